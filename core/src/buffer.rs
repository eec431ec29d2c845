//! The instruction buffer `B`: a fixed-capacity ring of the instructions given, each a
//! `(state, action, teacher)` [`Instruction`] (a *pair* below: the state and the action wanted
//! there, tagged with who wanted it), and uniform sampling of a batch without replacement, from
//! all pairs or from one teacher's.
//!
//! The authors' buffer is unbounded. Here the capacity is the const generic `B` and a runtime
//! limit `1 <= limit <= B` says how many pairs are kept; when full, a new pair evicts the oldest.
//! With a limit at least the number of instructions a run gives, nothing is ever evicted and
//! the buffer behaves exactly like an unbounded one.

use crate::random::below;
use crate::teachers::Teacher;
use crate::world::Action;
use core::num::NonZeroUsize;
use rand_core::Rng;

/// Largest batch the learner samples per instruction (the paper uses 100).
pub const MAX_BATCH: usize = 256;

/// One instruction: in `state`, `teacher` wanted `action`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Instruction {
    /// Row-major state index.
    pub state: u16,
    /// The instructed action.
    pub action: Action,
    /// Who gave it ([`Teacher::FIRST`] unless several teachers are told apart).
    pub teacher: Teacher,
}

/// An invalid buffer limit: it must be in `1..=B`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LimitError;

/// A ring of at most `limit <= B` instructions, oldest first.
#[derive(Clone, Debug)]
pub struct InstructionBuffer<const B: usize> {
    items: [Instruction; B],
    /// Index of the oldest pair; the ring wraps at the limit, not at `B`.
    start: usize,
    len: usize,
    /// The runtime limit; `None` is the whole capacity `B`. (So an empty buffer at full
    /// capacity is all zero bytes and a `static` of it costs no flash; and the ring's `%` is by
    /// a `NonZeroUsize`, which has no division-by-zero panic path.)
    limit: Option<NonZeroUsize>,
}

impl<const B: usize> Default for InstructionBuffer<B> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const B: usize> InstructionBuffer<B> {
    /// What unused slots hold: all zero bytes (`Up` is action 0), see `limit`.
    const FILLER: Instruction = Instruction {
        state: 0,
        action: Action::Up,
        teacher: Teacher::FIRST,
    };

    /// The capacity as a ring modulus.
    const CAPACITY: NonZeroUsize = match NonZeroUsize::new(B) {
        Some(b) => b,
        None => NonZeroUsize::MIN,
    };

    /// An empty buffer whose limit is the full capacity `B`.
    ///
    /// `B` must be in `1..=65536` (indices are sampled as `u16`); other sizes fail to compile.
    pub const fn new() -> Self {
        const {
            assert!(
                B >= 1 && B <= 1 << 16,
                "buffer capacity must be in 1..=65536"
            );
        }
        InstructionBuffer {
            items: [Self::FILLER; B],
            start: 0,
            len: 0,
            limit: None,
        }
    }

    #[inline]
    fn modulus(&self) -> NonZeroUsize {
        match self.limit {
            Some(l) => l,
            None => Self::CAPACITY,
        }
    }

    /// The capacity `B`.
    pub const fn capacity(&self) -> usize {
        B
    }

    /// The runtime limit: at most this many pairs are kept.
    pub const fn limit(&self) -> usize {
        match self.limit {
            Some(l) => l.get(),
            None => B,
        }
    }

    /// Sets the limit. If fewer pairs than are stored are allowed, the oldest are dropped.
    pub fn set_limit(&mut self, limit: usize) -> Result<(), LimitError> {
        let new = NonZeroUsize::new(limit)
            .filter(|l| l.get() <= B)
            .ok_or(LimitError)?;
        // Lay the pairs out oldest-first from index 0 so the ring can wrap at the new limit.
        let (limit, start) = (self.limit(), self.start % self.modulus());
        rotate(self.items.get_mut(..limit), start);
        self.start = 0;
        if self.len > new.get() {
            let drop = self.len - new.get();
            rotate(self.items.get_mut(..self.len), drop);
            self.len = new.get();
        }
        self.limit = (new.get() != B).then_some(new);
        Ok(())
    }

    /// Number of stored pairs.
    pub const fn len(&self) -> usize {
        self.len
    }

