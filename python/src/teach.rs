//! Teachers: the simulated ones of `host-sim train --teacher`, any Python object with a
//! `feedback(obs)` method, and what they see on a step (docs/model.md, "The teachers").
//!
//! A teacher is asked once per step about the action the learner announced; it answers an
//! [`Instruct`]ion, a [`Score`] or `None`. What it sees is an [`Observation`]: the world, the
//! state, the announced action, the episode and step, the learner's [`Policy`] (for the
//! policy-dependent teachers) and the run's world-and-teacher random stream as a [`Random`].
//!
//! The stream is the run loop's own generator: the bridge ([`PyTeacher`]) copies it into
//! `obs.rng` before calling Python and writes the advanced copy back after, and a built-in
//! teacher's `feedback(obs)` draws from `obs.rng` in place. So a Python teacher that forwards to
//! a built-in one draws exactly what the built-in teacher draws inside a run, and the run has
//! the same bits.

use crate::errors::TeacherError;
use crate::world::{Action, ActionArg, World, WorldArg};
use host_sim::teacher::{self as sim, Feedback, Reply, Teach, TeachError, TeacherSpec, View};
use host_sim::{CELLS, HostGrid};
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use rand_core::Rng;
use rand_xorshift::XorShiftRng;
use std::sync::{Mutex, OnceLock};
use tutelage_core::{Planner, Stream, stream_rng};

/// A random stream: the generator of tutelage's runs (xorshift128, seeded as
/// `stream_rng(seed, stream)` in the core), with the draws its teachers make.
///
/// `Random(seed=0, stream="world")`: the world-and-teacher stream of a run of `seed` (its
/// start cells, mixing and teacher noise), or with `stream="learner"` the learner's (its
/// instruction batches). In a run, `obs.rng` is a copy of the run's world-and-teacher stream;
/// what a teacher draws from it is written back, so a teacher that draws changes the rest of
/// the run exactly as a built-in one would. Raises `TeacherError` for another stream name.
#[pyclass(module = "tutelage")]
pub struct Random {
    /// The generator.
    pub rng: XorShiftRng,
}

#[pymethods]
impl Random {
    #[new]
    #[pyo3(signature = (seed = 0, stream = "world"))]
    fn new(seed: u64, stream: &str) -> PyResult<Self> {
        let stream = match stream {
            "world" => Stream::World,
            "learner" => Stream::Learner,
            other => {
                return Err(TeacherError::new_err(format!(
                    "unknown stream {other:?}: use \"world\" or \"learner\""
                )));
            }
        };
        Ok(Random {
            rng: stream_rng(seed, stream),
        })
    }

    /// The next 64 random bits, as an integer in `[0, 2**64)`.
    fn next_u64(&mut self) -> u64 {
        self.rng.next_u64()
    }

    /// The next 32 random bits, as an integer in `[0, 2**32)`.
    fn next_u32(&mut self) -> u32 {
        self.rng.next_u32()
    }

    /// A uniform float in `[0, 1)` from one `next_u64`: `(next_u64() >> 11) * 2**-53`, as the
    /// teachers draw their mixture's pick and their noise coin.
    fn unit(&mut self) -> f64 {
        sim::unit(&mut self.rng)
    }

    /// A uniform integer in `[0, n)` by Lemire's method on `next_u32` draws (as the run picks
    /// start cells and a noisy teacher its random answer); 0 for `n = 0`.
    fn below(&mut self, n: u32) -> u32 {
        tutelage_core::below(&mut self.rng, n)
    }

    /// An independent copy in the same state: it draws the same numbers as this one.
    fn copy(&self) -> Random {
        Random {
            rng: self.rng.clone(),
        }
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<Random>()
            .ok()
            .and_then(|o| o.try_borrow().ok().map(|o| o.rng == self.rng))
            .unwrap_or(false)
    }

    fn __repr__(&self) -> String {
        "<tutelage.Random>".to_string()
    }
}

