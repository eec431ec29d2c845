//! Solving a world for given weights, its metrics, and the EPIC distance between weights.
//!
//! `solve` is `host-sim solve --json`'s computation: softmax value iteration with the
//! process's planner kernel (every kernel gives the same bits), the policy, Q, V and the exact
//! gradient of log pi with respect to the weights.

use crate::errors::{self, PlanError};
use crate::world::{WorldArg, weights};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use tutelage_core::{Action, Config, NUM_ACTIONS, NUM_FEATURES, Planner};

/// The paper's planner settings, and the CLI's defaults.
pub const GAMMA: f32 = 0.9;
/// See [`GAMMA`].
pub const BETA: f32 = 10.0;
/// See [`GAMMA`].
pub const HORIZON: u16 = 50;

/// The planner's configuration, or a `PlanError` naming the argument out of range.
pub fn config(gamma: f32, beta: f32, horizon: u16) -> PyResult<Config> {
    Config::new(gamma, beta, horizon).map_err(|e| {
        let name = match e {
            tutelage_core::ConfigError::Gamma => "gamma",
            tutelage_core::ConfigError::Beta => "beta",
            tutelage_core::ConfigError::Horizon => "horizon",
        };
        PlanError::new_err(format!("{name}: {e}"))
    })
}

/// A world solved for one weight vector: numpy arrays over the grid's `(row, col)` cells.
///
/// - `pi`: `(rows, cols, 5)` float32, the softmax policy over up, right, down, left, stay;
/// - `q`: `(rows, cols, 5)` float32, the action values after the horizon's iterations;
/// - `v`: `(rows, cols)` float32, the soft values `V(s) = logsumexp(beta Q(s, .)) / beta`;
/// - `grad_log_pi`: `(rows, cols, 5, 5)` float32, `d log pi(a|s) / dw` (action, then
///   feature: white, blue, orange, yellow, green), or `None` unless solved with
///   `gradients=True`.
///
/// The numbers are `host-sim solve --json`'s, bit for bit.
#[pyclass(module = "tutelage", frozen)]
pub struct Solution {
    /// The policy: `(rows, cols, 5)` float32, over up, right, down, left, stay.
    #[pyo3(get)]
    pub(crate) pi: Py<PyAny>,
    /// The action values: `(rows, cols, 5)` float32.
    #[pyo3(get)]
    pub(crate) q: Py<PyAny>,
    /// The soft state values: `(rows, cols)` float32.
    #[pyo3(get)]
    pub(crate) v: Py<PyAny>,
    /// `d log pi(a|s) / dw`: `(rows, cols, 5 actions, 5 features)` float32, or `None` unless
    /// solved with `gradients=True`.
    #[pyo3(get)]
    grad_log_pi: Option<Py<PyAny>>,
}

#[pymethods]
impl Solution {
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let shape = self.v.bind(py).getattr("shape")?;
        Ok(format!(
            "<tutelage.Solution {}{}>",
            shape.str()?,
            if self.grad_log_pi.is_some() {
                " with gradients"
            } else {
                ""
            }
        ))
    }
}

/// A float32 numpy array of `data` in `shape`.
fn array(py: Python<'_>, data: Vec<f32>, shape: &[usize]) -> PyResult<Py<PyAny>> {
    let flat = PyArray1::from_vec(py, data);
    Ok(flat
        .call_method1("reshape", PyTuple::new(py, shape)?)?
        .unbind())
}

/// The arrays of a solved planner.
pub fn solution(
    py: Python<'_>,
    grid: &host_sim::HostGrid,
    planner: &Planner<f32, { host_sim::CELLS }>,
    gradients: bool,
) -> PyResult<Solution> {
    let n = grid.len();
    let (rows, cols) = (grid.rows(), grid.cols());
    let mut pi = Vec::with_capacity(n * NUM_ACTIONS);
    let mut q = Vec::with_capacity(n * NUM_ACTIONS);
    let mut v = Vec::with_capacity(n);
    let mut g = Vec::with_capacity(if gradients {
        n * NUM_ACTIONS * NUM_FEATURES
    } else {
        0
    });
    for s in 0..n {
        pi.extend(planner.pi(s).map_err(errors::plan)?);
        q.extend(planner.q(s).map_err(errors::plan)?);
        v.push(planner.v(s).map_err(errors::plan)?);
        if gradients {
            for a in Action::ALL {
                g.extend(planner.grad_log_pi(s, a).map_err(errors::plan)?);
            }
        }
    }
    Ok(Solution {
        pi: array(py, pi, &[rows, cols, NUM_ACTIONS])?,
        q: array(py, q, &[rows, cols, NUM_ACTIONS])?,
        v: array(py, v, &[rows, cols])?,
        grad_log_pi: if gradients {
            Some(array(py, g, &[rows, cols, NUM_ACTIONS, NUM_FEATURES])?)
        } else {
            None
        },
    })
}

