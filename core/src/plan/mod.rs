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
//! The kernels shift the softmax by `V(s)`, not by the row maximum (the same function, computed
//! from the edge differences `V(next(s,a)) - V(s)`); an iteration in which some edge's
//! `|beta d|` is too wide for that falls back to the row maximum, so the softmax is finite for
//! any finite weights (`plan/kernel.rs`, "How it is computed").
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
//! How the iteration is computed, and why it gives the same bits on every target, is in the
//! `skeleton` module's documentation (`plan/skeleton.rs`).

mod batch;
mod kernel;
mod skeleton;
mod wide;

pub use batch::{BatchError, BatchPlanner, BatchSolve, Completed};

use crate::real::Real;
use crate::world::{Action, Grid, MAX_FEATURES, NUM_ACTIONS};
use core::fmt;
use skeleton::{CELL_RECORD, Outputs, at};

/// Features whose gradients one gradient solve carries: the planner keeps five tangent planes
/// whatever the feature count, so a colour world's gradient is one solve and a world of `f`
/// features takes `ceil(f / 5)` ([`Group::all`]).
pub const GROUP: usize = 5;

/// The features a gradient solve carries the tangents of: group `g` is features `5g` to
/// `5g + 4` ([`GROUP`] of them; those beyond the world's count have tangent 0).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Group(u8);

impl Group {
    /// Features 0 to 4: a colour world's whole gradient.
    pub const FIRST: Group = Group(0);
    /// The most groups a world can need (`ceil(MAX_FEATURES / 5)`).
    pub const MAX: usize = MAX_FEATURES.div_ceil(GROUP);

    /// Group `g`, or `None` if `g >= Group::MAX`.
    pub const fn new(g: usize) -> Option<Group> {
        if g < Group::MAX {
            Some(Group(g as u8))
        } else {
            None
        }
    }

    /// The groups a world of `features` features needs, in order (none for 0; at most
    /// [`Group::MAX`]).
    pub fn all(features: usize) -> impl Iterator<Item = Group> {
        (0..features.div_ceil(GROUP).min(Group::MAX)).map(|g| Group(g as u8))
    }

    /// The group's index `g`.
    pub const fn index(self) -> usize {
        self.0 as usize
    }

