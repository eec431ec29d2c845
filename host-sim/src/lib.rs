//! # host-sim
//!
//! The host side of tutelage: simulated teachers, training runs, the paper's experiments and
//! the command line. Everything that learns is `tutelage-core`, the very code a robot runs.
//!
//! No `unsafe` except in [`kernel`], which calls the planner kernels compiled for the CPU's
//! vector instructions once it has seen that the CPU has them.
#![deny(unsafe_code)]

pub mod bench;
pub mod cli;
pub mod declared;
pub mod epic;
pub mod experiment;
pub mod faults;
pub mod flash;
pub mod kernel;
pub mod link;
pub mod lockstep;
pub mod pendant;
pub mod robot;
pub mod run;
pub mod study;
pub mod teacher;
pub mod web;
pub mod world_gen;
pub mod world_spec;

/// Cell capacity of the host's grids: 32 x 32 and a row of 16 more. Results never depend on
/// it: the core only touches the cells a grid has. Not 1,024: the planner's planes are `N`
/// scalars each, and at 4 KiB apart every plane's cell `s` has the same address modulo 4 KiB,
/// which x86 cores mistake for a dependency between the stores to one plane and the loads from
/// another (4K aliasing); it made every solve 1.5 to 2 times slower (docs/performance.md).
pub const CELLS: usize = 1040;

/// Features the host's grids and learners hold: any world of up to
/// [`tutelage_core::MAX_FEATURES`] (a colour world's five are the first five; the weights of
/// the features a world does not have stay 0 and are never shown).
pub const FEATURES: usize = tutelage_core::MAX_FEATURES;

/// A grid as the host holds it.
pub type HostGrid = tutelage_core::Grid<CELLS, FEATURES>;

/// Reward weights as the host holds them, one per feature of [`FEATURES`]; a world's own are
/// the first `grid.features().count()` ([`world_weights`]).
pub type Weights = tutelage_core::Weights<FEATURES>;

/// Host weights from the first features' (the rest 0): a robot's five, a CSV row's.
pub fn widen(w: &[f32]) -> Weights {
    let mut wide = [0.0; FEATURES];
    for (x, &y) in wide.iter_mut().zip(w) {
        *x = y;
    }
    wide
}

/// The weights of `grid`'s own features: the first `count` of `w`.
pub fn world_weights<'a>(grid: &HostGrid, w: &'a Weights) -> &'a [f32] {
    &w[..grid.features().count().min(FEATURES)]
}
