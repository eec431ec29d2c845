//! Soft value iteration with forward-mode gradients: reward weights -> policy.
//!
//! With `R(s) = w[colour(s)]`, discount `gamma`, inverse temperature `beta` and horizon `H`:
//!
//! ```text
//! V_0(s)    = R(s)
//! Q_h(s,a)  = V_{h-1}(next(s,a))                        for h = 1..=H
//! pi_h(.|s) = softmax(beta * Q_h(s,.))
//! V_h(s)    = R(s) + gamma * sum_a pi_h(a|s) Q_h(s,a)
//! ```
//!
//! and the policy is `pi = pi_H`, `Q = Q_H`. There is no early stop: the answer depends on `H`.
//! The softmax subtracts the row maximum, so it is finite for any finite weights.
//!
//! Gradients are exact and analytic: the tangents `dV_h/dw` (`S x 5`) are carried through the
//! same `H` iterations (forward mode), with `dV_0(s) = e_colour(s)` and
//!
//! ```text
//! dV_h(s) = e_colour(s) + gamma * sum_a pi_a dQ_a (1 + beta (Q_a - sum_b pi_b Q_b))
//! d log pi(a|s) = beta * (dQ(s,a) - sum_b pi(b|s) dQ(s,b))
//! ```
//!
//! (from `d pi_a = beta pi_a (dQ_a - sum_b pi_b dQ_b)`). Unlike the authors' reference code, the
//! dependence of `V_0` on `w` is kept, so the gradient is that of the policy computed here and
//! agrees with finite differences of it. Only the current and previous `V` and `dV` are stored.

use crate::real::Real;
use crate::world::{Action, Grid, NUM_ACTIONS, NUM_FEATURES};
use core::fmt;

/// Discount `gamma`, inverse temperature `beta` and horizon `H` of the soft value iteration.
///
/// Invariants (checked by [`Config::new`]): `0 <= gamma <= 1`, `beta` finite and `> 0`,
/// `1 <= horizon`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    gamma: f32,
    beta: f32,
    horizon: u16,
}

impl Default for Config {
    /// The paper's values: `gamma = 0.9`, `beta = 10`, `H = 50`.
    fn default() -> Self {
        Config {
            gamma: 0.9,
            beta: 10.0,
            horizon: 50,
        }
    }
}

impl Config {
    /// Checks and builds a configuration.
    pub fn new(gamma: f32, beta: f32, horizon: u16) -> Result<Self, ConfigError> {
        if !(0.0..=1.0).contains(&gamma) {
            return Err(ConfigError::Gamma);
        }
        if !(beta.is_finite() && beta > 0.0) {
            return Err(ConfigError::Beta);
        }
        if horizon == 0 {
            return Err(ConfigError::Horizon);
        }
        Ok(Config {
            gamma,
            beta,
            horizon,
        })
    }

    /// The discount factor.
    pub const fn gamma(&self) -> f32 {
        self.gamma
    }

    /// The inverse temperature of the softmax.
    pub const fn beta(&self) -> f32 {
        self.beta
    }

    /// The number of value iterations.
    pub const fn horizon(&self) -> u16 {
        self.horizon
    }
}

/// A [`Config`] value out of range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigError {
    /// `gamma` is not in `[0, 1]`.
    Gamma,
    /// `beta` is not a finite positive number.
    Beta,
    /// The horizon is 0.
    Horizon,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ConfigError::Gamma => "gamma must be in [0, 1]",
            ConfigError::Beta => "beta must be finite and positive",
            ConfigError::Horizon => "the horizon must be at least 1",
        })
    }
}

impl core::error::Error for ConfigError {}

/// Why a solve or a query of its result failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlanError {
    /// A weight is infinite or NaN.
    NonFiniteWeights,
    /// The weights are finite but so large that a value overflowed.
    Overflow,
    /// The state is not a cell of the solved grid.
    StateOutOfRange,
    /// Nothing has been solved yet.
    NotSolved,
    /// The last solve did not compute gradients.
    NoGradients,
}

