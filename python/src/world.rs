//! Worlds, states and actions as Python sees them.
//!
//! A [`World`] is a host grid (up to [`host_sim::CELLS`] cells). A state is a `(row, col)`
//! tuple, counted from 0 as in the core; an action is an [`Action`] or its lower-case name
//! (`"up"`, `"right"`, `"down"`, `"left"`, `"stay"`).

use crate::errors::{self, WorldError};
use host_sim::HostGrid;
use numpy::{PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use tutelage_core::{Colour, NUM_FEATURES};

/// A grid world: rows x columns of cell colours (0 white floor, 1 blue, 2 orange and 3 yellow
/// prohibited rooms, 4 green goal), at least one green cell, at most 1,040 cells.
///
/// Build one with `World.builtin(k)`, `World.parse(text)`, `World.random(rows, cols, seed)`,
/// `World.from_array(a)` or `World.load(spec)`; `str(world)` is its world file, which
/// `World.parse` reads back. Worlds are immutable and compare by their cells.
#[pyclass(module = "tutelage", frozen, eq, from_py_object)]
#[derive(Clone, PartialEq)]
pub struct World {
    /// The grid.
    pub grid: HostGrid,
}

#[pymethods]
impl World {
    /// The paper's world `k` (1, 2 or 3): `builtin:k` on the command line.
    #[staticmethod]
    fn builtin(k: usize) -> PyResult<World> {
        HostGrid::builtin(k)
            .map(|grid| World { grid })
            .ok_or_else(|| WorldError::new_err(format!("no builtin world {k}: use 1, 2 or 3")))
    }

    /// The world of a world file's text: one row per line, one digit 0-4 per cell. A bad text
    /// raises `WorldError` naming its line and column.
    #[staticmethod]
    fn parse(text: &str) -> PyResult<World> {
        HostGrid::parse(text)
            .map(|grid| World { grid })
            .map_err(errors::world)
    }

    /// The generated world `random:RxC:SEED` of the command line: `rows` x `cols` (at least
    /// the generator's minimum side, at most 1,040 cells) from `seed`.
    #[staticmethod]
    fn random(rows: usize, cols: usize, seed: u64) -> PyResult<World> {
        host_sim::world_gen::generate(rows, cols, seed)
            .map(|grid| World { grid })
            .map_err(errors::world)
    }

    /// The world named as on the command line: `builtin:K`, `random:RxC:SEED` or the path of
    /// a world file.
    #[staticmethod]
    fn load(spec: &str) -> PyResult<World> {
        host_sim::world_spec::load_world(spec)
            .map(|grid| World { grid })
            .map_err(errors::world)
    }

    /// The world of a 2-D numpy array of colour codes (any integer dtype, values 0-4), row
    /// by row. Another shape, dtype or value raises `WorldError`.
    #[staticmethod]
    fn from_array(a: &Bound<'_, PyAny>) -> PyResult<World> {
        let np = a.py().import("numpy")?;
        let array = np.call_method1("asarray", (a,))?;
        let kind: String = array.getattr("dtype")?.getattr("kind")?.extract()?;
        if kind != "i" && kind != "u" {
            let dtype = array.getattr("dtype")?.str()?.to_string();
            return Err(WorldError::new_err(format!(
                "a world's array holds integer colour codes 0-4, not {dtype}"
            )));
        }
        let array = array.call_method1("astype", ("int64",))?;
        let array = array.cast::<PyArray2<i64>>().map_err(|_| {
            let ndim = array
                .getattr("ndim")
                .and_then(|n| n.extract::<usize>())
                .unwrap_or(0);
            WorldError::new_err(format!(
                "a world's array has 2 dimensions (rows, columns), not {ndim}"
            ))
        })?;
        let array = array.readonly();
        let (rows, cols) = (array.shape()[0], array.shape()[1]);
        let mut colours = Vec::with_capacity(rows * cols);
        for (i, &code) in array.as_array().iter().enumerate() {
            let colour = usize::try_from(code)
                .ok()
                .and_then(Colour::from_index)
                .ok_or_else(|| {
                    WorldError::new_err(format!(
                        "cell ({}, {}) has colour code {code}: codes are 0-4",
                        i / cols.max(1),
                        i % cols.max(1)
                    ))
                })?;
            colours.push(colour);
        }
        HostGrid::new(rows, cols, &colours)
            .map(|grid| World { grid })
            .map_err(errors::world)
    }

    /// Rows.
    #[getter]
    fn rows(&self) -> usize {
        self.grid.rows()
    }

    /// Columns.
    #[getter]
    fn cols(&self) -> usize {
        self.grid.cols()
    }

    /// The colour codes as a `(rows, cols)` int64 numpy array (a copy).
    #[getter]
    fn colours<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<i64>>> {
        let rows: Vec<Vec<i64>> = self
            .grid
            .kinds()
            .chunks(self.grid.cols().max(1))
            .map(|row| row.iter().map(|&c| i64::from(c)).collect())
            .collect();
        PyArray2::from_vec2(py, &rows).map_err(|e| WorldError::new_err(e.to_string()))
    }

    /// The goal: the `(row, col)` of the first green cell in row-major order.
    #[getter]
    fn goal(&self) -> (usize, usize) {
        let s = self.grid.goal_states().next().unwrap_or(0);
        self.grid.position(s)
    }

    /// Every green cell's `(row, col)`, in row-major order.
    #[getter]
    fn goals(&self) -> Vec<(usize, usize)> {
        self.grid
            .goal_states()
            .map(|s| self.grid.position(s))
            .collect()
    }

    /// The colour code 0-4 of the cell `state` (a `(row, col)` tuple).
    fn colour(&self, state: (i64, i64)) -> PyResult<usize> {
        let s = self::state(&self.grid, state)?;
        Ok(self.grid.colour(s).map_or(0, Colour::index))
    }

    /// Where `action` takes the agent from `state`: the neighbouring cell, or `state` itself
    /// for a move off the grid (and for `STAY`).
    fn next(&self, state: (i64, i64), action: ActionArg) -> PyResult<(usize, usize)> {
        let s = self::state(&self.grid, state)?;
        Ok(self.grid.position(self.grid.next(s, action.0)))
    }

    /// Every cell of colour code `colour` (0-4), as `(row, col)` tuples in row-major order.
    fn cells_of(&self, colour: usize) -> PyResult<Vec<(usize, usize)>> {
        let colour = Colour::from_index(colour)
            .ok_or_else(|| WorldError::new_err(format!("colour code {colour}: codes are 0-4")))?;
        Ok(self
            .grid
            .states_of(colour as u8)
            .map(|s| self.grid.position(s))
            .collect())
    }

    /// The world file (rows of digits, each line ending in a newline, as `host-sim world`
    /// prints it): `World.parse(str(world)) == world`.
    fn __str__(&self) -> String {
        format!("{}\n", self.grid)
    }

    fn __repr__(&self) -> String {
        format!("<tutelage.World {}x{}>", self.grid.rows(), self.grid.cols())
    }

    fn __hash__(&self) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        self.grid.to_string().hash(&mut h);
        h.finish()
    }
}

