//! Several teachers: who gave a feedback, and a fit of the reward weights per teacher.
//!
//! One robot may be taught by up to [`MAX_TEACHERS`] people whose norms differ. The learner's
//! weights are the *joint* fit of everything it was told; beside them, with
//! `Learner::set_teachers(n)` for `n >= 2`, it keeps one fit per teacher: weights learnt by
//! the same two updates from that teacher's feedback alone, with a random stream of their own
//! (a copy of the learner's when the fits start). A fit never acts: the robot moves by its
//! joint policy, and every fit learns about those steps. Comparing the fits (their EPIC
//! distance, the colours one forbids and the other does not) shows whether the teachers
//! disagree; `docs/model.md` ("Teachers who disagree") states the rules.
//!
//! The instruction buffer is shared: every instruction carries its [`Teacher`], and a fit's
//! instruction update samples its batch from its own teacher's instructions only (so the
//! buffer limit caps all teachers' instructions together).

use crate::world::NUM_FEATURES;

/// Most teachers a learner tells apart (1 with the feature `one-teacher`: it keeps no fits).
#[cfg(not(feature = "one-teacher"))]
pub const MAX_TEACHERS: usize = 4;
/// Most teachers a learner tells apart (1 with the feature `one-teacher`: it keeps no fits).
// A constant, not a runtime check, so that with one teacher the optimiser proves every fit
// empty and drops the fits' updates, saves and restores from the build (a small part's flash).
#[cfg(feature = "one-teacher")]
pub const MAX_TEACHERS: usize = 1;

/// Most fits a learner keeps: [`MAX_TEACHERS`], or none if that is 1 (a single fit would be
/// the joint one).
pub(crate) const MAX_FITS: usize = if MAX_TEACHERS < 2 { 0 } else { MAX_TEACHERS };

/// A teacher's id, `0..MAX_TEACHERS`. A robot with one teacher hears only [`Teacher::FIRST`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Teacher(u8);

impl Teacher {
    /// Teacher 0: the only one unless several are set.
    pub const FIRST: Teacher = Teacher(0);

    /// The teacher with id `id`, if `id < MAX_TEACHERS`.
    pub const fn new(id: u8) -> Option<Teacher> {
        if (id as usize) < MAX_TEACHERS {
            Some(Teacher(id))
        } else {
            None
        }
    }

    /// The id, `0..MAX_TEACHERS`.
    pub const fn id(self) -> u8 {
        self.0
    }

    /// The id as an index.
    pub const fn index(self) -> usize {
        self.0 as usize
    }
}

/// One teacher's fit: reward weights and the random stream its batches are drawn from.
#[derive(Clone, Debug, PartialEq)]
pub struct Fit<R, const F: usize = NUM_FEATURES> {
    /// The fit's reward weights.
    pub weights: [f32; F],
    /// What the fit's instruction updates draw next.
    pub rng: R,
}

/// The fits of a learner's teachers: none (one teacher), or one for each of teachers
/// `0..count` with `2 <= count <= MAX_TEACHERS`.
#[derive(Clone, Debug)]
pub struct Fits<R, const F: usize = NUM_FEATURES> {
    /// 0 (no fits) or `2..=MAX_TEACHERS`: the constructors keep that.
    count: u8,
    // Slots `count..` are unused (their contents mean nothing). Not `Option`s: an empty
    // `Fits` of a zeroed stream must be all zero bytes (see `Learner::zeroed`), and an
    // `Option`'s `None` may be another bit pattern.
    weights: [[f32; F]; MAX_TEACHERS],
    rngs: [R; MAX_TEACHERS],
}

/// Fits are equal when they fit the same teachers alike (unused slots are not compared).
impl<R: PartialEq, const F: usize> PartialEq for Fits<R, F> {
    fn eq(&self, other: &Self) -> bool {
        self.count == other.count && self.iter().eq(other.iter())
    }
}

/// An invalid number of teachers: it must be in `1..=MAX_TEACHERS`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TeachersError;

impl core::fmt::Display for TeachersError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "the number of teachers must be between 1 and {MAX_TEACHERS}"
        )
    }
}

impl core::error::Error for TeachersError {}

impl<R: Clone, const F: usize> Fit<&R, F> {
    /// The fit with its own copy of the stream.
    pub fn cloned(&self) -> Fit<R, F> {
        Fit {
            weights: self.weights,
            rng: self.rng.clone(),
        }
    }
}

impl<R, const F: usize> Fits<R, F> {
    /// No fits, the unused slots holding `spare` (all zero bytes if those are).
    pub(crate) const fn off(spare: [R; MAX_TEACHERS]) -> Self {
        Fits {
            count: 0,
            weights: [[0.0; F]; MAX_TEACHERS],
            rngs: spare,
        }
    }

    /// How many fits are kept; 0 whenever [`MAX_FITS`] is, which the optimiser sees.
    fn count(&self) -> usize {
        if MAX_FITS == 0 {
            0
        } else {
            usize::from(self.count)
        }
    }

    /// How many teachers the learner tells apart: 1 (no fits) to [`MAX_TEACHERS`].
    pub fn teachers(&self) -> usize {
        self.count().max(1)
    }

    /// Whether fits are kept (two teachers or more).
    pub fn is_on(&self) -> bool {
        self.count() > 0
    }

