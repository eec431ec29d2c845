//! Runs and experiments: `host-sim train` and `host-sim experiment` from Python, with the
//! same bits (docs/model.md, "Episodes and runs"; docs/results.md for the panels).
//!
//! The run loop is host-sim's ([`host_sim::run::run_with`]), on a learner in this process or
//! any other [`Agent`] (`run_agent` is generic over it). It runs with the GIL released;
//! the GIL is taken back only to call a Python teacher, and to look for Ctrl-C at most every
//! [`SIGNAL_PERIOD`] (a `KeyboardInterrupt` then ends the run).

use crate::errors::{self, LearnError, OptionsError, RunError as RunFailed, WorldError};
use crate::learn::{ALPHA, BATCH, GRADIENT_STEPS};
use crate::plan::{BETA, GAMMA, HORIZON};
use crate::teach::{BuiltinTeacher, PyTeacher, teach_error};
use crate::world::WorldArg;
use host_sim::Weights;
use host_sim::experiment::output::{Existing, Output};
use host_sim::experiment::shard::{self, Shard, ShardError};
use host_sim::experiment::sweep::{self, Sweep};
use host_sim::experiment::{self as exp, RunResult};
use host_sim::run::{
    self as hrun, Agent, BUFFER_CAPACITY, LocalAgent, MAX_STEPS, Outcome, RunError, RunOptions,
};
use host_sim::teacher::{self, Feedback, Teach, TeachError};
use host_sim::{CELLS, HostGrid};
use pyo3::exceptions::PyImportError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;
use std::path::PathBuf;
use std::sync::PoisonError;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tutelage_core::{Action, Planner, Teacher, Trace};

/// How often a run looks for Ctrl-C (`py.check_signals()`, which takes the GIL).
pub const SIGNAL_PERIOD: Duration = Duration::from_millis(100);

/// Why a [`Watched`] agent stopped: its own error, a Python exception (Ctrl-C), or the
/// experiment it belongs to was cancelled.
#[derive(Debug)]
pub(crate) enum Stopped<E> {
    /// The agent's error.
    Agent(E),
    /// `KeyboardInterrupt` (or what a signal handler raised).
    Python(PyErr),
    /// Another run of the experiment was interrupted.
    Cancelled,
}

impl<E: std::fmt::Display> std::fmt::Display for Stopped<E> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Stopped::Agent(e) => e.fmt(f),
            Stopped::Python(e) => write!(f, "interrupted: {e}"),
            Stopped::Cancelled => f.write_str("cancelled"),
        }
    }
}

impl<E: std::error::Error + 'static> std::error::Error for Stopped<E> {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Stopped::Agent(e) => e.source(),
            Stopped::Python(_) | Stopped::Cancelled => None,
        }
    }
}

/// An agent that looks for Ctrl-C (at most every [`SIGNAL_PERIOD`]) or a cancel flag at the
/// start of every step, episode and prepopulated instruction; otherwise the agent itself.
pub(crate) struct Watched<'a, A> {
    agent: &'a mut A,
    signals: bool,
    cancel: Option<&'a AtomicBool>,
    last: Instant,
}

impl<'a, A: Agent> Watched<'a, A> {
    /// `agent`, watched for Ctrl-C if `signals` (only the main thread sees them) and for
    /// `cancel`.
    pub(crate) fn new(agent: &'a mut A, signals: bool, cancel: Option<&'a AtomicBool>) -> Self {
        Watched {
            agent,
            signals,
            cancel,
            last: Instant::now(),
        }
    }

    fn watch(&mut self) -> Result<(), Stopped<A::Error>> {
        if self.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            return Err(Stopped::Cancelled);
        }
        if self.signals && self.last.elapsed() >= SIGNAL_PERIOD {
            self.last = Instant::now();
            Python::attach(|py| py.check_signals()).map_err(Stopped::Python)?;
        }
        Ok(())
    }
}

