//! `TUTELAGE_SKIP_QEMU=1` at build time marks the QEMU firmware tests ignored (cfg
//! `skip_qemu`), so that a run without QEMU reports them as ignored, never as passed.

fn main() {
    println!("cargo::rerun-if-env-changed=TUTELAGE_SKIP_QEMU");
    println!("cargo::rustc-check-cfg=cfg(skip_qemu)");
    if std::env::var_os("TUTELAGE_SKIP_QEMU").is_some_and(|v| !v.is_empty()) {
        println!("cargo::rustc-cfg=skip_qemu");
    }
}
