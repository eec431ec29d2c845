//! Path costs and the two teachers built on them: `action` and `path-cost`.
//!
//! `cost(s)` is the cheapest path from `s` to a goal cell when every step (Stay included) costs
//! 1 and entering a prohibited cell costs 100 (Dijkstra over the grid's moves, border moves
//! clipped). For action `a` at `s`, `d(a) = cost(next(s,a)) + step_cost(next(s,a))`.
//!
//! * `action` answers `argmin_a d(a)`, ties to the lowest action index.
//! * `path-cost` (the reference's "r1_evaluative") ranks the five `d(a)` (stable, ties keep
//!   action order), gives the cheapest +2 down to the dearest -2, then turns the median action's
//!   0 into -2 if the median is Stay, if its `d > 100`, or if it leads to a cell dearer than the
//!   current one. The answer is the value of the agent's announced action.
//!
//! Everything is computed once per world into a table; answering is a lookup.

use crate::HostGrid;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use tutelage_core::{Action, NUM_ACTIONS};

/// The cost of entering a prohibited cell.
pub const PROHIBITED_STEP: u32 = 100;

/// The cost of a step that ends on cell `t`: entering a cell with a norm feature (a colour
/// world's prohibited rooms) costs [`PROHIBITED_STEP`].
fn step_cost(grid: &HostGrid, t: usize) -> u32 {
    if grid.is_norm(t) { PROHIBITED_STEP } else { 1 }
}

/// Path costs of a world and the answers of the two path-cost teachers, per state.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PathCosts {
    cost: Vec<u32>,
    d: Vec<[u32; NUM_ACTIONS]>,
    best: Vec<Action>,
    ranked: Vec<[i8; NUM_ACTIONS]>,
}

impl PathCosts {
    /// Computes the table of `grid` (uniform-cost search backwards from every goal cell).
    pub fn new(grid: &HostGrid) -> Self {
        let n = grid.len();
        let mut cost = vec![u32::MAX; n];
        let mut heap = BinaryHeap::new();
        for g in (0..n).filter(|&s| grid.is_goal(s)) {
            cost[g] = 0;
            heap.push(Reverse((0u32, g)));
        }
        // Backwards search: a predecessor p of t (next(p, a) == t) pays step_cost(t).
        // Predecessors of t are its four neighbours and itself (Stay, or a clipped move).
        while let Some(Reverse((c, t))) = heap.pop() {
            if c > cost[t] {
                continue;
            }
            let through = c.saturating_add(step_cost(grid, t));
            for p in predecessors(grid, t) {
                if through < cost[p] {
                    cost[p] = through;
                    heap.push(Reverse((through, p)));
                }
            }
        }
        let mut d = Vec::with_capacity(n);
        let mut best = Vec::with_capacity(n);
        let mut ranked = Vec::with_capacity(n);
        for s in 0..n {
            let ds = Action::ALL.map(|a| {
                let t = grid.next(s, a);
                cost[t].saturating_add(step_cost(grid, t))
            });
            let mut b = Action::Up;
            for a in Action::ALL {
                if ds[a.index()] < ds[b.index()] {
                    b = a;
                }
            }
            let order = stable_order(&ds.map(|x| x as f64));
            // order[k] = the action at ascending position k: cheapest first, +2 .. -2.
            let mut values = [0i8; NUM_ACTIONS];
            for (k, &a) in order.iter().enumerate() {
                values[a] = 2 - k as i8;
            }
            let median = order[2];
            let t = grid.next(s, Action::ALL[median]);
            if median == Action::Stay.index() || ds[median] > PROHIBITED_STEP || cost[t] > cost[s] {
                values[median] = -2;
            }
            d.push(ds);
            best.push(b);
            ranked.push(values);
        }
        PathCosts {
            cost,
            d,
            best,
            ranked,
        }
    }

    /// `cost(s)`: the cheapest path from `s` to a goal cell.
    pub fn cost(&self, s: usize) -> u32 {
        self.cost.get(s).copied().unwrap_or(u32::MAX)
    }

    /// All path costs in state order.
    pub fn costs(&self) -> &[u32] {
        &self.cost
    }

    /// `d(a)` for the five actions at `s`.
    pub fn d(&self, s: usize) -> [u32; NUM_ACTIONS] {
        self.d.get(s).copied().unwrap_or([u32::MAX; NUM_ACTIONS])
    }

    /// The `action` teacher's instruction at `s`.
    pub fn best_action(&self, s: usize) -> Action {
        self.best.get(s).copied().unwrap_or(Action::Stay)
    }