impl<A: Agent> Agent for Watched<'_, A> {
    type Error = Stopped<A::Error>;

    fn begin_episode(&mut self, start: usize) -> Result<(), Self::Error> {
        self.watch()?;
        self.agent.begin_episode(start).map_err(Stopped::Agent)
    }

    fn announce(&mut self, s: usize) -> Result<Action, Self::Error> {
        self.watch()?;
        self.agent.announce(s).map_err(Stopped::Agent)
    }

    fn learn(
        &mut self,
        s: usize,
        announced: Action,
        feedback: Option<Feedback>,
        by: Teacher,
        last: bool,
    ) -> Result<(), Self::Error> {
        self.agent
            .learn(s, announced, feedback, by, last)
            .map_err(Stopped::Agent)
    }

    fn set_teachers(&mut self, teachers: usize) -> Result<(), Self::Error> {
        self.agent.set_teachers(teachers).map_err(Stopped::Agent)
    }

    fn fits(&mut self) -> Result<Vec<Weights>, Self::Error> {
        self.agent.fits().map_err(Stopped::Agent)
    }

    fn prepopulate(&mut self, s: usize, a: Action) -> Result<(), Self::Error> {
        self.watch()?;
        self.agent.prepopulate(s, a).map_err(Stopped::Agent)
    }

    fn policy(&self) -> &Planner<f32, CELLS> {
        self.agent.policy()
    }

    fn weights(&self) -> Weights {
        self.agent.weights()
    }

    fn instruction_nll(&self) -> f32 {
        self.agent.instruction_nll()
    }

    fn status(&self) -> Option<String> {
        self.agent.status()
    }
}

/// A run's teacher, resolved from what Python passed.
pub(crate) enum Teaching {
    /// A spec string's teacher, made for this run.
    Owned(Box<dyn Teach + Send>),
    /// A `tutelage.Teacher`: the run holds its lock, and leaves it where the run ended.
    Shared(Py<BuiltinTeacher>),
    /// A Python object with `feedback(obs)`.
    Python(Box<PyTeacher>),
}

impl Teaching {
    /// The teacher `obj` names for runs on `grid`: a spec (with `noise` and `compat`), a
    /// built-in teacher for the same world, or a Python teacher.
    pub(crate) fn new(
        obj: &Bound<'_, PyAny>,
        grid: &HostGrid,
        noise: f64,
        compat: bool,
    ) -> PyResult<Teaching> {
        if let Ok(spec) = obj.extract::<String>() {
            let t = crate::teach::builtin(&spec, grid, noise, compat)?;
            let inner = t.inner.into_inner().unwrap_or_else(PoisonError::into_inner);
            return Ok(Teaching::Owned(inner));
        }
        if noise != 0.0 || compat {
            return Err(errors::TeacherError::new_err(
                "teacher_noise and compat_state_index go with a spec string; for a teacher \
                 object, give them to tutelage.teacher(spec, world, noise=..., \
                 compat_state_index=...)",
            ));
        }
        if let Ok(t) = obj.cast::<BuiltinTeacher>() {
            if t.get().grid != *grid {
                return Err(errors::TeacherError::new_err(
                    "the teacher was made for another world than the run's: make it with \
                     tutelage.teacher(spec, world) for the run's world",
                ));
            }
            return Ok(Teaching::Shared(t.clone().unbind()));
        }
        PyTeacher::new(obj, grid).map(|t| Teaching::Python(Box::new(t)))
    }
}

/// The exception of a run's error: Ctrl-C and a Python teacher's exception as they were
/// raised, the checks as the argument's class, the rest a `RunError` with the episode and
/// step in its message.
pub(crate) fn run_error<E: std::error::Error + 'static>(e: RunError<Stopped<E>>) -> PyErr {
    match e {
        RunError::Agent {
            source: Stopped::Python(p),
            ..
        }
        | RunError::Begin {
            source: Stopped::Python(p),
            ..
        }
        | RunError::Prepopulate {
            source: Stopped::Python(p),
            ..
        } => p,
        RunError::Teacher {
            source: TeachError::Foreign(inner),
            ..
        } => teach_error(TeachError::Foreign(inner)),
        e @ RunError::NoWhiteCell => WorldError::new_err(e.to_string()),
        e @ RunError::BufferLimit { .. } => LearnError::new_err(format!("buffer: {e}")),
        e @ (RunError::NoEpisodes | RunError::NoSteps) => OptionsError::new_err(e.to_string()),
        e => RunFailed::new_err(errors::message(&e)),
    }
}

