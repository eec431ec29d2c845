//! The learner: the core's `Learner` as `host-sim train` builds it, driven from Python, and
//! its snapshot record.

use crate::errors::{self, LearnError};
use crate::plan::{BETA, GAMMA, HORIZON, config};
use crate::world::{Action, ActionArg, World, WorldArg};
use embedded_storage::nor_flash::{
    ErrorType, NorFlash, NorFlashError, NorFlashErrorKind, ReadNorFlash,
};
use host_sim::run::{BUFFER_CAPACITY, HostLearner};
use host_sim::{CELLS, HostGrid};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use tutelage_core::{
    DEFAULT_MAX_STEPS, Fits, Hyper, Restored, Session, Settings, Slots, State, Stream, Teacher,
    stream_rng,
};

/// A learner: reward weights (one per colour), the instruction buffer, the policy of the
/// weights, and its own random stream, exactly as `host-sim train` builds it for the same
/// arguments (docs/model.md: "The learner").
///
/// `Learner(world, gamma=0.9, beta=10, horizon=50, alpha=0.001, gradient_steps=100,
/// batch=100, buffer=16384, seed=0)`: the paper's learner by default. `instruct` adds an
/// action instruction to the buffer and takes `gradient_steps` steps of gradient ascent on the
/// buffer's log-likelihood, on batches of `batch` drawn from the learner's stream; `score`
/// takes one step along `value * d log pi(action|state) / dw`. Both re-solve the policy and
/// release the GIL while they work. Raises `LearnError` for what the learner refuses.
#[pyclass(module = "tutelage")]
pub struct Learner {
    learner: Box<HostLearner>,
}

/// The paper's learning rate, and the default of `Learner` and `train`.
pub const ALPHA: f32 = 0.001;
/// The paper's gradient steps per instruction update; see [`ALPHA`].
pub const GRADIENT_STEPS: u16 = 100;
/// The paper's instruction batch; see [`ALPHA`].
pub const BATCH: u16 = 100;

/// The learner's hyper-parameters, or a `LearnError` naming the argument out of range.
pub(crate) fn hyper(
    gamma: f32,
    beta: f32,
    horizon: u16,
    alpha: f32,
    gradient_steps: u16,
    batch: u16,
) -> PyResult<Hyper> {
    Hyper::new(config(gamma, beta, horizon)?, alpha, gradient_steps, batch).map_err(|e| {
        let name = match e {
            tutelage_core::HyperError::Alpha => "alpha",
            tutelage_core::HyperError::Batch => "batch",
            tutelage_core::HyperError::Plan(_) => "gamma, beta or horizon",
        };
        LearnError::new_err(format!("{name}: {e}"))
    })
}

/// Teacher `id` of `learner`, or a `LearnError` saying which teachers there are.
fn teacher(learner: &HostLearner, id: usize) -> PyResult<Teacher> {
    u8::try_from(id)
        .ok()
        .filter(|&id| usize::from(id) < learner.teachers())
        .and_then(Teacher::new)
        .ok_or_else(|| {
            LearnError::new_err(format!(
                "teacher {id} does not exist: the learner tells {} teacher(s) apart, numbered \
                 from 0 (set_teachers changes that)",
                learner.teachers()
            ))
        })
}

