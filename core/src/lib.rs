//! # tutelage-core
//!
//! The learner of *Learning Reward Functions from a Combination of Demonstration and Evaluative
//! Feedback* (HRI 2022 LBR) for robots: a robot on a grid of coloured cells learns one reward
//! weight per colour from whatever mix of teaching its human gives, "do this instead" (action
//! instruction) and "that was good/bad" (evaluative scores). The model, every rule the code
//! follows and where it differs from the authors' code are in `docs/model.md`.
//!
//! `#![no_std]`, no allocator, no `unsafe`; every buffer is a fixed array sized by const
//! generics, and no input makes it panic: bad input is an error value.
//!
//! ## The API
//!
//! The crate root is the API: every type, function and constant a robot, a host or a test
//! needs is re-exported there (`tutelage_core::Learner`, `tutelage_core::Session`,
//! `tutelage_core::Server`, ...). The modules listed under "The layers" are the implementation
//! and are private. Two modules are public, because their items belong together under a name of
//! their own (as postcard's `ser_flavors` do):
//!
//! - [`wire`]: the protocol between a pendant and a robot (`docs/protocol.md`): the messages
//!   ([`wire::ToRobot`], [`wire::FromRobot`], ...), the frame codec ([`wire::Decoder`],
//!   [`wire::write_frame`]), their limits ([`wire::MAX_FRAME`], ...) and, with the feature
//!   `auth`, the keyed channel (`wire::auth`). A robot needs none of it (the [`Server`] speaks
//!   it); a pendant, a protocol test or a fuzzer needs all of it, and names such as `VERSION` or
//!   `MAX_BODY` only mean something as the protocol's.
//! - [`kernel`]: the planner's kernels, for a host that brings its own: it implements
//!   [`kernel::Kernel`] by running a [`kernel::Solve`]; the core's own kernels are
//!   [`kernel::Portable`] and [`kernel::Lanes`]. A firmware uses the default and never names it.
//!
//! The feature `bench-hooks` adds `Session::learner_for_benchmarks`, a mutable view of a
//! session's learner that bypasses the protocol, for benchmarks only (the firmware's `bench`
//! mode); it is not part of the stable API.
//!
//! For a small part: the feature `one-teacher` makes [`MAX_TEACHERS`] 1, so no teachers' fits
//! are kept or built (a `SetHyper` with more teachers is refused), and `small-crc` computes
//! the frames' and snapshots' CRC-32 in one table-less function. Both are off unless a build
//! asks for them (the example firmware's `small` build does).
//!
//! ## The layers
//!
//! Each module is one concept; each uses only the ones above it in this list:
//!
//! ```text
//! world     Colour, Features, Action, Grid<N, F>: cells and their features, moves clipped at
//!           the border, parsing
//! real      the scalar (f32 on the robot, f64 for checks) and its bit-exact exponential
//! random    the run's two seeded streams and the one way numbers are drawn from them
//! plan      soft value iteration + forward-mode gradients: weights -> Planner (pi, Q, V, ...)
//! teachers  who gave a feedback (Teacher), and a fit of the weights per teacher (Fits)
//! buffer    the instruction ring (each pair with its teacher) and batch sampling
//! trace     eligibility traces: the decay and length, and the ring of an episode's last steps
//! learn     Learner: weights, Hyper, the two updates (instruct, score), the greedy action
//! metrics   the paper's goal success and violations of a solved policy
//! wire      the pendant <-> robot messages and frames (postcard, CRC-32, COBS; auth)
//! session   Session: the robot's state machine, messages in -> answers out, no I/O;
//!           Settings, and State (what a restart must keep)
//! snapshot  a State in a record of its own format, two power-cut-safe NOR-flash slots
//! serve     Server: the one serving loop, a link (embedded-io) + a flash -> a taught robot
//! ```
//!
//! One feedback flows one way: frame -> `wire` -> `session` -> `learn` (-> `plan`) ->
//! `session`'s answer and the next proposal -> `snapshot` -> `wire` -> frame.
//!
//! ## A robot in a firmware
//!
//! ```no_run
//! use tutelage_core::{Grid, Hyper, Server, StaticSession, Stopped, Volatile};
//! # fn uart() -> embedded_io_adapters_stub::Uart { embedded_io_adapters_stub::Uart }
//! # mod embedded_io_adapters_stub {
//! #     pub struct Uart;
//! #     impl embedded_io::ErrorType for Uart { type Error = core::convert::Infallible; }
//! #     impl embedded_io::Read for Uart {
//! #         fn read(&mut self, _: &mut [u8]) -> Result<usize, Self::Error> { Ok(0) }
//! #     }
//! #     impl embedded_io::Write for Uart {
//! #         fn write(&mut self, b: &[u8]) -> Result<usize, Self::Error> { Ok(b.len()) }
//! #         fn flush(&mut self) -> Result<(), Self::Error> { Ok(()) }
//! #     }
//! # }
//!
//! static mut ROBOT: StaticSession<64, 1024> = StaticSession::new(); // .bss, no flash image
//!
//! # fn main() {
//! // SAFETY: the only reference to ROBOT, taken once at start-up.
//! let cell = unsafe { &mut *core::ptr::addr_of_mut!(ROBOT) };
//! let session = cell.boot(Grid::builtin(1).unwrap(), Hyper::PAPER, 0);
//! // With a flash: `Autosave::open(Slots::new(flash, SLOT)?, scratch, session)` instead of
//! // `Volatile`, and the robot keeps what it learnt across power cuts.
//! let mut server = Server::new(session, uart(), Volatile);
//! match server.serve() {
//!     Ok(Stopped::Shutdown) => { /* the pendant said goodbye */ }
//!     Ok(Stopped::LinkClosed) | Err(_) => { /* report and stop */ }
//! }
//! # }
//! ```
//!
//! ## A learner on its own
//!
//! ```
//! use tutelage_core::{Action, Grid, Hyper, Learner, measure};
//! use rand_core::SeedableRng;
//!
//! let grid = Grid::<50>::builtin(1).unwrap();
//! let mut robot: Learner<50, 256> =
//!     Learner::new(grid, Hyper::default(), rand_xorshift::XorShiftRng::seed_from_u64(1));
//! let s = 18;
//! let planned = robot.act(s)?;
//! robot.instruct(s, Action::Right)?;          // "go right instead"
//! robot.score(s, Action::Right, 1.0)?;        // "that was good"
//! let m = measure(robot.grid(), robot.policy())?;
//! assert!(m.goal_success >= 0.0 && m.violations >= 0.0);
//! # let _ = planned;
//! # Ok::<(), Box<dyn core::error::Error>>(())
//! ```
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