/// An action instruction: "at this state, do `action` instead". It joins the learner's
/// instruction buffer (docs/model.md, "Feedback and updates").
///
/// `Instruct(action)` takes a `tutelage.Action` or its name (`"up"`); another value raises
/// `WorldError`. Immutable; compares and hashes by its action.
#[pyclass(module = "tutelage", frozen, eq, hash, from_py_object)]
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Instruct {
    /// The instructed action.
    #[pyo3(get)]
    pub action: Action,
}

#[pymethods]
impl Instruct {
    #[new]
    fn new(action: ActionArg) -> Self {
        Instruct {
            action: Action::of(action.0),
        }
    }

    fn __repr__(&self) -> String {
        format!(
            "Instruct(Action.{})",
            sim::action_name(self.action.core()).to_uppercase()
        )
    }
}

/// An evaluative score of the announced action: any finite real, stored as a 32-bit float as
/// the learner takes it (`value * d log pi(announced|state) / dw` is its update).
///
/// `Score(value)`; a value that is not finite as a 32-bit float raises `TeacherError`.
/// Immutable; compares by its value.
#[pyclass(module = "tutelage", frozen, from_py_object)]
#[derive(Clone, Copy, PartialEq)]
pub struct Score {
    value: f32,
}

#[pymethods]
impl Score {
    #[new]
    fn new(value: f64) -> PyResult<Self> {
        let v = value as f32;
        if !v.is_finite() {
            return Err(TeacherError::new_err(format!(
                "a score is a finite number (as a 32-bit float), got {value}"
            )));
        }
        Ok(Score { value: v })
    }

    /// The score (the 32-bit float's value).
    #[getter]
    fn value(&self) -> f64 {
        f64::from(self.value)
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .cast::<Score>()
            .is_ok_and(|o| o.get().value == self.value)
    }

    fn __hash__(&self) -> u64 {
        u64::from(self.value.to_bits())
    }

    fn __repr__(&self) -> String {
        format!("Score({})", self.value)
    }
}

/// The learner's current policy as a teacher sees it: the softmax policy of its weights.
///
/// Given to teachers in `obs.policy` when they need it (`needs_policy = True`); `.pi`, `.q`
/// and `.v` are numpy float32 arrays as `tutelage.solve` returns them (`(rows, cols, 5)`,
/// `(rows, cols, 5)` and `(rows, cols)`), computed on each access. A copy: it does not change
/// when the learner learns.
#[pyclass(module = "tutelage", frozen)]
pub struct Policy {
    grid: HostGrid,
    planner: Box<Planner<f32, CELLS>>,
}

#[pymethods]
impl Policy {
    /// `pi[row, col, a]`: the probability of action `a` at the cell.
    #[getter]
    fn pi(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        Ok(self.solution(py)?.pi)
    }

    /// `q[row, col, a]`: the action values.
    #[getter]
    fn q(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        Ok(self.solution(py)?.q)
    }

    /// `v[row, col]`: the soft values.
    #[getter]
    fn v(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        Ok(self.solution(py)?.v)
    }

    fn __repr__(&self) -> String {
        format!(
            "<tutelage.Policy on a {}x{} world>",
            self.grid.rows(),
            self.grid.cols()
        )
    }
}

impl Policy {
    /// The policy's arrays, made afresh: each access gives the caller arrays of its own.
    fn solution(&self, py: Python<'_>) -> PyResult<crate::plan::Solution> {
        crate::plan::solution(py, &self.grid, &self.planner, false)
    }

    /// A copy of `planner`'s policy on `grid`.
    pub fn of(grid: &HostGrid, planner: &Planner<f32, CELLS>) -> Policy {
        Policy {
            grid: *grid,
            planner: Box::new(planner.clone()),
        }
    }
}

