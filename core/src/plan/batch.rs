//! The batched planner: up to `L` weight vectors solved on one grid in one pass, each lane's
//! result the bits of its own single solve.
//!
//! # Layout
//!
//! The batch's planes are those of a [`Planner`] of `NB` elements, lane `l` of cell `s` at
//! element `s L + l`: the planes of a grid of `L` times as many elements, in which a cell's
//! right neighbour is `L` elements on and the one below `L cols`. The skeleton runs on them
//! with the block width (`wide.rs`, `Blocks<W, L>`), so a vector of `W = L` lanes holds one cell
//! of every solve: no block overlaps, every load is a whole cell, and a 5 x 10 grid fills the
//! vector unit as a 32 x 32 one does.
//!
//! # Why each lane has its single solve's bits
//!
//! Every pass is element-wise, so lane `l` gets exactly the IEEE operations its own solve
//! applies to it, in the same order, with the same constants. What is shared between lanes is
//! the choice, per iteration, between the edge exponentials and the plain softmax: a single
//! solve takes the plain way when one of *its* edges is too wide. A batch cannot take both ways
//! at once, so the iteration in which any lane would take the plain way stops the batch
//! ([`BatchError::Wide`]): its lanes are then solved one at a time ([`Solve::from_batch_or`]),
//! which is what they would have been anyway. (None of Figure 1's iterations is wide,
//! docs/performance.md.) Overflow stops it the same way: an overflowing lane's edges are
//! infinite or NaN, hence wide, in the iteration after its values overflow, and if they
//! overflow in the last one the final check fails the whole batch.

use super::skeleton::{Outputs, Problem, RECORD_ONEHOT, RECORD_REWARD, Stop, at, source};
use super::wide::Blocks;
use super::{Config, GROUP, Group, PlanError, Planner, Solve, Solved};
use crate::real::Real;
use crate::world::{Grid, NUM_FEATURES};
use core::fmt;

/// Up to `L` solves of one grid with different weights, computed together (see the module
/// docs): planes of `NB` elements, so grids of up to `NB / L` cells.
///
/// A lane's result is read by completing a single [`Solve`] from it
/// ([`Solve::from_batch_or`]), which checks that the lane solved exactly that problem. `F` is
/// the feature count of the grids and weights ([`Grid`]'s).
#[derive(Clone, Debug)]
pub struct BatchPlanner<T: Real, const NB: usize, const L: usize, const F: usize = NUM_FEATURES> {
    planes: Planner<T, NB>,
    /// The weights of lanes `0..lanes`.
    weights: [[T; F]; L],
    lanes: usize,
    config: Config,
    solved: Solved,
}

impl<T: Real, const NB: usize, const L: usize, const F: usize> Default
    for BatchPlanner<T, NB, L, F>
{
    fn default() -> Self {
        Self::new()
    }
}

/// Why a batch was not solved. Each of its lanes can still be solved alone.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BatchError {
    /// More weight vectors than lanes, or none.
    Lanes,
    /// The grid has more than `NB / L` cells.
    TooLarge,
    /// Some lane's iteration needs the plain softmax (or its values overflowed): the lanes
    /// must be solved one at a time.
    Wide,
    /// The solve failed as a single solve would (non-finite weights).
    Failed(PlanError),
}

impl fmt::Display for BatchError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BatchError::Lanes => f.write_str("a batch holds from one weight vector to its lanes"),
            BatchError::TooLarge => f.write_str("the grid is too large for the batch"),
            BatchError::Wide => {
                f.write_str("a lane needs the plain softmax: solve the lanes one at a time")
            }
            BatchError::Failed(e) => write!(f, "{e}"),
        }
    }
}

impl core::error::Error for BatchError {}

impl<T: Real, const NB: usize, const L: usize, const F: usize> BatchPlanner<T, NB, L, F> {
    /// A batch with nothing solved.
    pub const fn new() -> Self {
        BatchPlanner {
            planes: Planner::new(),
            weights: [[T::ZERO; F]; L],
            lanes: 0,
            config: Config::ZEROED,
            solved: Solved::Nothing,
        }
    }

