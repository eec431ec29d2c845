//! # tutelage-core
//!
//! The learner of *Learning Reward Functions from a Combination of Demonstration and Evaluative
//! Feedback* (HRI 2022 LBR) for robots: a robot on a grid of coloured cells learns one reward
//! weight per colour from whatever mix of teaching its human gives, "do this instead" (action
//! instruction) and "that was good/bad" (evaluative scores).
//!
//! `#![no_std]`, no allocator, no `unsafe`; every buffer is a fixed array sized by const
//! generics, and no input makes it panic: bad input is an error value.
//!
//! Data flows one way:
//!
//! ```text
//! world (grid, colours, moves) -> plan (soft value iteration + gradients -> policy)
//!   -> learn (weights, buffer, the two updates, greedy action) -> metrics
//! wire (frames, messages) <-> session (the robot's state machine: frames in, frames out)
//! ```
//!
//! ```
//! use tutelage_core::{learn::{Hyper, Learner}, world::{Action, Grid}, metrics};
//! use rand_core::SeedableRng;
//!
//! let grid = Grid::<50>::builtin(1).unwrap();
//! let mut robot: Learner<50, 256> =
//!     Learner::new(grid, Hyper::default(), rand_xorshift::XorShiftRng::seed_from_u64(1));
//! let s = 18;
//! let planned = robot.act(s)?;
//! robot.instruct(s, Action::Right)?;          // "go right instead"
//! robot.score(s, Action::Right, 1.0)?;     // "that was good"
//! let m = metrics::measure(robot.grid(), robot.policy())?;
//! assert!(m.goal_success >= 0.0 && m.violations >= 0.0);
//! # let _ = planned;
//! # Ok::<(), Box<dyn core::error::Error>>(())
//! ```
#![no_std]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod buffer;
pub mod learn;
pub mod metrics;
pub mod plan;
pub mod random;
pub mod real;
pub mod session;
pub mod snapshot;
pub mod wire;
pub mod world;
