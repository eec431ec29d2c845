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
//!
//! # How it is computed
//!
//! The moves are deterministic, so everything a cell needs is the difference to each neighbour,
//! `d_a(s) = V(next(s,a)) - V(s)` (0 for Stay and for a move clipped at the border), and such a
//! difference belongs to a grid *edge*: the edge between `s` and its right neighbour gives
//! `d_Right(s) = -d_Left(s+1)`. So per iteration:
//!
//! 1. The edge differences are computed once, laid out flat with zeros on the border edges
//!    (horizontal edge `s -> s+1` at index `s + 1`, vertical `s -> s+cols` at `s + cols`).
//! 2. Each edge's `e^{beta d}` and `e^{-beta d}` come from one [`Real::exp_pair`] (one range
//!    reduction and one polynomial for both): about two pairs per cell instead of five `exp`.
//! 3. `pi_a(s) = r_a / (1 + sum_b r_b)` with `r_a = e^{beta d_a(s)}` (Stay's is 1). This
//!    shifts the softmax by `V(s)` instead of the row maximum; it is the same function, finite
//!    as long as every `|beta d| <= EXP_PAIR_MAX`. If any edge exceeds that, the iteration
//!    computes `pi` the plain way (shifted by the maximum, five `exp` per cell) instead, so the
//!    solver stays exact and finite for any finite weights, only slower.
//! 4. `V_h(s) = R(s) + gamma (V(s) + sum_a pi_a d_a)`, and the tangents, one plane per feature,
//!    `dV_h = e_colour + gamma (sum_a w_a) dV(s) + gamma sum_a w_a (dV(next(s,a)) - dV(s))` with
//!    `w_a = pi_a (1 + beta (d_a - sum_b pi_b d_b))`: the formula above rewritten so that the
//!    rounding falls on small differences; the tangent differences use the edge layout too.
//!
//! Every step is a loop over the flat cells without branches, which the compiler vectorises on
//! the host; the operations are the same on every target (no fused multiply-add, no
//! target-specific path), so host and microcontroller give identical bits. `core/tests/accuracy.rs`
//! checks the result against a straightforward `f64` solver: it is at least as accurate as the
//! straightforward algorithm run in `f32`.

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
    /// [`Config::PAPER`].
    fn default() -> Self {
        Config::PAPER
    }
}

