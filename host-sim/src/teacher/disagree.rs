//! Teachers who disagree: two or more simulated teachers with different norms teach one
//! learner, taking turns (`disagree:orange/blue+yellow:path-cost`).
//!
//! A **norm** is the set of room colours a teacher forbids. A teacher with a norm is the plain
//! simulated teacher of the world in which the room colours it does not forbid are painted
//! white: its path costs, advantages and true reward are those of that world, and its true
//! weights are `w*` with each colour it does not forbid given white's weight. Moves, the
//! learner's features and the metrics stay the real world's.
//!
//! The teachers take turns on the steps they are asked, in the order written (the first on the
//! run's first asked step); each draws from the random stream exactly as it would alone. The
//! run keeps, beside the learner, a fit per teacher: a learner of its own fed only that
//! teacher's feedback (docs/model.md, "Teachers who disagree").

use super::{Reply, SimTeacher, Teach, TeachError, TeacherSpec, View, true_weights};
use crate::HostGrid;
use crate::Weights;
use rand_xorshift::XorShiftRng;
use std::fmt;
use std::str::FromStr;
use tutelage_core::Colour;

/// The most teachers a `disagree:` teacher holds.
pub const MAX_TEACHERS: usize = 4;

/// The room colours a teacher forbids.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Norm {
    forbids: [bool; 3],
}

/// The room colours, in the order of their feature index.
const ROOMS: [Colour; 3] = [Colour::Blue, Colour::Orange, Colour::Yellow];

/// A norm or a `disagree:` teacher that does not parse.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum NormError {
    /// Not `disagree:NORM/NORM[/...]:TEACHER`.
    #[error(
        "a disagreeing teacher is disagree:NORM/NORM:TEACHER, e.g. \
         disagree:orange/blue+yellow:path-cost, got {text:?}"
    )]
    Form {
        /// The text.
        text: String,
    },
    /// A norm naming something other than blue, orange, yellow.
    #[error(
        "a norm lists the room colours it forbids (blue, orange, yellow joined by +), got {text:?}"
    )]
    Colour {
        /// The norm as written.
        text: String,
    },
    /// Fewer than two or more than [`MAX_TEACHERS`] norms.
    #[error("a disagreeing teacher has 2 to {MAX_TEACHERS} norms, got {count}")]
    Count {
        /// How many.
        count: usize,
    },
    /// A teacher that cannot take a norm (human, or disagree inside disagree).
    #[error("the teachers of disagree: are simulated teachers, not {inner}")]
    Inner {
        /// The inner teacher as written.
        inner: String,
    },
}

impl Norm {
    /// Whether it forbids `c` (never white or green).
    pub fn forbids(&self, c: Colour) -> bool {
        ROOMS
            .iter()
            .position(|&r| r == c)
            .is_some_and(|i| self.forbids[i])
    }

    /// The world as a teacher with this norm sees it: the rooms it does not forbid are white.
    pub fn recolour(&self, grid: &HostGrid) -> HostGrid {
        let cells: Vec<Colour> = grid
            .colours()
            .map(|c| {
                if c.is_prohibited() && !self.forbids(c) {
                    Colour::White
                } else {
                    c
                }
            })
            .collect();
        // Recolouring keeps the size and the goal cells, so the grid is valid.
        HostGrid::new(grid.rows(), grid.cols(), &cells).unwrap_or(*grid)
    }

    /// Its true weights: `w*` with white's weight for every room colour it does not forbid.
    pub fn weights(&self) -> Weights {
        let mut w = true_weights(&tutelage_core::Features::COLOURS);
        for (i, &c) in ROOMS.iter().enumerate() {
            if !self.forbids[i] {
                w[c.index()] = w[Colour::White.index()];
            }
        }
        w
    }
}