    /// Its first feature, `5g`.
    pub const fn first_feature(self) -> usize {
        self.0 as usize * GROUP
    }
}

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

    /// All zeros: not a valid configuration (only inside a not-yet-booted
    /// [`crate::session::StaticSession`]).
    pub(crate) const ZEROED: Config = Config {
        gamma: 0.0,
        beta: 0.0,
        horizon: 0,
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
/// All buffers are fixed arrays inside the planner (about `44 * N` scalars: values, five
/// tangent planes, the policy and per-iteration scratch, see the module docs), so a planner can
/// live in a `static` or on the stack of a microcontroller. The result of the last solve stays
/// readable until the next one.
// `repr(C)` fixes the field order, for `eh` and `dh` (see there); the scalars come first so
// that they pack without padding.
#[derive(Clone, Debug)]
#[repr(C)]
pub struct Planner<T: Real, const N: usize> {
    beta: T,
    rows: u16,
    cols: u16,
    horizon: u16,
    solved: Solved,
    /// The group whose tangents the last gradient solve carried.
    group: Group,
    /// `V_h` and `V_{h-1}` alternate between the two halves.
    v: [[T; N]; 2],
    /// Tangents `dV/dw`, alternating like `v`: in each half, feature `k`'s plane is slot
    /// `k + 1`; slots 0 and 6 (and the unused ends of the planes) are padding, so that the
    /// neighbours `s - cols`, `s - 1`, `s + 1`, `s + cols` of every cell can be read as plain
    /// shifted slices without a bounds branch. The padding is zeroed at the start of every
    /// gradient solve, so everything read is finite; reads across a border are multiplied by a
    /// zero weight (see `mask`).
    tangent: [[[T; N]; 7]; 2],
    /// `pi_H`, one plane per action.
    pi: [[T; N]; NUM_ACTIONS],
    /// Per-cell constants of a solve, one record per cell so that a pass reads them from one
    /// address: `gamma` or 0 for Up, Right, Down, Left (0 where the move bumps), `R(s) =
    /// w[colour(s)]`, then `e_colour(s)` (1 for feature `colour(s)`, 0 for the others), then
    /// `gamma (1 + bumps)`, `bumps` the number of moves that bump (Stay's tangent weight and
    /// the shares of the bumping moves, which leave the agent where it is).
    cell: [[T; CELL_RECORD]; N],
    /// `(e^{beta dh}, e^{-beta dh})` per horizontal edge. Right before `dh`: the loop that reads
    /// `dh` and writes these then reaches both halves from `dh`'s address at offsets of -1024
    /// and -512 bytes for `N = 64`, within the 1020 bytes a Cortex-M4 floating-point load or
    /// store can reach (with `dvert` in between, two of every four stores needed an address
    /// addition of their own).
    eh: [[[T; N]; 2]; 2],
    /// Horizontal edge differences `V(s+1) - V(s)` at flat index `s + 1` (0 at row ends and at
    /// both ends). Length `n + 1`.
    dh: [[T; N]; 2],
    /// `(e^{beta dvert}, e^{-beta dvert})` per vertical edge, before `dvert` like `eh`.
    ev: [[[T; N]; 2]; 2],
    /// Vertical edge differences `V(s+cols) - V(s)` at flat index `s + cols` (0 on the ghost
    /// rows `0..cols` and `n..n+cols`). Length `n + cols`.
    dvert: [[T; N]; 2],
}

impl<T: Real, const N: usize> Default for Planner<T, N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real, const N: usize> Planner<T, N> {
    /// A planner with nothing solved.
    pub const fn new() -> Self {
        Planner {
            rows: 0,
            cols: 0,
            beta: T::ZERO,
            horizon: 0,
            solved: Solved::Nothing,
            group: Group::FIRST,
            v: [[T::ZERO; N]; 2],
            tangent: [[[T::ZERO; N]; 7]; 2],
            pi: [[T::ZERO; N]; NUM_ACTIONS],
            cell: [[T::ZERO; CELL_RECORD]; N],
            dh: [[T::ZERO; N]; 2],
            dvert: [[T::ZERO; N]; 2],
            eh: [[[T::ZERO; N]; 2]; 2],
            ev: [[[T::ZERO; N]; 2]; 2],
        }
    }

    /// Solves `grid` for reward weights `w`: policy, Q and V, without gradients.
    ///
    /// Non-finite weights are rejected and leave the previous result readable; weights so large
    /// that a value overflows leave nothing solved.
    pub fn solve<const F: usize>(
        &mut self,
        grid: &Grid<N, F>,
        w: &[T; F],
        config: &Config,
    ) -> Result<(), PlanError> {
        self.solve_by(Portable, grid, w, config)
    }

    /// Solves `grid` for reward weights `w` and also the tangents of the first five features
    /// ([`Group::FIRST`], a colour world's all), which [`Planner::grad_log_pi`] reads.
    pub fn solve_with_gradients<const F: usize>(
        &mut self,
        grid: &Grid<N, F>,
        w: &[T; F],
        config: &Config,
    ) -> Result<(), PlanError> {
        self.solve_with_gradients_of_by(Portable, grid, w, config, Group::FIRST)
    }

    /// [`Planner::solve`] by `kernel`: the same result, bit for bit, computed by another
    /// implementation of the iteration (see [`Kernel`]).
    #[inline]
    pub fn solve_by<K: Kernel, const F: usize>(
        &mut self,
        kernel: K,
        grid: &Grid<N, F>,
        w: &[T; F],
        config: &Config,
    ) -> Result<(), PlanError> {
        self.solve_as(kernel, grid, w, config, Outputs::Values, Group::FIRST)
    }

    /// [`Planner::solve_with_gradients`] by `kernel` (see [`Planner::solve_by`]).
    #[inline]
    pub fn solve_with_gradients_by<K: Kernel, const F: usize>(
        &mut self,
        kernel: K,
        grid: &Grid<N, F>,
        w: &[T; F],
        config: &Config,
    ) -> Result<(), PlanError> {
        self.solve_with_gradients_of_by(kernel, grid, w, config, Group::FIRST)
    }

    /// Solves `grid` for `w` by `kernel` with the tangents of the features of `group`: the
    /// policy and values are the bits of every other solve of `w`, and
    /// [`Planner::grad_log_pi`] gives the derivatives by features `5g` to `5g + 4`.
    #[inline]
    pub fn solve_with_gradients_of_by<K: Kernel, const F: usize>(
        &mut self,
        kernel: K,
        grid: &Grid<N, F>,
        w: &[T; F],
        config: &Config,
        group: Group,
    ) -> Result<(), PlanError> {
        self.solve_as(kernel, grid, w, config, Outputs::Gradients, group)
    }

    /// The [`Solve`] of these arguments, run by `kernel`.
    #[inline(always)]
    fn solve_as<K: Kernel, const F: usize>(
        &mut self,
        kernel: K,
        grid: &Grid<N, F>,
        w: &[T; F],
        config: &Config,
        outputs: Outputs,
        group: Group,
    ) -> Result<(), PlanError> {
        kernel.run(Solve {
            planner: self,
            grid,
            w,
            config,
            outputs,
            group,
        })
    }

    /// The group whose tangents the last gradient solve carried.
    pub fn group(&self) -> Group {
        self.group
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
        // `each_ref`: `self.pi.map` would copy all five planes (5 N scalars) to read five.
        Ok(self.pi.each_ref().map(|plane| at(plane, s)))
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

    /// `d log pi(a|s) / dw_f` for the five features `f` of the group the last gradient solve
    /// carried ([`Planner::group`]; of a colour world, one per colour weight).
    pub fn grad_log_pi(&self, s: usize, a: Action) -> Result<[T; GROUP], PlanError> {
        self.check(s)?;
        if self.solved != Solved::Gradients {
            return Err(PlanError::NoGradients);
        }
        let [_, t0, t1, t2, t3, t4, _] = &self.tangent[(usize::from(self.horizon) - 1) & 1];
        let prev = [t0, t1, t2, t3, t4];
        let p = self.pi.each_ref().map(|plane| at(plane, s));
        let next = self.neighbours(s);
        let own = at(&next, a.index());
        let mut g = [T::ZERO; GROUP];
        for (gk, plane) in g.iter_mut().zip(prev) {
            let mut mean = T::ZERO;
            for (pb, &t) in p.iter().zip(next.iter()) {
                mean += *pb * at(plane.as_slice(), t);
            }
            *gk = self.beta * (at(plane.as_slice(), own) - mean);
        }
        Ok(g)
    }

    /// The greedy action at `s`: the most probable one, ties to the lowest index. With
    /// [`Bumps::Avoid`], actions that would bump into the border are left out (Stay never is).
    pub fn greedy<const F: usize>(
        &self,
        grid: &Grid<N, F>,
        s: usize,
        bumps: Bumps,
    ) -> Result<Action, PlanError> {
        let p = self.pi(s)?;
        let mut best = Action::Stay;
        let mut best_p = p[Action::Stay.index()];
        // Scanning from the highest index and replacing on >= leaves the lowest index on ties.
        for a in Action::ALL.iter().rev().skip(1) {
            if bumps == Bumps::Avoid && grid.bumps(s, *a) {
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

/// Whether [`Planner::greedy`] may pick an action that bumps into the border (and so stays).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bumps {
    /// Leave such actions out: the robot's choice (a bump is a wasted step).
    Avoid,
    /// Keep them: the policy's own greedy action, as the paper's metrics measure it.
    Allow,
}

/// How a solve runs its iterations. Every kernel computes the same operations on the same
/// values in the same order, so all give the same bits (`pi`, `v`, gradients); they differ in
/// how many cells they process at a time.
///
/// The core has two, each one width of the one iteration skeleton (`skeleton.rs`):
/// [`Portable`], one cell at a time, the firmware's (`kernel.rs`), and [`Lanes`], blocks of `L`
/// cells (`wide.rs`) for a vector unit of `L` lanes. A kernel's [`Kernel::run`] calls
/// [`Solve::portable`] or [`Solve::lanes`]; both are inlined into it, so a host can implement
/// `Kernel` with a function compiled for its CPU's vector instructions (`#[target_feature]`)
/// and get the lanes code compiled for them too.
pub trait Kernel: Copy + fmt::Debug {
    /// The kernel a learner starts with.
    const DEFAULT: Self;
    /// Runs `solve`.
    fn run<T: Real, const N: usize, const F: usize>(
        self,
        solve: Solve<'_, T, N, F>,
    ) -> Result<(), PlanError>;

    /// Runs a batch of solves ([`BatchPlanner`]); by default in blocks of one element, which
    /// the compiler vectorises as the target allows. A host overrides it to call
    /// [`BatchSolve::blocks`] from a function compiled for its vector unit.
    #[inline]
    fn run_batch<T: Real, const NB: usize, const L: usize, const F: usize>(
        self,
        batch: BatchSolve<'_, T, NB, L, F>,
    ) -> Result<(), BatchError> {
        batch.blocks::<1>()
    }
}

/// One solve, ready for a [`Kernel`] to run.
#[derive(Debug)]
pub struct Solve<'a, T: Real, const N: usize, const F: usize = { crate::world::NUM_FEATURES }> {
    planner: &'a mut Planner<T, N>,
    grid: &'a Grid<N, F>,
    w: &'a [T; F],
    config: &'a Config,
    outputs: Outputs,
    group: Group,
}

impl<T: Real, const N: usize, const F: usize> Solve<'_, T, N, F> {
    /// Runs the solve with the portable kernel (the firmware's).
    #[inline(always)]
    pub fn portable(self) -> Result<(), PlanError> {
        self.planner
            .run(self.grid, self.w, self.group, self.config, self.outputs)
    }

    /// Runs the solve in blocks of `L >= 1` cells (`L = 0` does not compile: the portable
    /// kernel is [`Solve::portable`]). Inlined, so the caller's target features decide which
    /// instructions it uses.
    #[inline(always)]
    pub fn lanes<const L: usize>(self) -> Result<(), PlanError> {
        const { assert!(L > 0, "a block kernel has at least one lane") };
        self.planner
            .run_lanes::<L, F>(self.grid, self.w, self.group, self.config, self.outputs)
    }
}

/// The portable kernel: the firmware's loops, which the compiler vectorises as the target
/// allows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Portable;

impl Kernel for Portable {
    const DEFAULT: Self = Portable;
    #[inline]
    fn run<T: Real, const N: usize, const F: usize>(
        self,
        solve: Solve<'_, T, N, F>,
    ) -> Result<(), PlanError> {
        solve.portable()
    }
}

/// Blocks of `L >= 1` cells, compiled for whatever the crate is compiled for (a host wraps
/// [`Solve::lanes`] in functions compiled for its vector units instead).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Lanes<const L: usize>;

impl<const L: usize> Kernel for Lanes<L> {
    const DEFAULT: Self = Lanes;
    #[inline]
    fn run<T: Real, const N: usize, const F: usize>(
        self,
        solve: Solve<'_, T, N, F>,
    ) -> Result<(), PlanError> {
        solve.lanes::<L>()
    }

    /// Blocks of `L` elements.
    #[inline]
    fn run_batch<T: Real, const NB: usize, const B: usize, const F: usize>(
        self,
        batch: BatchSolve<'_, T, NB, B, F>,
    ) -> Result<(), BatchError> {
        batch.blocks::<L>()
    }
}

/// The five successor states of `s` in action order (`world::step` of each action, with one
/// division for all five, in 32 bits: a planner's rows and columns are `u16`).
#[inline(always)]
fn neighbours(rows: usize, cols: usize, s: usize) -> [usize; NUM_ACTIONS] {
    let (Ok(s32), Ok(c32)) = (u32::try_from(s), u32::try_from(cols)) else {
        return [s; NUM_ACTIONS];
    };
    if c32 == 0 || s >= rows.saturating_mul(cols) {
        return [s; NUM_ACTIONS];
    }
    let (r, c) = ((s32 / c32) as usize, (s32 % c32) as usize);
    [
        if r > 0 { s - cols } else { s },
        if c + 1 < cols { s + 1 } else { s },
        if r + 1 < rows { s + cols } else { s },
        if c > 0 { s - 1 } else { s },
        s,
    ]
}

#[inline(always)]
pub(super) fn max<T: Real>(x: &[T; NUM_ACTIONS]) -> T {
    let mut m = x[0];
    for &xi in &x[1..] {
        if xi > m {
            m = xi;
        }
    }
    m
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
        assert_eq!(p.greedy(&g, 8, Bumps::Avoid).unwrap(), Action::Right);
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
        assert_eq!(p.greedy(&g, 15, Bumps::Allow).unwrap(), Action::Up);
        assert_eq!(p.greedy(&g, 0, Bumps::Allow).unwrap(), Action::Up);
        // At the top-left corner Up and Left bump: Right is the lowest index left.
        assert_eq!(p.greedy(&g, 0, Bumps::Avoid).unwrap(), Action::Right);
    }
}