    /// Whether no pair is stored.
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Removes every pair.
    pub fn clear(&mut self) {
        self.start = 0;
        self.len = 0;
    }

    /// The `i`-th oldest pair.
    pub fn get(&self, i: usize) -> Option<Instruction> {
        if i >= self.len {
            return None;
        }
        self.items.get((self.start + i) % self.modulus()).copied()
    }

    /// The pairs, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = Instruction> + Clone + '_ {
        (0..self.len).filter_map(|i| self.get(i))
    }

    /// Appends a pair, evicting the oldest if the buffer is at its limit; returns the evicted
    /// pair.
    pub fn push(&mut self, x: Instruction) -> Option<Instruction> {
        let limit = self.modulus();
        if self.len < limit.get() {
            if let Some(slot) = self.items.get_mut((self.start + self.len) % limit) {
                *slot = x;
            }
            self.len += 1;
            None
        } else {
            let evicted = self.items.get_mut(self.start).map(|slot| {
                let old = *slot;
                *slot = x;
                old
            });
            self.start = (self.start + 1) % limit;
            evicted
        }
    }

    /// Takes back the last [`push`](Self::push), given what it returned, restoring the pair it
    /// evicted. Only valid right after that push (the learner's rollback).
    pub(crate) fn undo(&mut self, evicted: Option<Instruction>) {
        match evicted {
            None => self.len = self.len.saturating_sub(1),
            Some(old) => {
                let limit = self.modulus();
                self.start = (self.start + limit.get() - 1) % limit;
                if let Some(slot) = self.items.get_mut(self.start) {
                    *slot = old;
                }
            }
        }
    }

    /// Writes the positions (`0..len`, oldest = 0) of a uniformly random subset of
    /// `min(k, len, MAX_BATCH)` distinct pairs into `out` and returns how many it wrote.
    ///
    /// If the whole buffer fits in the batch, the batch is the buffer in order and no random
    /// number is drawn; otherwise Floyd's algorithm draws exactly one number per chosen pair.
    pub fn sample<R: Rng + ?Sized>(
        &self,
        k: usize,
        rng: &mut R,
        out: &mut [u16; MAX_BATCH],
    ) -> usize {
        floyd(self.len, k, rng, out)
    }

    /// [`sample`](Self::sample) among `teacher`'s pairs only: draws as `sample` would from a
    /// buffer holding just those pairs (in their order), and writes their positions in this
    /// buffer. (A fit of one teacher then sees exactly what a learner taught by that teacher
    /// alone would.)
    pub fn sample_of<R: Rng + ?Sized>(
        &self,
        teacher: Teacher,
        k: usize,
        rng: &mut R,
        out: &mut [u16; MAX_BATCH],
    ) -> usize {
        let theirs = self.iter().filter(|x| x.teacher == teacher).count();
        let count = floyd(theirs, k, rng, out);
        // Ranks among the teacher's pairs -> positions in the buffer.
        for o in out.iter_mut().take(count) {
            let rank = usize::from(*o);
            let at = (0..self.len)
                .filter(|&i| self.get(i).is_some_and(|x| x.teacher == teacher))
                .nth(rank);
            *o = at.map_or(0, |i| i as u16);
        }
        count
    }
}

/// Positions `0..n` of a uniformly random subset of `min(k, n, MAX_BATCH)` of `n` items into
/// `out` (see [`InstructionBuffer::sample`]); returns how many.
fn floyd<R: Rng + ?Sized>(n: usize, k: usize, rng: &mut R, out: &mut [u16; MAX_BATCH]) -> usize {
    let k = k.min(n).min(MAX_BATCH);
    if k == n {
        for (i, o) in out.iter_mut().enumerate().take(n) {
            *o = i as u16;
        }
        return n;
    }
    let mut count = 0;
    for j in (n - k)..n {
        let t = below(rng, j as u32 + 1) as u16;
        let chosen = out.get(..count).unwrap_or(&[]);
        let pick = if chosen.contains(&t) { j as u16 } else { t };
        if let Some(o) = out.get_mut(count) {
            *o = pick;
        }
        count += 1;
    }
    count
}