/// An action of the agent: a move to a neighbouring cell, or staying. A move off the grid
/// leaves the agent where it is. Functions that take an action also take its lower-case name.
#[pyclass(module = "tutelage", frozen, eq, eq_int, hash, from_py_object)]
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
#[allow(clippy::upper_case_acronyms)]
pub enum Action {
    /// Row - 1.
    UP = 0,
    /// Column + 1.
    RIGHT = 1,
    /// Row + 1.
    DOWN = 2,
    /// Column - 1.
    LEFT = 3,
    /// Stay in place.
    STAY = 4,
}

#[pymethods]
impl Action {
    /// The lower-case name (`"up"` ...), as the CLI's JSON writes it.
    #[getter]
    fn name(&self) -> &'static str {
        host_sim::teacher::action_name(self.core())
    }

    /// The index 0-4 (the order of `pi` and `q`'s last axis).
    #[getter]
    fn index(&self) -> usize {
        self.core().index()
    }

    fn __str__(&self) -> &'static str {
        self.name()
    }
}

impl Action {
    /// The core's action.
    pub fn core(self) -> tutelage_core::Action {
        tutelage_core::Action::ALL[self as usize]
    }

    /// The Python action of the core's.
    pub fn of(a: tutelage_core::Action) -> Action {
        [
            Action::UP,
            Action::RIGHT,
            Action::DOWN,
            Action::LEFT,
            Action::STAY,
        ][a.index()]
    }
}