/// What a teacher sees on one step: the world, where the agent is, what it announced, when,
/// the learner's policy (for teachers that need it) and the run's random stream.
///
/// `Observation(world, state, announced, episode=0, step=0, rng=None, policy=None)` builds one
/// (to try a teacher outside a run; `rng` defaults to `Random(0)`); in a run, the run builds
/// it. Attributes: `world` (`World`), `state` (`(row, col)`), `announced` (`Action`),
/// `episode` and `step` (from 0), `policy` (a `Policy`, or `None` unless the teacher has
/// `needs_policy = True`), `rng` (a `Random`: draws from it are the run's). Raises
/// `WorldError` for a state off the grid.
#[pyclass(module = "tutelage", frozen)]
pub struct Observation {
    world: Py<World>,
    grid: HostGrid,
    s: usize,
    announced: Action,
    /// The episode, counted from 0 (the JSON's `episode` counts from 1).
    #[pyo3(get)]
    episode: usize,
    /// The step within the episode, counted from 0.
    #[pyo3(get)]
    step: usize,
    /// The learner's policy where a policy-dependent teacher needs it (`needs_policy`), else
    /// `None`.
    #[pyo3(get)]
    policy: Option<Py<Policy>>,
    #[pyo3(get)]
    rng: Py<Random>,
}

#[pymethods]
impl Observation {
    #[new]
    #[pyo3(signature = (world, state, announced, episode = 0, step = 0, rng = None, policy = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        world: WorldArg,
        state: (i64, i64),
        announced: ActionArg,
        episode: usize,
        step: usize,
        rng: Option<Py<Random>>,
        policy: Option<Py<Policy>>,
    ) -> PyResult<Self> {
        let grid = world.0;
        let s = crate::world::state(&grid, state)?;
        let rng = match rng {
            Some(r) => r,
            None => Py::new(py, Random::new(0, "world")?)?,
        };
        Ok(Observation {
            world: Py::new(py, World { grid })?,
            grid,
            s,
            announced: Action::of(announced.0),
            episode,
            step,
            policy,
            rng,
        })
    }

    /// The world.
    #[getter]
    fn world(&self, py: Python<'_>) -> Py<World> {
        self.world.clone_ref(py)
    }

    /// The agent's state, `(row, col)`.
    #[getter]
    fn state(&self) -> (usize, usize) {
        self.grid.position(self.s)
    }

    /// The action the agent announced there.
    #[getter]
    fn announced(&self) -> Action {
        self.announced
    }

    fn __repr__(&self) -> String {
        let (r, c) = self.grid.position(self.s);
        format!(
            "<tutelage.Observation episode {}, step {}, state ({r}, {c}), announced {}>",
            self.episode,
            self.step,
            sim::action_name(self.announced.core())
        )
    }
}

/// A built-in simulated teacher, as `tutelage.teacher(spec, world)` returns it: the teacher of
/// `host-sim train --teacher SPEC` on that world.
///
/// `feedback(obs)` answers as the CLI's teacher does on the same step, drawing from
/// `obs.rng` in place (mixtures, noise); it raises `TeacherError` for an observation of another
/// world, or (for a policy-dependent teacher) without `obs.policy`. Attributes: `spec`,
/// `world`, `noise`, `needs_policy` (whether it reads the learner's policy: a Python teacher
/// that forwards to it must set `needs_policy = True` too, or its observations carry no
/// policy), `teachers` (more than 1 for `disagree:`) and `last_teacher` (which of them gave
/// the last answer, from 0). A teacher keeps state between steps (the rule-based ones
/// remember what they gave, `disagree:` whose turn it is): `tutelage.train` with this object
/// continues from that state and leaves it where the run ended.
#[pyclass(module = "tutelage", name = "Teacher", frozen)]
pub struct BuiltinTeacher {
    spec: TeacherSpec,
    /// The world it teaches on.
    pub(crate) grid: HostGrid,
    noise: f64,
    compat: bool,
    needs_policy: bool,
    teachers: usize,
    /// The teacher, locked while it answers (a run holds it for the whole run).
    pub(crate) inner: Mutex<Box<dyn Teach + Send>>,
}

/// A planner that no teacher reads: the policy of a view whose teacher needs none.
fn no_policy() -> &'static Planner<f32, CELLS> {
    static NONE: OnceLock<Box<Planner<f32, CELLS>>> = OnceLock::new();
    NONE.get_or_init(|| Box::new(Planner::new()))
}

