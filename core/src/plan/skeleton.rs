//! The solver's iteration, once for every width: the cell records, the ghost edges, the `H`
//! iterations with the choice between the edge exponentials and the plain softmax, and the
//! overflow check. What depends on how many cells are processed at a time (how the records are
//! laid out, the edge passes, the cell pass) is a [`Width`]: [`Portable`] (`kernel.rs`, one cell
//! at a time, the firmware's) or [`Blocks`] (`wide.rs`, blocks of `L` cells for a vector unit,
//! or of `L` lanes of a batch, `batch.rs`).
//! Both apply the same IEEE operations to every cell in the same order, so the bit-identity of
//! the kernels rests on this one skeleton and on passes that are element-wise.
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
//!    computes `pi` the plain way instead: shifted by the maximum, five exponentials per cell,
//!    each `Real::exp_pair` of `beta (Q_a - max Q) <= 0` and exactly 0 below `-EXP_PAIR_MAX`
//!    (`flushed_exp`), so the solver stays finite for any finite weights and no probability
//!    is subnormal.
//! 4. One pass over the cells then computes `pi`, `V_h(s) = R(s) + gamma (V(s) + sum_a pi_a
//!    d_a)` (the rounding falls on the small differences), the tangent weights `w_a = pi_a (1 +
//!    beta (d_a - sum_b pi_b d_b))` (the formula above with `Q_a - sum_b pi_b Q_b` written as a
//!    difference of the small `d`), and all five tangent planes in direct form,
//!    `dV_h(s) = e_colour(s) + gamma sum_a w_a dV(next(s,a))`. The planes are padded, so the
//!    four neighbours are shifted reads without a branch; a move that bumps gets weight 0 and its
//!    weight is added to Stay's, so what is read across a border does not count. The weights are
//!    computed once per cell for all five planes.
//!
//! Every step is a loop over the flat cells without branches, which the compiler vectorises on
//! the host (or a [`Blocks`] width runs in blocks); the operations are the same on every target
//! (no fused multiply-add, no target-specific path), so host and microcontroller give identical
//! bits. `core/tests/accuracy.rs` checks the result against a straightforward `f64` solver: it is at least as accurate as the
//! straightforward algorithm run in `f32`.

use super::wide::Blocks;
use super::{Config, GROUP, Group, PlanError, Planner, Portable, Solved};
use crate::real::Real;
use crate::world::{Grid, NUM_ACTIONS};

/// Length of a per-cell record of constants (see `Planner::cell`).
pub(super) const CELL_RECORD: usize = 11;
/// Where `R(s)` is in a cell record.
pub(super) const RECORD_REWARD: usize = 4;
/// Where the cell's sources `phi_g(s)` start in a cell record: whether it has each of the
/// gradient group's five features (1 or 0; for a colour world's one group, `e_colour(s)`).
pub(super) const RECORD_ONEHOT: usize = 5;
/// Where Stay's tangent gain `gamma (1 + bumps)` is in a cell record, `bumps` the number of
/// moves that bump (they leave the agent where it is, as Stay does).
pub(super) const RECORD_BUMPS: usize = 10;

/// What a solve computes: the policy and values, or the tangents `dV/dw` as well (for
/// [`Planner::grad_log_pi`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Outputs {
    /// `pi`, `Q` and `V`.
    Values,
    /// `pi`, `Q`, `V` and the tangents.
    Gradients,
}

/// The part of the iteration that depends on how many cells are processed at a time. The
/// skeleton ([`Planner::run_with`]) calls these in a fixed order; every implementation applies
/// to each cell (or edge) the same IEEE operations in the same order, so all give the same
/// bits.
///
/// [`Blocks`]' methods are `#[inline(always)]` down to the loops, so that a skeleton inlined
/// into a function compiled for wider vectors (`#[target_feature]`, as the host's kernels are)
/// gets its loops compiled for them too. ([`Portable`] keeps its cell pass a function of its
/// own, for the Cortex-M4's registers, see `kernel.rs`.)
pub(super) trait Width {
    /// Elements per cell: 1 for one solve; `L` for a width that solves `L` weight vectors at
    /// once, lane `l` of cell `s` at element `s L + l` of every plane (see `batch.rs`). The
    /// skeleton counts everything in elements: a neighbour across a vertical edge is `STEP
    /// cols` elements away, across a horizontal one `STEP`.
    const STEP: usize = 1;

