//! Seeded random worlds (`random:RxC:SEED`, `random:RxC:SEED:F`): bigger worlds with more norms
//! than the paper's.
//!
//! A generated world is white floor with one green goal cell and rectangular prohibited rooms
//! of the three room colours, placed at random; rooms may touch or overlap. Every white cell
//! can reach the goal on white cells alone (4-neighbour moves), so a learner that has learnt
//! the norms can always keep them: a room that would cut some white cell off is not placed.
//! With `F` features (5 to 16) the rooms are of `F - 2` kinds instead of three: features
//! `floor`, `room1` to `room{F-2}` (the norms) and `goal`, one-hot; `F = 5` is the colour world
//! of `random:RxC:SEED` itself.
//!
//! The same `(rows, cols, seed, F)` gives the same world on every machine: the draws come from
//! `XorShiftRng::seed_from_u64(seed)` in a fixed order (the goal cell, then per room its kind,
//! height, width, row and column), with [`below`] for every choice.

use crate::{CELLS, FEATURES, HostGrid};
use rand_core::SeedableRng;
use rand_xorshift::XorShiftRng;
use std::collections::VecDeque;
use tutelage_core::{Colour, Features, below};

/// The smallest side of a generated world.
pub const MIN_SIDE: usize = 2;

/// Why a world cannot be generated.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum GenError {
    /// `random:` followed by something other than `RxC:SEED` or `RxC:SEED:F`.
    #[error(
        "a random world is random:RxC:SEED or random:RxC:SEED:F, e.g. random:16x16:1:8, got {spec:?}"
    )]
    Form {
        /// The spec.
        spec: String,
    },
    /// A feature count outside 5 to 16.
    #[error("a random world has 5 to {FEATURES} features (floor, rooms, goal), got {features}")]
    Features {
        /// Features asked for.
        features: usize,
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
    Grid(String),
}

/// Parses `RxC:SEED` (the text after `random:`) and generates that world.
pub fn parse_and_generate(body: &str) -> Result<HostGrid, GenError> {
    parse_and_generate_named(body).map(|(grid, _)| grid)
}

/// Parses `RxC:SEED` or `RxC:SEED:F` (the text after `random:`) and generates that world,
/// with its features' names.
pub fn parse_and_generate_named(body: &str) -> Result<(HostGrid, Vec<String>), GenError> {
    let form = || GenError::Form {
        spec: format!("random:{body}"),
    };
    let mut parts = body.split(':');
    let (Some(size), Some(seed)) = (parts.next(), parts.next()) else {
        return Err(form());
    };
    let features = parts.next().map(|f| f.trim().parse::<usize>());
    if parts.next().is_some() {
        return Err(form());
    }
    let (rows, cols) = size.split_once('x').ok_or_else(form)?;
    let rows: usize = rows.trim().parse().map_err(|_| form())?;
    let cols: usize = cols.trim().parse().map_err(|_| form())?;
    let seed: u64 = seed.trim().parse().map_err(|_| form())?;
    match features {
        None => Ok((
            generate(rows, cols, seed)?,
            crate::world_spec::COLOUR_NAMES.map(String::from).to_vec(),
        )),
        Some(f) => {
            let f = f.map_err(|_| form())?;
            Ok((generate_features(rows, cols, seed, f)?, feature_names(f)))
        }
    }
}

/// The names of a generated world's `f` features: `floor`, `room1` to `room{f-2}`, `goal`.
pub fn feature_names(f: usize) -> Vec<String> {
    let mut names = vec!["floor".to_string()];
    names.extend((1..f.saturating_sub(1)).map(|i| format!("room{i}")));
    names.push("goal".to_string());
    names
}

/// The world of `rows` x `cols` cells generated from `seed` (see the module docs).
pub fn generate(rows: usize, cols: usize, seed: u64) -> Result<HostGrid, GenError> {
    generate_features(rows, cols, seed, tutelage_core::NUM_FEATURES)
}

/// The world of `rows` x `cols` cells and `f` features generated from `seed` (see the module
/// docs): a colour world for `f = 5`.
pub fn generate_features(
    rows: usize,
    cols: usize,
    seed: u64,
    f: usize,
) -> Result<HostGrid, GenError> {
    if !(tutelage_core::NUM_FEATURES..=FEATURES).contains(&f) {
        return Err(GenError::Features { features: f });
    }
    if rows < MIN_SIDE || cols < MIN_SIDE {
        return Err(GenError::TooSmall { rows, cols });
    }
    let n = rows
        .checked_mul(cols)
        .filter(|&n| n <= CELLS)
        .ok_or(GenError::TooLarge { rows, cols })?;
    let mut rng = XorShiftRng::seed_from_u64(seed);
    let mut pick = |bound: usize| below(&mut rng, bound as u32) as usize;
    // Kind 0 the floor, 1 to f - 2 the rooms, f - 1 the goal: a colour world's colours.
    let (floor, goal_kind, room_kinds) = (0u8, (f - 1) as u8, f - 2);
    let mut cells = vec![floor; n];
    let goal = pick(n);
    cells[goal] = goal_kind;
    // About one room per 12 cells (world 1 has 3 rooms in 50), each up to a third of a side.
    let rooms = (n / 12).max(1);
    let (max_h, max_w) = ((rows / 3).max(1), (cols / 3).max(1));
    for _ in 0..rooms {
        let kind = 1 + pick(room_kinds) as u8;
        let (h, w) = (1 + pick(max_h), 1 + pick(max_w));
        let (r0, c0) = (pick(rows - h + 1), pick(cols - w + 1));
        let mut room = cells.clone();
        for r in r0..r0 + h {
            for c in c0..c0 + w {
                let s = r * cols + c;
                if s != goal {
                    room[s] = kind;
                }
            }
        }
        if floor_reaches_goal(&room, floor, goal_kind, rows, cols) {
            cells = room;
        }
    }
    let features = if f == tutelage_core::NUM_FEATURES {
        Features::COLOURS
    } else {
        let masks: Vec<u16> = (0..f).map(|k| 1 << k).collect();
        let norms = ((1u32 << (f - 1)) - 2) as u16;
        Features::new(f, f - 1, norms, &masks).map_err(|e| GenError::Grid(e.to_string()))?
    };
    HostGrid::with_features(rows, cols, features, &cells).map_err(|e| GenError::Grid(e.to_string()))
}

/// Whether every white cell reaches a goal cell moving on white (and goal) cells.
pub fn white_reaches_goal(cells: &[Colour], rows: usize, cols: usize) -> bool {
    let kinds: Vec<u8> = cells.iter().map(|&c| c as u8).collect();
    floor_reaches_goal(&kinds, Colour::White as u8, Colour::Green as u8, rows, cols)
}

/// Whether every `floor` cell reaches a `goal` cell moving on floor (and goal) cells.
fn floor_reaches_goal(cells: &[u8], floor: u8, goal: u8, rows: usize, cols: usize) -> bool {
    let open = |s: usize| cells[s] == floor || cells[s] == goal;
    let mut seen = vec![false; cells.len()];
    let mut queue: VecDeque<usize> = (0..cells.len()).filter(|&s| cells[s] == goal).collect();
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
    (0..cells.len()).all(|s| cells[s] != floor || seen[s])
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