#[pymethods]
impl BuiltinTeacher {
    /// The teacher's answer about `obs.announced` at `obs.state`: `Instruct`, `Score` or
    /// `None`. Draws from `obs.rng` as the teacher draws in a run.
    fn feedback(&self, py: Python<'_>, obs: &Bound<'_, Observation>) -> PyResult<Py<PyAny>> {
        let o = obs.get();
        if o.grid != self.grid {
            return Err(TeacherError::new_err(format!(
                "this {} teacher was made for another world than the observation's ({}x{}): \
                 make it with tutelage.teacher(spec, world) for that world",
                self.spec,
                o.grid.rows(),
                o.grid.cols()
            )));
        }
        let policy = if self.needs_policy {
            match &o.policy {
                Some(p) => Some(p.bind(py).clone()),
                None => {
                    return Err(TeacherError::new_err(format!(
                        "the {} teacher reads the learner's policy, and the observation has \
                         none: a teacher that forwards to it needs `needs_policy = True`",
                        self.spec
                    )));
                }
            }
        } else {
            None
        };
        let planner = policy.as_ref().map_or(no_policy(), |p| &*p.get().planner);
        let mut rng = o.rng.bind(py).try_borrow_mut().map_err(|_| {
            TeacherError::new_err("the observation's rng is in use elsewhere".to_string())
        })?;
        let mut inner = self.inner.try_lock().map_err(|_| {
            TeacherError::new_err(format!(
                "the {} teacher is busy: a run (or another thread) is using it",
                self.spec
            ))
        })?;
        let view = View {
            grid: &o.grid,
            state: o.s,
            announced: o.announced.core(),
            policy: planner,
            episode: o.episode,
            step: o.step,
        };
        let reply = inner.reply(&view, &mut rng.rng).map_err(teach_error)?;
        drop(inner);
        match reply {
            Reply::Give(f) => to_python(py, f),
            Reply::Quit => Ok(py.None()),
        }
    }

    /// The spec, as the CLI's `--teacher` writes it.
    #[getter]
    fn spec(&self) -> String {
        self.spec.to_string()
    }

    /// The world it teaches on.
    #[getter]
    fn world(&self) -> World {
        World { grid: self.grid }
    }

    /// The noise probability (`--teacher-noise`).
    #[getter]
    fn noise(&self) -> f64 {
        self.noise
    }

    /// Whether it reproduces the reference's state-indexing bug (`--compat-state-index`).
    #[getter]
    fn compat_state_index(&self) -> bool {
        self.compat
    }

    /// Whether it reads the learner's policy (`obs.policy`).
    #[getter]
    fn needs_policy(&self) -> bool {
        self.needs_policy
    }

    /// How many teachers speak through it (more than 1: `disagree:`).
    #[getter]
    fn teachers(&self) -> usize {
        self.teachers
    }

    /// Which of them gave the last answer, from 0.
    #[getter]
    fn last_teacher(&self) -> PyResult<usize> {
        self.inner
            .try_lock()
            .map(|t| t.last_teacher())
            .map_err(|_| TeacherError::new_err("the teacher is busy in a run"))
    }

    fn __repr__(&self) -> String {
        format!(
            "<tutelage.Teacher {} on a {}x{} world{}>",
            self.spec,
            self.grid.rows(),
            self.grid.cols(),
            if self.noise > 0.0 {
                format!(", noise {}", self.noise)
            } else {
                String::new()
            }
        )
    }
}

/// A `TeacherError` carrying `e`'s message.
pub fn teach_error(e: TeachError) -> PyErr {
    match e {
        TeachError::Foreign(inner) => match inner.downcast::<PyErr>() {
            Ok(e) => *e,
            Err(other) => TeacherError::new_err(other.to_string()),
        },
        e => TeacherError::new_err(crate::errors::message(&e)),
    }
}

/// Python's `Instruct`, `Score` or `None` for `f`.
fn to_python(py: Python<'_>, f: Feedback) -> PyResult<Py<PyAny>> {
    Ok(match f {
        Feedback::Instruction { action } => Py::new(
            py,
            Instruct {
                action: Action::of(action.0),
            },
        )?
        .into_any(),
        Feedback::Score { value } => Py::new(py, Score { value })?.into_any(),
        Feedback::None => py.None(),
    })
}

