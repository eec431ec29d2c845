//! A fault-injecting link, in the spirit of smoltcp's `FaultInjector`: seeded, frame-aware
//! drops, duplicates, corruption and delays in both directions.
//!
//! `--link-faults drop=0.05,corrupt=0.05,dup=0.05,delay=0.02,seed=7` wraps a link so that each
//! frame (the bytes up to and including a `0x00`) passing either way is, independently:
//! dropped with probability `drop`; else one random byte of it is XOR-ed with a random
//! non-zero value with probability `corrupt`; sent twice with probability `dup`; and held for
//! `delay-ms` (default 300) before it is sent with probability `delay`. Bytes that are not yet a
//! whole frame pass through with the frame they end up in.

use crate::link::Link;
use rand_core::{Rng, SeedableRng};
use rand_xorshift::XorShiftRng;
use std::collections::VecDeque;
use std::io::{self, Read, Write};
use std::time::Duration;

/// Fault rates of a [`FaultyLink`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Faults {
    /// Probability that a frame is dropped.
    pub drop: f64,
    /// Probability that a frame has one byte corrupted.
    pub corrupt: f64,
    /// Probability that a frame is sent twice.
    pub dup: f64,
    /// Probability that a frame is delayed.
    pub delay: f64,
    /// How long a delayed frame is held.
    pub delay_time: Duration,
    /// Seed of the faults' own random stream.
    pub seed: u64,
}

impl Default for Faults {
    fn default() -> Self {
        Faults {
            drop: 0.0,
            corrupt: 0.0,
            dup: 0.0,
            delay: 0.0,
            delay_time: Duration::from_millis(300),
            seed: 0,
        }
    }
}

/// A fault specification that does not parse.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FaultsError {
    /// A part without `=`.
    #[error("link fault {part:?} is not KEY=VALUE")]
    NotKeyValue {
        /// The part.
        part: String,
    },
    /// A probability that is not a number.
    #[error("{key}={value}: not a number")]
    NotNumber {
        /// The key.
        key: String,
        /// Its value.
        value: String,
    },
    /// A probability outside `[0, 1]`.
    #[error("{key}={value}: a probability must be in [0, 1]")]
    NotProbability {
        /// The key.
        key: String,
        /// Its value.
        value: String,
    },
    /// A delay or seed that is not a whole number.
    #[error("{key}={value}: not a whole number")]
    NotWhole {
        /// The key.
        key: String,
        /// Its value.
        value: String,
    },
    /// A key that names no fault.
    #[error("unknown link fault {key:?}: use drop, corrupt, dup, delay, delay-ms, seed")]
    UnknownKey {
        /// The key.
        key: String,
    },
}

impl std::str::FromStr for Faults {
    type Err = FaultsError;

    /// Parses `drop=P,corrupt=P,dup=P,delay=P,delay-ms=MS,seed=S` (any subset, any order).
    fn from_str(text: &str) -> Result<Self, FaultsError> {
        let mut f = Faults::default();
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (key, value) = part
                .split_once('=')
                .ok_or_else(|| FaultsError::NotKeyValue {
                    part: part.to_string(),
                })?;
            let (k, v) = (key.to_string(), value.to_string());
            let prob = || -> Result<f64, FaultsError> {
                let p: f64 = value.parse().map_err(|_| FaultsError::NotNumber {
                    key: k.clone(),
                    value: v.clone(),
                })?;
                if !(0.0..=1.0).contains(&p) {
                    return Err(FaultsError::NotProbability {
                        key: k.clone(),
                        value: v.clone(),
                    });
                }
                Ok(p)
            };
            let whole = || FaultsError::NotWhole {
                key: k.clone(),
                value: v.clone(),
            };
            match key {
                "drop" => f.drop = prob()?,
                "corrupt" => f.corrupt = prob()?,
                "dup" => f.dup = prob()?,
                "delay" => f.delay = prob()?,
                "delay-ms" => {
                    f.delay_time = Duration::from_millis(value.parse().map_err(|_| whole())?)
                }
                "seed" => f.seed = value.parse().map_err(|_| whole())?,
                _ => return Err(FaultsError::UnknownKey { key: k }),
            }
        }
        Ok(f)
    }
}

/// Counts of what a [`FaultyLink`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultCounts {
    /// Frames seen.
    pub frames: u64,
    /// Frames dropped.
    pub dropped: u64,
    /// Frames corrupted.
    pub corrupted: u64,
    /// Frames duplicated.
    pub duplicated: u64,
    /// Frames delayed.
    pub delayed: u64,
}

/// One direction's bytes that are not yet a whole frame.
#[derive(Default)]
struct Direction {
    pending: Vec<u8>,
}

/// The fault decisions, shared by both directions: rates, their random stream, counts.
struct Injector {
    faults: Faults,
    rng: XorShiftRng,
    counts: FaultCounts,
}