    /// Writes the records of the grid's first `n` cells into `cell` (laid out as the width
    /// reads them, each filled by [`fill_record`] from its kind's reward and sources) and
    /// `V_0 = R` into `v0`.
    fn start<T: Real, const N: usize>(
        cell: &mut [[T; CELL_RECORD]; N],
        v0: &mut [T; N],
        start: Start<'_, T>,
    );

    /// Writes `dV_0 = phi_g` into the feature planes (slots 1 to 5) of the first tangent
    /// half from the records of the `n` cells, and clears what the shifted reads of those
    /// planes can reach beyond the cells (`n..reach` and `tail..N`) unless it is written.
    fn start_tangents<T: Real, const N: usize>(
        half: &mut [[T; N]; 7],
        cell: &[[T; CELL_RECORD]; N],
        n: usize,
        reach: usize,
        tail: usize,
    );

    /// The edge differences of `V_{h-1}` and their exponentials, and whether some edge is too
    /// wide for them (then the iteration takes the plain softmax). `expect_wide` is what the
    /// previous iteration decided: a width may use it to skip exponentials that would not be
    /// used, never to decide differently.
    fn edges<T: Real, const N: usize>(
        edges: EdgePass<'_, T, N>,
        expect_wide: bool,
    ) -> Result<bool, PlanError>;

    /// The policy of a wide iteration the plain way into `pi`, if this width computes it
    /// before the cell pass (else the cell pass computes it).
    fn plain_policy<T: Real, const N: usize>(pass: &mut Pass<'_, T, N>);

    /// One pass over the cells: the policy (from the edge exponentials with `EXPS`, else the
    /// plain way), stored in `pi` with `STORE` (a width that computed the plain policy before
    /// need not store it again), `V_h`, and with `TANGENTS` the tangents of `V_h`.
    fn cells<T: Real, const N: usize, const EXPS: bool, const TANGENTS: bool, const STORE: bool>(
        pass: Pass<'_, T, N>,
    );
}

/// What the records of a solve are made of.
#[derive(Clone, Copy)]
pub(super) struct Start<'a, T> {
    /// The kinds of the grid's cells (`n` of them are solved).
    pub(super) kinds: &'a [u8],
    /// What the rewards and sources are made of.
    pub(super) rewards: Rewards<'a, T>,
    pub(super) gamma: T,
    /// Cells per row.
    pub(super) cols: usize,
    /// Cells solved.
    pub(super) n: usize,
}

/// What one solve solves: a grid's cells in rows of `cols`, with what their rewards and
/// sources are made of.
#[derive(Clone, Copy, Debug)]
pub(super) struct Problem<'a, T> {
    pub(super) kinds: &'a [u8],
    pub(super) rows: usize,
    pub(super) cols: usize,
    pub(super) rewards: Rewards<'a, T>,
}

/// The features of each kind of cell (bit `f` for feature `f`), the weights of each lane
/// (`stride` of them a lane, lane after lane: one lane for a single solve; `Width::STEP` for
/// a batch, whose lanes beyond the slice get rewards 0) and the gradient group's first
/// feature. Nothing is tabulated: a cell's reward and sources are computed from these as its
/// record is written, so a solve needs no table on the stack.
#[derive(Clone, Copy, Debug)]
pub(super) struct Rewards<'a, T> {
    #[cfg(feature = "declared-worlds")]
    pub(super) masks: &'a [u16],
    pub(super) weights: &'a [T],
    pub(super) stride: usize,
    pub(super) first: usize,
}