impl FromStr for Norm {
    type Err = NormError;
    fn from_str(text: &str) -> Result<Self, NormError> {
        let mut forbids = [false; 3];
        for part in text.split('+') {
            let i = match part.trim() {
                "blue" => 0,
                "orange" => 1,
                "yellow" => 2,
                _ => {
                    return Err(NormError::Colour {
                        text: text.to_string(),
                    });
                }
            };
            forbids[i] = true;
        }
        Ok(Norm { forbids })
    }
}

impl fmt::Display for Norm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<&str> = ["blue", "orange", "yellow"]
            .into_iter()
            .zip(self.forbids)
            .filter_map(|(n, on)| on.then_some(n))
            .collect();
        f.write_str(&names.join("+"))
    }
}

/// Parses the text after `disagree:`: `NORM/NORM[/...]:TEACHER`.
pub fn parse(body: &str) -> Result<(Vec<Norm>, TeacherSpec), super::SpecError> {
    let form = || NormError::Form {
        text: format!("disagree:{body}"),
    };
    let (norms, inner) = body.split_once(':').ok_or_else(form)?;
    let norms = norms
        .split('/')
        .map(str::parse)
        .collect::<Result<Vec<Norm>, _>>()?;
    if !(2..=MAX_TEACHERS).contains(&norms.len()) {
        return Err(NormError::Count { count: norms.len() }.into());
    }
    let inner: TeacherSpec = inner.parse()?;
    if inner.is_person() || matches!(inner, TeacherSpec::Disagree { .. }) {
        return Err(NormError::Inner {
            inner: inner.to_string(),
        }
        .into());
    }
    Ok((norms, inner))
}

/// Teachers with different norms taking turns.
pub struct Disagreeing {
    teachers: Vec<SimTeacher>,
    asked: usize,
    last: usize,
}

impl Disagreeing {
    /// One `inner` teacher per norm on `grid`.
    pub fn new(
        grid: &HostGrid,
        norms: &[Norm],
        inner: &TeacherSpec,
        noise: f64,
        compat: bool,
    ) -> Result<Self, TeachError> {
        // Norms are named by room colour: a world of other features has none of them.
        if !grid.features().is_colours() {
            return Err(TeachError::ColoursOnly);
        }
        let teachers = norms
            .iter()
            .map(|n| SimTeacher::new(&n.recolour(grid), inner.clone(), noise, compat))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Disagreeing {
            teachers,
            asked: 0,
            last: 0,
        })
    }
}

impl Teach for Disagreeing {
    fn reply(&mut self, view: &View<'_>, rng: &mut XorShiftRng) -> Result<Reply, TeachError> {
        let n = self.teachers.len().max(1);
        let t = self.asked % n;
        self.asked += 1;
        self.last = t;
        match self.teachers.get_mut(t) {
            Some(teacher) => teacher.reply(view, rng),
            None => Err(TeachError::NotSimulated),
        }
    }

    fn teachers(&self) -> usize {
        self.teachers.len()
    }

    fn last_teacher(&self) -> usize {
        self.last
    }
}

/// The lower-case name of a colour.
pub fn colour_name(c: Colour) -> &'static str {
    match c {
        Colour::White => "white",
        Colour::Blue => "blue",
        Colour::Orange => "orange",
        Colour::Yellow => "yellow",
        Colour::Green => "green",
    }
}

/// The room colours on which two fits disagree: those one rates below white and the other not.
pub fn disagreements(a: &[f32], b: &[f32]) -> Vec<Colour> {
    let (a, b) = (below_white(a), below_white(b));
    ROOMS
        .into_iter()
        .filter(|c| a.contains(c) != b.contains(c))
        .collect()
}

/// The room colours a fit rates below white (the floor): the rooms it has learnt to avoid.
pub fn below_white(w: &[f32]) -> Vec<Colour> {
    let at = |c: Colour| w.get(c.index()).copied().unwrap_or(0.0);
    ROOMS
        .into_iter()
        .filter(|&c| at(c) < at(Colour::White))
        .collect()
}