/// Runs `opts` with `agent` and `teaching` with the GIL released (taken back only for a
/// Python teacher and to look for Ctrl-C). The core of `train`; any [`Agent`] can run.
pub(crate) fn run_agent<A>(
    py: Python<'_>,
    opts: &RunOptions,
    agent: &mut A,
    teaching: &mut Teaching,
) -> PyResult<Outcome>
where
    A: Agent + Send,
{
    py.detach(|| {
        let mut watched = Watched::new(agent, true, None);
        let nothing = |_: &hrun::EpisodeRecord, _: &Watched<'_, A>| {};
        match teaching {
            Teaching::Owned(t) => hrun::run_with(opts, &mut watched, t.as_mut(), nothing),
            Teaching::Shared(t) => {
                let mut inner = t.get().inner.lock().unwrap_or_else(PoisonError::into_inner);
                hrun::run_with(opts, &mut watched, inner.as_mut(), nothing)
            }
            Teaching::Python(t) => hrun::run_with(opts, &mut watched, t.as_mut(), nothing),
        }
    })
    .map_err(run_error)
}

/// The options of `host-sim train` for these arguments, checked as it checks them.
#[allow(clippy::too_many_arguments)]
pub(crate) fn options(
    grid: HostGrid,
    episodes: usize,
    seed: u64,
    max_steps: usize,
    gamma: f32,
    beta: f32,
    horizon: u16,
    alpha: f32,
    gradient_steps: u16,
    batch: u16,
    buffer: usize,
    request_feedback: bool,
    prepopulate: bool,
    follow_instructions: bool,
    trace_lambda: f32,
    trace_len: usize,
) -> PyResult<RunOptions> {
    let hyper = crate::learn::hyper(gamma, beta, horizon, alpha, gradient_steps, batch)?;
    let trace = Trace::new(trace_lambda, trace_len).map_err(|e| {
        LearnError::new_err(format!(
            "trace_lambda {trace_lambda}, trace_len {trace_len}: {e}"
        ))
    })?;
    let opts = RunOptions {
        grid,
        hyper,
        episodes,
        max_steps,
        seed,
        request_feedback,
        prepopulate,
        buffer,
        first_episode: 0,
        follow_instructions,
        trace,
    };
    opts.check().map_err(|e| match e {
        RunError::BufferLimit { .. } => LearnError::new_err(format!("buffer: {e}")),
        RunError::NoEpisodes | RunError::NoSteps => OptionsError::new_err(e.to_string()),
        e => RunFailed::new_err(errors::message(&e)),
    })?;
    Ok(opts)
}

/// `json.loads(text)`.
fn loads<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

/// `pandas.DataFrame(rows)`, or an `ImportError` saying what `what` needs.
fn data_frame(py: Python<'_>, rows: &Py<PyAny>, what: &str) -> PyResult<Py<PyAny>> {
    let pandas = py.import("pandas").map_err(|e| {
        let err = PyImportError::new_err(format!(
            "{what} needs pandas, which is not installed: pip install pandas \
             (or pip install 'tutelage[pandas]')"
        ));
        err.set_cause(py, Some(e));
        err
    })?;
    Ok(pandas.call_method1("DataFrame", (rows,))?.unbind())
}

/// A finished run: what `host-sim train --json` prints, as Python data.
///
/// `episodes` is a list of one dict per episode with the keys and values of the CLI's JSON
/// (`episode` from 1, `steps`, `reached_goal`, `goal_success`, `violations`, `instructions`,
/// `scores`, `asked`, `weights` (five floats: white, blue, orange, yellow, green), `epic`,
/// `nll`, and with several teachers `fits` and `fits_apart`); `prepopulated` counts the
/// instructions of `prepopulate`; `quit` and `unfinished` are the JSON's (a simulated
/// teacher never quits); `json` is the CLI's text itself. `to_pandas()` gives the episodes as
/// a `pandas.DataFrame`.
#[pyclass(module = "tutelage", frozen)]
pub struct Run {
    /// The episodes, one dict each.
    #[pyo3(get)]
    episodes: Py<PyAny>,
    /// Instructions given by `prepopulate` before the first episode.
    #[pyo3(get)]
    prepopulated: usize,
    /// Whether the teacher ended the run early.
    #[pyo3(get)]
    quit: bool,
    /// The effort of the episode the teacher quit in, or `None`.
    #[pyo3(get)]
    unfinished: Py<PyAny>,
    /// The JSON text `host-sim train --json` prints for the same run (without the newline).
    #[pyo3(get)]
    json: String,
}

