//! # host-sim
//!
//! The host side of tutelage: simulated teachers, training runs, the paper's experiments and
//! the command line. Everything that learns is `tutelage-core`, the very code a robot runs.
#![forbid(unsafe_code)]

pub mod bench;
pub mod cli;
pub mod epic;
pub mod experiment;
pub mod faults;
pub mod flash;
pub mod link;
pub mod pendant;
pub mod robot;
pub mod run;
pub mod teacher;
pub mod web;
pub mod world_gen;
pub mod world_spec;

/// Cell capacity of the host's grids (32 x 32). Results never depend on it: the core only
/// touches the cells a grid has.
pub const CELLS: usize = 1024;

/// A grid as the host holds it.
pub type HostGrid = tutelage_core::world::Grid<CELLS>;
