//! Chooses the board's `memory.x` (cortex-m-rt's `link.x` includes it) by Cargo feature.

use std::{env, fs, path::PathBuf};

fn main() {
    // The small layout first: the default features keep board-mps2-an386 on beside it.
    let board = if env::var_os("CARGO_FEATURE_BOARD_MPS2_AN386_SMALL").is_some() {
        "mps2-an386-small"
    } else if env::var_os("CARGO_FEATURE_BOARD_MPS2_AN386").is_some() {
        "mps2-an386"
    } else {
        panic!("select a board feature, e.g. --features board-mps2-an386");
    };
    let src = PathBuf::from(format!("boards/{board}/memory.x"));
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("OUT_DIR"));
    fs::copy(&src, out.join("memory.x")).expect("copy memory.x");
    // cortex-m-rt's `device` feature (the small build's own interrupt vectors) has link.x
    // include a device.x naming the interrupt handlers: the firmware handles none.
    if env::var_os("CARGO_FEATURE_SMALL").is_some() {
        fs::write(out.join("device.x"), "/* no interrupt handlers */\n").expect("write device.x");
    }
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed={}", src.display());
    println!("cargo:rerun-if-changed=build.rs");

    // The pairing key is compiled in: check it here, so that a bad one fails the build.
    println!("cargo:rerun-if-env-changed=TUTELAGE_PAIRING_KEY");
    if env::var_os("CARGO_FEATURE_AUTH").is_some() {
        let key = env::var("TUTELAGE_PAIRING_KEY").unwrap_or_default();
        if key.len() != 64 || !key.bytes().all(|b| b.is_ascii_hexdigit()) {
            panic!(
                "feature auth: set TUTELAGE_PAIRING_KEY to the pairing key, 64 hex digits \
                 (e.g. `openssl rand -hex 32`); it is {} characters",
                key.len()
            );
        }
    }
}