#[pymethods]
impl Run {
    /// The episodes as a `pandas.DataFrame`, one row per episode and one column per key
    /// (`weights` holds lists). Raises `ImportError` when pandas is not installed.
    fn to_pandas(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        data_frame(py, &self.episodes, "Run.to_pandas")
    }

    fn __len__(&self, py: Python<'_>) -> PyResult<usize> {
        self.episodes.bind(py).len()
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        Ok(format!(
            "<tutelage.Run of {} episodes>",
            self.episodes.bind(py).len()?
        ))
    }
}

impl Run {
    /// The Python form of `outcome`, through the CLI's JSON text.
    pub(crate) fn of(py: Python<'_>, outcome: &Outcome) -> PyResult<Run> {
        let json = serde_json::to_string(outcome).map_err(|e| RunFailed::new_err(e.to_string()))?;
        let value = loads(py, &json)?;
        Ok(Run {
            episodes: value.get_item("episodes")?.unbind(),
            prepopulated: outcome.prepopulated,
            quit: outcome.quit,
            unfinished: value.call_method1("get", ("unfinished",))?.unbind(),
            json,
        })
    }
}

/// Trains a learner on `world` with `teacher` for `episodes` episodes: `host-sim train
/// --json` with the same arguments, and the same bits.
///
/// `teacher` is a `--teacher` spec (`"path-cost"`, `"mix:action=0.3,path-cost=0.7"`, ...;
/// `teacher_noise` and `compat_state_index` are its `--teacher-noise` and
/// `--compat-state-index`), a `tutelage.Teacher`, or any object with a `feedback(obs)` method
/// returning `Instruct`, `Score` or `None` (see `Observation`; its optional attributes
/// `needs_policy`, `teachers` and `last_teacher` are read as the built-in teachers expose
/// them). The other arguments are the CLI's flags: `seed` fixes start cells, mixing, noise
/// and batches; `max_steps` per episode; the learner's `gamma`, `beta`, `horizon`, `alpha`,
/// `gradient_steps` (per instruction update), `batch` and `buffer` (instruction-buffer
/// limit, 1 to 16384); `request_feedback` (ask only while the learner's metrics are not yet
/// good), `prepopulate` (instruct once in every cell first), `follow_instructions` (take an
/// instructed action), `trace_lambda` and `trace_len` (the eligibility trace of scores).
///
/// Returns a `Run`. The GIL is released while the run works (taken back only to call a
/// Python teacher); Ctrl-C raises `KeyboardInterrupt` within about 0.1 s. Raises
/// `WorldError`, `PlanError` (`gamma`, `beta`, `horizon`), `LearnError` (`alpha`, `batch`,
/// `buffer`, the trace), `OptionsError` (no episodes or steps), `TeacherError` (a bad spec
/// or noise; a Python teacher that raises, with its exception as `__cause__`, or returns
/// something else), `RunError` for a run that fails while it runs.
#[pyfunction]
#[pyo3(signature = (world, teacher, episodes = 100, seed = 0, max_steps = MAX_STEPS,
    gamma = GAMMA, beta = BETA, horizon = HORIZON, alpha = ALPHA, gradient_steps = GRADIENT_STEPS,
    batch = BATCH, buffer = BUFFER_CAPACITY, request_feedback = false, prepopulate = false,
    follow_instructions = false, trace_lambda = 0.0, trace_len = 1, teacher_noise = 0.0,
    compat_state_index = false))]