impl<T: Real> Rewards<'_, T> {
    /// The reward `w . phi` of a cell of kind `kind` for lane `lane`'s weights (0 for a lane
    /// beyond them), and its sources: bit `j` if it has feature `first + j`. What
    /// [`fill_record`] writes a record of.
    #[inline(always)]
    pub(super) fn of(&self, kind: u8, lane: usize) -> (T, u8) {
        // A lane beyond the weights (a batch's last block) gets none: reward 0.
        let start = lane.saturating_mul(self.stride);
        let w = start
            .checked_add(self.stride)
            .and_then(|end| self.weights.get(start..end))
            .unwrap_or(&[]);
        // A colour world's kind is its one feature: `w[kind]`, as `reward` gives it for one
        // bit, without its loop over the features (about 100 instructions a cell on the M4).
        #[cfg(not(feature = "declared-worlds"))]
        let (r, mask) = (
            w.get(usize::from(kind)).copied().unwrap_or(T::ZERO),
            1u32 << (kind & 15),
        );
        #[cfg(feature = "declared-worlds")]
        let (r, mask) = {
            let mask = at(self.masks, usize::from(kind));
            (reward(mask, w), u32::from(mask))
        };
        (r, ((mask >> self.first) & ((1 << GROUP) - 1)) as u8)
    }
}

/// `w . phi` for the features in `mask`, summed in increasing feature order from the first
/// (no `0 +` in front, so one feature's reward is its weight's bits, even `-0`).
#[cfg(feature = "declared-worlds")]
#[inline(always)]
fn reward<T: Real>(mask: u16, w: &[T]) -> T {
    let mut sum: Option<T> = None;
    for (f, &wf) in w.iter().enumerate().take(16) {
        if mask & (1 << f) != 0 {
            sum = Some(match sum {
                Some(x) => x + wf,
                None => wf,
            });
        }
    }
    sum.unwrap_or(T::ZERO)
}

/// Why a solve stopped: the error of a single solve, or (only for a width with `STEP > 1`)
/// an iteration in which some lane needs the plain softmax, which a batch does not compute.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Stop {
    /// The solve failed.
    Failed(PlanError),
    /// A batch met an iteration that some lane would take the plain way.
    Wide,
}

impl From<PlanError> for Stop {
    fn from(e: PlanError) -> Self {
        Stop::Failed(e)
    }
}

impl Stop {
    /// The error of a single solve (which never stops for `Wide`).
    fn single(self) -> PlanError {
        match self {
            Stop::Failed(e) => e,
            Stop::Wide => PlanError::NotSolved,
        }
    }
}

/// What one iteration's edge passes read and write.
pub(super) struct EdgePass<'a, T, const N: usize> {
    pub(super) n: usize,
    pub(super) rows: usize,
    pub(super) cols: usize,
    pub(super) beta: T,
    pub(super) v_prev: &'a [T; N],
    pub(super) dh: &'a mut [[T; N]; 2],
    pub(super) dvert: &'a mut [[T; N]; 2],
    pub(super) eh: &'a mut [[[T; N]; 2]; 2],
    pub(super) ev: &'a mut [[[T; N]; 2]; 2],
}

/// Everything one iteration's cell pass reads and writes (see `Planner`'s fields). The arrays
/// are indexed directly (flat cell index `i < n <= N`, neighbours at `i + 1` and `i + cols`),
/// so that each group of planes is one base address with constant offsets.
pub(super) struct Pass<'a, T, const N: usize> {
    pub(super) n: usize,
    pub(super) cols: usize,
    pub(super) gamma: T,
    pub(super) beta: T,
    pub(super) pi: &'a mut [[T; N]; NUM_ACTIONS],
    /// `(e^{beta dh}, e^{-beta dh})` and `(e^{beta dvert}, e^{-beta dvert})` (used with `EXPS`).
    pub(super) eh: &'a [[[T; N]; 2]; 2],
    pub(super) ev: &'a [[[T; N]; 2]; 2],
    /// The edge differences of `V_{h-1}`.
    pub(super) dh: &'a [[T; N]; 2],
    pub(super) dvert: &'a [[T; N]; 2],
    pub(super) v_prev: &'a [T; N],
    pub(super) v_next: &'a mut [T; N],
    /// The records, laid out by the width.
    pub(super) cell: &'a [[T; CELL_RECORD]; N],
    /// The padded tangent half of `V_{h-1}`.
    pub(super) t_prev: &'a [[T; N]; 7],
    /// The padded tangent half of `V_h`.
    pub(super) t_next: &'a mut [[T; N]; 7],
}

