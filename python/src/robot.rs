//! The robot link: `tutelage.Robot`, a pendant in Python. It is host-sim's pendant client
//! ([`host_sim::pendant::RobotLink`]: framing, authentication, adaptive retransmission) over
//! the links of `host-sim pendant --link` (`tcp:HOST:PORT`, a serial device path), speaking
//! the protocol of docs/protocol.md; this module only converts arguments and answers, and
//! keeps the robot's current proposal.
//!
//! **Waiting.** Every call releases the GIL while it waits on the link. The link is wrapped
//! in `Watched`, which cuts every read into slices of at most [`SLICE`]: between slices it
//! checks for Python signals (so Ctrl-C raises `KeyboardInterrupt` within a slice, even in the
//! middle of a wait before a retransmission) and for the call's overall deadline (the
//! `timeout` of `tutelage.Robot`), after which the call raises `LinkError`. The client's own
//! timer (RFC 6298, `host_sim::pendant::rto`) still decides when a request is sent again.

use crate::errors::{self, LinkArgumentError, LinkError, WorldError};
use crate::world::{Action, ActionArg, World, WorldArg};
use host_sim::HostGrid;
use host_sim::link::{self as hlink, Link, LinkSpec};
use host_sim::pendant::{Next, PendantError, Request, RobotLink, Said};
use numpy::PyArray1;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyString};
use std::io::{self, ErrorKind, Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};
use tutelage_core::wire::auth::Key;
use tutelage_core::wire::{ErrorCode, FromRobot, MAX_WIRE_CELLS, VERSION, WireFeedback, WireHyper};

/// The longest a read waits before the link checks for signals and the call's deadline.
pub const SLICE: Duration = Duration::from_millis(100);

/// What a call shares with its link while it waits: the call's deadline, and a Python signal
/// (`KeyboardInterrupt`) caught while waiting.
#[derive(Default)]
struct Guard {
    deadline: Mutex<Option<Instant>>,
    interrupt: Mutex<Option<PyErr>>,
    expired: Mutex<bool>,
}

/// A lock that a panic elsewhere does not make unusable (the data are plain values).
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Guard {
    /// A call begins: it may wait until `timeout` from now.
    fn arm(&self, timeout: Duration) {
        *lock(&self.deadline) = Some(Instant::now() + timeout);
        *lock(&self.interrupt) = None;
        *lock(&self.expired) = false;
    }

    fn deadline(&self) -> Option<Instant> {
        *lock(&self.deadline)
    }

    /// Whether Python has a signal to raise (it is kept for the caller).
    fn signalled(&self) -> bool {
        match Python::attach(|py| py.check_signals()) {
            Ok(()) => false,
            Err(e) => {
                *lock(&self.interrupt) = Some(e);
                true
            }
        }
    }
}

/// Why a wait on the link stopped before the client's own timeout.
#[derive(Debug)]
enum Stop {
    /// A Python signal is pending.
    Interrupted,
    /// The call's deadline passed.
    Expired,
}

impl std::fmt::Display for Stop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Stop::Interrupted => "interrupted",
            Stop::Expired => "the call's time is up",
        })
    }
}

impl std::error::Error for Stop {}

/// A link whose reads wait in slices of [`SLICE`], checking between them for signals and for
/// the call's deadline (see the module docs).
struct Watched {
    inner: Box<dyn Link>,
    guard: Arc<Guard>,
    /// The end of the read timeout the client set (`None`: wait without end).
    until: Option<Instant>,
}

impl Read for Watched {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        loop {
            let now = Instant::now();
            let deadline = self.guard.deadline();
            if deadline.is_some_and(|d| now >= d) {
                *lock(&self.guard.expired) = true;
                return Err(io::Error::other(Stop::Expired));
            }
            if self.until.is_some_and(|u| now >= u) {
                return Err(io::Error::from(ErrorKind::TimedOut));
            }
            let end = match (self.until, deadline) {
                (Some(u), Some(d)) => Some(u.min(d)),
                (u, d) => u.or(d),
            };
            let slice = end
                .map_or(SLICE, |e| e.saturating_duration_since(now).min(SLICE))
                .max(Duration::from_millis(1));
            self.inner.set_timeout(Some(slice))?;
            match self.inner.read(buf) {
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted
                    ) =>
                {
                    if self.guard.signalled() {
                        return Err(io::Error::other(Stop::Interrupted));
                    }
                }
                other => return other,
            }
        }
    }
}

