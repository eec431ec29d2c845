//! `host-sim bench`: a short fixed set of timings on world 1 (gamma 0.9, beta 10, H 50), so
//! that machines can be compared (see docs/performance.md for what the numbers mean).
//!
//! - `solve_grad_ns`: one solve with gradients (`Planner::solve_with_gradients`).
//! - `solve_grad_batched_ns`: the same per weight vector, [`crate::lockstep::LANES`] weight
//!   vectors solved together by the batched planner (`BatchPlanner::solve_by`), each lane
//!   then copied into a planner of its own (`Solve::from_batch_or`), as a sweep's runs do;
//!   `batch_lanes` says how many.
//! - `instruction_update_ns`: one `Learner::instruct` (100 steps, batch 100) with 100
//!   instructions already in the buffer.
//! - `evaluative_update_ns`: one `Learner::score` (the same learner, weights below 1).
//! - `evaluative_update_large_w_ns`: the same with weights of magnitude up to 9
//!   ([`LARGE_WEIGHTS`]), where the policy is nearly deterministic and tiny probabilities
//!   are common: a slower figure than `evaluative_update_ns` means the time depends on the
//!   weights (docs/performance.md, "Subnormals").
//! - `run_ms`: one full 100-episode run of the mixed teacher `mix:action=0.7,path-cost=0.3`
//!   through [`crate::run::run`] (seed 0); `run_episodes` says how many episodes it had.
//! - `kernel`: the planner kernel that ran (`TUTELAGE_KERNEL`, else the CPU's fastest; see
//!   [`crate::kernel`]).
//!
//! Every figure is the median over repeated batches of wall-clock time, so it is robust to a
//! few slow samples on a busy machine but not to a machine that is busy all the time.
//! `--quick` shrinks the repeats, the pre-filled buffer (10 instructions) and the run (2
//! episodes) so that the command finishes in moments even in a debug build: its numbers only
//! show that the benchmark works.

use crate::Weights;
use crate::kernel::{self, HostKernel, KernelError};
use crate::lockstep::LANES;
use crate::run::{self, HostLearner, RunError, RunOptions};
use crate::teacher::{SimTeacher, SpecError, TeachError};
use crate::{CELLS, FEATURES, HostGrid};
use serde::Serialize;
use std::time::Instant;
use tutelage_core::kernel::{BatchError, BatchPlanner};
use tutelage_core::{
    Action, Config, ConfigError, LearnError, PlanError, Planner, Stream, stream_rng,
};

/// The teacher of the full-run benchmark.
pub const RUN_TEACHER: &str = "mix:action=0.7,path-cost=0.3";

/// The weights of `evaluative_update_large_w_ns`: those `profile evaluate` (alternating scores
/// of +-1, core/examples/profile.rs) reaches after 4,500 updates, white near -8 and blue near
/// +9.
pub const LARGE_WEIGHTS: [f32; 5] = [-8.023971, 9.440596, -0.6436698, -0.9571804, 0.18422976];