impl Config {
    /// The paper's values: `gamma = 0.9`, `beta = 10`, `H = 50`.
    pub const PAPER: Config = Config {
        gamma: 0.9,
        beta: 10.0,
        horizon: 50,
    };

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
/// All buffers are fixed arrays inside the planner (about `35 * N` scalars: values, five
/// tangent planes, the policy and per-iteration scratch, see the module docs), so a planner can
/// live in a `static` or on the stack of a microcontroller. The result of the last solve stays
/// readable until the next one.
#[derive(Clone, Debug)]
pub struct Planner<T: Real, const N: usize> {
    rows: u16,
    cols: u16,
    beta: T,
    horizon: u16,
    solved: Solved,
    /// `V_h` and `V_{h-1}` alternate between the two halves.
    v: [[T; N]; 2],
    /// Tangents `dV/dw`, one plane per feature, alternating like `v`.
    dv: [[[T; N]; NUM_FEATURES]; 2],
    /// `pi_H`, one plane per action.
    pi: [[T; N]; NUM_ACTIONS],
    /// `R(s) = w[colour(s)]`.
    reward: [T; N],
    /// `colour(s)` as a number, so the tangent loops compare lanes of the same width.
    feature: [T; N],
    /// Horizontal edge differences `V(s+1) - V(s)` at flat index `s + 1` (0 at row ends and at
    /// both ends), then the same for a tangent plane. Length `n + 1`.
    dh: [[T; N]; 2],
    /// Vertical edge differences `V(s+cols) - V(s)` at flat index `s + cols` (0 on the ghost
    /// rows `0..cols` and `n..n+cols`), then the same for a tangent plane. Length `n + cols`.
    dvert: [[T; N]; 2],
    /// `(e^{beta dh}, e^{-beta dh})` per horizontal edge.
    eh: [[[T; N]; 2]; 2],
    /// `(e^{beta dvert}, e^{-beta dvert})` per vertical edge.
    ev: [[[T; N]; 2]; 2],
    /// Tangent weights of an iteration: `gamma w_a` for Up, Right, Down, Left and
    /// `gamma sum_a w_a` (see the module docs).
    weight: [[T; N]; NUM_ACTIONS],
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

/// `a[start..start + len]`, or an empty slice if that is out of range (never, for the ranges
/// the solver asks for: the loops then simply do nothing rather than panic).
#[inline(always)]
fn win<X>(a: &[X], start: usize, len: usize) -> &[X] {
    start
        .checked_add(len)
        .and_then(|end| a.get(start..end))
        .unwrap_or(&[])
}

/// Mutable [`win`].
#[inline(always)]
fn win_mut<X>(a: &mut [X], start: usize, len: usize) -> &mut [X] {
    match start.checked_add(len) {
        Some(end) if end <= a.len() => a.get_mut(start..end).unwrap_or(&mut []),
        _ => &mut [],
    }
}

/// Sets `a[i] = x` if `i` is in range.
#[inline(always)]
fn put<X>(a: &mut [X], i: usize, x: X) {
    if let Some(slot) = a.get_mut(i) {
        *slot = x;
    }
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
            dv: [[[T::ZERO; N]; NUM_FEATURES]; 2],
            pi: [[T::ZERO; N]; NUM_ACTIONS],
            reward: [T::ZERO; N],
            feature: [T::ZERO; N],
            dh: [[T::ZERO; N]; 2],
            dvert: [[T::ZERO; N]; 2],
            eh: [[[T::ONE; N]; 2]; 2],
            ev: [[[T::ONE; N]; 2]; 2],
            weight: [[T::ZERO; N]; NUM_ACTIONS],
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
        let (rows, cols) = (grid.rows(), grid.cols());

        let Planner {
            v,
            dv,
            pi,
            reward,
            feature,
            dh,
            dvert,
            eh,
            ev,
            weight,
            ..
        } = self;
        let dh = dh.as_flattened_mut();
        let dvert = dvert.as_flattened_mut();
        let [eh_p, eh_m] = eh;
        let [ev_p, ev_m] = ev;
        let (eh_p, eh_m) = (eh_p.as_flattened_mut(), eh_m.as_flattened_mut());
        let (ev_p, ev_m) = (ev_p.as_flattened_mut(), ev_m.as_flattened_mut());

        for (s, colour) in cells.iter().enumerate().take(n) {
            let r = at(w, colour.index());
            put(reward, s, r);
            put(feature, s, T::from_f32(colour.index() as f32));
            put(&mut v[0], s, r);
        }
        if gradients {
            for (k, plane) in dv[0].iter_mut().enumerate() {
                for (d, colour) in plane.iter_mut().zip(cells) {
                    *d = if colour.index() == k { T::ONE } else { T::ZERO };
                }
            }
        }
        // Ghost edges (borders): difference 0, exponentials exactly 1. The loops below only
        // write inside them, except the row ends, which they reset every time.
        for i in [0, n] {
            put(dh, i, T::ZERO);
            put(eh_p, i, T::ONE);
            put(eh_m, i, T::ONE);
        }
        for i in (0..cols).chain(n..n + cols) {
            put(dvert, i, T::ZERO);
            put(ev_p, i, T::ONE);
            put(ev_m, i, T::ONE);
        }

        for h in 1..=usize::from(self.horizon) {
            let src = (h - 1) & 1;
            let (v_prev, v_next) = split(v, src);
            let v_prev = win(v_prev, 0, n);

            edge_differences(v_prev, dh, dvert, rows, cols);
            // Every cell's five exponentials are built from the shared edge exponentials, two
            // pairs per cell instead of five calls. That needs every |beta * difference| within
            // the pair's domain; if one is not, this iteration takes the plain per-cell path.
            let tail = n.saturating_sub(1);
            let wide_h = edge_exps(
                win(dh, 1, tail),
                win_mut(eh_p, 1, tail),
                win_mut(eh_m, 1, tail),
                beta,
            );
            let tail = n.saturating_sub(cols);
            let wide_v = edge_exps(
                win(dvert, cols, tail),
                win_mut(ev_p, cols, tail),
                win_mut(ev_m, cols, tail),
                beta,
            );
            // Per cell, the differences to the four neighbours (Up, Right, Down, Left) are
            // -dvert[s], dh[s + 1], dvert[s + cols], -dh[s]; the border entries are 0.
            let edges = Edges {
                up: win(dvert, 0, n),
                right: win(dh, 1, n),
                down: win(dvert, cols, n),
                left: win(dh, 0, n),
            };
            if wide_h || wide_v {
                policy_plain(pi, &edges, beta, n);
            } else {
                let exps = Edges {
                    up: win(ev_m, 0, n),
                    right: win(eh_p, 1, n),
                    down: win(ev_p, cols, n),
                    left: win(eh_m, 0, n),
                };
                policy_from_edges(pi, &exps, n);
            }
            values(
                win_mut(v_next, 0, n),
                v_prev,
                win(reward, 0, n),
                pi,
                &edges,
                gamma,
            );

            if gradients {
                tangent_weights(weight, pi, &edges, gamma, beta, n);
                // dV_h(s) = e_colour(s) + gamma sum_a w_a dV(next(s,a))
                //         = e_colour(s) + gamma (sum_a w_a) dV(s)
                //           + gamma sum_a w_a (dV(next(s,a)) - dV(s)),
                // with the tangent differences laid out as edges like V's (0 across the border).
                let (dv_prev, dv_next) = split(dv, src);
                for (k, (prev, next)) in dv_prev.iter().zip(dv_next.iter_mut()).enumerate() {
                    let prev = win(prev, 0, n);
                    edge_differences(prev, dh, dvert, rows, cols);
                    let diffs = Edges {
                        up: win(dvert, 0, n),
                        right: win(dh, 1, n),
                        down: win(dvert, cols, n),
                        left: win(dh, 0, n),
                    };
                    let kf = T::from_f32(k as f32);
                    tangent_plane(
                        win_mut(next, 0, n),
                        prev,
                        win(feature, 0, n),
                        kf,
                        weight,
                        &diffs,
                    );
                }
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
        Ok(self.pi.map(|plane| at(&plane, s)))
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
        let p = self.pi(s)?;
        let next = self.neighbours(s);
        let own = at(&next, a.index());
        let mut g = [T::ZERO; NUM_FEATURES];
        for (gk, plane) in g.iter_mut().zip(prev) {
            let mut mean = T::ZERO;
            for (pb, &t) in p.iter().zip(next.iter()) {
                mean += *pb * at(plane, t);
            }
            *gk = self.beta * (at(plane, own) - mean);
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

/// Writes the edge differences of the field `x` (the first `rows * cols` cells): `dh[s + 1] =
/// x[s + 1] - x[s]` within rows and 0 at the row ends, `dvert[s + cols] = x[s + cols] - x[s]`.
/// The ghost entries (`dh[0]`, `dh[n]`, `dvert[..cols]`, `dvert[n..]`) are left as they are.
#[inline(always)]
fn edge_differences<T: Real>(x: &[T], dh: &mut [T], dvert: &mut [T], rows: usize, cols: usize) {
    let n = x.len();
    let tail = n.saturating_sub(1);
    difference(win_mut(dh, 1, tail), win(x, 0, tail), win(x, 1, tail));
    // The flat difference at a row's end pairs it with the next row's start: not an edge.
    for r in 1..rows {
        put(dh, r * cols, T::ZERO);
    }
    let tail = n.saturating_sub(cols);
    difference(
        win_mut(dvert, cols, tail),
        win(x, 0, tail),
        win(x, cols, tail),
    );
}

// The kernels below first cut every slice to exactly the length of the first (with `get`, so
// failing gives `None`, not a panic); then the compiler can prove every index of their loops in
// range, drops the bounds checks (no panic path is left, also on thumbv7em) and vectorises them. The planner always passes slices of equal length; a mismatch would make a
// kernel do nothing rather than panic.

/// `out[i] = b[i] - a[i]`.
#[inline(always)]
fn difference<T: Real>(out: &mut [T], a: &[T], b: &[T]) {
    let n = out.len();
    let (Some(a), Some(b)) = (a.get(..n), b.get(..n)) else {
        return;
    };
    for ((o, a), b) in out.iter_mut().zip(a).zip(b) {
        *o = *b - *a;
    }
}

/// `(plus[i], minus[i]) = (e^{beta d[i]}, e^{-beta d[i]})` with the argument clamped to
/// `[-EXP_PAIR_MAX, EXP_PAIR_MAX]`. Returns whether any argument had to be clamped (or was NaN):
/// then the values are not those of the policy and the caller must not use them.
#[inline(always)]
fn edge_exps<T: Real>(d: &[T], plus: &mut [T], minus: &mut [T], beta: T) -> bool {
    let n = d.len();
    let (Some(plus), Some(minus)) = (plus.get_mut(..n), minus.get_mut(..n)) else {
        return true;
    };
    let limit = T::EXP_PAIR_MAX;
    let mut outside = 0u32;
    for i in 0..n {
        let x = beta * d[i];
        // Counting (rather than or-ing a flag) keeps the loop a plain vectorisable reduction;
        // NaN fails the test and counts as outside.
        outside += u32::from(!(x <= limit && x >= -limit));
        let x = if x > limit { limit } else { x };
        let x = if x < -limit { -limit } else { x };
        let (p, m) = x.exp_pair();
        plus[i] = p;
        minus[i] = m;
    }
    outside != 0
}

/// Per-cell quantities of the four moves (Up, Right, Down, Left), each a slice of `n`.
struct Edges<'a, T> {
    up: &'a [T],
    right: &'a [T],
    down: &'a [T],
    left: &'a [T],
}

impl<'a, T> Edges<'a, T> {
    /// The same four slices cut to exactly `n` (so that indices below `n` are provably in
    /// range), or `None` if one is shorter.
    fn exact(&self, n: usize) -> Option<Edges<'a, T>> {
        Some(Edges {
            up: self.up.get(..n)?,
            right: self.right.get(..n)?,
            down: self.down.get(..n)?,
            left: self.left.get(..n)?,
        })
    }
}

/// The five policy planes as slices of `n`, or `None` if `n > N`.
#[inline(always)]
fn planes_mut<T, const N: usize>(p: &mut [[T; N]; 5], n: usize) -> Option<[&mut [T]; 5]> {
    let [a, b, c, d, e] = p;
    Some([
        a.get_mut(..n)?,
        b.get_mut(..n)?,
        c.get_mut(..n)?,
        d.get_mut(..n)?,
        e.get_mut(..n)?,
    ])
}

/// Read-only [`planes_mut`].
#[inline(always)]
fn planes<T, const N: usize>(p: &[[T; N]; 5], n: usize) -> Option<[&[T]; 5]> {
    let [a, b, c, d, e] = p;
    Some([
        a.get(..n)?,
        b.get(..n)?,
        c.get(..n)?,
        d.get(..n)?,
        e.get(..n)?,
    ])
}

/// `pi(.|s)` from the exponentials `r_a = e^{beta (V(next(s,a)) - V(s))}` of the four moves
/// (Stay's is 1): `pi_a = r_a / (1 + sum r)`.
#[inline(always)]
fn policy_from_edges<T: Real, const N: usize>(pi: &mut [[T; N]; 5], r: &Edges<'_, T>, n: usize) {
    let Some([pu, pr, pd, pl, ps]) = planes_mut(pi, n) else {
        return;
    };
    let Some(r) = r.exact(n) else {
        return;
    };
    for i in 0..n {
        // The sum is >= 1 (the Stay term) and finite (each term <= e^EXP_PAIR_MAX).
        let inv = T::ONE / (((r.up[i] + r.right[i]) + (r.down[i] + r.left[i])) + T::ONE);
        pu[i] = r.up[i] * inv;
        pr[i] = r.right[i] * inv;
        pd[i] = r.down[i] * inv;
        pl[i] = r.left[i] * inv;
        ps[i] = inv;
    }
}

/// `pi(.|s)` the plain way, a softmax of the five Q shifted by their maximum: used when some
/// neighbour differences are too wide for [`policy_from_edges`].
fn policy_plain<T: Real, const N: usize>(
    pi: &mut [[T; N]; 5],
    d: &Edges<'_, T>,
    beta: T,
    n: usize,
) {
    let Some([pu, pr, pd, pl, ps]) = planes_mut(pi, n) else {
        return;
    };
    let Some(d) = d.exact(n) else {
        return;
    };
    for i in 0..n {
        // Q_a - V(s): the up and left entries are stored as the neighbour's edge, negated.
        let q = [-d.up[i], d.right[i], d.down[i], -d.left[i], T::ZERO];
        [pu[i], pr[i], pd[i], pl[i], ps[i]] = softmax(beta, &q);
    }
}

/// `V_h(s) = R(s) + gamma (V(s) + sum_a pi_a d_a)` with `d_a = V(next(s,a)) - V(s)` (Stay's
/// `d` is 0): the same as `R + gamma sum_a pi_a Q_a` since `pi` sums to 1, with the rounding
/// of the small differences rather than of the values.
#[inline(always)]
fn values<T: Real, const N: usize>(
    out: &mut [T],
    v: &[T],
    reward: &[T],
    pi: &[[T; N]; 5],
    d: &Edges<'_, T>,
    gamma: T,
) {
    let n = out.len();
    let Some([pu, pr, pd, pl, _]) = planes(pi, n) else {
        return;
    };
    let (Some(v), Some(reward), Some(d)) = (v.get(..n), reward.get(..n), d.exact(n)) else {
        return;
    };
    for i in 0..n {
        let dbar = (pr[i] * d.right[i] - pu[i] * d.up[i]) + (pd[i] * d.down[i] - pl[i] * d.left[i]);
        out[i] = reward[i] + gamma * (v[i] + dbar);
    }
}

/// The tangent weights `gamma w_a`, `w_a = pi_a (1 + beta (d_a - dbar))`, of the four moves,
/// and `gamma sum_a w_a` (Stay included) in the fifth plane.
#[inline(always)]
fn tangent_weights<T: Real, const N: usize>(
    weight: &mut [[T; N]; 5],
    pi: &[[T; N]; 5],
    d: &Edges<'_, T>,
    gamma: T,
    beta: T,
    n: usize,
) {
    let Some([wu, wr, wd, wl, wa]) = planes_mut(weight, n) else {
        return;
    };
    let Some([pu, pr, pd, pl, ps]) = planes(pi, n) else {
        return;
    };
    let Some(d) = d.exact(n) else {
        return;
    };
    for i in 0..n {
        let (du, dr, dd, dl) = (-d.up[i], d.right[i], d.down[i], -d.left[i]);
        let dbar = (pr[i] * dr + pu[i] * du) + (pd[i] * dd + pl[i] * dl);
        let u = pu[i] * (T::ONE + beta * (du - dbar));
        let r = pr[i] * (T::ONE + beta * (dr - dbar));
        let dn = pd[i] * (T::ONE + beta * (dd - dbar));
        let l = pl[i] * (T::ONE + beta * (dl - dbar));
        let st = ps[i] * (T::ONE - beta * dbar);
        wu[i] = gamma * u;
        wr[i] = gamma * r;
        wd[i] = gamma * dn;
        wl[i] = gamma * l;
        wa[i] = gamma * (((u + r) + (dn + l)) + st);
    }
}

/// One tangent plane `k`: `out = e_k + (gamma sum_a w_a) p + sum_moves gamma w_a g_a`, where
/// `g` are the plane's edge differences (signed like `V`'s).
#[inline(always)]
fn tangent_plane<T: Real, const N: usize>(
    out: &mut [T],
    p: &[T],
    feature: &[T],
    k: T,
    weight: &[[T; N]; 5],
    g: &Edges<'_, T>,
) {
    let n = out.len();
    let Some([wu, wr, wd, wl, wa]) = planes(weight, n) else {
        return;
    };
    let (Some(p), Some(feature), Some(g)) = (p.get(..n), feature.get(..n), g.exact(n)) else {
        return;
    };
    for i in 0..n {
        let e = if feature[i] == k { T::ONE } else { T::ZERO };
        let moves =
            (wr[i] * g.right[i] - wu[i] * g.up[i]) + (wd[i] * g.down[i] - wl[i] * g.left[i]);
        out[i] = e + (wa[i] * p[i] + moves);
    }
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