#[allow(clippy::too_many_arguments)]
pub fn train(
    py: Python<'_>,
    world: WorldArg,
    teacher: &Bound<'_, PyAny>,
    episodes: usize,
    seed: u64,
    max_steps: usize,
    gamma: f32,
    beta: f32,
    horizon: u16,
    alpha: f32,
    gradient_steps: u16,
    batch: u16,
    buffer: usize,
    request_feedback: bool,
    prepopulate: bool,
    follow_instructions: bool,
    trace_lambda: f32,
    trace_len: usize,
    teacher_noise: f64,
    compat_state_index: bool,
) -> PyResult<Run> {
    let opts = options(
        world.0,
        episodes,
        seed,
        max_steps,
        gamma,
        beta,
        horizon,
        alpha,
        gradient_steps,
        batch,
        buffer,
        request_feedback,
        prepopulate,
        follow_instructions,
        trace_lambda,
        trace_len,
    )?;
    teacher::check_noise(teacher_noise).map_err(teach_error)?;
    let mut teaching = Teaching::new(teacher, &opts.grid, teacher_noise, compat_state_index)?;
    let mut agent = LocalAgent::new(&opts)
        .map_err(|e| LearnError::new_err(format!("buffer: {}", errors::message(&e))))?;
    let outcome = run_agent(py, &opts, &mut agent, &mut teaching)?;
    Run::of(py, &outcome)
}

/// The result of an experiment: `host-sim experiment`'s summary and rows as Python data.
///
/// `summary`: one dict per curve, as `summary.json` holds it (label, panel, the per-episode
/// means and bands of goal success, violations, EPIC, ...); `runs`: one dict per run and
/// episode with the columns of `runs.csv` (`curve` is the curve's index in `summary`), the
/// numbers as the CSV's text reads back (`fits_apart` `None` with one teacher); `curves`:
/// the labels; `text`: the table the CLI prints; `out`: the folder written, or `None`.
/// `to_pandas()` gives `runs` as a `pandas.DataFrame`.
#[pyclass(module = "tutelage", frozen)]
pub struct Experiment {
    /// One dict per curve (`summary.json`).
    #[pyo3(get)]
    summary: Py<PyAny>,
    /// One dict per run and episode (`runs.csv`).
    #[pyo3(get)]
    runs: Py<PyAny>,
    /// The curves' labels, in order.
    #[pyo3(get)]
    curves: Vec<String>,
    /// The final-episode table the CLI prints.
    #[pyo3(get)]
    text: String,
    /// The folder the files were written to, or `None`.
    #[pyo3(get)]
    out: Option<String>,
}

#[pymethods]
impl Experiment {
    /// `runs` as a `pandas.DataFrame`. Raises `ImportError` when pandas is not installed.
    fn to_pandas(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        data_frame(py, &self.runs, "Experiment.to_pandas")
    }

    fn __repr__(&self) -> String {
        format!("<tutelage.Experiment of {} curves>", self.curves.len())
    }
}

/// The columns of `runs.csv` that hold integers.
const INT_FIELDS: [&str; 8] = [
    "curve",
    "seed",
    "episode",
    "steps",
    "reached_goal",
    "instructions",
    "scores",
    "asked",
];

