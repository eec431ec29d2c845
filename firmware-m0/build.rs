//! Puts the board's `memory.x` (cortex-m-rt's `link.x` includes it) on the linker's path.

use std::{env, fs, path::PathBuf};

fn main() {
    let src = PathBuf::from("boards/microbit/memory.x");
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("OUT_DIR"));
    fs::copy(&src, out.join("memory.x")).expect("copy memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed={}", src.display());
    println!("cargo:rerun-if-changed=build.rs");
}