/// An action argument: an [`Action`] or its lower-case name.
pub struct ActionArg(pub tutelage_core::Action);

impl<'a, 'py> FromPyObject<'a, 'py> for ActionArg {
    type Error = PyErr;

    fn extract(ob: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        if let Ok(a) = ob.extract::<Action>() {
            return Ok(ActionArg(a.core()));
        }
        if let Ok(name) = ob.extract::<String>() {
            return tutelage_core::Action::ALL
                .into_iter()
                .find(|&a| host_sim::teacher::action_name(a) == name)
                .map(ActionArg)
                .ok_or_else(|| {
                    WorldError::new_err(format!(
                        "unknown action {name:?}: use up, right, down, left or stay"
                    ))
                });
        }
        Err(WorldError::new_err(format!(
            "an action is a tutelage.Action or its name, not {}",
            ob.get_type().name()?
        )))
    }
}

/// A world argument: a [`World`] or a spec string as `World.load` takes.
pub struct WorldArg(pub HostGrid);

impl<'a, 'py> FromPyObject<'a, 'py> for WorldArg {
    type Error = PyErr;

    fn extract(ob: Borrowed<'a, 'py, PyAny>) -> PyResult<Self> {
        if let Ok(w) = ob.cast::<World>() {
            return Ok(WorldArg(w.get().grid));
        }
        if let Ok(spec) = ob.extract::<String>() {
            return World::load(&spec).map(|w| WorldArg(w.grid));
        }
        Err(WorldError::new_err(format!(
            "a world is a tutelage.World or a spec such as \"builtin:1\", not {}",
            ob.get_type().name()?
        )))
    }
}

/// The state index of `(row, col)` on `grid`, or a `WorldError` saying it is off the grid.
pub fn state(grid: &HostGrid, (row, col): (i64, i64)) -> PyResult<usize> {
    usize::try_from(row)
        .ok()
        .zip(usize::try_from(col).ok())
        .and_then(|(r, c)| grid.state(r, c))
        .ok_or_else(|| {
            WorldError::new_err(format!(
                "state ({row}, {col}) is off the {}x{} grid (rows and columns count from 0)",
                grid.rows(),
                grid.cols()
            ))
        })
}

/// Five weights (one per colour) from any sequence of numbers: each finite, or a
/// `PlanError`.
pub fn weights(ob: &Bound<'_, PyAny>) -> PyResult<host_sim::Weights> {
    let values: Vec<f64> = ob.extract().map_err(|_| {
        crate::errors::PlanError::new_err(
            "weights are a sequence of 5 numbers (white, blue, orange, yellow, green)",
        )
    })?;
    let mut w = [0.0f32; NUM_FEATURES];
    if values.len() != NUM_FEATURES {
        return Err(crate::errors::PlanError::new_err(format!(
            "expected 5 weights (white, blue, orange, yellow, green), got {}",
            values.len()
        )));
    }
    for (i, (slot, &v)) in w.iter_mut().zip(&values).enumerate() {
        if !v.is_finite() {
            return Err(crate::errors::PlanError::new_err(format!(
                "weight {i} ({v}) is not finite"
            )));
        }
        *slot = v as f32;
        if !slot.is_finite() {
            return Err(crate::errors::PlanError::new_err(format!(
                "weight {i} ({v}) is beyond the range of a 32-bit float"
            )));
        }
    }
    Ok(host_sim::widen(&w))
}

/// Adds the classes to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<World>()?;
    m.add_class::<Action>()?;
    Ok(())
}