impl Write for Watched {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.inner.write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

impl Link for Watched {
    fn set_timeout(&mut self, timeout: Option<Duration>) -> io::Result<()> {
        self.until = timeout.map(|t| Instant::now() + t);
        Ok(())
    }
}

/// Why a call failed, carried out of the GIL-free wait and made a Python exception after it.
enum Failure {
    /// The client's error (a refusal carries the robot's code).
    Pendant(PendantError),
    /// Ctrl-C (or another signal's exception).
    Interrupted(PyErr),
    /// The call's deadline passed while it waited for the answer to `request`.
    Expired {
        request: Request,
        retransmissions: u64,
        rejected: u64,
    },
    /// Anything else, already an exception.
    Py(PyErr),
}

impl From<PyErr> for Failure {
    fn from(e: PyErr) -> Self {
        Failure::Py(e)
    }
}

/// A `LinkError` with `message`.
fn link_error(message: String) -> PyErr {
    LinkError::new_err(message)
}

/// The Python exception of a failure. A refusal's `LinkError` has the attributes `code` (the
/// robot's error code, an int), `code_name` (its name, e.g. `"BadSequence"`) and `seq`.
fn to_py(py: Python<'_>, failure: Failure, timeout: Duration) -> PyErr {
    match failure {
        Failure::Py(e) | Failure::Interrupted(e) => e,
        Failure::Expired {
            request,
            retransmissions,
            rejected,
        } => {
            let mut text = format!(
                "no answer from the robot to {request} within {} s ({retransmissions} \
                 retransmissions)",
                timeout.as_secs_f64()
            );
            if rejected > 0 {
                text.push_str(&format!(
                    "; {rejected} frames from it failed authentication: does it have this \
                     pairing key?"
                ));
            }
            link_error(text)
        }
        Failure::Pendant(e) => {
            let err = link_error(errors::message(&e));
            if let PendantError::Refused { code, seq, .. } = e {
                let value = err.value(py);
                // Setting attributes on a new exception cannot fail; if it did, the message
                // still names the code.
                let _ = value.setattr("code", code as u8);
                let _ = value.setattr("code_name", format!("{code:?}"));
                let _ = value.setattr("seq", seq);
            }
            err
        }
    }
}

/// The open link and what the pendant knows of the robot.
struct Inner {
    link: RobotLink,
    guard: Arc<Guard>,
    /// The robot's world, when known (given, or loaded through this link).
    grid: Option<HostGrid>,
    /// The outstanding proposal.
    proposal: Option<(u32, usize, tutelage_core::Action)>,
    /// The end of the last episode, until `end_episode` returns it.
    ended: Option<EpisodeEnd>,
    /// The weights of the last `Ack`.
    weights: Option<[f32; 5]>,
    /// The last handshake's answer.
    hello: RobotHello,
}

impl Inner {
    /// Runs `f` on the client; a failure that the watched link caused (a signal, the deadline)
    /// is reported as such, with `request` for a deadline.
    fn call<T>(
        &mut self,
        request: Request,
        f: impl FnOnce(&mut RobotLink) -> Result<T, PendantError>,
    ) -> Result<T, Failure> {
        f(&mut self.link).map_err(|e| self.failure(e, request))
    }

    fn failure(&self, e: PendantError, request: Request) -> Failure {
        if let Some(signal) = lock(&self.guard.interrupt).take() {
            return Failure::Interrupted(signal);
        }
        if *lock(&self.guard.expired) {
            return Failure::Expired {
                request,
                retransmissions: self.link.retransmissions,
                rejected: self.link.rejected,
            };
        }
        Failure::Pendant(e)
    }

    fn hello(&mut self) -> Result<RobotHello, Failure> {
        let answer = self.call(Request::Hello { version: VERSION }, RobotLink::hello)?;
        let FromRobot::Hello {
            version,
            max_cells,
            buffer_capacity,
            episodes,
            buffered,
            instruction_nll,
        } = answer
        else {
            return Err(Failure::Pendant(PendantError::Unexpected { answer }));
        };
        self.hello = RobotHello {
            version,
            max_cells,
            buffer_capacity,
            episodes,
            buffered,
            instruction_nll,
            session: self.link.session(),
        };
        Ok(self.hello.clone())
    }

    /// The proposal of `next` (kept as the outstanding one), or `None` for an episode's end
    /// (kept for `end_episode`).
    fn follow(&mut self, next: Next) -> Result<Option<Proposal>, Failure> {
        match next {
            Next::Proposal { seq, state, action } => {
                self.proposal = Some((seq, state, action));
                Ok(Some(self.proposal_of(seq, state, action)?))
            }
            Next::End {
                steps,
                reached_goal,
                goal_success,
                violations,
                instruction_nll,
            } => {
                self.proposal = None;
                self.ended = Some(EpisodeEnd {
                    steps,
                    reached_goal,
                    goal_success,
                    violations,
                    instruction_nll,
                });
                Ok(None)
            }
        }
    }

