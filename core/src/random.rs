//! The random streams of a run, and the one way numbers are drawn from them.
//!
//! Every random choice of a run comes from one of two seeded `XorShiftRng` streams
//! ([`Stream`]): the learner's own (instruction batches) and the world's (start cells, a
//! teacher's mixing and noise), so that one seed fixes a run bit for bit whether the learner runs
//! in host-sim or on a microcontroller taught by a pendant. docs/model.md ("Random streams")
//! lists every draw in order.
//!
//! [`below`] is written here rather than taken from `rand`'s `gen_range`: `rand` does not
//! promise that its distributions draw the same numbers across versions, and the draw order is
//! part of the project's documented behaviour (the host and the firmware must consume a stream
//! identically for years of releases). Lemire's method is a dozen lines and fixes both the
//! numbers and how many are drawn.

use rand_core::Rng;
use rand_xorshift::XorShiftRng;

/// The two random streams of a run. Each is an `XorShiftRng` seeded from the run's seed and
/// the stream's number, so one seed fixes a run bit for bit wherever the learner runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stream {
    /// The learner's own stream (number 1): it samples instruction batches.
    Learner,
    /// Whoever plays the world and the teacher (number 2): start cells, mixing, teacher noise.
    World,
}

impl Stream {
    /// The stream's number in the seed formula of [`stream_rng`]. (Not the enum's
    /// discriminant: `Learner` is variant 0, so that a not-yet-seeded [`StreamRng`] is all zero
    /// bytes and a `static` robot costs no flash.)
    pub const fn number(self) -> u64 {
        match self {
            Stream::Learner => 1,
            Stream::World => 2,
        }
    }
}

/// The generator of `stream` for a run with seed `seed`:
/// `XorShiftRng::seed_from_u64(seed ^ (stream * 0x9E37_79B9_7F4A_7C15))`.
pub fn stream_rng(seed: u64, stream: Stream) -> XorShiftRng {
    use rand_core::SeedableRng;
    XorShiftRng::seed_from_u64(seed ^ stream.number().wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// The generator of `stream_rng(seed, stream)`, seeded on its first draw.
///
/// [`StreamRng::new`] is `const`, so a learner can be built in a `static` at compile time
/// (firmware then needs no start-up copy of it on its stack); the numbers it draws are exactly
/// those of [`stream_rng`]`(seed, stream)`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StreamRng {
    seed: u64,
    stream: Stream,
    rng: Generator,
}

/// A stream's generator, once it is seeded.
///
/// `repr(u8)` with `Unseeded = 0` fixes the layout (a tag byte, then the generator's fields),
/// so that an unseeded stream is a zero byte and padding, which an `Option<XorShiftRng>`'s
/// `None` is not guaranteed to be (see `session::StaticSession`). Not a flag beside a
/// generator, as the session's episode is: `XorShiftRng` has no `const` constructor to fill
/// an unseeded stream's generator with.
#[derive(Clone, Debug, PartialEq, Eq)]
#[repr(u8)]
enum Generator {
    Unseeded = 0,
    Seeded(XorShiftRng) = 1,
}

impl StreamRng {
    /// The stream `stream` of seed `seed`, not yet seeded.
    pub const fn new(seed: u64, stream: Stream) -> Self {
        StreamRng {
            seed,
            stream,
            rng: Generator::Unseeded,
        }
    }

    /// Continues from a generator's state (as saved in a snapshot).
    pub fn from_state(rng: XorShiftRng) -> Self {
        StreamRng {
            seed: 0,
            stream: Stream::Learner,
            rng: Generator::Seeded(rng),
        }
    }

    /// The generator's state: what it will draw next.
    pub fn state(&self) -> XorShiftRng {
        match &self.rng {
            Generator::Seeded(rng) => rng.clone(),
            Generator::Unseeded => stream_rng(self.seed, self.stream),
        }
    }

    /// `draw` on the generator, seeding it first if it is not yet.
    fn draw<T>(&mut self, draw: impl FnOnce(&mut XorShiftRng) -> T) -> T {
        if let Generator::Unseeded = self.rng {
            self.rng = Generator::Seeded(stream_rng(self.seed, self.stream));
        }
        match &mut self.rng {
            Generator::Seeded(rng) => draw(rng),
            // Never taken (seeded just above: the compiler drops this arm), but a `&mut` to
            // the generator cannot be had without it, and `unreachable!` would be a panic path.
            Generator::Unseeded => draw(&mut stream_rng(self.seed, self.stream)),
        }
    }
}

impl rand_core::TryRng for StreamRng {
    type Error = core::convert::Infallible;

    fn try_next_u32(&mut self) -> Result<u32, Self::Error> {
        Ok(self.draw(|rng| rng.next_u32()))
    }

    fn try_next_u64(&mut self) -> Result<u64, Self::Error> {
        Ok(self.draw(|rng| rng.next_u64()))
    }

    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Self::Error> {
        self.draw(|rng| rng.fill_bytes(dst));
        Ok(())
    }
}

/// A uniform integer in `0..n` (Lemire's multiply-and-reject, unbiased).
pub fn below<R: Rng + ?Sized>(rng: &mut R, n: u32) -> u32 {
    let Some(n) = core::num::NonZeroU32::new(n) else {
        return 0;
    };
    let threshold = n.get().wrapping_neg() % n;
    loop {
        let m = u64::from(rng.next_u32()) * u64::from(n.get());
        if (m as u32) >= threshold {
            return (m >> 32) as u32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stream_rng_draws_like_the_stream() {
        let mut lazy = StreamRng::new(5, Stream::Learner);
        let mut eager = stream_rng(5, Stream::Learner);
        assert_eq!(lazy.state(), eager);
        for _ in 0..10 {
            assert_eq!(lazy.next_u32(), eager.next_u32());
        }
        assert_eq!(lazy.next_u64(), eager.next_u64());
        assert_eq!(lazy.state(), eager);
        let mut resumed = StreamRng::from_state(eager.clone());
        assert_eq!(resumed.next_u32(), eager.next_u32());
    }

    #[test]
    fn streams_differ() {
        let mut a = stream_rng(1, Stream::Learner);
        let mut b = stream_rng(1, Stream::World);
        let mut c = stream_rng(1, Stream::Learner);
        assert_ne!(a.next_u64(), b.next_u64());
        assert_eq!(stream_rng(1, Stream::Learner).next_u64(), c.next_u64());
    }

    #[test]
    fn below_stays_below() {
        let mut rng = stream_rng(1, Stream::World);
        for n in [1u32, 2, 3, 7, 100, 65536] {
            for _ in 0..100 {
                assert!(below(&mut rng, n) < n);
            }
        }
        assert_eq!(below(&mut rng, 0), 0);
    }
}
