//! The exception classes: every error of the Rust side reaches Python as one of these, with
//! the Rust message, never as a panic.
//!
//! Errors in what the caller passed (a world, weights, a state, a teacher spec, a snapshot)
//! are `ValueError`s; errors while work runs (a run that fails, a robot that does not answer)
//! are `RuntimeError`s, so that `except ValueError` catches every bad argument.

use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

create_exception!(
    tutelage,
    WorldError,
    PyValueError,
    "A world, a state or an action that is not valid: bad world text (its line and column in \
     the message), a colour array of the wrong shape or dtype, a state off the grid, an \
     unknown action name."
);
create_exception!(
    tutelage,
    PlanError,
    PyValueError,
    "Weights or planner settings that cannot be solved: not five finite weights, a discount \
     outside (0, 1), a horizon of 0, values that overflow."
);
create_exception!(
    tutelage,
    LearnError,
    PyValueError,
    "What the learner refuses: a state off its grid, a non-finite score, a bad buffer limit \
     or hyper-parameter, a snapshot that is damaged or for another build."
);
create_exception!(
    tutelage,
    TeacherError,
    PyValueError,
    "A teacher that cannot teach: an unknown `--teacher` spec, noise outside [0, 1], a Python \
     teacher whose `feedback` raised (the original exception is its `__cause__`) or returned \
     something other than `Instruct`, `Score` or `None`."
);
create_exception!(
    tutelage,
    OptionsError,
    PyValueError,
    "Options of a run or an experiment that cannot run: no episodes, episodes of no steps, an \
     unknown panel, a sweep config that does not parse, no seeds."
);
create_exception!(
    tutelage,
    RunError,
    PyRuntimeError,
    "A run or experiment that failed while it ran (its episode and step in the message)."
);
create_exception!(
    tutelage,
    LinkArgumentError,
    PyValueError,
    "An argument of `tutelage.Robot` that cannot name or open a link: a link spec that names \
     no kind of link (or one a script cannot use: `stdio`, `listen:`), a pairing key that is \
     not 32 bytes or 64 hex digits, a key file that cannot be read, a timeout that is not a \
     positive number of seconds, a robot whose world the pendant does not know."
);
create_exception!(
    tutelage,
    LinkError,
    PyRuntimeError,
    "The robot across a link: not there, not answering after every retransmission, refusing \
     (with its error code), or answering with something else than the protocol allows."
);

/// `e`'s message followed by those of its sources, `": "` apart (as the CLI prints them).
pub fn message(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let next = s.to_string();
        // Some errors repeat their source's text in their own (`#[error(transparent)]`).
        if !text.ends_with(&next) {
            text.push_str(": ");
            text.push_str(&next);
        }
        source = s.source();
    }
    text
}

/// A `WorldError` carrying `e`'s message.
pub fn world(e: impl std::error::Error + 'static) -> PyErr {
    WorldError::new_err(message(&e))
}

/// A `PlanError` carrying `e`'s message.
pub fn plan(e: impl std::error::Error + 'static) -> PyErr {
    PlanError::new_err(message(&e))
}

/// A `LearnError` carrying `e`'s message.
pub fn learn(e: impl std::error::Error + 'static) -> PyErr {
    LearnError::new_err(message(&e))
}

/// Adds the exception classes to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("WorldError", py.get_type::<WorldError>())?;
    m.add("PlanError", py.get_type::<PlanError>())?;
    m.add("LearnError", py.get_type::<LearnError>())?;
    m.add("TeacherError", py.get_type::<TeacherError>())?;
    m.add("OptionsError", py.get_type::<OptionsError>())?;
    m.add("RunError", py.get_type::<RunError>())?;
    m.add("LinkError", py.get_type::<LinkError>())?;
    m.add("LinkArgumentError", py.get_type::<LinkArgumentError>())?;
    Ok(())
}