    /// The number of lanes solved by the last batch (0 if it failed or none ran).
    pub fn lanes(&self) -> usize {
        if self.solved == Solved::Nothing {
            0
        } else {
            self.lanes
        }
    }

    /// Solves `grid` for each of `weights` (1 to `L` vectors), with the tangents of the first
    /// feature group if `gradients` (see [`BatchPlanner::solve_group_by`]).
    pub fn solve_by<K: super::Kernel, const N: usize>(
        &mut self,
        kernel: K,
        grid: &Grid<N, F>,
        weights: &[[T; F]],
        config: &Config,
        gradients: bool,
    ) -> Result<(), BatchError> {
        let group = gradients.then_some(Group::FIRST);
        self.solve_group_by(kernel, grid, weights, config, group)
    }

    /// Solves `grid` for each of `weights` (1 to `L` vectors), with the tangents of `group`
    /// if one is given, by `kernel`'s batch width ([`super::Kernel::run_batch`]). On an error
    /// nothing is solved.
    pub fn solve_group_by<K: super::Kernel, const N: usize>(
        &mut self,
        kernel: K,
        grid: &Grid<N, F>,
        weights: &[[T; F]],
        config: &Config,
        group: Option<Group>,
    ) -> Result<(), BatchError> {
        self.solved = Solved::Nothing;
        if weights.is_empty() || weights.len() > L {
            return Err(BatchError::Lanes);
        }
        if grid.len().saturating_mul(L) > NB {
            return Err(BatchError::TooLarge);
        }
        let gradients = group.is_some();
        let group = group.unwrap_or(Group::FIRST);

        let outputs = if gradients {
            Outputs::Gradients
        } else {
            Outputs::Values
        };
        kernel.run_batch(BatchSolve {
            batch: self,
            problem: Problem::new(grid, weights, group),
            config,
            outputs,
        })?;
        self.planes.group = group;
        for (slot, w) in self.weights.iter_mut().zip(weights) {
            *slot = *w;
        }
        self.lanes = weights.len();
        self.config = *config;
        self.solved = if gradients {
            Solved::Gradients
        } else {
            Solved::Values
        };
        Ok(())
    }

    /// Whether lane `lane` solved exactly `grid`, `w` and `config` (the weights bit for bit,
    /// so that even the sign of a zero is the same), with the tangents of `group` if
    /// `gradients`.
    fn holds<const N: usize>(
        &self,
        lane: usize,
        grid: &Grid<N, F>,
        w: &[T; F],
        config: &Config,
        gradients: bool,
        group: Group,
    ) -> bool {
        let solved = match self.solved {
            Solved::Nothing => return false,
            Solved::Values => !gradients,
            Solved::Gradients => !gradients || self.planes.group == group,
        };
        // The records as the solve wrote them (`Rewards::of`, `fill_record`).
        let rewards = Problem::new(grid, core::slice::from_ref(w), self.planes.group).rewards;
        let same_w = self.weights.get(lane).is_some_and(|mine| {
            mine.iter()
                .zip(w)
                .all(|(a, b)| a.to_f64().to_bits() == b.to_f64().to_bits())
        });
        let p = &self.planes;
        let same_grid = usize::from(p.rows) == grid.rows()
            && usize::from(p.cols) == grid.cols()
            && grid.len().saturating_mul(L) <= NB
            && grid.kinds().iter().enumerate().all(|(s, &k)| {
                // The solve depends on the grid through the records alone: the cell's reward
                // and sources (`wide.rs` lays the records out as planes of `NB`).
                let field = |f: usize| at(p.cell.as_flattened(), f * NB + s * L + lane);
                let (r, sources) = rewards.of(k, 0);
                field(RECORD_REWARD).to_f64().to_bits() == r.to_f64().to_bits()
                    && (0..GROUP).all(|j| field(RECORD_ONEHOT + j) == source::<T>(sources, j))
            });
        solved && lane < self.lanes && same_w && same_grid && self.config == *config
    }
}

/// How [`Solve::from_batch_or`] completed a solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Completed {
    /// Copied from the batch's lane.
    FromBatch,
    /// Solved alone: the lane did not hold this problem (or the batch had stopped).
    Alone,
}