impl fmt::Display for PlanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            PlanError::NonFiniteWeights => "a reward weight is not finite",
            PlanError::Overflow => "the values overflowed (weights too large)",
            PlanError::StateOutOfRange => "state out of range",
            PlanError::NotSolved => "nothing has been solved yet",
            PlanError::NoGradients => "the last solve computed no gradients",
        })
    }
}

impl core::error::Error for PlanError {}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Solved {
    Nothing,
    Values,
    Gradients,
}

/// The soft value iteration solver and its result, for grids of up to `N` cells.
///
/// All buffers are fixed arrays inside the planner (about `(2 + 2*5 + 5) * N` scalars), so a
/// planner can live in a `static` or on the stack of a microcontroller. The result of the last
/// solve stays readable until the next one.
#[derive(Clone, Debug)]
pub struct Planner<T: Real, const N: usize> {
    rows: u16,
    cols: u16,
    beta: T,
    horizon: u16,
    solved: Solved,
    /// `V_h` and `V_{h-1}` alternate between the two halves.
    v: [[T; N]; 2],
    /// Tangents `dV/dw`, alternating like `v`.
    dv: [[[T; NUM_FEATURES]; N]; 2],
    /// `pi_H`.
    pi: [[T; NUM_ACTIONS]; N],
}

impl<T: Real, const N: usize> Default for Planner<T, N> {
    fn default() -> Self {
        Self::new()
    }
}

/// Splits a two-slot buffer into (read `src`, write the other).
#[inline]
fn split<X>(pair: &mut [X; 2], src: usize) -> (&X, &mut X) {
    let [a, b] = pair;
    if src == 0 { (a, b) } else { (b, a) }
}

/// Reads `a[i]`; out-of-range reads (which the solver never makes) give zero instead of a panic.
#[inline(always)]
fn at<X: Copy + Default>(a: &[X], i: usize) -> X {
    a.get(i).copied().unwrap_or_default()
}

impl<T: Real, const N: usize> Planner<T, N> {
    /// A planner with nothing solved.
    pub const fn new() -> Self {
        Planner {
            rows: 0,
            cols: 0,
            beta: T::ONE,
            horizon: 0,
            solved: Solved::Nothing,
            v: [[T::ZERO; N]; 2],
            dv: [[[T::ZERO; NUM_FEATURES]; N]; 2],
            pi: [[T::ZERO; NUM_ACTIONS]; N],
        }
    }

    /// Solves `grid` for reward weights `w`: policy, Q and V, without gradients.
    ///
    /// Non-finite weights are rejected and leave the previous result readable; weights so large
    /// that a value overflows leave nothing solved.
    pub fn solve(
        &mut self,
        grid: &Grid<N>,
        w: &[T; NUM_FEATURES],
        config: &Config,
    ) -> Result<(), PlanError> {
        self.run(grid, w, config, false)
    }

    /// Solves `grid` for reward weights `w` and also the tangents needed by
    /// [`Planner::grad_log_pi`].
    pub fn solve_with_gradients(
        &mut self,
        grid: &Grid<N>,
        w: &[T; NUM_FEATURES],
        config: &Config,
    ) -> Result<(), PlanError> {
        self.run(grid, w, config, true)
    }