#[pymethods]
impl Learner {
    #[new]
    #[pyo3(signature = (world, gamma = GAMMA, beta = BETA, horizon = HORIZON, alpha = ALPHA,
        gradient_steps = GRADIENT_STEPS, batch = BATCH, buffer = BUFFER_CAPACITY, seed = 0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        world: WorldArg,
        gamma: f32,
        beta: f32,
        horizon: u16,
        alpha: f32,
        gradient_steps: u16,
        batch: u16,
        buffer: usize,
        seed: u64,
    ) -> PyResult<Self> {
        let hyper = hyper(gamma, beta, horizon, alpha, gradient_steps, batch)?;
        let mut learner = Box::new(HostLearner::new(
            world.0,
            hyper,
            stream_rng(seed, Stream::Learner),
        ));
        learner.set_buffer_limit(buffer).map_err(errors::learn)?;
        Ok(Learner { learner })
    }

    /// The world the learner plans on.
    #[getter]
    fn world(&self) -> World {
        World {
            grid: *self.learner.grid(),
        }
    }

    /// The reward weights (white, blue, orange, yellow, green) as a float32 numpy array (a
    /// copy). Setting them re-solves the policy; non-finite weights raise `LearnError`.
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(
            py,
            host_sim::world_weights(self.learner.grid(), self.learner.weights()),
        )
    }

    #[setter]
    fn set_weights(&mut self, py: Python<'_>, weights: &Bound<'_, PyAny>) -> PyResult<()> {
        let w = crate::world::weights(weights)?;
        let learner = &mut self.learner;
        py.detach(|| learner.set_weights(w)).map_err(errors::learn)
    }

    /// The number of instructions in the buffer.
    #[getter]
    fn buffered(&self) -> usize {
        self.learner.buffer().len()
    }

    /// The buffer limit: beyond it the oldest instruction is dropped.
    #[getter]
    fn buffer(&self) -> usize {
        self.learner.buffer().limit()
    }

    /// The mean negative log-likelihood of the buffered instructions under the current
    /// policy (0 for an empty buffer).
    #[getter]
    fn instruction_nll(&self) -> f32 {
        self.learner.instruction_nll()
    }

    /// The action the learner announces at `state` (a `(row, col)` tuple): the most likely
    /// under its policy, ties broken towards up, right, down, left, stay.
    fn act(&self, state: (i64, i64)) -> PyResult<Action> {
        let s = crate::world::state(self.learner.grid(), state)?;
        self.learner.act(s).map(Action::of).map_err(errors::learn)
    }

    /// "At `state`, do `action` instead": the instruction joins the buffer (as teacher
    /// `teacher`'s, see `set_teachers`) and the weights take the instruction update.
    #[pyo3(signature = (state, action, teacher = 0))]
    fn instruct(
        &mut self,
        py: Python<'_>,
        state: (i64, i64),
        action: ActionArg,
        teacher: usize,
    ) -> PyResult<()> {
        let s = crate::world::state(self.learner.grid(), state)?;
        let t = self::teacher(&self.learner, teacher)?;
        let learner = &mut self.learner;
        py.detach(|| learner.instruct_by(t, s, action.0))
            .map_err(errors::learn)
    }

    /// "That was good (`value` > 0) or bad (< 0)": the evaluative update of `action` at
    /// `state`, `w += alpha * value * d log pi(action|state) / dw` (the value is clipped as
    /// docs/model.md says). A non-finite value raises `LearnError`.
    #[pyo3(signature = (state, action, value, teacher = 0))]
    fn score(
        &mut self,
        py: Python<'_>,
        state: (i64, i64),
        action: ActionArg,
        value: f32,
        teacher: usize,
    ) -> PyResult<()> {
        let s = crate::world::state(self.learner.grid(), state)?;
        let t = self::teacher(&self.learner, teacher)?;
        let learner = &mut self.learner;
        py.detach(|| learner.score_by(t, s, action.0, value))
            .map_err(errors::learn)
    }

    /// The learner took `action` at `state` (what the run loop tells it after each step: it
    /// feeds the eligibility trace of scores; without a trace it changes nothing).
    fn took(&mut self, state: (i64, i64), action: ActionArg) -> PyResult<()> {
        let s = crate::world::state(self.learner.grid(), state)?;
        self.learner.took(s, action.0).map_err(errors::learn)
    }

    /// An episode begins (the trace of scores is cleared).
    fn begin_episode(&mut self) {
        self.learner.begin_episode();
    }

    /// The policy of the current weights as a `Solution` (`pi`, `q`, `v`; no gradients).
    fn policy(&self, py: Python<'_>) -> PyResult<crate::plan::Solution> {
        crate::plan::solution(py, self.learner.grid(), self.learner.policy(), false)
    }

    /// How many teachers the learner tells apart (1: it keeps no fits).
    #[getter]
    fn teachers(&self) -> usize {
        self.learner.teachers()
    }

    /// Tells `teachers` teachers apart from now on (1 to 4): beside the joint weights, a fit
    /// per teacher learns from that teacher's feedback alone. A new number starts the fits
    /// over.
    fn set_teachers(&mut self, teachers: usize) -> PyResult<()> {
        self.learner.set_teachers(teachers).map_err(errors::learn)
    }

    /// The teachers' fits: one float32 weight array per teacher (empty with one teacher).
    fn fits<'py>(&self, py: Python<'py>) -> Vec<Bound<'py, PyArray1<f32>>> {
        self.learner
            .fits()
            .iter()
            .map(|f| {
                PyArray1::from_slice(py, host_sim::world_weights(self.learner.grid(), &f.weights))
            })
            .collect()
    }

    /// The learner's whole state as bytes: the robot's snapshot record (docs/protocol.md,
    /// "Snapshots": versioned, CRC-checked), holding the world, hyper-parameters, buffer
    /// limit, weights, random stream, fits and buffered instructions. `Learner.restore` takes
    /// it back and continues with the same bits.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let record = snapshot(&self.learner).map_err(errors::learn)?;
        Ok(PyBytes::new(py, &record))
    }

    /// The learner a `state()` record holds. A damaged or foreign record raises
    /// `LearnError`.
    #[staticmethod]
    fn restore(py: Python<'_>, record: &[u8]) -> PyResult<Learner> {
        let record = record.to_vec();
        py.detach(|| restore(&record))
            .map(|learner| Learner { learner })
    }

    fn __repr__(&self) -> String {
        format!(
            "<tutelage.Learner on a {}x{} world, {} instructions, weights {:?}>",
            self.learner.grid().rows(),
            self.learner.grid().cols(),
            self.learner.buffer().len(),
            host_sim::world_weights(self.learner.grid(), self.learner.weights())
        )
    }
}

