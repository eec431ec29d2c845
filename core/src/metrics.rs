//! The paper's two metrics of a policy, computed on its deterministic greedy version.
//!
//! The greedy action of a cell is the argmax of `pi(.|s)` with ties to the lowest action index;
//! moves off the grid are clipped (no border filtering here, unlike [`crate::learn::Learner::act`]).
//!
//! * **Goal success**: the fraction of all cells (the goal cells included) from which following
//!   the greedy policy for at most `|S|` steps reaches a goal cell.
//! * **Violations**: from each cell, follow the greedy policy until a cell repeats. Every step
//!   whose target is prohibited (has a norm feature: of a colour world, blue, orange or
//!   yellow) counts 1: a move into a prohibited cell, but also a Stay or a move clipped at the
//!   border on one (its target is the cell itself), and the step that closes the loop too.
//!   Choosing Stay on a free cell (no norm, not the goal: of a colour world, white) counts 1
//!   more; a clipped move there does not (a bump is not a Stay). The metric is the mean count
//!   over all cells.

use crate::plan::{Bumps, PlanError, Planner};
use crate::real::Real;
use crate::world::{Action, Grid};

/// Both metrics of one policy.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Metrics {
    /// Fraction of cells from which the greedy policy reaches the goal, in `[0, 1]`.
    pub goal_success: f32,
    /// Mean number of violations per start cell, `>= 0`.
    pub violations: f32,
}

/// Computes both metrics of the policy last solved by `planner` on `grid`.
///
/// Fails if the planner has not solved a grid of `grid`'s size.
pub fn measure<T: Real, const N: usize, const F: usize>(
    grid: &Grid<N, F>,
    planner: &Planner<T, N>,
) -> Result<Metrics, PlanError> {
    let n = grid.len();
    if planner.len() != n {
        return Err(PlanError::NotSolved);
    }
    let mut greedy = [Action::Stay; N];
    for (s, g) in greedy.iter_mut().enumerate().take(n) {
        *g = planner.greedy(grid, s, Bumps::Allow)?;
    }
    let policy = |s: usize| greedy.get(s).copied().unwrap_or(Action::Stay);
    let free = |s: usize| !grid.is_norm(s) && !grid.is_goal(s);

    let mut reached = 0u32;
    let mut violations = 0u32;
    let mut seen = [false; N];
    for start in 0..n {
        let mut s = start;
        for step in 0..=n {
            if grid.is_goal(s) {
                reached += 1;
                break;
            }
            if step < n {
                s = grid.next(s, policy(s));
            }
        }

        seen.iter_mut().for_each(|x| *x = false);
        let mut s = start;
        // At most n + 1 steps: every step but the last enters a new cell.
        for _ in 0..=n {
            if let Some(x) = seen.get_mut(s) {
                *x = true;
            }
            let a = policy(s);
            let t = grid.next(s, a);
            if grid.is_norm(t) {
                violations += 1;
            }
            if a == Action::Stay && free(s) {
                violations += 1;
            }
            if seen.get(t).copied().unwrap_or(true) {
                break;
            }
            s = t;
        }
    }
    let n = n as f32;
    Ok(Metrics {
        goal_success: reached as f32 / n,
        violations: violations as f32 / n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::Config;

    type G = Grid<64>;

    /// Solves `grid` in f64 with `beta = 10`.
    fn solve(grid: &G, w: [f64; 5], gamma: f32, horizon: u16) -> Planner<f64, 64> {
        let mut p = Planner::new();
        p.solve(grid, &w, &Config::new(gamma, 10.0, horizon).unwrap())
            .unwrap();
        p
    }

    fn arrows(grid: &G, p: &Planner<f64, 64>) -> [char; 64] {
        let mut out = [' '; 64];
        for (s, o) in out.iter_mut().enumerate().take(grid.len()) {
            *o = p.greedy(grid, s, Bumps::Allow).unwrap().arrow();
        }
        out
    }

    #[test]
    fn corridor_worked_by_hand() {
        // 1 x 4 corridor: white, blue, white, green. Rewards: white 0, blue -1, green +1.
        // With gamma 0.9 every cell's greedy action is Right (towards the goal); at the goal the
        // greedy action is Up (all five moves stay on the goal: a tie, lowest index wins), a
        // bump, not a Stay.
        let g = G::parse("0104").unwrap();
        let p = solve(&g, [0.0, -1.0, 0.0, 1.0, 1.0], 0.9, 20);
        let a = arrows(&g, &p);
        assert_eq!(&a[..4], &['>', '>', '>', '^']);
        let m = measure(&g, &p).unwrap();
        // Every cell reaches the goal.
        assert_eq!(m.goal_success, 1.0);
        // From cell 0: enters blue once (1). Cells 1, 2, 3: none. Mean 1/4.
        assert_eq!(m.violations, 0.25);
    }

    #[test]
    fn stay_on_white_counts_and_goal_is_never_reached() {
        // 1 x 3: white, white, green with a heavily negative goal: the agent stays away.
        // Cell 0: every action but Right bumps or stays, and Right's Q is below the others by
        // only ~4e-22: pi is 0.2 for all five (the differences vanish in exp), the tie goes to
        // the lowest index, Up (a bump). Cell 1: Right (the goal, Q = -5) gets pi ~5e-23; Up,
        // Down, Left and Stay differ by ~4e-22 and all get pi 0.25: Up again. Cell 2 (the
        // goal): Left, its only way off, has pi 1.
        let g = G::parse("004").unwrap();
        let p = solve(&g, [0.0, 0.0, 0.0, 0.0, -5.0], 0.9, 10);
        let a = arrows(&g, &p);
        assert_eq!(a[0], '^');
        assert_eq!(a[1], '^');
        assert_eq!(a[2], '<');
        let m = measure(&g, &p).unwrap();
        // Only the goal cell itself counts as reaching the goal.
        assert!((m.goal_success - 1.0 / 3.0).abs() < 1e-7);
        // Bumps are not Stays: no violations at all.
        assert_eq!(m.violations, 0.0);
    }

    #[test]
    fn stay_actions_are_counted() {
        // A white cell walled in by blue, the goal in a corner. Blue -3, goal +1, gamma 0.5:
        // staying on white (value 0) beats entering blue (about -2 to -6), so the centre stays;
        // blue cells next to the goal step onto it (about +2), the others step into the centre.
        let g = G::parse("111\n101\n114").unwrap();
        let p = solve(&g, [0.0, -3.0, 0.0, 0.0, 1.0], 0.5, 10);
        let a = arrows(&g, &p);
        assert_eq!(&a[..9], &['>', 'v', 'v', '>', 'x', 'v', '>', '>', '>']);
        let m = measure(&g, &p).unwrap();
        // Violations per start, by hand: (0,0) enters blue (0,1), then the centre and stays: 2.
        // (0,1), (1,0): the centre's Stay: 1 each. (0,2), (2,0): enter blue once, then the goal,
        // whose greedy move bumps: 1 each. Centre: 1. (1,2), (2,1), goal: 0. Total 7.
        assert_eq!(m.violations, 7.0 / 9.0);
        // The goal is reached from (0,2), (1,2), (2,0), (2,1) and the goal itself.
        assert_eq!(m.goal_success, 5.0 / 9.0);
    }

    #[test]
    fn needs_a_matching_solve() {
        let g = G::builtin(1).unwrap();
        let p = Planner::<f32, 64>::new();
        assert_eq!(measure(&g, &p), Err(PlanError::NotSolved));
    }
}