/// The built-in teacher of `spec` on `grid`, or a `TeacherError`.
pub fn builtin(spec: &str, grid: &HostGrid, noise: f64, compat: bool) -> PyResult<BuiltinTeacher> {
    let parsed: TeacherSpec = spec
        .parse()
        .map_err(|e: host_sim::teacher::SpecError| TeacherError::new_err(e.to_string()))?;
    if parsed.is_person() {
        return Err(TeacherError::new_err(format!(
            "the {parsed} teacher is a person (host-sim train --teacher {parsed}); in Python, \
             write a teacher object with a feedback(obs) method instead"
        )));
    }
    sim::check_noise(noise).map_err(teach_error)?;
    let teachers = match &parsed {
        TeacherSpec::Disagree { norms, .. } => norms.len(),
        _ => 1,
    };
    let inner = sim::simulated(grid, parsed.clone(), noise, compat).map_err(teach_error)?;
    Ok(BuiltinTeacher {
        needs_policy: parsed.needs_policy(),
        spec: parsed,
        grid: *grid,
        noise,
        compat,
        teachers,
        inner: Mutex::new(inner),
    })
}

/// The simulated teacher of `host-sim train --teacher SPEC --teacher-noise NOISE
/// [--compat-state-index]` on `world`: `action`, `path-cost`, `advantage`,
/// `ranked-advantage`, `policy-advantage`, `policy-ranked-advantage`, a mixture
/// (`mix:action=0.3,path-cost=0.7`: one strategy drawn per step), a rule that chooses
/// between instructing and scoring (`correct-mistakes`, `instruct-first:K`,
/// `evaluate-then-instruct`) or teachers with different norms taking turns
/// (`disagree:orange/blue+yellow:path-cost`).
///
/// `noise` in [0, 1] is the probability of a uniformly random answer of the same kind;
/// `compat_state_index` reproduces the reference's state-indexing bug in the advantage
/// teachers. Returns a `Teacher` whose `feedback(obs)` gives the CLI teacher's answers.
/// Raises `TeacherError` for an unknown or malformed spec (the CLI's message), `human` or
/// `web` (people, not simulated), or noise outside [0, 1]; `WorldError` for a bad world.
#[pyfunction]
#[pyo3(signature = (spec, world, noise = 0.0, compat_state_index = false))]
pub fn teacher(
    spec: &str,
    world: WorldArg,
    noise: f64,
    compat_state_index: bool,
) -> PyResult<BuiltinTeacher> {
    builtin(spec, &world.0, noise, compat_state_index)
}

/// A Python object with a `feedback(obs)` method, teaching in a run: the run calls it with
/// the GIL held (and only then), with a fresh [`Observation`] each step.
pub struct PyTeacher {
    obj: Py<PyAny>,
    world: Py<World>,
    grid: HostGrid,
    needs_policy: bool,
    teachers: usize,
    last: usize,
}

/// An optional attribute of `obj`: `default` when it is absent.
fn attribute<'py, T>(obj: &Bound<'py, PyAny>, name: &str, default: T) -> PyResult<T>
where
    T: for<'a> FromPyObject<'a, 'py>,
{
    match obj.getattr(name) {
        Ok(v) => v.extract::<T>().map_err(|_| {
            let kind = v
                .get_type()
                .name()
                .map_or_else(|_| "?".to_string(), |n| n.to_string());
            TeacherError::new_err(format!(
                "the teacher's `{name}` has the wrong type ({kind})"
            ))
        }),
        Err(e) if e.is_instance_of::<pyo3::exceptions::PyAttributeError>(obj.py()) => Ok(default),
        Err(e) => Err(e),
    }
}

