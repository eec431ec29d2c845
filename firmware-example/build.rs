//! Chooses the board's `memory.x` (cortex-m-rt's `link.x` includes it) by Cargo feature.

use std::{env, fs, path::PathBuf};

fn main() {
    let board = if env::var_os("CARGO_FEATURE_BOARD_MPS2_AN386").is_some() {
        "mps2-an386"
    } else {
        panic!("select a board feature, e.g. --features board-mps2-an386");
    };
    let src = PathBuf::from(format!("boards/{board}/memory.x"));
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("OUT_DIR"));
    fs::copy(&src, out.join("memory.x")).expect("copy memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed={}", src.display());
    println!("cargo:rerun-if-changed=build.rs");
}
