//! A `StaticSession` is all zero bytes, so that a firmware's robot lives in `.bss` and its flash
//! carries no image of it (memory-budget.md, "The firmware"). The firmware test checks the
//! outcome (`.data` is empty) but only where QEMU and the ARM tools are installed; this checks
//! the cause on every host: every byte the compiler gives the `static`s below is zero.
//!
//! The bytes are read from `static`s, not from values on the stack: a `static`'s image (its
//! padding and never-written buffers included) is what the compiler hands the linker, and the
//! linker puts it in `.bss` only if all of it is zero. Reading padding as `u8` is beyond what
//! Rust defines (Miri would refuse it), which is why this view lives in a test and not in the
//! core: `read_volatile` reads the memory as it is, with nothing assumed about it.

use tutelage_core::{StaticSession, Stream, StreamRng};

/// The firmware's robot (`firmware-example`: `StaticSession<CELLS, BUFFER>`).
static FIRMWARE: StaticSession<64, 1024> = StaticSession::new();
/// A small robot, for parts of 16 KiB of RAM (memory-budget.md, "What fits").
static SMALL: StaticSession<50, 256> = StaticSession::new();
/// The stream every not-yet-booted learner holds.
static UNSEEDED: StreamRng = StreamRng::new(0, Stream::Learner);
/// Not zero: seed 7.
static SEEDED_7: StreamRng = StreamRng::new(7, Stream::Learner);
/// Not zero: the world's stream is variant 1.
static WORLD: StreamRng = StreamRng::new(0, Stream::World);

/// The offsets of `value`'s bytes that are not zero.
fn nonzero_bytes<T>(value: &'static T) -> Vec<usize> {
    let base = (value as *const T).cast::<u8>();
    (0..size_of::<T>())
        // SAFETY: `base + i` for `i < size_of::<T>()` lies in the `static`, which lives for
        // the whole run and is never written (no interior mutability is reached through it).
        .filter(|&i| unsafe { base.add(i).read_volatile() } != 0)
        .collect()
}

/// Fails with the offsets that are not zero (the first few), so that the field can be found.
fn assert_zero<T>(name: &str, value: &'static T) {
    let nonzero = nonzero_bytes(value);
    assert!(
        nonzero.is_empty(),
        "{name}: {} of its {} bytes are not zero, at offsets {:?}...",
        nonzero.len(),
        size_of::<T>(),
        &nonzero[..nonzero.len().min(16)]
    );
}

#[test]
fn a_static_session_is_all_zero_bytes() {
    assert_zero("StaticSession<64, 1024>", &FIRMWARE);
    assert_zero("StaticSession<50, 256>", &SMALL);
}

#[test]
fn an_unseeded_learner_stream_is_all_zero_bytes() {
    assert_zero("StreamRng::new(0, Stream::Learner)", &UNSEEDED);
}

/// The check sees the bytes: a seed or a stream that is not zero shows up.
#[test]
fn a_stream_that_is_not_zero_is_seen() {
    assert!(!nonzero_bytes(&SEEDED_7).is_empty());
    assert!(!nonzero_bytes(&WORLD).is_empty());
    // The seed is a u64 in the stream, 7 in one of its bytes, whatever the field order.
    assert_eq!(nonzero_bytes(&SEEDED_7).len(), 1);
}