    fn proposal_of(
        &self,
        seq: u32,
        state: usize,
        action: tutelage_core::Action,
    ) -> Result<Proposal, Failure> {
        let grid = self.grid.as_ref().ok_or_else(no_world)?;
        if state >= grid.len() {
            return Err(Failure::Py(link_error(format!(
                "the robot proposed at state {state}, which is not a cell of the {}x{} world \
                 this pendant knows: is it the robot's?",
                grid.rows(),
                grid.cols()
            ))));
        }
        Ok(Proposal {
            seq,
            state: grid.position(state),
            action: Action::of(action),
        })
    }

    /// Feedback on the outstanding proposal.
    fn feedback(
        &mut self,
        feedback: WireFeedback,
        teacher: u8,
    ) -> Result<Option<Proposal>, Failure> {
        let Some((seq, _, _)) = self.proposal else {
            return Err(Failure::Py(link_error(
                "no proposal to give feedback on: start an episode first".into(),
            )));
        };
        let said = Said { feedback, teacher };
        let request = Request::Feedback {
            seq,
            feedback,
            teacher,
        };
        let (weights, next) = self.call(request, |l| l.feedback(seq, said))?;
        self.weights = Some(weights);
        self.follow(next)
    }
}

fn no_world() -> Failure {
    Failure::Py(LinkArgumentError::new_err(
        "the robot's world is not known to this pendant: pass world= to tutelage.Robot, or \
         load_world() one",
    ))
}

/// What a robot says at the handshake (docs/protocol.md, "Messages": `Hello`).
#[pyclass(module = "tutelage", frozen, get_all, eq, from_py_object)]
#[derive(Clone, Debug, PartialEq)]
pub struct RobotHello {
    /// The robot's protocol version.
    version: u16,
    /// The most cells a world it holds may have.
    max_cells: u16,
    /// The most instructions its buffer holds.
    buffer_capacity: u32,
    /// Episodes it has completed since its last reset.
    episodes: u32,
    /// Instructions in its buffer.
    buffered: u32,
    /// The mean negative log-likelihood of its buffered instructions under its policy (0 for
    /// an empty buffer).
    instruction_nll: f32,
    /// With a pairing key: the authenticated session the handshake opened; else `None`.
    session: Option<u32>,
}

#[pymethods]
impl RobotHello {
    fn __repr__(&self) -> String {
        format!(
            "RobotHello(version={}, max_cells={}, buffer_capacity={}, episodes={}, \
             buffered={}, instruction_nll={}, session={})",
            self.version,
            self.max_cells,
            self.buffer_capacity,
            self.episodes,
            self.buffered,
            self.instruction_nll,
            self.session
                .map_or_else(|| "None".to_string(), |s| s.to_string())
        )
    }
}

/// A robot's proposal: at `state` (a `(row, col)` tuple) it announces `action` (a
/// `tutelage.Action`), the proposal numbered `seq` (numbers go on across episodes). Feedback
/// through `Robot.instruct`, `Robot.score` or `Robot.skip` is on it.
#[pyclass(module = "tutelage", frozen, get_all, eq, from_py_object)]
#[derive(Clone, PartialEq)]
pub struct Proposal {
    /// The proposal's sequence number.
    seq: u32,
    /// The state, `(row, col)`.
    state: (usize, usize),
    /// The action the robot announces (and will take, whatever the feedback).
    action: Action,
}

#[pymethods]
impl Proposal {
    fn __repr__(&self) -> String {
        format!(
            "Proposal(seq={}, state={:?}, action={})",
            self.seq,
            self.state,
            host_sim::teacher::action_name(self.action.core())
        )
    }
}

/// The end of an episode on the robot (docs/protocol.md, `EpisodeEnd`): its `steps`, whether it
/// `reached_goal`, and the robot's `goal_success`, `violations` (the metrics of its policy
/// after the episode, docs/model.md) and `instruction_nll` (of its whole buffer).
#[pyclass(module = "tutelage", frozen, get_all, eq, from_py_object)]
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeEnd {
    /// Steps the episode took.
    steps: u16,
    /// Whether it ended on entering a goal cell (else after `max_steps`).
    reached_goal: bool,
    /// Goal success of the robot's greedy policy, in [0, 1].
    goal_success: f32,
    /// Violations of the robot's greedy policy (prohibited cells entered per start), in
    /// [0, 1].
    violations: f32,
    /// The mean negative log-likelihood of the robot's buffered instructions.
    instruction_nll: f32,
}

#[pymethods]
impl EpisodeEnd {
    fn __repr__(&self) -> String {
        format!(
            "EpisodeEnd(steps={}, reached_goal={}, goal_success={}, violations={}, \
             instruction_nll={})",
            self.steps,
            if self.reached_goal { "True" } else { "False" },
            self.goal_success,
            self.violations,
            self.instruction_nll
        )
    }
}

/// A robot across a link, taught from Python: the pendant of `host-sim pendant`, with its
/// framing, retransmission and authentication, and the protocol of docs/protocol.md.
///
/// `Robot(link, key=None, timeout=30.0, *, world=None, max_wait=5.0, baud=115200)`:
///
/// - `link`: `"tcp:HOST:PORT"` (a `host-sim robot --link listen:...`, QEMU's serial port) or a
///   serial device path (`"/dev/ttyUSB0"`), as `host-sim pendant --link` takes them. Another
///   spec (and `stdio`, `listen:`, which a script cannot use) raises `LinkArgumentError`.
/// - `key`: the pairing key of an authenticated robot: 32 `bytes`, a `str` of 64 hex digits,
///   or an `os.PathLike` path of a key file holding them (`host-sim --key-file`'s format).
///   A bad key raises `LinkArgumentError`.
/// - `timeout`: the longest any one call waits for the robot, in seconds: connecting (a TCP
///   connection is retried until then, as a robot may still be starting), and each request
///   with all its retransmissions. Then the call raises `LinkError`.
/// - `world`: the world the robot holds (a `World` or a spec), if this pendant does not
///   `load_world` one: states are `(row, col)` on it.
/// - `max_wait`: the longest wait for an answer before a request is sent again, in seconds
///   (`host-sim pendant --timeout-ms`); the wait adapts to the measured round trip.
/// - `baud`: the baud rate of a serial device.
///
/// The constructor connects and makes the handshake (`hello`). Every call releases the GIL
/// while it waits, and Ctrl-C interrupts a wait within 0.1 s (`KeyboardInterrupt`; the
/// request may or may not have reached the robot, and repeating it is safe). A robot that is
/// not there, does not answer, or answers what the protocol does not allow raises `LinkError`
/// with the Rust message; a refusal raises `LinkError` whose `code` is the robot's error code
/// (docs/protocol.md, "Error codes"), `code_name` its name and `seq` the sequence number it
/// gave (`code` is `None` on other `LinkError`s). A `host-sim robot` serves one pendant at a
/// time: while it serves another, the constructor raises `LinkError` ("the robot is teaching
/// another pendant ..."), and it drops a connection silent for its `--idle-timeout` (600 s by
/// default). Use it as a context manager to close it.
#[pyclass(module = "tutelage")]
pub struct Robot {
    inner: Mutex<Option<Inner>>,
    spec: String,
    timeout: Duration,
}

/// A positive, finite number of seconds, or a `LinkArgumentError` naming `name`.
fn seconds(name: &str, value: f64) -> PyResult<Duration> {
    if value.is_finite() && value > 0.0 {
        Duration::try_from_secs_f64(value)
            .map_err(|e| LinkArgumentError::new_err(format!("{name} = {value} s: {e}")))
    } else {
        Err(LinkArgumentError::new_err(format!(
            "{name} is a positive number of seconds, not {value}"
        )))
    }
}

/// The pairing key of a `key` argument.
fn key_of(ob: &Bound<'_, PyAny>) -> PyResult<Key> {
    let bad = |what: String| LinkArgumentError::new_err(format!("not a pairing key: {what}"));
    if let Ok(bytes) = ob.cast::<PyBytes>() {
        let raw: [u8; tutelage_core::wire::auth::KEY_LEN] =
            bytes.as_bytes().try_into().map_err(|_| {
                bad(format!(
                    "a key of bytes has 32 of them, this one {}",
                    bytes.as_bytes().len()
                ))
            })?;
        return Ok(Key::new(raw));
    }
    if ob.cast::<PyString>().is_ok() {
        let text: String = ob.extract()?;
        return Key::from_hex(text.trim()).map_err(|e| bad(errors::message(&e)));
    }
    let os = ob.py().import("os")?;
    let Ok(path) = os.call_method1("fspath", (ob,)) else {
        return Err(PyTypeError::new_err(format!(
            "a key is bytes, a str of 64 hex digits or a key file's path, not {}",
            ob.get_type().name()?
        )));
    };
    let path: std::path::PathBuf = path.extract()?;
    let text = std::fs::read_to_string(&path).map_err(|e| {
        LinkArgumentError::new_err(format!("cannot read the key file {}: {e}", path.display()))
    })?;
    Key::from_hex(text.trim()).map_err(|e| {
        LinkArgumentError::new_err(format!(
            "{}: not a pairing key: {}",
            path.display(),
            errors::message(&e)
        ))
    })
}

/// Opens `spec` before `guard`'s deadline: a TCP connection is tried again every 0.1 s until
/// then (checking for signals); a serial device is opened once.
fn open(spec: &LinkSpec, baud: u32, guard: &Guard) -> Result<Box<dyn Link>, Failure> {
    let unreachable = |e| Failure::Pendant(PendantError::Unreachable(e));
    match spec {
        LinkSpec::Tcp(addr) => {
            let addrs: Vec<_> = match addr.to_socket_addrs() {
                Ok(a) => a.collect(),
                Err(source) => {
                    return Err(unreachable(hlink::LinkError::BadAddress {
                        addr: addr.clone(),
                        source,
                    }));
                }
            };
            let deadline = guard.deadline().unwrap_or_else(Instant::now);
            loop {
                let mut last = io::Error::from(ErrorKind::AddrNotAvailable);
                for a in &addrs {
                    let left = deadline.saturating_duration_since(Instant::now());
                    let wait = left.clamp(Duration::from_millis(1), Duration::from_secs(1));
                    match TcpStream::connect_timeout(a, wait) {
                        Ok(stream) => {
                            stream
                                .set_nodelay(true)
                                .map_err(|e| unreachable(hlink::LinkError::Setup(e)))?;
                            return Ok(Box::new(stream));
                        }
                        Err(e) => last = e,
                    }
                }
                if guard.signalled() {
                    let e = lock(&guard.interrupt).take();
                    return Err(e.map_or_else(
                        || Failure::Py(link_error("interrupted".into())),
                        Failure::Interrupted,
                    ));
                }
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    return Err(unreachable(hlink::LinkError::Connect {
                        addr: addr.clone(),
                        source: last,
                    }));
                }
                std::thread::sleep(left.min(SLICE));
            }
        }
        LinkSpec::Serial(_) => hlink::open(spec, baud).map_err(unreachable),
        LinkSpec::Stdio | LinkSpec::Listen(_) => Err(Failure::Py(LinkArgumentError::new_err(
            format!("a Robot connects to tcp:HOST:PORT or a serial device path, not {spec}"),
        ))),
    }
}

