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
//! ## The layers
//!
//! Each module is one concept; each uses only the ones above it in this list:
//!
//! ```text
//! world     Colour, Action, Grid<N>: cells, moves clipped at the border, parsing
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
//! serve     Robot: the one serving loop, a link (embedded-io) + a flash -> a taught robot
//! ```
//!
//! One feedback flows one way: frame -> `wire` -> `session` -> `learn` (-> `plan`) ->
//! `session`'s answer and the next proposal -> `snapshot` -> `wire` -> frame.
//!
//! ## A robot in a firmware
//!
//! ```no_run
//! use tutelage_core::{Grid, Hyper, Robot, StaticSession, Stopped, Volatile};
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
//! let mut robot = Robot::new(session, uart(), Volatile);
//! match robot.serve() {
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
#![warn(missing_docs)]

pub mod buffer;
pub mod learn;
pub mod metrics;
pub mod plan;
pub mod random;
pub mod real;
pub mod serve;
pub mod session;
pub mod snapshot;
pub mod teachers;
pub mod trace;
pub mod wire;
pub mod world;

pub use buffer::{Instruction, InstructionBuffer};
pub use learn::{Hyper, HyperError, LearnError, Learner, Weights};
pub use metrics::{Metrics, measure};
pub use plan::{Config, ConfigError, PlanError, Planner};
pub use random::{Stream, StreamRng, stream_rng};
pub use serve::{Persist, Robot, ServeError, Stopped, Volatile};
pub use session::{Session, Settings, SettingsError, State, StaticSession};
pub use snapshot::{Autosave, Restored, Slots, SnapshotError};
pub use teachers::{Fit, Fits, MAX_TEACHERS, Teacher};
pub use trace::{Trace, TraceError};
pub use world::{Action, Colour, Grid, GridError, ParseError};
