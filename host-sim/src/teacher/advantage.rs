//! The advantage-based teachers: myopic (`advantage`, `ranked-advantage`, policy-independent)
//! and forward-looking (`policy-advantage`, `policy-ranked-advantage`, which read the learner's
//! current policy, never its weights).
//!
//! * Myopic: the teacher solves the same soft value iteration as the learner for the true
//!   reward `w*` (gamma 0.9, beta 10, H 50, in f64) and answers `A*(s,a) = Q(s,a) - V(s)`, or
//!   its per-state ranks mapped to `{-2, ..., 2}` (stable, the lowest advantage -2).
//! * Forward-looking: the teacher evaluates the agent's policy `pi` under `w*` with gamma 0.99
//!   by 100 synchronous sweeps `V(s) <- sum_a pi(a|s) (R*(next(s,a)) + 0.99 V(next(s,a)))`
//!   starting from `V = R*`, then `Q(s,a) = R*(next(s,a)) + 0.99 V(next(s,a))` and answers
//!   `Q(s,a) - V(s)`; the ranked form gives Stay -2 and turns a rank of 0 into -1.
//!
//! The reference's state-indexing bug (`r*rows + c` instead of `r*cols + c`) can be reproduced
//! with [`lookup_state`]'s `compat` flag; indices past the grid wrap modulo `|S|` (the
//! reference's grids never get there: on 5 x 10 the largest is 29).

use super::path_cost::ranked_ascending;
use crate::{CELLS, HostGrid};
use tutelage_core::{Action, Config, NUM_ACTIONS, PlanError, Planner};

/// Discount of the forward-looking teacher's policy evaluation.
pub const POLICY_GAMMA: f64 = 0.99;
/// Sweeps of the forward-looking teacher's policy evaluation.
pub const POLICY_SWEEPS: usize = 100;

/// The cell an advantage-based teacher looks up for the agent at `s`: `s` itself, or with
/// `compat` the reference's `r*rows + c` (modulo the number of cells).
pub fn lookup_state(grid: &HostGrid, s: usize, compat: bool) -> usize {
    if compat {
        let (r, c) = grid.position(s);
        (r * grid.rows() + c) % grid.len()
    } else {
        s
    }
}

/// The myopic teacher's tables: `A*(s, .)` and its ranks, per state.
#[derive(Clone, Debug, PartialEq)]
pub struct Myopic {
    advantage: Vec<[f64; NUM_ACTIONS]>,
    ranked: Vec<[i8; NUM_ACTIONS]>,
}

impl Myopic {
    /// Solves `grid` for the true reward `w` with the paper's defaults (gamma 0.9, beta 10,
    /// H 50).
    pub fn new(grid: &HostGrid, w: &[f64; crate::FEATURES]) -> Result<Self, PlanError> {
        let mut planner: Box<Planner<f64, CELLS>> = Box::default();
        planner.solve(grid, w, &Config::default())?;
        let mut advantage = Vec::with_capacity(grid.len());
        let mut ranked = Vec::with_capacity(grid.len());
        for s in 0..grid.len() {
            let q = planner.q(s)?;
            let v = planner.v(s)?;
            let a = q.map(|x| x - v);
            ranked.push(ranked_ascending(&a));
            advantage.push(a);
        }
        Ok(Myopic { advantage, ranked })
    }

    /// `A*(s, .)`.
    pub fn advantage(&self, s: usize) -> [f64; NUM_ACTIONS] {
        self.advantage.get(s).copied().unwrap_or_default()
    }

    /// The ranks of `A*(s, .)` mapped to `{-2, ..., 2}`.
    pub fn ranked(&self, s: usize) -> [i8; NUM_ACTIONS] {
        self.ranked.get(s).copied().unwrap_or_default()
    }
}

/// The forward-looking teacher's advantages `Q(s,.) - V(s)` of the policy `pi` (one row of
/// five probabilities per state) under the true reward `r_star` (one value per state).
pub fn policy_advantages(
    grid: &HostGrid,
    r_star: &[f64],
    pi: &[[f64; NUM_ACTIONS]],
) -> Vec<[f64; NUM_ACTIONS]> {
    let n = grid.len();
    let next: Vec<[usize; NUM_ACTIONS]> = (0..n)
        .map(|s| Action::ALL.map(|a| grid.next(s, a)))
        .collect();
    let mut v: Vec<f64> = r_star.to_vec();
    let mut v_new = vec![0.0; n];
    for _ in 0..POLICY_SWEEPS {
        for s in 0..n {
            let mut sum = 0.0;
            for a in 0..NUM_ACTIONS {
                let t = next[s][a];
                sum += pi[s][a] * (r_star[t] + POLICY_GAMMA * v[t]);
            }
            v_new[s] = sum;
        }
        std::mem::swap(&mut v, &mut v_new);
    }
    (0..n)
        .map(|s| {
            let mut adv = [0.0; NUM_ACTIONS];
            for (a, x) in adv.iter_mut().enumerate() {
                let t = next[s][a];
                *x = r_star[t] + POLICY_GAMMA * v[t] - v[s];
            }
            adv
        })
        .collect()
}