/// Why the benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The built-in world 1 is missing.
    #[error("the built-in world 1 is missing")]
    NoWorld,
    /// A solve failed.
    #[error("a timed solve failed")]
    Plan(#[from] PlanError),
    /// A timed batch failed.
    #[error("a timed batch failed")]
    Batch(#[source] BatchError),
    /// An update failed.
    #[error("a timed update failed")]
    Learn(#[from] LearnError),
    /// The run's teacher does not parse.
    #[error("the run's teacher does not parse")]
    Spec(#[from] SpecError),
    /// The run's teacher could not be built.
    #[error("the run's teacher could not be built")]
    Teacher(#[from] TeachError),
    /// The timed run failed.
    #[error("the timed run failed")]
    Run(#[from] RunError),
    /// `TUTELAGE_KERNEL` names no kernel this CPU runs.
    #[error(transparent)]
    Kernel(#[from] KernelError),
    /// A grid of the cost-growth table could not be built.
    #[error("a grid of the cost-growth table could not be built")]
    World(#[from] tutelage_core::GridError),
    /// A horizon of the cost-growth table is invalid.
    #[error("a horizon of the cost-growth table is invalid")]
    Config(#[from] ConfigError),
    /// The learner's hyper-parameters are invalid.
    #[error("the benchmark's hyper-parameters are invalid")]
    Hyper(#[from] tutelage_core::HyperError),
}

/// The results, in the order and with the names `--json` prints.
#[derive(Clone, Debug, Serialize)]
pub struct BenchResult {
    /// One solve with gradients, nanoseconds (median).
    pub solve_grad_ns: f64,
    /// One solve with gradients in a batch of `batch_lanes`, per weight vector, nanoseconds
    /// (median).
    pub solve_grad_batched_ns: f64,
    /// The weight vectors of a batch.
    pub batch_lanes: usize,
    /// One instruction update, nanoseconds (median).
    pub instruction_update_ns: f64,
    /// One evaluative update, nanoseconds (median).
    pub evaluative_update_ns: f64,
    /// One evaluative update from [`LARGE_WEIGHTS`], nanoseconds (median).
    pub evaluative_update_large_w_ns: f64,
    /// One run of the mixed teacher, milliseconds (median).
    pub run_ms: f64,
    /// The episodes of that run (100; 2 with `--quick`).
    pub run_episodes: usize,
    /// Cells of the grid.
    pub cells: usize,
    /// The planner's horizon.
    pub horizon: u16,
    /// The planner kernel.
    pub kernel: &'static str,
}

/// How much to repeat.
#[derive(Clone, Copy, Debug)]
struct Plan {
    /// Batches per figure (the median is over batches).
    batches: usize,
    /// Calls per batch for the solve, the instruction update, the evaluative update.
    solves: usize,
    instructions: usize,
    evaluations: usize,
    /// Instructions in the buffer before an instruction update is timed.
    prefill: usize,
    /// Full runs and their episodes.
    runs: usize,
    episodes: usize,
}

const FULL: Plan = Plan {
    batches: 7,
    solves: 500,
    instructions: 5,
    evaluations: 50,
    prefill: 100,
    runs: 3,
    episodes: 100,
};

const QUICK: Plan = Plan {
    batches: 1,
    solves: 2,
    instructions: 1,
    evaluations: 2,
    prefill: 10,
    runs: 1,
    episodes: 2,
};

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        xs[n / 2]
    } else {
        (xs[n / 2 - 1] + xs[n / 2]) / 2.0
    }
}

/// The median over `batches` of the mean time of one call in a batch of `calls`, in ns.
/// `prepare` builds a fresh state for every call (not timed); `call` is timed.
fn time_calls<S>(
    batches: usize,
    calls: usize,
    mut prepare: impl FnMut() -> S,
    mut call: impl FnMut(&mut S) -> Result<(), BenchError>,
) -> Result<f64, BenchError> {
    let mut samples = Vec::with_capacity(batches);
    for _ in 0..batches {
        let mut states: Vec<S> = (0..calls).map(|_| prepare()).collect();
        let t = Instant::now();
        for s in states.iter_mut() {
            call(s)?;
        }
        samples.push(t.elapsed().as_nanos() as f64 / calls.max(1) as f64);
    }
    Ok(median(samples))
}

/// Runs the benchmark set (`quick`: the smoke-test sizes).
pub fn bench(quick: bool) -> Result<BenchResult, BenchError> {
    let plan = if quick { QUICK } else { FULL };
    let choice = kernel::selected()?;
    let grid = HostGrid::builtin(1).ok_or(BenchError::NoWorld)?;
    let opts = RunOptions::paper(grid);
    let hyper = opts.hyper;
    let config = *hyper.plan();
    let weights = crate::widen(&[-0.0049f32, -0.5110, -0.5086, -0.6423, 0.2599]);

    let mut planner: Box<Planner<f32, CELLS>> = Box::new(Planner::new());
    let solve_grad_ns = time_calls(
        plan.batches,
        plan.solves,
        || (),
        |_| {
            planner.solve_with_gradients_by(HostKernel::PROCESS, &grid, &weights, &config)?;
            Ok(())
        },
    )?;

    let solve_grad_batched_ns = batched_solves(&plan, &grid, &weights, &config)?;

    // A learner with `prefill` instructions in its buffer (each one an update of its own).
    let mut base = Box::new(HostLearner::new(
        grid,
        hyper,
        stream_rng(0, Stream::Learner),
    ));
    let n = grid.len();
    for i in 0..plan.prefill {
        base.instruct((i * 37) % n, Action::ALL[i % Action::ALL.len()])?;
    }
    let instruction_update_ns = time_calls(
        plan.batches,
        plan.instructions,
        || base.clone(),
        |l| Ok(l.instruct(17, Action::Right)?),
    )?;
    let evaluative_update_ns = time_calls(
        plan.batches,
        plan.evaluations,
        || base.clone(),
        |l| Ok(l.score(17, Action::Right, 1.0)?),
    )?;
    let mut large = base.clone();
    large.set_weights(crate::widen(&LARGE_WEIGHTS))?;
    let evaluative_update_large_w_ns = time_calls(
        plan.batches,
        plan.evaluations,
        || large.clone(),
        |l| Ok(l.score(17, Action::Right, 1.0)?),
    )?;

    let run_opts = RunOptions {
        episodes: plan.episodes,
        ..opts.clone()
    };
    let spec: crate::teacher::TeacherSpec = RUN_TEACHER.parse()?;
    let mut runs = Vec::with_capacity(plan.runs);
    for _ in 0..plan.runs {
        let mut teacher = SimTeacher::new(&grid, spec.clone(), 0.0, false)?;
        let t = Instant::now();
        run::run(&run_opts, &mut teacher, |_| {})?;
        runs.push(t.elapsed().as_secs_f64() * 1e3);
    }

    Ok(BenchResult {
        solve_grad_ns,
        solve_grad_batched_ns,
        batch_lanes: LANES,
        instruction_update_ns,
        evaluative_update_ns,
        evaluative_update_large_w_ns,
        run_ms: median(runs),
        run_episodes: plan.episodes,
        cells: n,
        horizon: config.horizon(),
        kernel: choice.name(),
    })
}

/// The median time per weight vector of a batched solve with gradients of `LANES` weight
/// vectors near `weights` (each lane's copied into a planner of its own), ns.
fn batched_solves(
    plan: &Plan,
    grid: &HostGrid,
    weights: &Weights,
    config: &Config,
) -> Result<f64, BenchError> {
    // Weights that differ from lane to lane, as a sweep's runs' do.
    let lanes: Vec<Weights> = (0..LANES)
        .map(|l| weights.map(|w| w * (1.0 + l as f32 / 64.0)))
        .collect();
    let mut batch: Box<BatchPlanner<f32, CELLS, LANES, FEATURES>> = Box::default();
    let mut planners: Vec<Planner<f32, CELLS>> = vec![Planner::new(); LANES];
    let kernel = HostKernel::PROCESS;
    let per_batch = time_calls(
        plan.batches,
        (plan.solves / LANES).max(1),
        || (),
        |_| {
            batch
                .solve_by(kernel, grid, &lanes, config, true)
                .map_err(BenchError::Batch)?;
            for (lane, (p, w)) in planners.iter_mut().zip(&lanes).enumerate() {
                p.solve_with_gradients_by(
                    FromLane {
                        batch: &batch,
                        lane,
                    },
                    grid,
                    w,
                    config,
                )?;
            }
            Ok(())
        },
    )?;
    Ok(per_batch / LANES as f64)
}

/// Completes a solve from lane `lane` of `batch` (by the process's kernel if it does not
/// hold it: a timing then shows it, it never changes a result).
#[derive(Clone, Copy, Debug)]
struct FromLane<'a> {
    batch: &'a BatchPlanner<f32, CELLS, LANES, FEATURES>,
    lane: usize,
}

impl tutelage_core::kernel::Kernel for FromLane<'_> {
    const DEFAULT: Self = FromLane {
        batch: &EMPTY,
        lane: 0,
    };
    fn run<T: tutelage_core::Real, const N: usize, const F: usize>(
        self,
        solve: tutelage_core::kernel::Solve<'_, T, N, F>,
    ) -> Result<(), PlanError> {
        match (self.batch as &dyn std::any::Any).downcast_ref::<BatchPlanner<T, CELLS, LANES, F>>()
        {
            Some(batch) => solve
                .from_batch_or(batch, self.lane, HostKernel::PROCESS)
                .map(|_| ()),
            None => HostKernel::PROCESS.run(solve),
        }
    }
}

/// The batch of [`FromLane::DEFAULT`] (never used: a kernel needs a default).
static EMPTY: BatchPlanner<f32, CELLS, LANES, FEATURES> = BatchPlanner::new();

/// One line of the cost-growth table (`host-sim bench --growth`).
#[derive(Clone, Debug, Serialize)]
pub struct Growth {
    /// Grid rows and columns (world 1 tiled, as `core/benches/planner.rs` builds it).
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// The horizon.
    pub horizon: u16,
    /// One solve with gradients, nanoseconds (median).
    pub solve_grad_ns: f64,
    /// The same per cell and iteration.
    pub ns_per_cell_iteration: f64,
    /// One instruction update (100 steps, batch 100), nanoseconds (median).
    pub instruction_update_ns: f64,
    /// The planner kernel.
    pub kernel: &'static str,
}

/// World 1 tiled to `rows x cols` (the colour of `(r, c)` is world 1's `(r % 5, c % 10)`).
fn tiled(rows: usize, cols: usize) -> Result<HostGrid, BenchError> {
    let w1 = HostGrid::builtin(1).ok_or(BenchError::NoWorld)?;
    let cells: Vec<_> = (0..rows * cols)
        .map(|s| {
            let (r, c) = (s / cols, s % cols);
            w1.colour((r % w1.rows()) * w1.cols() + c % w1.cols())
        })
        .collect::<Option<_>>()
        .ok_or(BenchError::NoWorld)?;
    Ok(HostGrid::new(rows, cols, &cells)?)
}

/// How the cost grows with the grid and the horizon: 5 x 10 (world 1), 16 x 16 and 32 x 32 at
/// H 50 and 100 (`quick`: 5 x 10 and 16 x 16 at H 50, a few repeats).
pub fn growth(quick: bool) -> Result<Vec<Growth>, BenchError> {
    let choice = kernel::selected()?;
    let sizes: &[(usize, usize, u16)] = if quick {
        &[(5, 10, 50), (16, 16, 50)]
    } else {
        &[
            (5, 10, 50),
            (5, 10, 100),
            (16, 16, 50),
            (16, 16, 100),
            (32, 32, 50),
            (32, 32, 100),
        ]
    };
    let weights = crate::widen(&[-0.0049f32, -0.5110, -0.5086, -0.6423, 0.2599]);
    let mut out = Vec::new();
    for &(rows, cols, horizon) in sizes {
        let grid = if (rows, cols) == (5, 10) {
            HostGrid::builtin(1).ok_or(BenchError::NoWorld)?
        } else {
            tiled(rows, cols)?
        };
        let paper = RunOptions::paper(grid).hyper;
        let config = Config::new(paper.plan().gamma(), paper.plan().beta(), horizon)?;
        let hyper = paper.with_plan(config);
        let cells = rows * cols;
        // About 20 ms of solving per batch, at least one solve.
        let solves = if quick {
            2
        } else {
            (2_000_000 / (cells * usize::from(horizon))).max(1)
        };
        let batches = if quick { 1 } else { 7 };
        let mut planner: Box<Planner<f32, CELLS>> = Box::new(Planner::new());
        let solve_grad_ns = time_calls(
            batches,
            solves,
            || (),
            |_| {
                planner.solve_with_gradients_by(HostKernel::PROCESS, &grid, &weights, &config)?;
                Ok(())
            },
        )?;
        // A learner with 100 instructions in its buffer, set without gradient steps.
        let quiet = tutelage_core::Hyper::new(config, hyper.alpha(), 0, hyper.batch())?;
        let mut base = Box::new(HostLearner::new(
            grid,
            quiet,
            stream_rng(0, Stream::Learner),
        ));
        base.set_weights(weights)?;
        for i in 0..100 {
            base.instruct((i * 37) % cells, Action::ALL[i % Action::ALL.len()])?;
        }
        base.set_hyper(hyper)?;
        let instruction_update_ns = time_calls(
            if quick { 1 } else { 5 },
            1,
            || base.clone(),
            |l| Ok(l.instruct(cells / 2, Action::Right)?),
        )?;
        out.push(Growth {
            rows,
            cols,
            horizon,
            solve_grad_ns,
            ns_per_cell_iteration: solve_grad_ns / (cells as f64 * f64::from(horizon)),
            instruction_update_ns,
            kernel: choice.name(),
        });
    }
    Ok(out)
}

/// The table `host-sim bench --growth` prints.
pub fn growth_table(rows: &[Growth]) -> String {
    let kernel = rows.first().map_or("", |r| r.kernel);
    let mut s = format!(
        "cost growth (world 1 tiled), gamma 0.9, beta 10, kernel {kernel}; medians of wall-clock time\n\
         grid      H    solve with gradients   per cell-iteration   instruction update\n"
    );
    for r in rows {
        s += &format!(
            "{:>2}x{:<3} {:>5} {:>16.1} us {:>17.2} ns {:>17.2} ms\n",
            r.rows,
            r.cols,
            r.horizon,
            r.solve_grad_ns / 1e3,
            r.ns_per_cell_iteration,
            r.instruction_update_ns / 1e6
        );
    }
    s
}

/// What the numbers of a quick [`bench()`] (its smoke-test sizes) are worth, as a caveat for
/// [`table`].
pub const QUICK_CAVEAT: &str = "smoke-test sizes, not comparable";

/// The table `host-sim bench` prints; a `caveat` (such as [`QUICK_CAVEAT`], in the caller's
/// words) follows its first line in parentheses.
pub fn table(r: &BenchResult, caveat: Option<&str>) -> String {
    let mut s = format!(
        "world 1 ({} cells), gamma 0.9, beta 10, H {}, kernel {}; medians of wall-clock time{}\n",
        r.cells,
        r.horizon,
        r.kernel,
        caveat.map(|c| format!(" ({c})")).unwrap_or_default()
    );
    s += &format!(
        "  solve with gradients        {:>12.1} us\n",
        r.solve_grad_ns / 1e3
    );
    s += &format!(
        "  the same, batched           {:>12.1} us   (per weight vector, {} in a batch)\n",
        r.solve_grad_batched_ns / 1e3,
        r.batch_lanes
    );
    s += &format!(
        "  instruction update          {:>12.3} ms   (100 steps, batch 100)\n",
        r.instruction_update_ns / 1e6
    );
    s += &format!(
        "  evaluative update           {:>12.1} us\n",
        r.evaluative_update_ns / 1e3
    );
    s += &format!(
        "  evaluative update, |w| ~ 9  {:>12.1} us\n",
        r.evaluative_update_large_w_ns / 1e3
    );
    s += &format!(
        "  full run ({RUN_TEACHER}) {:>8.0} ms   ({} episodes)\n",
        r.run_ms, r.run_episodes
    );
    s
}
