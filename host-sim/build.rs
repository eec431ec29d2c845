//! `TUTELAGE_SKIP_BROWSER=1` at build time marks the browser tests ignored (cfg
//! `skip_browser`), so that a run without Chromium reports them as ignored, never as passed.

fn main() {
    println!("cargo::rerun-if-env-changed=TUTELAGE_SKIP_BROWSER");
    println!("cargo::rustc-check-cfg=cfg(skip_browser)");
    if std::env::var_os("TUTELAGE_SKIP_BROWSER").is_some_and(|v| !v.is_empty()) {
        println!("cargo::rustc-cfg=skip_browser");
    }
}