    /// Teacher `t`'s fit, if fits are kept and `t` is one of the teachers.
    pub fn get(&self, t: Teacher) -> Option<Fit<&R, F>> {
        self.iter().nth(t.index())
    }

    /// Teacher `t`'s weights and stream, to update them.
    pub(crate) fn get_mut(&mut self, t: Teacher) -> Option<(&mut [f32; F], &mut R)> {
        if t.index() >= self.count() {
            return None;
        }
        Some((
            self.weights.get_mut(t.index())?,
            self.rngs.get_mut(t.index())?,
        ))
    }

    /// The fits in teacher order (empty with one teacher).
    pub fn iter(&self) -> impl Iterator<Item = Fit<&R, F>> + Clone + '_ {
        self.weights
            .iter()
            .zip(&self.rngs)
            .take(self.count())
            .map(|(w, rng)| Fit { weights: *w, rng })
    }

    /// Whether every fit's weights are finite.
    pub fn all_finite(&self) -> bool {
        self.iter().all(|f| f.weights.iter().all(|w| w.is_finite()))
    }
}

impl<R: Clone, const F: usize> Fits<R, F> {
    /// No fits (one teacher).
    pub fn none(spare: &R) -> Self {
        #[cfg(not(feature = "one-teacher"))]
        let spares = [spare.clone(), spare.clone(), spare.clone(), spare.clone()];
        #[cfg(feature = "one-teacher")]
        let spares = [spare.clone()];
        Fits::off(spares)
    }

    /// Fits for `teachers` teachers (`1` = none), each starting at weights 0 with a copy of
    /// `rng`.
    pub fn new(teachers: usize, rng: &R) -> Result<Self, TeachersError> {
        if !(1..=MAX_TEACHERS).contains(&teachers) {
            return Err(TeachersError);
        }
        let mut fits = Fits::none(rng);
        if teachers > 1 {
            // At most MAX_TEACHERS: checked above.
            fits.count = teachers as u8;
        }
        Ok(fits)
    }

    /// Fits from their slots in teacher order: none, or 2 to [`MAX_TEACHERS`] of them (a
    /// single fit is the joint one and is dropped); `spare` fills the unused slots.
    pub fn from_fits(
        fits: impl IntoIterator<Item = Fit<R, F>>,
        spare: &R,
    ) -> Result<Self, TeachersError> {
        let mut out = Fits::none(spare);
        let mut count = 0;
        for fit in fits {
            let (w, rng) = out
                .weights
                .get_mut(count)
                .zip(out.rngs.get_mut(count))
                .ok_or(TeachersError)?;
            (*w, *rng) = (fit.weights, fit.rng);
            count += 1;
        }
        // At most MAX_TEACHERS: more failed above.
        out.count = if count == 1 { 0 } else { count as u8 };
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[cfg_attr(feature = "one-teacher", ignore = "several teachers")]
    fn teacher_ids_are_checked() {
        assert_eq!(Teacher::new(3).map(Teacher::id), Some(3));
        assert_eq!(Teacher::new(4), None);
        assert_eq!(Teacher::default(), Teacher::FIRST);
    }

    #[test]
    fn one_teacher_keeps_no_fit() {
        let one = Fits::<u32>::new(1, &7u32).unwrap();
        assert_eq!(
            one,
            Fits::<u32>::none(&8u32),
            "unused slots are not compared"
        );
        assert!(!one.is_on());
        assert_eq!(one.teachers(), 1);
        assert_eq!(one.iter().count(), 0);
        assert_eq!(one.get(Teacher::FIRST), None);
    }

    #[test]
    #[cfg_attr(feature = "one-teacher", ignore = "several teachers")]
    fn fits_start_at_zero_with_the_stream_copied() {
        let f = Fits::<u32>::new(3, &7u32).unwrap();
        assert_eq!(f.teachers(), 3);
        assert!(f.iter().all(|x| x.weights == [0.0; 5] && *x.rng == 7));
        assert!(f.get(Teacher::new(2).unwrap()).is_some());
        assert!(f.get(Teacher::new(3).unwrap()).is_none());
    }

    #[test]
    #[cfg(feature = "one-teacher")]
    fn one_teacher_is_all_there_is() {
        assert_eq!((MAX_TEACHERS, MAX_FITS), (1, 0));
        assert_eq!(Teacher::new(1), None);
        assert_eq!(Fits::<u32>::new(2, &0u32), Err(TeachersError));
        let two = (0..2).map(|_| Fit {
            weights: [1.0; 5],
            rng: 0u32,
        });
        assert_eq!(Fits::<u32>::from_fits(two, &0u32), Err(TeachersError));
        assert!(!Fits::<u32>::new(1, &0u32).unwrap().is_on());
    }

    #[test]
    fn counts_outside_the_range_are_refused() {
        assert_eq!(Fits::<u32>::new(0, &0u32), Err(TeachersError));
        assert_eq!(
            Fits::<u32>::new(MAX_TEACHERS + 1, &0u32),
            Err(TeachersError)
        );
        let five = (0..5).map(|_| Fit {
            weights: [0.0; 5],
            rng: 0u32,
        });
        assert_eq!(Fits::<u32>::from_fits(five, &0u32), Err(TeachersError));
        let single = [Fit {
            weights: [1.0; 5],
            rng: 0u32,
        }];
        assert!(!Fits::<u32>::from_fits(single, &0u32).unwrap().is_on());
    }
}