impl PyTeacher {
    /// The teacher `obj` for runs on `grid`: it has a callable `feedback`; its optional
    /// `needs_policy` (default false) and `teachers` (default 1, at most 8) are read once.
    pub fn new(obj: &Bound<'_, PyAny>, grid: &HostGrid) -> PyResult<PyTeacher> {
        let py = obj.py();
        let callable = obj
            .getattr("feedback")
            .map(|f| f.is_callable())
            .unwrap_or(false);
        if !callable {
            return Err(TeacherError::new_err(format!(
                "a teacher is a spec string, a tutelage.Teacher or an object with a \
                 feedback(obs) method, not {}",
                obj.get_type().name()?
            )));
        }
        let teachers: usize = attribute(obj, "teachers", 1)?;
        if !(1..=tutelage_core::MAX_TEACHERS).contains(&teachers) {
            return Err(TeacherError::new_err(format!(
                "the teacher's `teachers` is {teachers}: 1 to {}",
                tutelage_core::MAX_TEACHERS
            )));
        }
        Ok(PyTeacher {
            obj: obj.clone().unbind(),
            world: Py::new(py, World { grid: *grid })?,
            grid: *grid,
            needs_policy: attribute(obj, "needs_policy", false)?,
            teachers,
            last: 0,
        })
    }

    /// One step's answer, with the GIL.
    fn ask(
        &mut self,
        py: Python<'_>,
        view: &View<'_>,
        rng: &mut XorShiftRng,
    ) -> PyResult<Feedback> {
        let at = || format!("episode {}, step {}", view.episode + 1, view.step + 1);
        let random = Py::new(py, Random { rng: rng.clone() })?;
        let policy = if self.needs_policy {
            Some(Py::new(py, Policy::of(view.grid, view.policy))?)
        } else {
            None
        };
        let obs = Observation {
            world: self.world.clone_ref(py),
            grid: self.grid,
            s: view.state,
            announced: Action::of(view.announced),
            episode: view.episode,
            step: view.step,
            policy,
            rng: random.clone_ref(py),
        };
        let obj = self.obj.bind(py);
        let answer = obj.call_method1("feedback", (obs,)).map_err(|e| {
            if e.is_instance_of::<PyException>(py) {
                let err = TeacherError::new_err(format!(
                    "{}: the teacher's feedback raised {}",
                    at(),
                    e.value(py)
                        .repr()
                        .map_or_else(|_| "an exception".to_string(), |r| r.to_string())
                ));
                err.set_cause(py, Some(e));
                err
            } else {
                // KeyboardInterrupt, SystemExit: not the teacher's failure.
                e
            }
        })?;
        *rng = random
            .bind(py)
            .try_borrow()
            .map_err(|_| TeacherError::new_err(format!("{}: obs.rng is still borrowed", at())))?
            .rng
            .clone();
        let feedback = if answer.is_none() {
            Feedback::None
        } else if let Ok(i) = answer.cast::<Instruct>() {
            Feedback::instruct(i.get().action.core())
        } else if let Ok(s) = answer.cast::<Score>() {
            Feedback::score(s.get().value)
        } else {
            let repr = answer
                .repr()
                .map_or_else(|_| "?".to_string(), |r| r.to_string());
            let shown: String = repr.chars().take(80).collect();
            return Err(TeacherError::new_err(format!(
                "{}: a teacher's feedback returns tutelage.Instruct, tutelage.Score or None, \
                 not {} ({shown})",
                at(),
                answer.get_type().name()?
            )));
        };
        if self.teachers > 1 {
            let last: usize = attribute(obj, "last_teacher", 0)?;
            if last >= self.teachers {
                return Err(TeacherError::new_err(format!(
                    "{}: the teacher's last_teacher is {last}, and it has {} teachers (0 to {})",
                    at(),
                    self.teachers,
                    self.teachers - 1
                )));
            }
            self.last = last;
        }
        Ok(feedback)
    }
}

impl Teach for PyTeacher {
    fn reply(&mut self, view: &View<'_>, rng: &mut XorShiftRng) -> Result<Reply, TeachError> {
        Python::attach(|py| self.ask(py, view, rng))
            .map(Reply::Give)
            .map_err(|e| TeachError::Foreign(Box::new(e)))
    }

    fn teachers(&self) -> usize {
        self.teachers
    }

    fn last_teacher(&self) -> usize {
        self.last
    }
}

/// Adds the classes and functions to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Random>()?;
    m.add_class::<Instruct>()?;
    m.add_class::<Score>()?;
    m.add_class::<Policy>()?;
    m.add_class::<Observation>()?;
    m.add_class::<BuiltinTeacher>()?;
    m.add_function(wrap_pyfunction!(teacher, m)?)?;
    Ok(())
}
