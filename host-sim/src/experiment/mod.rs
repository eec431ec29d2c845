//! The paper's experiments: sweeps of runs in parallel, their CSV rows, the summary, the
//! plots, and sharding for batch schedulers.
//!
//! * [`sweep`]: what runs (Figure 1's panels or a TOML file of curves);
//! * [`shard`]: which runs this process does (`--shard K/N`), the per-run CSV and the
//!   manifest, and `merge` of shard outputs;
//! * [`summary`]: per-curve, per-episode mean and std over seeds (`summary.json`);
//! * [`plot`]: SVG plots like the paper's Figure 1;
//! * [`output`]: the output folder checked before the first run, each run written as it ends,
//!   and a sweep gone on from where it was interrupted;
//! * [`progress`]: a bar on a terminal, plain lines in a log;
//! * [`report`]: the final-episode table next to the paper's claims.
//!
//! Every run is independent and seeded, runs go to worker threads in any order, and results
//! are put back in run order, so the output does not depend on the number of threads or
//! shards. With [`Exec::lockstep`] the workers run in lock step in groups of up to
//! [`lockstep::LANES`], one group per core, their solves batched (see [`crate::lockstep`]),
//! which changes when a solve is computed and nothing else.

pub mod output;
pub mod plot;
pub mod progress;
pub mod report;
pub mod shard;
pub mod summary;
pub mod sweep;

use crate::lockstep::{self, Pool};
use crate::run::{self, EpisodeRecord, RunError};
use crate::teacher::{self, TeachError};
use progress::Progress;
use rayon::prelude::*;
use shard::{Shard, ShardError};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use summary::SummaryError;
use sweep::{Sweep, SweepError};