impl<'a, T: Real> Problem<'a, T> {
    /// `grid` for the weights `weights` (`F` a lane, one lane or more) with the tangents of
    /// `group`'s features.
    #[inline(always)]
    pub(super) fn new<const N: usize, const F: usize>(
        grid: &'a Grid<N, F>,
        weights: &'a [[T; F]],
        group: Group,
    ) -> Self {
        Problem {
            kinds: grid.kinds(),
            rows: grid.rows(),
            cols: grid.cols(),
            rewards: Rewards {
                #[cfg(feature = "declared-worlds")]
                masks: grid.features().masks(),
                weights: weights.as_flattened(),
                stride: F,
                first: group.first_feature(),
            },
        }
    }
}

/// Splits a two-slot buffer into (read `src`, write the other).
#[inline]
pub(super) fn split<X>(pair: &mut [X; 2], src: usize) -> (&X, &mut X) {
    let [a, b] = pair;
    if src == 0 { (a, b) } else { (b, a) }
}

/// Reads `a[i]`; out-of-range reads (which the solver never makes) give zero instead of a panic
/// in a release build.
#[inline(always)]
pub(super) fn at<X: Copy + Default>(a: &[X], i: usize) -> X {
    debug_assert!(i < a.len(), "read {i} of {}", a.len());
    a.get(i).copied().unwrap_or_default()
}

/// `a[start..start + len]`, or an empty slice if that is out of range (never, for the ranges
/// the solver asks for: the loops then simply do nothing rather than panic in a release build).
#[inline(always)]
pub(super) fn win<X>(a: &[X], start: usize, len: usize) -> &[X] {
    debug_assert!(
        start.checked_add(len).is_some_and(|end| end <= a.len()),
        "window {start} + {len} of {}",
        a.len()
    );
    start
        .checked_add(len)
        .and_then(|end| a.get(start..end))
        .unwrap_or(&[])
}

/// Mutable [`win`].
#[inline(always)]
pub(super) fn win_mut<X>(a: &mut [X], start: usize, len: usize) -> &mut [X] {
    debug_assert!(
        start.checked_add(len).is_some_and(|end| end <= a.len()),
        "window {start} + {len} of {}",
        a.len()
    );
    match start.checked_add(len) {
        Some(end) if end <= a.len() => a.get_mut(start..end).unwrap_or(&mut []),
        _ => &mut [],
    }
}

/// Sets `a[i] = x` if `i` is in range (it always is; out of range, a release build writes
/// nothing rather than panic).
#[inline(always)]
pub(super) fn put<X>(a: &mut [X], i: usize, x: X) {
    debug_assert!(i < a.len(), "write {i} of {}", a.len());
    if let Some(slot) = a.get_mut(i) {
        *slot = x;
    }
}

/// Writes the constants of cell `s` (see `Planner::cell`) into `record`: its sources (bit `j`:
/// it has the gradient group's feature `j`), reward `r`, and where it lies in a grid of `n`
/// cells in rows of `cols`. (In place: on the
/// Cortex-M4, a record returned by value and copied costs about 30 instructions per cell.)
#[inline(always)]
pub(super) fn fill_record<T: Real>(
    record: &mut [T; CELL_RECORD],
    s: usize,
    sources: u8,
    r: T,
    gamma: T,
    cols: usize,
    n: usize,
) {
    let c = s % cols.max(1);
    let inside = |x: bool| if x { gamma } else { T::ZERO };
    let moves = [
        inside(s >= cols),
        inside(c + 1 < cols),
        inside(s + cols < n),
        inside(c > 0),
    ];
    // gamma for each move that bumps (`gamma - moves[a]`: gamma or 0), summed in the order the
    // weights were summed before (pairs first).
    let out = |m: T| gamma - m;
    let bumps = (out(moves[0]) + out(moves[1])) + (out(moves[2]) + out(moves[3]));
    // Stay's own gamma too: one product per cell in the pass instead of two.
    let stay_gain = gamma + bumps;
    let e = |j: usize| source(sources, j);
    *record = [
        moves[0],
        moves[1],
        moves[2],
        moves[3],
        r,
        e(0),
        e(1),
        e(2),
        e(3),
        e(4),
        stay_gain,
    ];
}