    fn run(
        &mut self,
        grid: &Grid<N>,
        w: &[T; NUM_FEATURES],
        config: &Config,
        gradients: bool,
    ) -> Result<(), PlanError> {
        if !w.iter().all(|x| x.is_finite()) {
            return Err(PlanError::NonFiniteWeights);
        }
        self.solved = Solved::Nothing;
        self.rows = grid.rows() as u16;
        self.cols = grid.cols() as u16;
        self.horizon = config.horizon();
        let gamma = T::from_f32(config.gamma());
        let beta = T::from_f32(config.beta());
        self.beta = beta;
        let cells = grid.cells();
        let n = cells.len().min(N);

        for (s, colour) in cells.iter().enumerate().take(n) {
            let k = colour.index();
            self.v[0][s] = at(w, k);
            if gradients {
                let mut e = [T::ZERO; NUM_FEATURES];
                if let Some(x) = e.get_mut(k) {
                    *x = T::ONE;
                }
                self.dv[0][s] = e;
            }
        }

        let (rows, cols) = (grid.rows(), grid.cols());
        for h in 1..=usize::from(self.horizon) {
            let src = (h - 1) & 1;
            let (v_prev, v) = split(&mut self.v, src);
            let (dv_prev, dv) = split(&mut self.dv, src);
            for (s, colour) in cells.iter().enumerate().take(n) {
                let next = neighbours(rows, cols, s);
                let mut q = [T::ZERO; NUM_ACTIONS];
                for (qa, &t) in q.iter_mut().zip(next.iter()) {
                    *qa = at(v_prev, t);
                }
                let p = softmax(beta, &q);
                let mut q_bar = T::ZERO;
                for (pa, qa) in p.iter().zip(q.iter()) {
                    q_bar += *pa * *qa;
                }
                let k = colour.index();
                v[s] = at(w, k) + gamma * q_bar;
                if gradients {
                    let mut d = [T::ZERO; NUM_FEATURES];
                    for a in 0..NUM_ACTIONS {
                        let weight = p[a] * (T::ONE + beta * (q[a] - q_bar));
                        let dq = at(dv_prev, next[a]);
                        for (dk, dqk) in d.iter_mut().zip(dq.iter()) {
                            *dk += weight * *dqk;
                        }
                    }
                    for dk in d.iter_mut() {
                        *dk *= gamma;
                    }
                    if let Some(x) = d.get_mut(k) {
                        *x += T::ONE;
                    }
                    dv[s] = d;
                }
                self.pi[s] = p;
            }
        }

        let last = usize::from(self.horizon) & 1;
        if !self.v[last].iter().take(n).all(|x| x.is_finite()) {
            return Err(PlanError::Overflow);
        }
        self.solved = if gradients {
            Solved::Gradients
        } else {
            Solved::Values
        };
        Ok(())
    }

    #[inline(always)]
    fn neighbours(&self, s: usize) -> [usize; NUM_ACTIONS] {
        neighbours(usize::from(self.rows), usize::from(self.cols), s)
    }

    fn check(&self, s: usize) -> Result<(), PlanError> {
        if self.solved == Solved::Nothing {
            Err(PlanError::NotSolved)
        } else if s >= self.len() {
            Err(PlanError::StateOutOfRange)
        } else {
            Ok(())
        }
    }

    /// Number of states of the solved grid (0 before the first solve).
    pub fn len(&self) -> usize {
        if self.solved == Solved::Nothing {
            0
        } else {
            (usize::from(self.rows) * usize::from(self.cols)).min(N)
        }
    }

    /// Whether nothing has been solved.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The configuration's horizon used by the last solve.
    pub fn horizon(&self) -> u16 {
        self.horizon
    }

    /// `pi(.|s)`: five probabilities that sum to 1 (up to rounding).
    pub fn pi(&self, s: usize) -> Result<[T; NUM_ACTIONS], PlanError> {
        self.check(s)?;
        Ok(at(&self.pi, s))
    }

    /// `Q(s, .) = V_{H-1}(next(s, .))`.
    pub fn q(&self, s: usize) -> Result<[T; NUM_ACTIONS], PlanError> {
        self.check(s)?;
        let prev = &self.v[(usize::from(self.horizon) - 1) & 1];
        let next = self.neighbours(s);
        let mut q = [T::ZERO; NUM_ACTIONS];
        for (qa, t) in q.iter_mut().zip(next) {
            *qa = at(prev, t);
        }
        Ok(q)
    }