mod buffer;
mod learn;
mod metrics;
mod plan;
mod random;
mod real;
mod serve;
mod session;
mod snapshot;
mod teachers;
mod trace;
pub mod wire;
mod world;

/// The planner's kernels: how a solve runs its iterations, for a host that picks its own
/// (e.g. one compiled for its CPU's vector unit). Every kernel gives the same bits; see
/// [`Kernel`](kernel::Kernel).
///
/// A [`Learner`] (and a [`Planner`] through [`Planner::solve_by`]) is generic over its
/// kernel; the default, [`Portable`](kernel::Portable), is the firmware's.
pub mod kernel {
    pub use crate::plan::{
        BatchError, BatchPlanner, BatchSolve, Completed, Kernel, Lanes, Portable, Solve,
    };
}

pub use buffer::{Instruction, InstructionBuffer, LimitError, MAX_BATCH};
pub use learn::{Hyper, HyperError, LearnError, Learner, Weights, mean_nll};
pub use metrics::{Metrics, measure};
pub use plan::{Bumps, Config, ConfigError, GROUP, Group, PlanError, Planner};
pub use random::{Stream, StreamRng, below, stream_rng};
pub use real::Real;
pub use serve::{Persist, ServeError, Server, Stopped, Volatile};
pub use session::{
    DEFAULT_MAX_STEPS, Replies, Session, Settings, SettingsError, State, StaticSession,
};
pub use snapshot::{Autosave, Damaged, Restored, SlotHolds, Slots, SnapshotError, max_record_len};
pub use teachers::{Fit, Fits, MAX_TEACHERS, Teacher, TeachersError};
pub use trace::{MAX_TRACE, Trace, TraceError};
pub use world::{
    Action, BUILTIN_WORLDS, Colour, Features, FeaturesError, Grid, GridError, MAX_FEATURES,
    MAX_KINDS, NUM_ACTIONS, NUM_FEATURES, ParseError, ParseErrorKind, WORLD_1, WORLD_2, WORLD_3,
};