/// One batch, ready for a [`super::Kernel`] to run ([`super::Kernel::run_batch`]).
#[derive(Debug)]
pub struct BatchSolve<'a, T: Real, const NB: usize, const L: usize, const F: usize = NUM_FEATURES> {
    batch: &'a mut BatchPlanner<T, NB, L, F>,
    problem: Problem<'a, T>,
    config: &'a Config,
    outputs: Outputs,
}

impl<T: Real, const NB: usize, const L: usize, const F: usize> BatchSolve<'_, T, NB, L, F> {
    /// Runs the batch in blocks of `W >= 1` elements (`W = L`: one cell of every lane per
    /// block). Inlined, so the caller's target features decide which instructions it uses.
    #[inline(always)]
    pub fn blocks<const W: usize>(self) -> Result<(), BatchError> {
        const { assert!(W > 0 && L > 0, "a block has at least one lane") };
        self.batch
            .planes
            .run_with::<Blocks<W, L>>(self.problem, self.config, self.outputs)
            .map_err(|stop| match stop {
                Stop::Wide | Stop::Failed(PlanError::Overflow) => BatchError::Wide,
                Stop::Failed(e) => BatchError::Failed(e),
            })
    }
}

impl<T: Real, const N: usize, const F: usize> Solve<'_, T, N, F> {
    /// The grid solved.
    pub fn grid(&self) -> &Grid<N, F> {
        self.grid
    }

    /// The weights solved for.
    pub fn weights(&self) -> &[T; F] {
        self.w
    }

    /// The feature group whose tangents are asked for (if [`Solve::gradients`]).
    pub fn group(&self) -> Group {
        self.group
    }

    /// The solver's configuration.
    pub fn config(&self) -> &Config {
        self.config
    }

    /// Whether the tangents (gradients) are asked for.
    pub fn gradients(&self) -> bool {
        self.outputs == Outputs::Gradients
    }

    /// Completes this solve from lane `lane` of `batch` if that lane solved exactly this
    /// problem (grid, weights bit for bit, configuration, and the tangents if they are asked
    /// for), else runs it by `kernel`. Either way the planner then answers every query
    /// ([`Planner::pi`], [`Planner::grad_log_pi`], ...) with the bits of a single solve.
    pub fn from_batch_or<K: super::Kernel, const NB: usize, const L: usize>(
        self,
        batch: &BatchPlanner<T, NB, L, F>,
        lane: usize,
        kernel: K,
    ) -> Result<Completed, PlanError> {
        let gradients = self.gradients();
        if !batch.holds(lane, self.grid, self.w, self.config, gradients, self.group) {
            return kernel.run(self).map(|()| Completed::Alone);
        }
        let from = &batch.planes;
        let to = self.planner;
        let n = self.grid.len().min(N);
        let lane_of = |s: usize| s * L + lane;
        for (to, from) in to.v.iter_mut().zip(&from.v) {
            for (s, x) in to.iter_mut().enumerate().take(n) {
                *x = at(from, lane_of(s));
            }
        }
        for (to, from) in to.pi.iter_mut().zip(&from.pi) {
            for (s, x) in to.iter_mut().enumerate().take(n) {
                *x = at(from, lane_of(s));
            }
        }
        if gradients {
            // The queries read the tangents of `V_{H-1}` only, slots 1 to 5.
            let h = usize::from(self.config.horizon()).saturating_sub(1) & 1;
            if let (Some(to), Some(from)) = (to.tangent.get_mut(h), from.tangent.get(h)) {
                for (to, from) in to.iter_mut().zip(from).skip(1).take(GROUP) {
                    for (s, x) in to.iter_mut().enumerate().take(n) {
                        *x = at(from, lane_of(s));
                    }
                }
            }
        }
        to.rows = from.rows;
        to.cols = from.cols;
        to.horizon = from.horizon;
        to.beta = from.beta;
        to.group = self.group;
        to.solved = if gradients {
            Solved::Gradients
        } else {
            Solved::Values
        };
        Ok(Completed::FromBatch)
    }
}