/// Solves `world` for `weights` (five numbers: white, blue, orange, yellow, green) by
/// softmax value iteration with discount `gamma` in (0, 1), inverse temperature `beta` > 0
/// and `horizon` iterations; with `gradients=True` also the exact `d log pi / dw`.
///
/// Returns a `Solution` of numpy arrays, the same numbers bit for bit as
/// `host-sim solve --json`. Raises `WorldError` for a bad world, `PlanError` for bad weights
/// or settings or values that overflow. Releases the GIL while it solves.
#[pyfunction]
#[pyo3(signature = (world, weights, gamma = 0.9, beta = 10.0, horizon = 50, gradients = false))]
pub fn solve(
    py: Python<'_>,
    world: WorldArg,
    weights: &Bound<'_, PyAny>,
    gamma: f32,
    beta: f32,
    horizon: u16,
    gradients: bool,
) -> PyResult<Solution> {
    let w = crate::world::weights(weights)?;
    let config = config(gamma, beta, horizon)?;
    let grid = world.0;
    let planner = py
        .detach(|| host_sim::kernel::solved(&grid, &w, &config, gradients))
        .map_err(errors::plan)?;
    solution(py, &grid, &planner, gradients)
}

/// The deterministic metrics of `weights`' policy on `world` (docs/model.md, "Metrics"):
/// `(goal_success, violations)`, the fraction of white start cells whose greedy path reaches
/// the goal, and the mean number of prohibited cells entered per start. The numbers are
/// `host-sim metrics --json`'s.
#[pyfunction]
#[pyo3(signature = (world, weights, gamma = 0.9, beta = 10.0, horizon = 50))]
pub fn metrics(
    py: Python<'_>,
    world: WorldArg,
    weights: &Bound<'_, PyAny>,
    gamma: f32,
    beta: f32,
    horizon: u16,
) -> PyResult<(f32, f32)> {
    let w = crate::world::weights(weights)?;
    let config = config(gamma, beta, horizon)?;
    let grid = world.0;
    let m = py
        .detach(|| {
            let planner = host_sim::kernel::solved(&grid, &w, &config, false)?;
            tutelage_core::measure(&grid, &planner)
        })
        .map_err(errors::plan)?;
    Ok((m.goal_success, m.violations))
}

/// The EPIC distance (Gleave et al. 2021) between the rewards of weights `w1` and `w2` on
/// `world`: 0 for rewards that are positive affine images of each other, 1 for opposite ones,
/// `sqrt(1/2)` when either is constant over the cells (docs/model.md, "Metrics").
#[pyfunction]
pub fn epic(world: WorldArg, w1: &Bound<'_, PyAny>, w2: &Bound<'_, PyAny>) -> PyResult<f64> {
    let (a, b) = (weights(w1)?, weights(w2)?);
    Ok(host_sim::epic::distance(&world.0, &a, &b))
}

/// Adds the functions to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Solution>()?;
    // The true reward of docs/model.md ("The true reward"), as the teachers and metrics use it.
    let w_star: Vec<f64> = host_sim::teacher::true_weights(&tutelage_core::Features::COLOURS)[..5]
        .iter()
        .map(|&w| f64::from(w))
        .collect();
    m.add("TRUE_WEIGHTS", pyo3::types::PyTuple::new(m.py(), w_star)?)?;
    m.add_function(wrap_pyfunction!(solve, m)?)?;
    m.add_function(wrap_pyfunction!(metrics, m)?)?;
    m.add_function(wrap_pyfunction!(epic, m)?)?;
    Ok(())
}
