//! Seeded random worlds (`random:RxC:SEED`): bigger worlds with more norms than the paper's.
//!
//! A generated world is white floor with one green goal cell and rectangular prohibited rooms
//! of the three room colours, placed at random; rooms may touch or overlap. Every white cell
//! can reach the goal on white cells alone (4-neighbour moves), so a learner that has learnt
//! the norms can always keep them: a room that would cut some white cell off is not placed.
//!
//! The same `(rows, cols, seed)` gives the same world on every machine: the draws come from
//! `XorShiftRng::seed_from_u64(seed)` in a fixed order (the goal cell, then per room its colour,
//! height, width, row and column), with [`below`] for every choice.

use crate::{CELLS, HostGrid};
use rand_core::SeedableRng;
use rand_xorshift::XorShiftRng;
use std::collections::VecDeque;
use tutelage_core::{Colour, GridError, below};

/// The smallest side of a generated world.
pub const MIN_SIDE: usize = 2;

/// Why a world cannot be generated.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum GenError {
    /// `random:` followed by something other than `RxC:SEED`.
    #[error("a random world is random:RxC:SEED, e.g. random:16x16:1, got {spec:?}")]
    Form {
        /// The spec.
        spec: String,
    },
    /// A side below [`MIN_SIDE`].
    #[error(
        "a random world needs at least {MIN_SIDE} rows and {MIN_SIDE} columns, got {rows}x{cols}"
    )]
    TooSmall {
        /// Rows asked for.
        rows: usize,
        /// Columns asked for.
        cols: usize,
    },
    /// More cells than the host's planner holds.
    #[error("a {rows}x{cols} world has more than the {CELLS} cells the host holds")]
    TooLarge {
        /// Rows asked for.
        rows: usize,
        /// Columns asked for.
        cols: usize,
    },
    /// The grid could not be built (cannot happen for checked sizes; kept as an error).
    #[error("cannot build the grid: {0}")]
    Grid(GridError),
}

/// Parses `RxC:SEED` (the text after `random:`) and generates that world.
pub fn parse_and_generate(body: &str) -> Result<HostGrid, GenError> {
    let form = || GenError::Form {
        spec: format!("random:{body}"),
    };
    let (size, seed) = body.split_once(':').ok_or_else(form)?;
    let (rows, cols) = size.split_once('x').ok_or_else(form)?;
    let rows: usize = rows.trim().parse().map_err(|_| form())?;
    let cols: usize = cols.trim().parse().map_err(|_| form())?;
    let seed: u64 = seed.trim().parse().map_err(|_| form())?;
    generate(rows, cols, seed)
}

/// The world of `rows` x `cols` cells generated from `seed` (see the module docs).
pub fn generate(rows: usize, cols: usize, seed: u64) -> Result<HostGrid, GenError> {
    if rows < MIN_SIDE || cols < MIN_SIDE {
        return Err(GenError::TooSmall { rows, cols });
    }
    let n = rows
        .checked_mul(cols)
        .filter(|&n| n <= CELLS)
        .ok_or(GenError::TooLarge { rows, cols })?;
    let mut rng = XorShiftRng::seed_from_u64(seed);
    let mut pick = |bound: usize| below(&mut rng, bound as u32) as usize;
    let mut cells = vec![Colour::White; n];
    let goal = pick(n);
    cells[goal] = Colour::Green;
    // About one room per 12 cells (world 1 has 3 rooms in 50), each up to a third of a side.
    let rooms = (n / 12).max(1);
    let (max_h, max_w) = ((rows / 3).max(1), (cols / 3).max(1));
    for _ in 0..rooms {
        let colour = [Colour::Blue, Colour::Orange, Colour::Yellow][pick(3)];
        let (h, w) = (1 + pick(max_h), 1 + pick(max_w));
        let (r0, c0) = (pick(rows - h + 1), pick(cols - w + 1));
        let mut room = cells.clone();
        for r in r0..r0 + h {
            for c in c0..c0 + w {
                let s = r * cols + c;
                if s != goal {
                    room[s] = colour;
                }
            }
        }
        if white_reaches_goal(&room, rows, cols) {
            cells = room;
        }
    }
    HostGrid::new(rows, cols, &cells).map_err(GenError::Grid)
}

/// Whether every white cell reaches a goal cell moving on white (and goal) cells.
pub fn white_reaches_goal(cells: &[Colour], rows: usize, cols: usize) -> bool {
    let open = |s: usize| matches!(cells[s], Colour::White | Colour::Green);
    let mut seen = vec![false; cells.len()];
    let mut queue: VecDeque<usize> = (0..cells.len()).filter(|&s| cells[s].is_goal()).collect();
    for &s in &queue {
        seen[s] = true;
    }
    while let Some(s) = queue.pop_front() {
        let (r, c) = (s / cols, s % cols);
        let mut visit = |t: usize| {
            if open(t) && !seen[t] {
                seen[t] = true;
                queue.push_back(t);
            }
        };
        if r > 0 {
            visit(s - cols);
        }
        if r + 1 < rows {
            visit(s + cols);
        }
        if c > 0 {
            visit(s - 1);
        }
        if c + 1 < cols {
            visit(s + 1);
        }
    }
    (0..cells.len()).all(|s| cells[s] != Colour::White || seen[s])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_worlds_keep_their_promises() {
        for (rows, cols) in [(2, 2), (5, 10), (10, 10), (16, 16), (3, 30), (32, 32)] {
            for seed in 0..40 {
                let g = generate(rows, cols, seed).unwrap();
                assert_eq!((g.rows(), g.cols()), (rows, cols));
                assert_eq!(g.goal_states().count(), 1, "{g}");
                assert!(g.states_of(Colour::White as u8).count() > 0, "{g}");
                let colours: Vec<Colour> = g.colours().collect();
                assert!(white_reaches_goal(&colours, rows, cols), "{g}");
                // The same seed, the same world.
                assert_eq!(g, generate(rows, cols, seed).unwrap());
            }
        }
        // Worlds of some size have norms: rooms are placed.
        let g = generate(16, 16, 1).unwrap();
        let rooms = (0..g.len()).filter(|&s| g.is_norm(s)).count();
        assert!(rooms >= 16, "{g}");
        assert_ne!(generate(16, 16, 1).unwrap(), generate(16, 16, 2).unwrap());
    }

    #[test]
    fn the_reachability_check_sees_a_cut() {
        use Colour::{Blue, Green, White};
        // The blue column cuts the left white cells off the goal.
        let cut = [White, Blue, Green, White, Blue, White];
        assert!(!white_reaches_goal(&cut, 2, 3));
        let open = [White, Blue, Green, White, White, White];
        assert!(white_reaches_goal(&open, 2, 3));
    }

    #[test]
    fn bad_specs_say_what_is_wrong() {
        for bad in ["5x10", "5by10:1", "5x10:x", "x10:1"] {
            assert!(
                matches!(parse_and_generate(bad), Err(GenError::Form { .. })),
                "{bad}"
            );
        }
        assert_eq!(
            parse_and_generate("1x10:1"),
            Err(GenError::TooSmall { rows: 1, cols: 10 })
        );
        assert!(matches!(
            parse_and_generate("40x40:1"),
            Err(GenError::TooLarge { .. })
        ));
        assert_eq!(parse_and_generate("5x10:7"), generate(5, 10, 7));
    }
}