/// The rows of `runs.csv` for `results`, read back as Python numbers.
fn rows<'py>(py: Python<'py>, results: &[RunResult]) -> PyResult<Bound<'py, PyList>> {
    let mut text = Vec::new();
    shard::write_csv(&mut text, results).map_err(|e| RunFailed::new_err(e.to_string()))?;
    let text = String::from_utf8(text).map_err(|e| RunFailed::new_err(e.to_string()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let out = PyList::empty(py);
    for line in lines {
        let row = PyDict::new(py);
        for (key, cell) in header.iter().zip(line.split(',')) {
            if cell.is_empty() {
                row.set_item(key, py.None())?;
            } else if INT_FIELDS.contains(key) {
                let v: i64 = cell
                    .parse()
                    .map_err(|_| RunFailed::new_err(format!("runs.csv {key} {cell:?}")))?;
                row.set_item(key, v)?;
            } else {
                let v: f64 = cell
                    .parse()
                    .map_err(|_| RunFailed::new_err(format!("runs.csv {key} {cell:?}")))?;
                row.set_item(key, v)?;
            }
        }
        out.append(row)?;
    }
    Ok(out)
}

/// One run of a sweep, as `host_sim::experiment::run_one` does it, watched for `cancel`.
fn run_one(sweep: &Sweep, curve: usize, seed: u64, cancel: &AtomicBool) -> PyResult<RunResult> {
    let c = &sweep.curves[curve];
    let options = |e: sweep::SweepError| OptionsError::new_err(errors::message(&e));
    let opts = c.options(seed, sweep.episodes).map_err(options)?;
    let spec = c.teacher_spec().map_err(options)?;
    let mut teacher =
        teacher::simulated(&opts.grid, spec, c.noise, c.compat_state_index).map_err(|e| {
            errors::TeacherError::new_err(format!("curve {:?}: {}", c.label, errors::message(&e)))
        })?;
    let mut agent = LocalAgent::new(&opts).map_err(|e| {
        LearnError::new_err(format!("curve {:?}: {}", c.label, errors::message(&e)))
    })?;
    let mut watched = Watched::new(&mut agent, false, Some(cancel));
    let out = hrun::run_with(&opts, &mut watched, teacher.as_mut(), |_, _| {}).map_err(|e| {
        RunFailed::new_err(format!(
            "curve {:?}, seed {seed}: {}",
            c.label,
            errors::message(&e)
        ))
    })?;
    Ok(RunResult {
        curve,
        seed,
        episodes: out.episodes,
    })
}

/// The runs of `sweep` that `out` does not hold done, on `threads` workers (0: all cores),
/// each written to `out` as it ends, sorted by curve and seed as `host-sim experiment` sorts
/// them; stops early once `cancel` is set.
fn run_all(
    sweep: &Sweep,
    threads: usize,
    cancel: &AtomicBool,
    out: Option<&Output>,
) -> PyResult<Vec<RunResult>> {
    let done = out.map(Output::done_set).unwrap_or_default();
    let mut order: Vec<usize> = (0..sweep.runs())
        .filter(|&i| !done.contains(&sweep.run_at(i)))
        .collect();
    order.sort_by_key(|&i| {
        let (curve, seed) = sweep.run_at(i);
        (seed, curve)
    });
    let work = || {
        order
            .par_iter()
            .map(|&i| {
                let (curve, seed) = sweep.run_at(i);
                let run = run_one(sweep, curve, seed, cancel)?;
                if let Some(out) = out {
                    out.record(&run)
                        .map_err(|e| RunFailed::new_err(errors::message(&e)))?;
                }
                Ok(run)
            })
            .collect::<PyResult<Vec<_>>>()
    };
    let mut results = if threads == 0 {
        work()
    } else {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| RunFailed::new_err(format!("cannot start the worker threads: {e}")))?
            .install(work)
    }?;
    results.sort_by_key(|r| (r.curve, r.seed));
    Ok(results)
}

/// Runs an experiment: `host-sim experiment --panel PANEL --seeds SEEDS --episodes EPISODES
/// [--out OUT]`, with the same runs and the same numbers.
///
/// `panel`: `a`, `b`, `c` or `all` (the paper's Figure 1), or beyond the paper `follow`,
/// `systematic`, `traces`, `disagree` or `size` (docs/results.md); or `config`, the path of a
/// sweep's TOML file (then `panel` is ignored). `seeds` per curve (0..N; default 50 or the
/// config's), `episodes` per run (default 100 or the config's), `threads` workers (0: all
/// cores; results never depend on it), `compat_state_index` for every curve's teacher.
/// With `out`, writes the CLI's files there (`manifest.json`, `runs.csv`, `summary.json`, the
/// plots), as `host-sim experiment --out` does: the folder is checked before the first run,
/// each run is written as it ends (`runs.partial.csv`), and the same call again goes on from
/// the runs done there (an interrupted experiment loses only the runs under way) with the same
/// bytes at the end; a folder holding other results raises `OptionsError` unless `replace`,
/// which removes those outputs first. Returns an `Experiment`.
///
/// The GIL is released while the runs work; Ctrl-C raises `KeyboardInterrupt` within about
/// 0.1 s (the runs under way stop at their next step). Raises `OptionsError` for an unknown
/// panel, an unreadable config or no seeds or episodes, `RunError` for a run that fails or
/// files that cannot be written.
#[pyfunction]
#[pyo3(signature = (panel = "all", seeds = None, episodes = None, out = None, config = None,
    threads = 0, compat_state_index = false, replace = false))]