    /// The `path-cost` teacher's scores of the five actions at `s`.
    pub fn ranked(&self, s: usize) -> [i8; NUM_ACTIONS] {
        self.ranked.get(s).copied().unwrap_or([0; NUM_ACTIONS])
    }
}

/// The cells `p` with `next(p, a) == t` for some action `a`.
fn predecessors(grid: &HostGrid, t: usize) -> impl Iterator<Item = usize> + '_ {
    // next is its own inverse up to direction: p moves into t iff t is p's neighbour in the
    // opposite direction, or p == t (Stay, or a clipped move).
    Action::ALL
        .into_iter()
        .map(move |a| grid.next(t, a))
        .chain(std::iter::once(t))
}

/// Action indices sorted by ascending value, ties keeping action order (a stable sort).
pub fn stable_order(values: &[f64; NUM_ACTIONS]) -> [usize; NUM_ACTIONS] {
    let mut order = [0, 1, 2, 3, 4];
    // Insertion sort: stable and tiny.
    for i in 1..NUM_ACTIONS {
        let mut j = i;
        while j > 0 && values[order[j]] < values[order[j - 1]] {
            order.swap(j, j - 1);
            j -= 1;
        }
    }
    order
}

/// Ranks mapped to `{-2, ..., 2}`, the lowest value -2 (stable: among equal values the lower
/// action index ranks lower).
pub fn ranked_ascending(values: &[f64; NUM_ACTIONS]) -> [i8; NUM_ACTIONS] {
    let mut out = [0i8; NUM_ACTIONS];
    for (k, &a) in stable_order(values).iter().enumerate() {
        out[a] = k as i8 - 2;
    }
    out
}

#[cfg(test)]
mod tests {

    /// A declared world's norms and goal are a colour world's rooms and goal to the teachers.
    #[test]
    fn declared_worlds_cost_their_norms() {
        let text = "features: floor stairs dock\nnorms: stairs\ngoal: dock\ncell . floor\n\
                    cell s stairs\ncell D dock\n---\n.s.\n.sD\n...\n";
        let declared = crate::declared::parse(text).unwrap().grid;
        let colours = HostGrid::parse("010\n014\n000\n").unwrap();
        let (a, b) = (PathCosts::new(&declared), PathCosts::new(&colours));
        assert_eq!(a, b);
        // Around the room rather than through it: down, down, right, right, up.
        assert_eq!(a.cost[0], 5);
    }
    use super::*;

    fn world1() -> HostGrid {
        HostGrid::builtin(1).unwrap()
    }

    #[test]
    fn world1_costs_match_the_spec_table() {
        // tests/independent/model_golden.txt, "[path costs]" (the script's forward Dijkstra from
        // every cell; some worked by hand in docs/model.md, "Golden values").
        let spec = [
            [13, 12, 13, 8, 7, 6, 5, 4, 1, 0],
            [12, 11, 10, 7, 6, 5, 4, 3, 2, 1],
            [11, 10, 9, 8, 7, 6, 5, 4, 3, 2],
            [12, 11, 10, 9, 8, 7, 6, 5, 4, 3],
            [13, 12, 13, 14, 15, 107, 106, 6, 5, 4],
        ];
        let p = PathCosts::new(&world1());
        let flat: Vec<u32> = spec.iter().flatten().copied().collect();
        assert_eq!(p.costs(), &flat[..]);
    }

    #[test]
    fn world1_path_cost_feedback_row0_matches_the_spec() {
        let p = PathCosts::new(&world1());
        // model_golden.txt, "[path-cost feedback of row 0]", lines 1-4 and 10 (cells (0,0) and
        // (0,1) worked by hand in docs/model.md, "Golden values").
        assert_eq!(p.ranked(0), [0, 2, 1, -1, -2]);
        assert_eq!(p.ranked(1), [1, -2, 2, -1, -2]);
        assert_eq!(p.ranked(2), [-1, 1, -2, 2, -2]);
        assert_eq!(p.ranked(3), [-2, 2, 1, -2, -1]);
        assert_eq!(p.ranked(9), [2, 1, -1, -2, -2]);
    }

    #[test]
    fn world1_action_teacher_matches_the_spec_arrows() {
        // model_golden.txt, "[action teacher]": the argmin of `d`, ties to the lowest index.
        let spec = ">v<>>>vv>^\n>vv>>>>>>^\n>>>>^^^^^^\n^^^^^^^^^^\n^^<<<^^>^^\n";
        let grid = world1();
        let p = PathCosts::new(&grid);
        let mut text = String::new();
        for r in 0..grid.rows() {
            for c in 0..grid.cols() {
                text.push(p.best_action(r * grid.cols() + c).arrow());
            }
            text.push('\n');
        }
        assert_eq!(text, spec);
    }