impl Injector {
    /// Appends `bytes` to `dir`; returns the whole frames completed, with faults applied (and
    /// after the delay, if one of them is delayed).
    fn pass(&mut self, dir: &mut Direction, bytes: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        let mut delay = false;
        for &b in bytes {
            dir.pending.push(b);
            if b != 0 {
                continue;
            }
            let mut frame = std::mem::take(&mut dir.pending);
            self.counts.frames += 1;
            if chance(&mut self.rng, self.faults.drop) {
                self.counts.dropped += 1;
                continue;
            }
            if chance(&mut self.rng, self.faults.corrupt) && frame.len() > 1 {
                let i = tutelage_core::below(&mut self.rng, frame.len() as u32 - 1);
                frame[i as usize] ^= (self.rng.next_u32() % 255 + 1) as u8;
                self.counts.corrupted += 1;
            }
            if chance(&mut self.rng, self.faults.delay) {
                self.counts.delayed += 1;
                delay = true;
            }
            out.extend_from_slice(&frame);
            if chance(&mut self.rng, self.faults.dup) {
                self.counts.duplicated += 1;
                out.extend_from_slice(&frame);
            }
        }
        if delay {
            std::thread::sleep(self.faults.delay_time);
        }
        out
    }
}

fn chance(rng: &mut XorShiftRng, p: f64) -> bool {
    p > 0.0 && ((rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)) < p
}

/// A link with faults injected into both directions.
pub struct FaultyLink {
    inner: Box<dyn Link>,
    injector: Injector,
    outgoing: Direction,
    incoming: Direction,
    ready: VecDeque<u8>,
}

impl FaultyLink {
    /// Wraps `inner`.
    pub fn new(inner: Box<dyn Link>, faults: Faults) -> Self {
        FaultyLink {
            inner,
            injector: Injector {
                rng: XorShiftRng::seed_from_u64(faults.seed),
                faults,
                counts: FaultCounts::default(),
            },
            outgoing: Direction::default(),
            incoming: Direction::default(),
            ready: VecDeque::new(),
        }
    }

    /// What the faults did so far.
    pub fn counts(&self) -> FaultCounts {
        self.injector.counts
    }
}

impl Read for FaultyLink {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        while self.ready.is_empty() {
            let mut raw = [0u8; 512];
            let n = self.inner.read(&mut raw)?;
            if n == 0 {
                return Ok(0);
            }
            let frames = self.injector.pass(&mut self.incoming, &raw[..n]);
            self.ready.extend(frames);
        }
        let n = buf.len().min(self.ready.len());
        for (b, r) in buf.iter_mut().zip(self.ready.drain(..n)) {
            *b = r;
        }
        Ok(n)
    }
}

impl Write for FaultyLink {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let frames = self.injector.pass(&mut self.outgoing, buf);
        self.inner.write_all(&frames)?;
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

impl Link for FaultyLink {
    fn set_timeout(&mut self, timeout: Option<Duration>) -> io::Result<()> {
        self.inner.set_timeout(timeout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_with_clear_errors() {
        let f: Faults = "drop=0.05,corrupt=0.1,dup=0.2,delay=0.01,delay-ms=50,seed=3"
            .parse()
            .unwrap();
        assert_eq!(
            (f.drop, f.corrupt, f.dup, f.delay, f.seed),
            (0.05, 0.1, 0.2, 0.01, 3)
        );
        assert_eq!(f.delay_time, Duration::from_millis(50));
        let s = String::from;
        for (bad, want, words) in [
            (
                "drop",
                FaultsError::NotKeyValue { part: s("drop") },
                "KEY=VALUE",
            ),
            (
                "drop=2",
                FaultsError::NotProbability {
                    key: s("drop"),
                    value: s("2"),
                },
                "[0, 1]",
            ),
            (
                "drop=x",
                FaultsError::NotNumber {
                    key: s("drop"),
                    value: s("x"),
                },
                "not a number",
            ),
            (
                "seed=-1",
                FaultsError::NotWhole {
                    key: s("seed"),
                    value: s("-1"),
                },
                "not a whole number",
            ),
            (
                "lose=0.1",
                FaultsError::UnknownKey { key: s("lose") },
                "unknown link fault",
            ),
        ] {
            let e = bad.parse::<Faults>().unwrap_err();
            assert_eq!(e, want, "{bad}");
            assert!(e.to_string().contains(words), "{bad}: {e}");
        }
    }

    #[test]
    fn frames_are_faulted_at_the_given_rates() {
        let faults = Faults {
            drop: 0.1,
            corrupt: 0.1,
            dup: 0.1,
            seed: 1,
            ..Faults::default()
        };
        let mut injector = Injector {
            rng: XorShiftRng::seed_from_u64(faults.seed),
            faults,
            counts: FaultCounts::default(),
        };
        let mut dir = Direction::default();
        let mut out = Vec::new();
        let frame = [5u8, 1, 2, 3, 4, 0];
        for _ in 0..10_000 {
            out.extend(injector.pass(&mut dir, &frame));
        }
        let counts = injector.counts;
        assert_eq!(counts.frames, 10_000);
        for n in [counts.dropped, counts.duplicated] {
            assert!((800..1200).contains(&n), "{counts:?}");
        }
        // Corruption is decided only for frames that were not dropped.
        assert!((700..1100).contains(&counts.corrupted), "{counts:?}");
        // A corrupted byte may itself become a delimiter, so there may be more.
        let delivered = 10_000 - counts.dropped + counts.duplicated;
        let zeros = out.iter().filter(|&&b| b == 0).count() as u64;
        assert!(zeros >= delivered && zeros <= delivered + counts.corrupted);
    }
}