#[allow(clippy::too_many_arguments)]
pub fn experiment(
    py: Python<'_>,
    panel: &str,
    seeds: Option<u64>,
    episodes: Option<usize>,
    out: Option<PathBuf>,
    config: Option<PathBuf>,
    threads: usize,
    compat_state_index: bool,
    replace: bool,
) -> PyResult<Experiment> {
    let bad = |e: &(dyn std::error::Error + 'static)| OptionsError::new_err(errors::message(e));
    let mut sweep = match &config {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|e| {
                OptionsError::new_err(format!("cannot read config {}: {e}", path.display()))
            })?;
            Sweep::from_toml(&text).map_err(|e| {
                OptionsError::new_err(format!("{}: {}", path.display(), errors::message(&e)))
            })?
        }
        None => Sweep {
            seeds: sweep::DEFAULT_SEEDS,
            episodes: sweep::DEFAULT_EPISODES,
            curves: sweep::panels(panel).map_err(|e| bad(&e))?,
        },
    };
    if let Some(s) = seeds {
        sweep.seeds = s;
    }
    if let Some(e) = episodes {
        sweep.episodes = e;
    }
    if compat_state_index {
        for c in &mut sweep.curves {
            c.compat_state_index = true;
        }
    }
    sweep.check().map_err(|e| bad(&e))?;

    // Before the first run, as the CLI: an `out` that cannot be written, or holds other
    // results, is an error now; runs found done there are not run again.
    let existing = if replace {
        Existing::Replace
    } else {
        Existing::Resume
    };
    let output = match &out {
        Some(dir) => Some(
            py.detach(|| Output::open(dir, &sweep, Shard::WHOLE, existing))
                .map_err(|e| match e {
                    ShardError::OtherResults { .. } => OptionsError::new_err(format!(
                        "{}: pass replace=True to replace them, or another out",
                        errors::message(&e)
                    )),
                    e => RunFailed::new_err(errors::message(&e)),
                })?
                .0,
        ),
        None => None,
    };

    let cancel = AtomicBool::new(false);
    let (results, interrupted) = py.detach(|| {
        std::thread::scope(|scope| {
            let worker = scope.spawn(|| run_all(&sweep, threads, &cancel, output.as_ref()));
            let mut interrupted = None;
            let mut last = Instant::now();
            while !worker.is_finished() {
                std::thread::sleep(Duration::from_millis(10));
                if interrupted.is_none() && last.elapsed() >= SIGNAL_PERIOD {
                    last = Instant::now();
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        cancel.store(true, Ordering::Relaxed);
                        interrupted = Some(e);
                    }
                }
            }
            let results = worker
                .join()
                .unwrap_or_else(|_| Err(RunFailed::new_err("a worker thread panicked")));
            (results, interrupted)
        })
    });
    if let Some(e) = interrupted {
        return Err(e);
    }
    let mut results = results?;

    let write = |e: &(dyn std::error::Error + 'static)| RunFailed::new_err(errors::message(e));
    let report = py.detach(|| match output {
        Some(output) => {
            results.extend(output.done().iter().cloned());
            results.sort_by_key(|r| (r.curve, r.seed));
            let dir = output.dir().to_path_buf();
            output.complete(&results).map_err(|e| write(&e))?;
            exp::finish(&dir, &sweep, &results).map_err(|e| write(&e))
        }
        None => {
            let curves = exp::summary::summarise(&sweep, &results).map_err(|e| write(&e))?;
            Ok(exp::Report {
                escapes: exp::report::escapes(&sweep, &results),
                curves,
            })
        }
    })?;
    let summary = serde_json::to_string(&report.curves).map_err(|e| write(&e))?;
    Ok(Experiment {
        summary: loads(py, &summary)?.unbind(),
        runs: rows(py, &results)?.into_any().unbind(),
        curves: sweep.curves.iter().map(|c| c.label.clone()).collect(),
        text: report.text(),
        out: out.map(|p| p.display().to_string()),
    })
}

/// Adds the classes and functions to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Run>()?;
    m.add_class::<Experiment>()?;
    m.add_function(wrap_pyfunction!(train, m)?)?;
    m.add_function(wrap_pyfunction!(experiment, m)?)?;
    Ok(())
}