/// The forward-looking ranked answers of one state's advantages: Stay -2, otherwise the rank
/// mapped to `{-2, ..., 2}` with 0 turned into -1.
pub fn policy_ranked(adv: &[f64; NUM_ACTIONS]) -> [i8; NUM_ACTIONS] {
    let mut r = ranked_ascending(adv);
    for x in r.iter_mut() {
        if *x == 0 {
            *x = -1;
        }
    }
    r[Action::Stay.index()] = -2;
    r
}

/// The learner's policy as f64 rows, read from its planner.
pub fn policy_rows(
    grid: &HostGrid,
    planner: &Planner<f32, CELLS>,
) -> Result<Vec<[f64; NUM_ACTIONS]>, PlanError> {
    (0..grid.len())
        .map(|s| Ok(planner.pi(s)?.map(f64::from)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teacher::true_weights_f64;

    #[test]
    fn compat_index_is_the_reference_bug() {
        let g = HostGrid::builtin(1).unwrap();
        // (2, 3) is state 23; the reference looks at 2*5 + 3 = 13.
        assert_eq!(lookup_state(&g, 23, false), 23);
        assert_eq!(lookup_state(&g, 23, true), 13);
        assert_eq!(lookup_state(&g, 49, true), 29);
        // 4 x 3: (3, 2) -> 3*4 + 2 = 14, wrapped to 2.
        let tall = HostGrid::parse("000\n000\n000\n004").unwrap();
        assert_eq!(lookup_state(&tall, 11, true), 2);
    }

    #[test]
    fn myopic_advantage_on_a_corridor_by_hand() {
        // 1 x 3: white, white, green with w = [0, 0, 0, 0, 1], gamma 0.9, beta 10, H 50. At the
        // middle cell, Right (into the goal) has the largest advantage, Left the smallest;
        // Up, Down and Stay all stay and tie.
        let g = HostGrid::parse("004").unwrap();
        let mut goal = [0.0; crate::FEATURES];
        goal[4] = 1.0;
        let m = Myopic::new(&g, &goal).unwrap();
        let a = m.advantage(1);
        assert!(a[1] > a[0] && a[0] > a[3]);
        assert_eq!(a[0], a[2]);
        assert_eq!(a[0], a[4]);
        // ascending: Left, then Up, Down, Stay (tied, in action order), then Right.
        assert_eq!(m.ranked(1), [-1, 2, 0, -2, 1]);
    }

    #[test]
    fn world1_myopic_ranks_prefer_the_teachers_path() {
        let g = HostGrid::builtin(1).unwrap();
        let m = Myopic::new(&g, &true_weights_f64(g.features())).unwrap();
        // (2, 0): the greedy policy of w* goes Right; Right must rank +2.
        assert_eq!(m.ranked(20)[Action::Right.index()], 2);
        // (0, 8) is orange next to the goal: Right (into the goal) ranks +2.
        assert_eq!(m.ranked(8)[Action::Right.index()], 2);
    }

    #[test]
    fn policy_evaluation_by_hand() {
        // 1 x 2: white, green; R* = [0, 1]. A policy that always goes Right: from the goal,
        // Right bumps (stays on green): V(1) = sum_k 0.99^k (1) -> after 100 sweeps
        // V(1) = (1 - 0.99^100)/(1 - 0.99) + 0.99^100 * 1 (start V = R*). V(0) = 1 + 0.99 V(1)
        // of the previous sweep.
        let g = HostGrid::parse("04").unwrap();
        let r = [0.0, 1.0];
        let pi = vec![[0.0, 1.0, 0.0, 0.0, 0.0]; 2];
        let adv = policy_advantages(&g, &r, &pi);
        let geo = |k: i32| (1.0 - 0.99f64.powi(k)) / 0.01 + 0.99f64.powi(k);
        let v1 = geo(100);
        let v0 = 1.0 + 0.99 * geo(99);
        // Q(0, Right) = 1 + 0.99 V(1); Q(0, Left) = 0 + 0.99 V(0).
        assert!((adv[0][1] - (1.0 + 0.99 * v1 - v0)).abs() < 1e-9);
        assert!((adv[0][3] - (0.99 * v0 - v0)).abs() < 1e-9);
        // At the goal Right bumps: Q(1, Right) = 1 + 0.99 V(1), which after 100 sweeps
        // (not yet converged) is slightly above V(1).
        assert!((adv[1][1] - (1.0 + 0.99 * v1 - v1)).abs() < 1e-9);
        assert!(adv[1][1] > 0.0 && adv[1][1] < 0.5);
        // Up, Down, Left and Stay all stay on cell 0 and tie: ascending Up, Down, Left, Stay, Right.
        assert_eq!(policy_ranked(&adv[0]), [-2, 2, -1, -1, -2]);
    }
}
