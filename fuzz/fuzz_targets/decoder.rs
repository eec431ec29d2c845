#![no_main]
//! `cargo +nightly fuzz run decoder` (from the repository root): arbitrary bytes into the frame
//! decoder and the robot session, plain and keyed.

use libfuzzer_sys::fuzz_target;

include!("../harness.rs");

fuzz_target!(|data: &[u8]| {
    exercise(data);
    exercise_keyed(data);
});