    /// `V_H(s) = R(s) + gamma * sum_a pi(a|s) Q(s,a)`.
    pub fn v(&self, s: usize) -> Result<T, PlanError> {
        self.check(s)?;
        Ok(at(&self.v[usize::from(self.horizon) & 1], s))
    }

    /// `log pi(.|s)`, computed from Q as `beta (Q - max Q) - ln sum exp(beta (Q - max Q))`, so
    /// it is finite even where `pi` underflows to 0.
    pub fn log_pi(&self, s: usize) -> Result<[T; NUM_ACTIONS], PlanError> {
        let q = self.q(s)?;
        let m = max(&q);
        let mut z = T::ZERO;
        let mut x = [T::ZERO; NUM_ACTIONS];
        for (xa, qa) in x.iter_mut().zip(q) {
            *xa = self.beta * (qa - m);
            z += xa.exp();
        }
        let lz = z.ln();
        for xa in x.iter_mut() {
            *xa -= lz;
        }
        Ok(x)
    }

    /// `d log pi(a|s) / dw` (five partial derivatives, one per colour weight).
    pub fn grad_log_pi(&self, s: usize, a: Action) -> Result<[T; NUM_FEATURES], PlanError> {
        self.check(s)?;
        if self.solved != Solved::Gradients {
            return Err(PlanError::NoGradients);
        }
        let prev = &self.dv[(usize::from(self.horizon) - 1) & 1];
        let p = at(&self.pi, s);
        let next = self.neighbours(s);
        let mut mean = [T::ZERO; NUM_FEATURES];
        for (pb, t) in p.iter().zip(next) {
            for (m, d) in mean.iter_mut().zip(at(prev, t)) {
                *m += *pb * d;
            }
        }
        let own = at(prev, at(&next, a.index()));
        let mut g = [T::ZERO; NUM_FEATURES];
        for ((gk, dk), mk) in g.iter_mut().zip(own).zip(mean) {
            *gk = self.beta * (dk - mk);
        }
        Ok(g)
    }

    /// The greedy action at `s`: the most probable one, ties to the lowest index. With
    /// `avoid_bumps`, actions that would bump into the border are left out (Stay never is).
    pub fn greedy(&self, grid: &Grid<N>, s: usize, avoid_bumps: bool) -> Result<Action, PlanError> {
        let p = self.pi(s)?;
        let mut best = Action::Stay;
        let mut best_p = p[Action::Stay.index()];
        // Scanning from the highest index and replacing on >= leaves the lowest index on ties.
        for a in Action::ALL.iter().rev().skip(1) {
            if avoid_bumps && grid.bumps(s, *a) {
                continue;
            }
            let pa = p[a.index()];
            if pa >= best_p {
                best = *a;
                best_p = pa;
            }
        }
        Ok(best)
    }
}

/// The five successor states of `s` in action order.
#[inline(always)]
fn neighbours(rows: usize, cols: usize, s: usize) -> [usize; NUM_ACTIONS] {
    let mut out = [s; NUM_ACTIONS];
    for (o, a) in out.iter_mut().zip(Action::ALL) {
        *o = crate::world::step(rows, cols, s, a);
    }
    out
}

#[inline(always)]
fn max<T: Real>(x: &[T; NUM_ACTIONS]) -> T {
    let mut m = x[0];
    for &xi in &x[1..] {
        if xi > m {
            m = xi;
        }
    }
    m
}