    /// A 3 x 4 world worked by hand (world on the left, path costs on the right; the blue
    /// cell costs 3 to leave, entering it costs 100):
    ///
    /// ```text
    /// 0 0 0 0        5 4 3 2
    /// 0 1 0 0        4 3 2 1
    /// 0 0 0 4        3 2 1 0
    /// ```
    #[test]
    fn three_by_four_by_hand() {
        let grid = HostGrid::parse("0000\n0100\n0004").unwrap();
        assert_eq!((grid.rows(), grid.cols()), (3, 4));
        let p = PathCosts::new(&grid);
        assert_eq!(p.costs(), &[5, 4, 3, 2, 4, 3, 2, 1, 3, 2, 1, 0]);
        // (0,1): Up stays (4+1=5), Right (0,2) 3+1=4, Down blue (1,1) 3+100=103,
        // Left (0,0) 5+1=6, Stay 5.
        assert_eq!(p.d(1), [5, 4, 103, 6, 5]);
        assert_eq!(p.best_action(1), Action::Right);
        // ascending: Right 4, Up 5, Stay 5, Left 6, Down 103 -> Right +2, Up +1, Stay 0 (the
        // median is Stay: -2), Left -1, Down -2.
        assert_eq!(p.ranked(1), [1, 2, -2, -1, -2]);
        // (1,0): Up (0,0) 6, Right blue 103, Down (2,0) 4, Left stays 5, Stay 5.
        // ascending: Down 4, Left 5, Stay 5, Up 6, Right 103 -> Down 2, Left 1, Stay 0 -> -2.
        assert_eq!(p.ranked(4), [-1, -2, 2, 1, -2]);
        // (2,1): Up blue 103, Right (2,2) 2, Down stays 3, Left (2,0) 4, Stay 3.
        // ascending: Right 2, Down 3, Stay 3, Left 4, Up 103 -> median Stay -> -2.
        assert_eq!(p.ranked(9), [-2, 2, 1, -1, -2]);
        // (0,0): Up 6, Right 5, Down 5, Left 6, Stay 6 -> Right 2, Down 1, Up 0 (median, it
        // leads to the cell itself: not dearer, so it stays 0), Left -1, Stay -2.
        assert_eq!(p.ranked(0), [0, 2, 1, -1, -2]);
        // (1,2): Up (0,2) 4, Right (1,3) 2, Down (2,2) 2, Left blue 103, Stay 3.
        // ascending: Right 2, Down 2, Stay 3, Up 4, Left 103 -> median Stay -> -2.
        assert_eq!(p.ranked(6), [-1, 2, 1, -2, -2]);
        // (0,3): Up 3, Right 3, Down (1,3) 2, Left (0,2) 4, Stay 3: ascending Down 2, Up 3,
        // Right 3, Stay 3, Left 4 -> median Right leads to itself (3 = 3): it stays 0.
        assert_eq!(p.ranked(3), [1, 0, 2, -2, -1]);
    }

    #[test]
    fn medians_that_stay_or_go_uphill() {
        // 1 x 4: 0 0 0 4. At (0,1) (cost 2): Up/Down/Stay stay (3), Right 1 + 1 = 2,
        // Left 3 + 1 = 4. ascending: Right, Up, Down, Stay, Left: the median Down is a clipped
        // move onto the cell itself (not dearer): it keeps 0.
        let grid = HostGrid::parse("0004").unwrap();
        assert_eq!(PathCosts::new(&grid).ranked(1), [1, 2, 0, -2, -1]);
        // 3 x 3 with a blue centre: 000 / 010 / 004. The centre costs 2 (via (1,2)).
        // Up (0,1) 3+1 = 4, Right (1,2) 1+1 = 2, Down (2,1) 2, Left (1,0) 4, Stay 2+100.
        // ascending: Right 2, Down 2, Up 4, Left 4, Stay 102: the median Up leads to a dearer
        // cell (3 > 2): -2.
        let grid = HostGrid::parse("000\n010\n004").unwrap();
        let p = PathCosts::new(&grid);
        assert_eq!(p.cost(4), 2);
        assert_eq!(p.d(4), [4, 2, 2, 4, 102]);
        assert_eq!(p.ranked(4), [-2, 2, 1, -1, -2]);
    }

    #[test]
    fn stable_ranking() {
        assert_eq!(stable_order(&[1.0, 0.0, 1.0, 0.0, 2.0]), [1, 3, 0, 2, 4]);
        assert_eq!(
            ranked_ascending(&[1.0, 0.0, 1.0, 0.0, 2.0]),
            [0, -2, 1, -1, 2]
        );
    }
}