/// Why an experiment (or a merge) failed.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// The sweep is invalid.
    #[error(transparent)]
    Sweep(#[from] SweepError),
    /// A curve's teacher could not be built.
    #[error("curve {label:?}")]
    Teacher {
        /// The curve.
        label: String,
        /// Why.
        #[source]
        source: TeachError,
    },
    /// A run failed.
    #[error("curve {label:?}, seed {seed}")]
    Run {
        /// The curve.
        label: String,
        /// The seed.
        seed: u64,
        /// Why.
        #[source]
        source: RunError,
    },
    /// The worker threads could not be started.
    #[error("cannot start the worker threads")]
    Threads(#[source] std::io::Error),
    /// A shard's files could not be written or read, or the shards do not make a sweep.
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// The results do not cover the sweep.
    #[error(transparent)]
    Summary(#[from] SummaryError),
    /// A plot could not be drawn.
    #[error(transparent)]
    Plot(#[from] plot::PlotError),
    /// The summary could not be written.
    #[error("cannot write {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// The episodes of one run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunResult {
    /// Index of the curve in the sweep.
    pub curve: usize,
    /// The run's seed.
    pub seed: u64,
    /// Its episodes, in order.
    pub episodes: Vec<EpisodeRecord>,
}

/// Runs one curve for one seed.
pub fn run_one(sweep: &Sweep, curve: usize, seed: u64) -> Result<RunResult, ExperimentError> {
    let c = &sweep.curves[curve];
    let opts = c.options(seed, sweep.episodes)?;
    let mut teacher =
        teacher::simulated(&opts.grid, c.teacher_spec()?, c.noise, c.compat_state_index).map_err(
            |source| ExperimentError::Teacher {
                label: c.label.clone(),
                source,
            },
        )?;
    let out = run::run(&opts, teacher.as_mut(), |_| {}).map_err(|source| ExperimentError::Run {
        label: c.label.clone(),
        seed,
        source,
    })?;
    Ok(RunResult {
        curve,
        seed,
        episodes: out.episodes,
    })
}

/// Options of a sweep's execution that never change its results.
#[derive(Clone, Copy, Debug, Default)]
pub struct Exec {
    /// Worker threads (0: all cores); with `lockstep`, cores to use, one group of lock-step
    /// workers each.
    pub threads: usize,
    /// No progress shown.
    pub quiet: bool,
    /// Batch the solves of runs in lock step ([`crate::lockstep`]). Measured slower than
    /// without on the machines tried so far (docs/performance.md, "Round 5").
    pub lockstep: bool,
}

/// Runs this shard's runs of `sweep` in parallel (seed by seed, each seed's curves together);
/// results in run order.
pub fn run_sweep(
    sweep: &Sweep,
    shard: Shard,
    exec: Exec,
) -> Result<Vec<RunResult>, ExperimentError> {
    let mine: Vec<usize> = (0..sweep.runs()).filter(|&i| shard.owns(i)).collect();
    run_these(sweep, &mine, exec, |_| Ok(()))
}

/// Runs `runs` (indices of `sweep`'s runs) in parallel, calling `ended` with each run as it
/// ends (an error from it stops the sweep); results in run order.
fn run_these(
    sweep: &Sweep,
    runs: &[usize],
    exec: Exec,
    ended: impl Fn(&RunResult) -> Result<(), ExperimentError> + Sync,
) -> Result<Vec<RunResult>, ExperimentError> {
    sweep.check()?;
    let mut mine = runs.to_vec();
    // Seed-major: every stretch of the work holds each curve's runs, so the progress line's
    // estimate (time per run so far) is not fooled by cheap curves first and dear ones last,
    // and both cores end together. Results go back to run order below.
    mine.sort_by_key(|&i| {
        let (curve, seed) = sweep.run_at(i);
        (seed, curve)
    });
    let mut progress = if exec.quiet {
        Progress::hidden()
    } else {
        Progress::stderr(mine.len() as u64)
    };
    let one = |i: usize| {
        let (curve, seed) = sweep.run_at(i);
        let r = run_one(sweep, curve, seed)?;
        ended(&r)?;
        progress.inc();
        Ok(r)
    };
    let results = if exec.lockstep {
        let cores = match exec.threads {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        };
        in_lock_step(&mine, cores, one)
    } else {
        let work = || {
            mine.par_iter()
                .map(|&i| one(i))
                .collect::<Result<Vec<_>, ExperimentError>>()
        };
        if exec.threads == 0 {
            work()
        } else {
            rayon::ThreadPoolBuilder::new()
                .num_threads(exec.threads)
                .build()
                .map_err(|e| ExperimentError::Threads(std::io::Error::other(e)))?
                .install(work)
        }
    };
    progress.finish();
    let mut results = results?;
    results.sort_by_key(|r| (r.curve, r.seed));
    Ok(results)
}

/// Runs `work` on every item of `items` (in order of the items as far as the workers go), with
/// `cores` groups of up to [`lockstep::LANES`] workers, each group's solves batched
/// ([`Pool`]); the first error stops the workers from taking more items and is returned.
fn in_lock_step<R: Send>(
    items: &[usize],
    cores: usize,
    work: impl Fn(usize) -> Result<R, ExperimentError> + Sync,
) -> Result<Vec<R>, ExperimentError> {
    let cores = cores.max(1);
    let workers = (cores * lockstep::LANES).min(items.len());
    let pools: Vec<_> = (0..cores).map(|_| Pool::new()).collect();
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let done = Mutex::new(Vec::with_capacity(items.len()));
    let error = Mutex::new(None);
    let spawned = std::thread::scope(|scope| {
        for w in 0..workers {
            let pool = &pools[w % cores];
            let (next, failed, done, error, work) = (&next, &failed, &done, &error, &work);
            std::thread::Builder::new()
                .name(format!("run {w}"))
                .stack_size(lockstep::STACK)
                .spawn_scoped(scope, move || {
                    let _member = pool.join();
                    while !failed.load(Ordering::Relaxed) {
                        let Some(&item) = items.get(next.fetch_add(1, Ordering::Relaxed)) else {
                            break;
                        };
                        match work(item) {
                            Ok(r) => done.lock().unwrap_or_else(|e| e.into_inner()).push(r),
                            Err(e) => {
                                failed.store(true, Ordering::Relaxed);
                                error
                                    .lock()
                                    .unwrap_or_else(|e| e.into_inner())
                                    .get_or_insert(e);
                            }
                        }
                    }
                })?;
        }
        Ok(())
    });
    if let Err(e) = spawned {
        return Err(ExperimentError::Threads(e));
    }
    if let Some(e) = error.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(e);
    }
    Ok(done.into_inner().unwrap_or_else(|e| e.into_inner()))
}

/// What a whole sweep found: the per-episode summary of each curve and, per seed, when the
/// runs escaped a policy that rarely reaches the goal.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// Per curve, per episode: mean and std over seeds (`summary.json`).
    pub curves: Vec<summary::CurveSummary>,
    /// Per curve: the seeds that end stuck and when the others escaped.
    pub escapes: Vec<report::Escapes>,
}

impl Report {
    /// The final-episode table, the paper's claims and the escapes, as text.
    pub fn text(&self) -> String {
        report::table(&self.curves) + &report::escape_table(&self.escapes)
    }
}

/// Runs a sweep (or one shard of it) into `out`: always `manifest.json` and `runs.csv`; for a
/// whole sweep also `summary.json` and the plots. Returns the report of a whole sweep. The
/// folder is opened with [`output::Existing::Resume`]: see [`experiment_into`].
pub fn experiment(
    sweep: &Sweep,
    shard: Shard,
    exec: Exec,
    out: &Path,
) -> Result<Option<Report>, ExperimentError> {
    sweep.check()?;
    let (output, _) = output::Output::open(out, sweep, shard, output::Existing::Resume)?;
    experiment_into(sweep, shard, exec, output)
}

/// Runs the runs of `shard` of `sweep` that `out` does not hold done, writing each as it ends,
/// then `runs.csv` of all of them and, for a whole sweep, `summary.json` and the plots. The
/// outputs do not depend on how often the sweep was interrupted and gone on with.
pub fn experiment_into(
    sweep: &Sweep,
    shard: Shard,
    exec: Exec,
    out: output::Output,
) -> Result<Option<Report>, ExperimentError> {
    let done = out.done_set();
    let left: Vec<usize> = (0..sweep.runs())
        .filter(|&i| shard.owns(i) && !done.contains(&sweep.run_at(i)))
        .collect();
    let new = run_these(sweep, &left, exec, |r| Ok(out.record(r)?))?;
    let mut results: Vec<RunResult> = out.done().to_vec();
    results.extend(new);
    results.sort_by_key(|r| (r.curve, r.seed));
    let dir = out.dir().to_path_buf();
    out.complete(&results)?;
    if shard.is_whole() {
        Ok(Some(finish(&dir, sweep, &results)?))
    } else {
        Ok(None)
    }
}

/// Writes `summary.json` and the plots of complete results; returns their report.
pub fn finish(out: &Path, sweep: &Sweep, results: &[RunResult]) -> Result<Report, ExperimentError> {
    let curves = summary::summarise(sweep, results)?;
    let path = out.join("summary.json");
    let write = |source| ExperimentError::Write {
        path: path.clone(),
        source,
    };
    let json = serde_json::to_string_pretty(&curves).map_err(|e| write(e.into()))?;
    std::fs::write(&path, json + "\n").map_err(write)?;
    plot::plot_all(out, &curves)?;
    Ok(Report {
        escapes: report::escapes(sweep, results),
        curves,
    })
}
