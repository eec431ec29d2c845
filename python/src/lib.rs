//! # tutelage (Python)
//!
//! The `tutelage._tutelage` extension module: tutelage's worlds, planner, learner, teachers,
//! runs and robot link for Python, over PyO3. Every number is computed by the same Rust code
//! as `host-sim`'s (the core, and host-sim's teachers and run loop), so a Python script gets
//! the CLI's bits. `python/tutelage/__init__.py` is the package's face; this crate holds no
//! logic of its own beyond converting arguments and results.
//!
//! One module per concept, as in the crates it binds: [`errors`] (the exception classes),
//! [`world`] (worlds, states and actions), [`plan`] (solving, metrics, EPIC), [`learn`] (the
//! learner and its snapshot), [`teach`] (teachers, built-in and in Python, and what they
//! see), [`run`] (runs and experiments), [`robot`] (a robot across a link, taught from Python).
#![deny(unsafe_code)]
#![deny(missing_docs)]

pub mod errors;
pub mod learn;
pub mod plan;
pub mod robot;
pub mod run;
pub mod teach;
pub mod world;

use pyo3::prelude::*;

/// The extension module: every class, function and exception of the package.
#[pymodule]
fn _tutelage(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    world::register(m)?;
    plan::register(m)?;
    learn::register(m)?;
    teach::register(m)?;
    run::register(m)?;
    robot::register(m)?;
    Ok(())
}
