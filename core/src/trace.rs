//! Eligibility traces for evaluative feedback: a score also credits the steps before it.
//!
//! A teacher who scores what the agent did a moment ago, or a forward-looking teacher whose
//! score says more about where the agent is heading than about the last step, gives feedback
//! that belongs to several recent state-actions. With a trace of length `K` and decay
//! `lambda`, a score `f` of the announced action `a_0` at `s_0` updates, on one solve,
//!
//! ```text
//! w <- w + sum_{k=0}^{K-1} alpha * lambda^k * clip(f / pi(a_k|s_k), -1, 1) * grad log pi(a_k|s_k)
//! ```
//!
//! where `(s_k, a_k)`, `k >= 1`, are the episode's steps before it, most recent first (fewer at
//! the start of an episode). The `k = 0` term is the plain update, computed exactly as without a
//! trace; terms whose weight `lambda^k` (repeated f32 products) is 0 are skipped, so `lambda = 0`
//! or `K = 1` is the plain update bit for bit.
//!
//! [`Recent`] is a fixed ring of the last [`MAX_TRACE`]` - 1` steps: no allocation, the same on
//! a microcontroller.

use crate::world::Action;
use core::fmt;

/// The longest trace: the scored step and 15 before it.
pub const MAX_TRACE: usize = 16;

/// How far back a score reaches.
///
/// Invariants (checked by [`Trace::new`]): `0 <= lambda <= 1`, `1 <= len <= MAX_TRACE`. All
/// bytes zero is [`Trace::OFF`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Trace {
    lambda: f32,
    // len - 1, so that zeroed memory is the plain update.
    earlier: u8,
}

/// A trace that is not one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TraceError {
    /// `lambda` is not in `[0, 1]`.
    Lambda,
    /// `len` is not in `1..=MAX_TRACE`.
    Len,
}

impl fmt::Display for TraceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TraceError::Lambda => f.write_str("the trace decay lambda must be in [0, 1]"),
            TraceError::Len => write!(f, "the trace length must be between 1 and {MAX_TRACE}"),
        }
    }
}

impl core::error::Error for TraceError {}

impl Trace {
    /// The plain update: a score credits only the step it is about.
    pub const OFF: Trace = Trace {
        lambda: 0.0,
        earlier: 0,
    };

    /// A trace of `len` steps (the scored one included) with decay `lambda`.
    pub fn new(lambda: f32, len: usize) -> Result<Trace, TraceError> {
        if !(0.0..=1.0).contains(&lambda) {
            return Err(TraceError::Lambda);
        }
        if !(1..=MAX_TRACE).contains(&len) {
            return Err(TraceError::Len);
        }
        Ok(Trace {
            lambda,
            earlier: (len - 1) as u8,
        })
    }

    /// The decay `lambda`.
    pub fn lambda(&self) -> f32 {
        self.lambda
    }

    /// Steps credited by a score, the scored one included.
    pub fn steps(&self) -> usize {
        usize::from(self.earlier) + 1
    }

    /// Whether a score credits only its own step (`len == 1` or `lambda == 0`).
    pub fn is_off(&self) -> bool {
        self.earlier == 0 || self.lambda == 0.0
    }

    /// How many earlier steps it can credit.
    pub(crate) fn earlier(&self) -> usize {
        usize::from(self.earlier)
    }
}

/// The episode's last steps, most recent first, at most [`MAX_TRACE`]` - 1` of them.
#[derive(Clone, Debug)]
pub(crate) struct Recent {
    steps: [(u16, u8); MAX_TRACE - 1],
    // Index of the most recent step; steps before it at head - 1, head - 2, ... (mod size).
    head: u8,
    len: u8,
}

impl Recent {
    /// No steps.
    pub(crate) const fn new() -> Self {
        Recent {
            steps: [(0, 0); MAX_TRACE - 1],
            head: 0,
            len: 0,
        }
    }

    /// Forgets every step (a new episode).
    pub(crate) fn clear(&mut self) {
        self.len = 0;
    }

    /// Records a step, forgetting the oldest when full.
    pub(crate) fn push(&mut self, state: u16, action: Action) {
        let size = self.steps.len();
        let head = (usize::from(self.head) + 1) % size;
        if let Some(slot) = self.steps.get_mut(head) {
            *slot = (state, action.index() as u8);
        }
        self.head = head as u8;
        self.len = (usize::from(self.len) + 1).min(size) as u8;
    }

    /// The steps, most recent first.
    pub(crate) fn iter(&self) -> impl Iterator<Item = (usize, Action)> + '_ {
        let size = self.steps.len();
        (0..usize::from(self.len)).filter_map(move |k| {
            let i = (usize::from(self.head) + size - k) % size;
            let &(s, a) = self.steps.get(i)?;
            Some((usize::from(s), Action::from_index(usize::from(a))?))
        })
    }
}

impl Default for Recent {
    fn default() -> Self {
        Recent::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn traces_are_checked() {
        assert_eq!(Trace::new(-0.1, 4), Err(TraceError::Lambda));
        assert_eq!(Trace::new(f32::NAN, 4), Err(TraceError::Lambda));
        assert_eq!(Trace::new(1.5, 4), Err(TraceError::Lambda));
        assert_eq!(Trace::new(0.5, 0), Err(TraceError::Len));
        assert_eq!(Trace::new(0.5, MAX_TRACE + 1), Err(TraceError::Len));
        let t = Trace::new(0.9, MAX_TRACE).unwrap();
        assert_eq!((t.lambda(), t.steps(), t.is_off()), (0.9, MAX_TRACE, false));
        assert!(Trace::new(0.0, 8).unwrap().is_off());
        assert!(Trace::new(0.9, 1).unwrap().is_off());
        assert_eq!(Trace::default(), Trace::OFF);
        assert_eq!(Trace::OFF.steps(), 1);
    }

    #[test]
    fn the_ring_keeps_the_last_steps_most_recent_first() {
        let mut r = Recent::new();
        assert_eq!(r.iter().count(), 0);
        for s in 0..40u16 {
            r.push(s, Action::ALL[usize::from(s) % 5]);
        }
        let got: heapless::Vec<(usize, Action), 16> = r.iter().collect();
        assert_eq!(got.len(), MAX_TRACE - 1);
        for (k, &(s, a)) in got.iter().enumerate() {
            assert_eq!(s, 39 - k);
            assert_eq!(a, Action::ALL[s % 5]);
        }
        r.clear();
        assert_eq!(r.iter().count(), 0);
        r.push(7, Action::Stay);
        assert_eq!(r.iter().next(), Some((7, Action::Stay)));
    }
}