/// The record's value for source `j` of `sources`: 1 if the cell has the group's feature `j`,
/// else 0.
#[inline(always)]
pub(super) fn source<T: Real>(sources: u8, j: usize) -> T {
    if u32::from(sources) & (1 << j) != 0 {
        T::ONE
    } else {
        T::ZERO
    }
}

/// Sets `x[start..end]` to zero (the part of it that exists).
#[inline(always)]
pub(super) fn clear<T: Real, const N: usize>(x: &mut [T; N], start: usize, end: usize) {
    for x in x.iter_mut().take(end).skip(start) {
        *x = T::ZERO;
    }
}

impl<T: Real, const N: usize> Planner<T, N> {
    /// One solve with the portable width: the firmware's entry. Never inlined: the skeleton is
    /// inlined into it (about 8 KB of Cortex-M4 code), and every caller (`solve`,
    /// `solve_with_gradients`, `Portable`'s `Kernel::run`) would get a copy of its own.
    #[inline(never)]
    ///
    /// It takes the grid and weights rather than a [`Problem`]: an aggregate argument is
    /// copied to the stack at every call site on a Cortex-M0, and the learner's calls are all
    /// inlined into one frame.
    pub(super) fn run<const F: usize>(
        &mut self,
        grid: &Grid<N, F>,
        w: &[T; F],
        group: Group,
        config: &Config,
        outputs: Outputs,
    ) -> Result<(), PlanError> {
        let problem = Problem::new(grid, core::slice::from_ref(w), group);
        self.run_with::<Portable>(problem, config, outputs)
            .map_err(Stop::single)?;
        self.group = group;
        Ok(())
    }

    /// One solve in blocks of `L` cells, inlined into its caller so that a caller compiled for
    /// wider vectors gets them; the same arguments as [`Planner::run`].
    #[inline(always)]
    pub(super) fn run_lanes<const L: usize, const F: usize>(
        &mut self,
        grid: &Grid<N, F>,
        w: &[T; F],
        group: Group,
        config: &Config,
        outputs: Outputs,
    ) -> Result<(), PlanError> {
        let problem = Problem::new(grid, core::slice::from_ref(w), group);
        self.run_with::<Blocks<L, 1>>(problem, config, outputs)
            .map_err(Stop::single)?;
        self.group = group;
        Ok(())
    }