/// Rotates `slice` left by `mid`; the explicit bound keeps `rotate_left`'s assertion (a panic
/// path) out of the firmware.
fn rotate(slice: Option<&mut [Instruction]>, mid: usize) {
    if let Some(s) = slice
        && mid <= s.len()
    {
        s.rotate_left(mid);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;
    use rand_xorshift::XorShiftRng;

    fn ins(s: u16) -> Instruction {
        Instruction {
            state: s,
            action: Action::Up,
            teacher: Teacher::FIRST,
        }
    }

    #[test]
    #[cfg_attr(feature = "one-teacher", ignore = "several teachers")]
    fn a_teachers_batch_is_the_one_a_buffer_of_theirs_alone_gives() {
        let second = Teacher::new(1).unwrap();
        let (mut mixed, mut theirs) = (
            InstructionBuffer::<64>::new(),
            InstructionBuffer::<64>::new(),
        );
        for s in 0..40u16 {
            let t = if s % 3 == 0 { second } else { Teacher::FIRST };
            mixed.push(Instruction {
                teacher: t,
                ..ins(s)
            });
            if t == second {
                theirs.push(ins(s));
            }
        }
        for k in [1, 5, 13, 14, 100] {
            let (mut a, mut b) = ([0u16; MAX_BATCH], [0u16; MAX_BATCH]);
            let mut ra = XorShiftRng::seed_from_u64(k as u64);
            let mut rb = ra.clone();
            let n = mixed.sample_of(second, k, &mut ra, &mut a);
            assert_eq!(n, theirs.sample(k, &mut rb, &mut b));
            assert_eq!(ra, rb, "k {k}: the same draws");
            for (&i, &j) in a.iter().zip(&b).take(n) {
                let (x, y) = (
                    mixed.get(usize::from(i)).unwrap(),
                    theirs.get(usize::from(j)).unwrap(),
                );
                assert_eq!((x.state, x.teacher), (y.state, second), "k {k}");
            }
        }
    }

    fn states<const B: usize>(b: &InstructionBuffer<B>) -> [u16; 8] {
        let mut out = [u16::MAX; 8];
        for (o, x) in out.iter_mut().zip(b.iter()) {
            *o = x.state;
        }
        out
    }

    #[test]
    fn ring_evicts_the_oldest_at_the_limit() {
        let mut b = InstructionBuffer::<8>::new();
        b.set_limit(3).unwrap();
        for s in 0..5 {
            b.push(ins(s));
        }
        assert_eq!(b.len(), 3);
        assert_eq!(&states(&b)[..3], &[2, 3, 4]);
        let p = b.push(ins(5));
        assert_eq!(p, Some(ins(2)));
        b.undo(p);
        assert_eq!(&states(&b)[..3], &[2, 3, 4]);
        b.set_limit(2).unwrap();
        assert_eq!(&states(&b)[..2], &[3, 4]);
        b.set_limit(8).unwrap();
        b.push(ins(9));
        assert_eq!(&states(&b)[..3], &[3, 4, 9]);
        let p = b.push(ins(10));
        b.undo(p);
        assert_eq!(b.len(), 3);
        assert_eq!(b.set_limit(0), Err(LimitError));
        assert_eq!(b.set_limit(9), Err(LimitError));
        assert_eq!(b.get(3), None);
    }

    #[test]
    fn sampling_is_without_replacement_and_uniform() {
        let mut b = InstructionBuffer::<64>::new();
        for s in 0..40 {
            b.push(ins(s));
        }
        let mut rng = XorShiftRng::seed_from_u64(7);
        let mut out = [0u16; MAX_BATCH];
        let mut hits = [0u32; 40];
        for _ in 0..4000 {
            let k = b.sample(10, &mut rng, &mut out);
            assert_eq!(k, 10);
            let mut seen = [false; 40];
            for &i in &out[..k] {
                assert!(!seen[i as usize], "repeated index");
                seen[i as usize] = true;
                hits[i as usize] += 1;
            }
        }
        // Each index is chosen with probability 1/4: 1000 expected, sd ~27.
        for h in hits {
            assert!((850..1150).contains(&h), "{hits:?}");
        }
        // A batch at least as large as the buffer is the whole buffer, in order.
        let k = b.sample(100, &mut rng, &mut out);
        assert_eq!(k, 40);
        assert!(out[..40].iter().enumerate().all(|(i, &x)| x as usize == i));
    }
}