/// `softmax(beta * q)`, shifted by the maximum so no term overflows.
#[inline(always)]
fn softmax<T: Real>(beta: T, q: &[T; NUM_ACTIONS]) -> [T; NUM_ACTIONS] {
    let m = max(q);
    let mut e = [T::ZERO; NUM_ACTIONS];
    let mut z = T::ZERO;
    for (ea, &qa) in e.iter_mut().zip(q) {
        *ea = (beta * (qa - m)).exp();
        z += *ea;
    }
    // z >= 1: the maximum contributes exp(0).
    let inv = T::ONE / z;
    for ea in e.iter_mut() {
        *ea *= inv;
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    type G = Grid<64>;

    #[test]
    fn config_is_checked() {
        assert_eq!(Config::new(1.1, 10.0, 5), Err(ConfigError::Gamma));
        assert_eq!(Config::new(-0.1, 10.0, 5), Err(ConfigError::Gamma));
        assert_eq!(Config::new(f32::NAN, 10.0, 5), Err(ConfigError::Gamma));
        assert_eq!(Config::new(0.9, 0.0, 5), Err(ConfigError::Beta));
        assert_eq!(Config::new(0.9, f32::INFINITY, 5), Err(ConfigError::Beta));
        assert_eq!(Config::new(0.9, 10.0, 0), Err(ConfigError::Horizon));
        assert!(Config::new(0.0, 0.5, 1).is_ok());
    }

    #[test]
    fn queries_before_solve_fail() {
        let p = Planner::<f32, 64>::new();
        assert_eq!(p.pi(0), Err(PlanError::NotSolved));
        assert_eq!(p.len(), 0);
    }

    #[test]
    fn horizon_one_is_softmax_of_neighbour_rewards() {
        let g = G::builtin(1).unwrap();
        let w = [0.1f64, -1.0, -0.5, -0.7, 2.0];
        let c = Config::new(0.9, 2.0, 1).unwrap();
        let mut p = Planner::<f64, 64>::new();
        p.solve_with_gradients(&g, &w, &c).unwrap();
        // State 8 (row 0, col 8, orange): Up bumps -> 8 (orange), Right -> 9 (green),
        // Down -> 18 (white), Left -> 7 (orange), Stay -> 8.
        let q = [-0.5, 2.0, 0.1, -0.5, -0.5];
        assert_eq!(p.q(8).unwrap(), q);
        let z: f64 = q.iter().map(|x| (2.0 * x).exp()).sum();
        let pi = p.pi(8).unwrap();
        for a in 0..5 {
            assert!((pi[a] - (2.0 * q[a]).exp() / z).abs() < 1e-12);
        }
        let q_bar: f64 = (0..5).map(|a| pi[a] * q[a]).sum();
        assert!((p.v(8).unwrap() - (-0.5 + f64::from(0.9f32) * q_bar)).abs() < 1e-12);
        // d log pi(Right|8)/dw_green = beta * (1 - pi(Right)).
        let g4 = p.grad_log_pi(8, Action::Right).unwrap()[4];
        assert!((g4 - 2.0 * (1.0 - pi[1])).abs() < 1e-12);
        assert_eq!(p.greedy(&g, 8, true).unwrap(), Action::Right);
        assert_eq!(p.pi(50), Err(PlanError::StateOutOfRange));
    }

    #[test]
    fn gradients_need_a_gradient_solve() {
        let g = G::builtin(1).unwrap();
        let mut p = Planner::<f32, 64>::new();
        p.solve(&g, &[0.0; 5], &Config::default()).unwrap();
        assert_eq!(p.grad_log_pi(0, Action::Up), Err(PlanError::NoGradients));
        assert_eq!(
            p.solve(&g, &[f32::NAN, 0.0, 0.0, 0.0, 0.0], &Config::default()),
            Err(PlanError::NonFiniteWeights)
        );
        // Rejected input leaves the previous result readable.
        assert_eq!(p.pi(0), Ok([0.2; 5]));
    }

    #[test]
    fn greedy_ties_go_to_the_lowest_index() {
        // All weights zero: every action is equally likely.
        let g = G::builtin(1).unwrap();
        let mut p = Planner::<f32, 64>::new();
        p.solve(&g, &[0.0; 5], &Config::default()).unwrap();
        assert_eq!(p.greedy(&g, 15, false).unwrap(), Action::Up);
        assert_eq!(p.greedy(&g, 0, false).unwrap(), Action::Up);
        // At the top-left corner Up and Left bump: Right is the lowest index left.
        assert_eq!(p.greedy(&g, 0, true).unwrap(), Action::Right);
    }
}