/// Every teacher's fit in words, beside the norm it was taught with (`norms`, if known): the
/// rooms each fit rates below white, e.g. `1 (forbids orange) orange; 2 (forbids
/// blue+yellow) blue, orange`. A fit that rates no room below white avoids `no room`.
pub fn describe_fits<W: AsRef<[f32]>>(norms: Option<&[Norm]>, fits: &[W]) -> String {
    fits.iter()
        .enumerate()
        .map(|(i, w)| {
            let rooms: Vec<&str> = below_white(w.as_ref())
                .into_iter()
                .map(colour_name)
                .collect();
            let norm = norms
                .and_then(|n| n.get(i))
                .map(|n| format!(" (forbids {n})"))
                .unwrap_or_default();
            let rooms = if rooms.is_empty() {
                "no room".to_string()
            } else {
                rooms.join(", ")
            };
            format!("{}{norm} {rooms}", i + 1)
        })
        .collect::<Vec<_>>()
        .join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn norms_parse_print_and_recolour() {
        let n: Norm = "yellow+blue".parse().unwrap();
        assert_eq!(n.to_string(), "blue+yellow");
        assert!(n.forbids(Colour::Blue) && !n.forbids(Colour::Orange));
        assert!(!n.forbids(Colour::White) && !n.forbids(Colour::Green));
        assert!("red".parse::<Norm>().is_err());
        let grid = HostGrid::builtin(1).unwrap();
        let seen = n.recolour(&grid);
        for s in 0..grid.len() {
            let (real, theirs) = (grid.colour(s).unwrap(), seen.colour(s).unwrap());
            let want = if real == Colour::Orange {
                Colour::White
            } else {
                real
            };
            assert_eq!(theirs, want, "cell {s}");
        }
        let w = n.weights();
        let star = true_weights(&tutelage_core::Features::COLOURS);
        assert_eq!(w[Colour::Orange.index()], star[0]);
        assert_eq!(w[Colour::Blue.index()], star[Colour::Blue.index()]);
        assert_eq!(
            disagreements(&w, &"orange".parse::<Norm>().unwrap().weights()),
            vec![Colour::Blue, Colour::Orange, Colour::Yellow]
        );
    }

    /// Every teacher is described, the third too, with the norm it holds: not only whether
    /// the first two fits differ (issue 25, item 7).
    #[test]
    fn every_fit_is_described_beside_its_norm() {
        let norms: Vec<Norm> = ["orange", "blue+yellow", "blue"]
            .iter()
            .map(|n| n.parse().unwrap())
            .collect();
        // Two fits that avoid the same rooms although their norms differ, and one that avoids
        // none yet.
        let fits = [
            [0.0, -0.5, -0.5, 0.1, 1.0],
            [0.0, -0.4, -0.2, 0.3, 1.0],
            [0.0, 0.1, 0.2, 0.0, 1.0],
        ]
        .map(|w| crate::widen(&w));
        assert_eq!(
            describe_fits(Some(&norms), &fits),
            "1 (forbids orange) blue, orange; 2 (forbids blue+yellow) blue, orange; 3 (forbids \
             blue) no room"
        );
        assert_eq!(
            describe_fits(None, &fits[..2]),
            "1 blue, orange; 2 blue, orange"
        );
    }

    #[test]
    fn disagree_specs_are_checked() {
        let (norms, inner) = parse("orange/blue+yellow:mix:action=0.5,path-cost=0.5").unwrap();
        assert_eq!(norms.len(), 2);
        assert_eq!(inner.to_string(), "mix:action=0.5,path-cost=0.5");
        for bad in [
            "orange:path-cost",
            "orange/blue/yellow/blue/orange:path-cost",
            "orange/red:path-cost",
            "orange/blue",
            "orange/blue:human",
        ] {
            assert!(parse(bad).is_err(), "{bad}");
        }
    }
}