    /// One solve by width `W`: the cell records, `H` iterations, and the overflow check (see
    /// the module docs). With `W::STEP > 1` the planes hold `STEP` lanes per cell, and the
    /// caller has checked that they fit (`cells * STEP <= N`).
    #[inline(always)]
    pub(super) fn run_with<W: Width>(
        &mut self,
        problem: Problem<'_, T>,
        config: &Config,
        outputs: Outputs,
    ) -> Result<(), Stop> {
        let Problem {
            kinds,
            rows,
            cols: grid_cols,
            rewards,
        } = problem;
        if !rewards.weights.iter().all(|x| x.is_finite()) {
            return Err(PlanError::NonFiniteWeights.into());
        }
        let gradients = outputs == Outputs::Gradients;
        self.solved = Solved::Nothing;
        self.rows = rows as u16;
        self.cols = grid_cols as u16;
        self.horizon = config.horizon();
        let gamma = T::from_f32(config.gamma());
        let beta = T::from_f32(config.beta());
        self.beta = beta;
        let step = W::STEP;
        // From here on `n` and `cols` count elements (cells times lanes).
        let n = kinds.len().saturating_mul(step).min(N);
        let cols = grid_cols.saturating_mul(step);

        let Planner {
            v,
            tangent,
            pi,
            cell,
            dh,
            dvert,
            eh,
            ev,
            ..
        } = self;

        let start = Start {
            kinds,
            rewards,
            gamma,
            cols: grid_cols,
            n: n / step,
        };
        W::start(cell, &mut v[0], start);
        if gradients {
            // What the shifted reads can reach besides the planes' cells: the `cols` entries
            // after the cells of a slot and the `cols` at its end (a host planner has a large
            // `N`, so the whole buffer is not cleared). Of that, only what can be read before
            // it is written needs clearing: the first half's feature planes are the width's
            // (`Width::start_tangents`), the second half's cells are written by the first
            // iteration; slot 0 is only read at its end (above feature 0's first row) and
            // slot 6 only at its start (below feature 4's last row).
            let reach = n.saturating_add(cols).min(N);
            let tail = N.saturating_sub(cols);
            for (h, half) in tangent.iter_mut().enumerate() {
                let [s0, s1, s2, s3, s4, s5, s6] = half;
                clear(s0, tail, N);
                clear(s6, 0, reach);
                if h == 1 {
                    for s in [s1, s2, s3, s4, s5] {
                        clear(s, n, reach);
                        clear(s, tail, N);
                    }
                }
            }
            W::start_tangents(&mut tangent[0], cell, n, reach, tail);
        }
        // Ghost edges (borders): difference 0, exponentials exactly 1. The edge passes only
        // write inside them, except the row ends, which they reset every time.
        {
            let (dh, dvert) = (dh.as_flattened_mut(), dvert.as_flattened_mut());
            let [eh_p, eh_m] = &mut *eh;
            let [ev_p, ev_m] = &mut *ev;
            let (eh_p, eh_m) = (eh_p.as_flattened_mut(), eh_m.as_flattened_mut());
            let (ev_p, ev_m) = (ev_p.as_flattened_mut(), ev_m.as_flattened_mut());
            for i in [0, n] {
                for lane in 0..step {
                    put(dh, i + lane, T::ZERO);
                    put(eh_p, i + lane, T::ONE);
                    put(eh_m, i + lane, T::ONE);
                }
            }
            // Rows `0..cols` and `n..n + cols` (filled as slices: one range check per row
            // instead of one per entry, about 300 instructions less per solve on the M4).
            for start in [0, n] {
                win_mut(dvert, start, cols).fill(T::ZERO);
                win_mut(ev_p, start, cols).fill(T::ONE);
                win_mut(ev_m, start, cols).fill(T::ONE);
            }
        }

        let horizon = usize::from(self.horizon);
        // Whether the last iteration was wide (see `Width::edges`).
        let mut expect_wide = false;
        for h in 1..=horizon {
            let src = (h - 1) & 1;
            let (v_prev, v_next) = split(v, src);
            let edges = EdgePass {
                n,
                rows,
                cols,
                beta,
                v_prev,
                dh,
                dvert,
                eh,
                ev,
            };
            // Wide if some |beta d| is outside the exponential pair's domain: then this
            // iteration's policy is the plain softmax.
            let wide = W::edges(edges, expect_wide)?;
            if wide && step > 1 {
                return Err(Stop::Wide);
            }
            expect_wide = wide;
            // The tangents of the last iteration, dV_H, are never read (the gradient of
            // log pi_H needs dV_{H-1}), and pi is only kept from the last iteration.
            let last = h == horizon;
            let (t_prev, t_next) = split(tangent, src);
            let mut pass = Pass {
                n,
                cols,
                gamma,
                beta,
                pi,
                eh,
                ev,
                dh,
                dvert,
                v_prev,
                v_next,
                cell,
                t_prev,
                t_next,
            };
            if wide {
                W::plain_policy(&mut pass);
            }
            match (wide, gradients && !last, last) {
                (false, true, _) => W::cells::<T, N, true, true, false>(pass),
                (false, false, false) => W::cells::<T, N, true, false, false>(pass),
                (false, false, true) => W::cells::<T, N, true, false, true>(pass),
                (true, true, _) => W::cells::<T, N, false, true, false>(pass),
                (true, false, false) => W::cells::<T, N, false, false, false>(pass),
                (true, false, true) => W::cells::<T, N, false, false, true>(pass),
            }
        }

        let last = usize::from(self.horizon) & 1;
        if !self.v[last].iter().take(n).all(|x| x.is_finite()) {
            return Err(PlanError::Overflow.into());
        }
        self.solved = if gradients {
            Solved::Gradients
        } else {
            Solved::Values
        };
        Ok(())
    }
}