impl Robot {
    /// Runs `f` on the open link without the GIL, with this call's deadline armed.
    fn with<T: Send>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut Inner) -> Result<T, Failure> + Send,
    ) -> PyResult<T> {
        let timeout = self.timeout;
        let result = py.detach(|| {
            let mut inner = lock(&self.inner);
            let Some(inner) = inner.as_mut() else {
                return Err(Failure::Py(link_error(format!(
                    "the link to the robot at {} is closed",
                    self.spec
                ))));
            };
            inner.guard.arm(timeout);
            f(inner)
        });
        result.map_err(|e| to_py(py, e, timeout))
    }

    /// `f` of the link's state, read without the GIL: a call of another thread may hold the
    /// state while its wait takes the GIL to check for signals.
    fn peek<T: Send>(&self, py: Python<'_>, f: impl FnOnce(Option<&Inner>) -> T + Send) -> T {
        py.detach(|| f(lock(&self.inner).as_ref()))
    }
}

/// One setting of `set_settings`, if given.
fn set<T>(slot: &mut T, value: Option<T>) {
    if let Some(v) = value {
        *slot = v;
    }
}

#[pymethods]
impl Robot {
    #[new]
    #[pyo3(signature = (link, key = None, timeout = 30.0, *, world = None, max_wait = 5.0,
        baud = 115_200))]
    fn new(
        py: Python<'_>,
        link: &str,
        key: Option<&Bound<'_, PyAny>>,
        timeout: f64,
        world: Option<WorldArg>,
        max_wait: f64,
        baud: u32,
    ) -> PyResult<Self> {
        let spec: LinkSpec = link
            .parse()
            .map_err(|e: hlink::LinkError| LinkArgumentError::new_err(errors::message(&e)))?;
        let key = key.map(key_of).transpose()?;
        let timeout = seconds("timeout", timeout)?;
        let max_wait = seconds("max_wait", max_wait)?.min(timeout);
        let guard = Arc::new(Guard::default());
        let opened = py.detach(|| {
            guard.arm(timeout);
            let raw = open(&spec, baud, &guard)?;
            let watched = Box::new(Watched {
                inner: raw,
                guard: guard.clone(),
                until: None,
            });
            // The call's deadline ends the retransmissions, not a count of them.
            let client = RobotLink::new(watched, max_wait, u32::MAX - 1);
            let client = match key {
                Some(key) => client.with_key(key),
                None => client,
            };
            let mut inner = Inner {
                link: client,
                guard: guard.clone(),
                grid: world.map(|w| w.0),
                proposal: None,
                ended: None,
                weights: None,
                hello: RobotHello {
                    version: 0,
                    max_cells: 0,
                    buffer_capacity: 0,
                    episodes: 0,
                    buffered: 0,
                    instruction_nll: 0.0,
                    session: None,
                },
            };
            inner.hello()?;
            Ok(inner)
        });
        let inner = opened.map_err(|e| to_py(py, e, timeout))?;
        Ok(Robot {
            inner: Mutex::new(Some(inner)),
            spec: spec.to_string(),
            timeout,
        })
    }

    /// The handshake again (with a key: a new authenticated session): what the robot says
    /// now, as a `RobotHello` (version, max cells, buffer capacity, episodes, buffered
    /// instructions, instruction NLL, session).
    fn hello(&self, py: Python<'_>) -> PyResult<RobotHello> {
        self.with(py, Inner::hello)
    }

    /// The answer to the last handshake (the constructor's, or the last `hello()`), without
    /// asking the robot.
    #[getter]
    fn greeting(&self, py: Python<'_>) -> PyResult<RobotHello> {
        self.peek(py, |i| i.map(|i| i.hello.clone()))
            .ok_or_else(|| link_error(format!("the link to the robot at {} is closed", self.spec)))
    }

    /// Makes the robot forget what it learnt (between episodes): weights 0, an empty buffer,
    /// episodes 0, its learner's stream seeded with `seed` as `tutelage.Learner(seed=seed)`'s
    /// is (docs/protocol.md, "Seeds"). The world and settings are kept.
    fn reset(&self, py: Python<'_>, seed: u64) -> PyResult<()> {
        self.with(py, |i| {
            i.call(Request::Reset { seed }, |l| l.reset(seed))?;
            i.proposal = None;
            i.ended = None;
            Ok(())
        })
    }

    /// Gives the robot `world` (a `World` or a spec; between episodes): its buffer is cleared
    /// and states are `(row, col)` on this world from now on. A world of more than 256 cells
    /// (the wire's limit) or more than the robot's `max_cells` raises `WorldError`.
    fn load_world(&self, py: Python<'_>, world: WorldArg) -> PyResult<()> {
        let grid = world.0;
        let (rows, cols) = (grid.rows(), grid.cols());
        let too_large = || {
            WorldError::new_err(format!(
                "a world of {rows} x {cols} cells is too large for the wire (at most 255 rows \
                 and columns, {MAX_WIRE_CELLS} cells)"
            ))
        };
        let (Ok(r), Ok(c)) = (u8::try_from(rows), u8::try_from(cols)) else {
            return Err(too_large());
        };
        if grid.len() > MAX_WIRE_CELLS {
            return Err(too_large());
        }
        let cells: Vec<u8> = grid.kinds().to_vec();
        self.with(py, move |i| {
            let max = usize::from(i.hello.max_cells);
            if grid.len() > max {
                return Err(Failure::Py(WorldError::new_err(format!(
                    "the robot holds at most {max} cells; the world has {}",
                    grid.len()
                ))));
            }
            i.call(Request::LoadWorld { rows: r, cols: c }, |l| {
                l.load_world(r, c, &cells)
            })?;
            i.grid = Some(grid);
            i.proposal = None;
            Ok(())
        })
    }

    /// The world this pendant takes the robot's states on (`None` if not known).
    #[getter]
    fn world(&self, py: Python<'_>) -> Option<World> {
        self.peek(py, |i| i.and_then(|i| i.grid))
            .map(|grid| World { grid })
    }

    /// The robot's settings (GetHyper) as a dict: `gamma`, `beta`, `horizon`, `alpha`,
    /// `gradient_steps`, `batch`, `buffer_limit`, `max_steps` (steps per episode) and
    /// `teachers` (how many it tells apart).
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let h = self.with(py, |i| i.call(Request::GetHyper, RobotLink::hyper))?;
        hyper_dict(py, &h)
    }

    /// Changes the named settings (between episodes; the others keep the robot's values) and
    /// returns them all as `settings()` does. The robot checks them (docs/protocol.md,
    /// `SetHyper`): out of range raises `LinkError` with its code (`BadHyper`,
    /// `BufferLimit`, `ValuesOverflow`).
    #[pyo3(signature = (*, gamma = None, beta = None, horizon = None, alpha = None,
        gradient_steps = None, batch = None, buffer_limit = None, max_steps = None,
        teachers = None))]
    #[allow(clippy::too_many_arguments)]
    fn set_settings<'py>(
        &self,
        py: Python<'py>,
        gamma: Option<f32>,
        beta: Option<f32>,
        horizon: Option<u16>,
        alpha: Option<f32>,
        gradient_steps: Option<u16>,
        batch: Option<u16>,
        buffer_limit: Option<u32>,
        max_steps: Option<u16>,
        teachers: Option<u8>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let h = self.with(py, |i| {
            let mut h = i.call(Request::GetHyper, RobotLink::hyper)?;
            set(&mut h.gamma, gamma);
            set(&mut h.beta, beta);
            set(&mut h.horizon, horizon);
            set(&mut h.alpha, alpha);
            set(&mut h.gradient_steps, gradient_steps);
            set(&mut h.batch, batch);
            set(&mut h.buffer_limit, buffer_limit);
            set(&mut h.max_steps, max_steps);
            set(&mut h.teachers, teachers);
            i.call(Request::SetHyper(h), |l| l.set_hyper(h))?;
            Ok(h)
        })?;
        hyper_dict(py, &h)
    }

    /// Starts an episode at `start` (a `(row, col)` tuple on the robot's world; between
    /// episodes) and returns the robot's first `Proposal`. A state off the world raises
    /// `WorldError`; an episode that another pendant left running on the robot is first
    /// played out without feedback (as `host-sim pendant` does). An episode of this pendant's
    /// that is still running raises `LinkError`: finish it, or `end_episode()`.
    fn start_episode(&self, py: Python<'_>, start: (i64, i64)) -> PyResult<Proposal> {
        self.with(py, |i| {
            let grid = i.grid.ok_or_else(no_world)?;
            let s = crate::world::state(&grid, start)?;
            if i.proposal.is_some() {
                return Err(Failure::Py(link_error(
                    "an episode is running: give feedback to its end, or end_episode(), \
                     before starting another"
                        .into(),
                )));
            }
            let request = Request::StartEpisode {
                start: u16::try_from(s).unwrap_or(u16::MAX),
            };
            let first = match i.call(request, |l| l.start_episode(s)) {
                Err(Failure::Pendant(PendantError::Refused {
                    code: ErrorCode::EpisodeRunning,
                    ..
                })) => {
                    i.call(request, RobotLink::end_abandoned_episode)?;
                    i.call(request, |l| l.start_episode(s))?
                }
                other => other?,
            };
            i.ended = None;
            i.follow(first)?.ok_or_else(|| {
                Failure::Py(link_error(
                    "the robot ended the episode at its start".into(),
                ))
            })
        })
    }

    /// The outstanding proposal (`None` between episodes).
    #[getter]
    fn proposal(&self, py: Python<'_>) -> PyResult<Option<Proposal>> {
        self.peek(py, |i| match i.and_then(|i| i.proposal.map(|p| (i, p))) {
            None => Ok(None),
            Some((i, (seq, state, action))) => i.proposal_of(seq, state, action).map(Some),
        })
        .map_err(|e| match e {
            Failure::Py(e) => e,
            _ => link_error("the proposal is not on the known world".into()),
        })
    }

    /// "Do `action` instead" (an `Action` or its name) on the outstanding proposal, from
    /// teacher `teacher`: the robot buffers it, updates its weights, then takes the action it
    /// announced. Returns the next `Proposal`, or `None` when the step ended the episode
    /// (`end_episode()` then gives its end). Without a proposal: `LinkError`.
    #[pyo3(signature = (action, teacher = 0))]
    fn instruct(
        &self,
        py: Python<'_>,
        action: ActionArg,
        teacher: u8,
    ) -> PyResult<Option<Proposal>> {
        let a = action.0.index() as u8;
        self.with(py, |i| i.feedback(WireFeedback::Instruction(a), teacher))
    }

    /// A score on the outstanding proposal (> 0 good, < 0 bad), from teacher `teacher`: the
    /// robot takes the evaluative update. Returns as `instruct` does. A non-finite score is
    /// refused by the robot (`LinkError`, code `NonFiniteScore`).
    #[pyo3(signature = (value, teacher = 0))]
    fn score(&self, py: Python<'_>, value: f32, teacher: u8) -> PyResult<Option<Proposal>> {
        self.with(py, |i| i.feedback(WireFeedback::Score(value), teacher))
    }

    /// No feedback on the outstanding proposal: the robot just takes its step. Returns as
    /// `instruct` does.
    #[pyo3(signature = (teacher = 0))]
    fn skip(&self, py: Python<'_>, teacher: u8) -> PyResult<Option<Proposal>> {
        self.with(py, |i| i.feedback(WireFeedback::Nothing, teacher))
    }

    /// Ends this pendant's episode and returns its `EpisodeEnd`: if it is still running, the
    /// robot first plays it out without feedback (learning nothing from those steps). Raises
    /// `LinkError` if no episode was started since the last `end_episode()`.
    fn end_episode(&self, py: Python<'_>) -> PyResult<EpisodeEnd> {
        self.with(py, |i| {
            while let Some((seq, _, _)) = i.proposal {
                let request = Request::Feedback {
                    seq,
                    feedback: WireFeedback::Nothing,
                    teacher: 0,
                };
                let (weights, next) = i.call(request, |l| l.feedback(seq, Said::NOTHING))?;
                i.weights = Some(weights);
                i.follow(next)?;
            }
            i.ended.take().ok_or_else(|| {
                Failure::Py(link_error(
                    "no episode to end: start_episode() first".into(),
                ))
            })
        })
    }

    /// The weights (white, blue, orange, yellow, green) the robot's last acknowledgement
    /// carried, after the last feedback, as a float32 numpy array; `None` before any.
    #[getter]
    fn last_weights<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f32>>> {
        let w = self.peek(py, |i| i.and_then(|i| i.weights))?;
        Some(PyArray1::from_slice(py, &w))
    }

    /// Asks the robot for its weights (GetWeights): a float32 numpy array.
    fn weights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let w = self.with(py, |i| i.call(Request::GetWeights, RobotLink::weights))?;
        Ok(PyArray1::from_slice(py, &w))
    }

    /// Teacher `teacher`'s fit (GetFit): `(teachers, weights)`, how many teachers the robot
    /// tells apart and that teacher's weights (with one teacher, teacher 0's fit is the joint
    /// weights). A teacher it does not tell apart: `LinkError` with code `BadTeacher`.
    fn fit<'py>(&self, py: Python<'py>, teacher: u8) -> PyResult<(u8, Bound<'py, PyArray1<f32>>)> {
        let (n, w) = self.with(py, |i| {
            i.call(Request::GetFit { teacher }, |l| l.fit(teacher))
        })?;
        Ok((n, PyArray1::from_slice(py, &w)))
    }

    /// Tells the robot to stop serving (`Shutdown`: a `host-sim robot` exits, a firmware
    /// exits with code 0), then closes the link.
    fn shutdown(&self, py: Python<'_>) -> PyResult<()> {
        self.with(py, |i| i.call(Request::Shutdown, RobotLink::shutdown))?;
        self.close(py);
        Ok(())
    }

    /// Closes the link (the robot keeps what it learnt and waits for the next pendant). Calls
    /// after it raise `LinkError`; closing again does nothing.
    fn close(&self, py: Python<'_>) {
        let inner = py.detach(|| lock(&self.inner).take());
        drop(inner);
    }

    /// Whether the link is closed.
    #[getter]
    fn closed(&self, py: Python<'_>) -> bool {
        self.peek(py, |i| i.is_none())
    }

    /// The link, as given.
    #[getter]
    fn link(&self) -> String {
        self.spec.clone()
    }

    /// The longest one call waits, in seconds.
    #[getter]
    fn timeout(&self) -> f64 {
        self.timeout.as_secs_f64()
    }

    /// Requests sent again so far (after a timeout, or when the robot could not read one).
    #[getter]
    fn retransmissions(&self, py: Python<'_>) -> u64 {
        self.peek(py, |i| i.map_or(0, |i| i.link.retransmissions))
    }

    /// Error answers the link caused so far: the robot's word that it could not read a frame,
    /// and late or repeated copies of an earlier refusal. A refusal that answers a request
    /// raises `LinkError` and is not counted.
    #[getter]
    fn errors(&self, py: Python<'_>) -> u64 {
        self.peek(py, |i| i.map_or(0, |i| i.link.errors))
    }

    /// Frames from the robot that failed authentication so far.
    #[getter]
    fn rejected(&self, py: Python<'_>) -> u64 {
        self.peek(py, |i| i.map_or(0, |i| i.link.rejected))
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    #[pyo3(signature = (*_exc))]
    fn __exit__(&self, py: Python<'_>, _exc: &Bound<'_, pyo3::types::PyTuple>) -> bool {
        self.close(py);
        false
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "<tutelage.Robot at {}{}>",
            self.spec,
            if self.closed(py) { ", closed" } else { "" }
        )
    }
}

/// A robot's settings as a dict.
fn hyper_dict<'py>(py: Python<'py>, h: &WireHyper) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("gamma", h.gamma)?;
    d.set_item("beta", h.beta)?;
    d.set_item("horizon", h.horizon)?;
    d.set_item("alpha", h.alpha)?;
    d.set_item("gradient_steps", h.gradient_steps)?;
    d.set_item("batch", h.batch)?;
    d.set_item("buffer_limit", h.buffer_limit)?;
    d.set_item("max_steps", h.max_steps)?;
    d.set_item("teachers", h.teachers)?;
    Ok(d)
}

/// Adds the classes to the module, and the `LinkError` attributes of a refusal (`None` on
/// the class: on every other `LinkError`).
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Robot>()?;
    m.add_class::<RobotHello>()?;
    m.add_class::<Proposal>()?;
    m.add_class::<EpisodeEnd>()?;
    let py = m.py();
    let link_error = py.get_type::<LinkError>();
    for name in ["code", "code_name", "seq"] {
        link_error.setattr(name, py.None())?;
    }
    Ok(())
}