/// A NOR flash in memory, erased to `0xFF`, that remembers how far it was written: the
/// snapshot record is what lies before that.
struct Ram {
    bytes: Vec<u8>,
    end: usize,
}

/// An access outside the memory (cannot happen for the sizes used here).
#[derive(Debug)]
struct OutOfBounds;

impl NorFlashError for OutOfBounds {
    fn kind(&self) -> NorFlashErrorKind {
        NorFlashErrorKind::OutOfBounds
    }
}

impl ErrorType for Ram {
    type Error = OutOfBounds;
}

impl ReadNorFlash for Ram {
    const READ_SIZE: usize = 1;
    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), OutOfBounds> {
        let at = offset as usize;
        let src = self.bytes.get(at..at + bytes.len()).ok_or(OutOfBounds)?;
        bytes.copy_from_slice(src);
        Ok(())
    }
    fn capacity(&self) -> usize {
        self.bytes.len()
    }
}

impl NorFlash for Ram {
    const WRITE_SIZE: usize = 1;
    const ERASE_SIZE: usize = 1;
    fn erase(&mut self, from: u32, to: u32) -> Result<(), OutOfBounds> {
        self.bytes
            .get_mut(from as usize..to as usize)
            .ok_or(OutOfBounds)?
            .fill(0xFF);
        Ok(())
    }
    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), OutOfBounds> {
        let at = offset as usize;
        self.bytes
            .get_mut(at..at + bytes.len())
            .ok_or(OutOfBounds)?
            .copy_from_slice(bytes);
        self.end = self.end.max(at + bytes.len());
        Ok(())
    }
}

/// Why a learner's state cannot be written or read back.
#[derive(Debug)]
enum SnapshotFailure {
    Learn(tutelage_core::LearnError),
    Snapshot(tutelage_core::SnapshotError),
    Settings(tutelage_core::SettingsError),
    Blank,
    Declared,
}

impl std::fmt::Display for SnapshotFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SnapshotFailure::Learn(e) => write!(f, "the record's learner is not valid: {e}"),
            SnapshotFailure::Snapshot(e) => write!(f, "not a learner's state record: {e}"),
            SnapshotFailure::Settings(e) => write!(f, "the learner's settings: {e}"),
            SnapshotFailure::Blank => f.write_str("an empty record holds no learner"),
            SnapshotFailure::Declared => {
                f.write_str("a record holds a colour world's learner, not a declared world's")
            }
        }
    }
}

impl std::error::Error for SnapshotFailure {}

/// The session a learner's state goes through: a snapshot is a robot session's record.
type HostSession = Session<CELLS, BUFFER_CAPACITY>;

