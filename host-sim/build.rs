//! Stamps the build with the commit it was built from (TUTELAGE_COMMIT), for the outputs of
//! the experiments: a result says which code made it. "unknown" outside a git checkout;
//! "-modified" if the sources differed from the commit when the build script last ran (it runs
//! again whenever the commit or the core's or host-sim's sources change).
//!
//! `TUTELAGE_SKIP_BROWSER=1` at build time marks the web pendant's browser tests ignored (cfg
//! `skip_browser`), so that a run without Chromium reports them as ignored, never as passed.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    println!("cargo::rerun-if-env-changed=TUTELAGE_SKIP_BROWSER");
    println!("cargo::rustc-check-cfg=cfg(skip_browser)");
    if std::env::var_os("TUTELAGE_SKIP_BROWSER").is_some_and(|v| !v.is_empty()) {
        println!("cargo::rustc-cfg=skip_browser");
    }

    println!("cargo::rerun-if-changed=src");
    println!("cargo::rerun-if-changed=../core/src");
    if let Some(head) = git(&["rev-parse", "--git-path", "HEAD"]) {
        println!("cargo::rerun-if-changed={head}");
    }
    if let Some(reference) = git(&["symbolic-ref", "-q", "HEAD"])
        && let Some(path) = git(&["rev-parse", "--git-path", &reference])
    {
        println!("cargo::rerun-if-changed={path}");
    }
    let commit = git(&["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".into());
    let modified =
        git(&["status", "--porcelain", "--", "../core", "."]).is_some_and(|s| !s.is_empty());
    let stamp = if modified {
        format!("{commit}-modified")
    } else {
        commit
    };
    println!("cargo::rustc-env=TUTELAGE_COMMIT={stamp}");
}