/// The snapshot record of `learner`'s state.
fn snapshot(learner: &HostLearner) -> Result<Vec<u8>, SnapshotFailure> {
    let limit = u32::try_from(learner.buffer().limit()).unwrap_or(u32::MAX);
    let settings = Settings::new(*learner.hyper(), limit, DEFAULT_MAX_STEPS)
        .map_err(SnapshotFailure::Settings)?;
    // A record holds a colour world's five features (the robot's state, `HostSession`).
    let five = |w: &host_sim::Weights| -> [f32; 5] { [w[0], w[1], w[2], w[3], w[4]] };
    let fits = Fits::from_fits(
        learner.fits().iter().map(|f| tutelage_core::Fit {
            weights: five(&f.weights),
            rng: f.rng.clone(),
        }),
        learner.rng(),
    )
    .map_err(|_| SnapshotFailure::Learn(tutelage_core::LearnError::NoSuchTeacher))?;
    let grid = learner
        .grid()
        .with_capacity::<5>()
        .filter(|g| g.features().is_colours())
        .ok_or(SnapshotFailure::Declared)?;
    let mut session = Box::new(HostSession::new(grid, *learner.hyper(), 0));
    session
        .restore(State {
            grid,
            settings,
            weights: five(learner.weights()),
            rng: learner.rng().clone(),
            episodes: 0,
            seq: 0,
            sessions: 0,
            fits,
            instructions: learner.buffer().iter(),
        })
        .map_err(SnapshotFailure::Learn)?;
    let len = tutelage_core::max_record_len(CELLS, BUFFER_CAPACITY);
    let mut slots = Slots::new(
        Ram {
            bytes: vec![0xFF; 2 * len],
            end: 0,
        },
        len as u32,
    )
    .map_err(SnapshotFailure::Snapshot)?;
    let mut buf = vec![0u8; len];
    slots
        .save(&session, &mut buf)
        .map_err(SnapshotFailure::Snapshot)?;
    let ram = slots.into_inner();
    Ok(ram.bytes[..ram.end].to_vec())
}

/// The learner of a snapshot record.
fn restore(record: &[u8]) -> PyResult<Box<HostLearner>> {
    let fail = |e: SnapshotFailure| errors::learn(e);
    let len = tutelage_core::max_record_len(CELLS, BUFFER_CAPACITY).max(record.len());
    let mut bytes = vec![0xFF; 2 * len];
    bytes[..record.len()].copy_from_slice(record);
    let mut slots = Slots::new(Ram { bytes, end: 0 }, len as u32)
        .map_err(|e| fail(SnapshotFailure::Snapshot(e)))?;
    let grid = tutelage_core::Grid::builtin(1).ok_or_else(|| fail(SnapshotFailure::Blank))?;
    let mut session = Box::new(HostSession::new(grid, Hyper::PAPER, 0));
    let mut buf = vec![0u8; len];
    match slots.restore(&mut session, &mut buf) {
        Ok(Restored::Snapshot { .. }) => {}
        Ok(Restored::Blank) => return Err(fail(SnapshotFailure::Blank)),
        Err(e) => return Err(fail(SnapshotFailure::Snapshot(e))),
    }
    let state = session.state();
    let grid: HostGrid = state
        .grid
        .with_capacity()
        .ok_or_else(|| fail(SnapshotFailure::Blank))?;
    let mut learner = Box::new(HostLearner::new(
        grid,
        *state.settings.hyper(),
        state.rng.clone(),
    ));
    let limit = usize::try_from(state.settings.buffer_limit()).unwrap_or(usize::MAX);
    learner
        .restore(
            grid,
            *state.settings.hyper(),
            host_sim::widen(&state.weights),
            state.rng.clone(),
            limit,
            state.instructions,
        )
        .map_err(|e| fail(SnapshotFailure::Learn(e)))?;
    learner
        .set_fits(
            Fits::from_fits(
                state.fits.iter().map(|f| tutelage_core::Fit {
                    weights: host_sim::widen(&f.weights),
                    rng: f.rng.clone(),
                }),
                &state.rng,
            )
            .map_err(|_| {
                fail(SnapshotFailure::Learn(
                    tutelage_core::LearnError::NoSuchTeacher,
                ))
            })?,
        )
        .map_err(|e| fail(SnapshotFailure::Learn(e)))?;
    Ok(learner)
}

/// Adds the classes to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Learner>()?;
    Ok(())
}
