//! [`RemoteAgent`]: a robot across a link as the learner of a run.
//!
//! - **Continue or start over.** A robot that holds teaching (completed episodes, buffered
//!   instructions or weights) is continued from where it is by default: the run adopts its
//!   weights and goes on teaching. Before anything is taught, everything the run depends on
//!   must be what the robot was taught with: its world (`GetWorld`: size and digest of the
//!   cells), its hyper-parameters, buffer limit and episode length (`GetHyper`), and the number
//!   of teachers it tells apart; otherwise [`PendantError::OtherRun`] names every difference and
//!   nothing is sent that changes the robot. The seed is not compared (a robot does not keep
//!   it): a continued robot's learner goes on with the random stream its last `Reset` seeded,
//!   and the run's seed draws only the pendant's start cells and teacher noise. Only
//!   [`Start::Reset`] erases the robot (`Reset`, world, settings), which is also what a run
//!   that must equal `train` bit for bit uses. A new robot is set up the same way in both
//!   cases: there is nothing to erase.
//! - **The mirror.** The pendant solves the weights of every acknowledgement with the same code
//!   and hyper-parameters, so policy-dependent teachers and the metrics see exactly the robot's
//!   policy; at every episode's end the robot's own metrics must equal the mirror's, bit for
//!   bit. The policy is mirrored because a teacher reads it at every step and the robot cannot
//!   send it (a policy is 5 numbers a cell; a frame holds 272 bytes); the weights it is solved
//!   from come in every `Ack`.
//! - **What the robot reports.** The instruction NLL is the robot's own: it comes with every
//!   `EpisodeEnd` (and the handshake), computed over every instruction the robot holds, those of
//!   earlier pendants included, with the function a learner in this process uses. The pendant
//!   keeps no copy of the buffer; it counts the instructions, to check what a restarted robot
//!   restored.
//! - **What a robot cannot do.** Following instructions and eligibility traces have no setting
//!   in the protocol: [`RemoteAgent::connect`] refuses such options
//!   ([`PendantError::Unsupported`]) before it sends anything, rather than run another
//!   experiment than the one asked for.
//! - **A robot that restarts.** With [`RemoteAgent::with_reconnect`], a robot that goes away
//!   (the link closes, or no answer comes) is waited for: the pendant reopens the link with
//!   backoff, checks that the robot restored exactly what it had acknowledged at the last
//!   episode's end, teaches the interrupted episode again with the very same feedback (the
//!   robot answers with the very same weights, which is checked), and the run goes on as if
//!   nothing happened. A robot that did not restart (the link alone failed, or the robot
//!   dropped a pendant that stayed silent too long) still runs the episode where the pendant
//!   left it: the pendant sees so (the robot's outstanding proposal is its own) and goes on
//!   without re-teaching anything. With [`RemoteAgent::with_log`], each of these steps is said
//!   in a line: that the robot was lost, each attempt's outcome, and what was taught again.

use super::client::RobotLink;
use super::{Next, PendantError, Unsupported};
use crate::kernel::HostKernel;
use crate::run::{Agent, RunOptions};
use crate::teacher::Feedback;
use crate::{CELLS, HostGrid};
use std::time::{Duration, Instant};
use tutelage_core::wire::{ErrorCode, FromRobot, WireFeedback, WireHyper};
use tutelage_core::{Action, Planner, Settings, Teacher, Trace, Weights, measure};

/// What to do with what a robot already holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// Go on from the robot's episodes, buffered instructions and weights, if it was taught
    /// the run's world and settings by as many teachers as the run has (`Teach::teachers`);
    /// otherwise [`PendantError::OtherRun`], before anything is taught.
    Continue {
        /// The run's teachers.
        teachers: usize,
    },
    /// Erase them: `Reset` with the run's seed, then the run's world and settings.
    Reset,
}

/// Something a continued robot was taught with that differs from the run's.
#[derive(Clone, Debug, PartialEq)]
pub enum Difference {
    /// Another world.
    World {
        /// The robot's.
        robot: WorldId,
        /// The run's.
        run: WorldId,
    },
    /// Another value of a setting.
    Setting {
        /// The setting, as `RunOptions` names it (`gamma`, `beta`, `horizon`, `alpha`,
        /// `gradient_steps`, `batch`, `buffer`, `max_steps`).
        name: &'static str,
        /// The robot's value.
        robot: String,
        /// The run's.
        run: String,
    },
    /// Another number of teachers told apart.
    Teachers {
        /// The robot's.
        robot: u8,
        /// The run's.
        run: usize,
    },
}

/// A world as the wire names it: size and digest of its cells, and the built-in world it is,
/// if it is one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WorldId {
    /// Rows.
    pub rows: u16,
    /// Columns.
    pub cols: u16,
    /// [`tutelage_core::wire::world_crc`] of its cells.
    pub crc: u32,
    /// `n` of `builtin:n`, if it is that world.
    pub builtin: Option<usize>,
}

impl WorldId {
    /// The world of `rows` x `cols` cells whose digest is `crc`.
    pub fn new(rows: u16, cols: u16, crc: u32) -> Self {
        let builtin = (1..)
            .map_while(HostGrid::builtin)
            .position(|g| {
                (g.rows(), g.cols(), grid_crc(&g)) == (usize::from(rows), usize::from(cols), crc)
            })
            .map(|i| i + 1);
        WorldId {
            rows,
            cols,
            crc,
            builtin,
        }
    }

    /// The id of `grid`.
    pub fn of(grid: &HostGrid) -> Self {
        Self::new(
            u16::try_from(grid.rows()).unwrap_or(u16::MAX),
            u16::try_from(grid.cols()).unwrap_or(u16::MAX),
            grid_crc(grid),
        )
    }
}

impl std::fmt::Display for WorldId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.builtin {
            Some(n) => write!(f, "builtin:{n} ({} x {})", self.rows, self.cols),
            None => write!(
                f,
                "a world of {} x {} cells (digest {:08x})",
                self.rows, self.cols, self.crc
            ),
        }
    }
}

impl std::fmt::Display for Difference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Difference::World { robot, run } => {
                write!(f, "world {robot}, where this run's is {run}")
            }
            Difference::Setting { name, robot, run } => {
                write!(f, "{name} {robot}, where this run's is {run}")
            }
            Difference::Teachers { robot, run } => {
                write!(f, "{robot} teachers told apart, where this run has {run}")
            }
        }
    }
}

/// The digest of `grid`'s cells, as the robot computes it.
fn grid_crc(grid: &HostGrid) -> u32 {
    tutelage_core::wire::world_crc(grid.kinds().iter().copied())
}

/// What differs between the robot's settings `robot` and world `world` and the run's
/// (`run`, `grid`, `teachers`).
fn differences(
    robot: &WireHyper,
    world: WorldId,
    run: &WireHyper,
    grid: &HostGrid,
    teachers: usize,
) -> Vec<Difference> {
    let mut found = Vec::new();
    let ours = WorldId::of(grid);
    if (world.rows, world.cols, world.crc) != (ours.rows, ours.cols, ours.crc) {
        found.push(Difference::World {
            robot: world,
            run: ours,
        });
    }
    let float = |name, a: f32, b: f32| {
        (a.to_bits() != b.to_bits()).then(|| Difference::Setting {
            name,
            robot: a.to_string(),
            run: b.to_string(),
        })
    };
    let int = |name, a: u32, b: u32| {
        (a != b).then(|| Difference::Setting {
            name,
            robot: a.to_string(),
            run: b.to_string(),
        })
    };
    found.extend(
        [
            float("gamma", robot.gamma, run.gamma),
            float("beta", robot.beta, run.beta),
            int("horizon", robot.horizon.into(), run.horizon.into()),
            float("alpha", robot.alpha, run.alpha),
            int(
                "gradient_steps",
                robot.gradient_steps.into(),
                run.gradient_steps.into(),
            ),
            int("batch", robot.batch.into(), run.batch.into()),
            int("buffer", robot.buffer_limit, run.buffer_limit),
            int("max_steps", robot.max_steps.into(), run.max_steps.into()),
        ]
        .into_iter()
        .flatten(),
    );
    if usize::from(robot.teachers) != teachers {
        found.push(Difference::Teachers {
            robot: robot.teachers,
            run: teachers,
        });
    }
    found
}

/// What the robot held when the pendant connected, and what became of it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Connected {
    /// Episodes the robot had completed.
    pub episodes: u32,
    /// Instructions in its buffer.
    pub buffered: u32,
    /// Whether its weights were not all zero.
    pub taught_weights: bool,
    /// What the pendant did: continued from it, or set the robot up anew (a new robot, or
    /// [`Start::Reset`]).
    pub continued: bool,
}

impl Connected {
    /// Whether the robot held anything a reset erases.
    pub fn held_teaching(&self) -> bool {
        self.episodes > 0 || self.buffered > 0 || self.taught_weights
    }
}

/// How to reach a robot again after it went away: a function that opens a new link to it
/// (with the same key), and how long to keep trying.
pub struct Reconnect {
    /// Opens a new client of the robot.
    pub open: Box<dyn FnMut() -> Result<RobotLink, PendantError> + Send>,
    /// Give up after this long without a robot.
    pub within: Duration,
}

/// Where [`RemoteAgent::with_log`] sends its lines.
type Log = Box<dyn FnMut(&str) + Send>;

/// The episode being taught, as the robot acknowledged it: what a restarted robot must be
/// taught again.
#[derive(Clone, Debug)]
struct Journal {
    start: usize,
    /// The robot's first proposal.
    first: Next,
    /// Weights and buffered instructions at the episode's start.
    weights: Weights,
    buffered: u32,
    /// Each feedback given (and by whom), with the weights and what followed as the robot
    /// answered.
    steps: Vec<(Said, [u32; 5], Next)>,
}

/// One feedback as sent: what, and which teacher said it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Said {
    /// The feedback.
    pub feedback: WireFeedback,
    /// The teacher's id (0 with one teacher).
    pub teacher: u8,
}

impl From<WireFeedback> for Said {
    /// The first teacher's feedback.
    fn from(feedback: WireFeedback) -> Self {
        Said {
            feedback,
            teacher: 0,
        }
    }
}

impl Said {
    /// No feedback (teacher 0, whom every robot hears).
    pub const NOTHING: Said = Said {
        feedback: WireFeedback::Nothing,
        teacher: 0,
    };
}

/// A robot across a link as the learner of a run ([`crate::run::Agent`]).
pub struct RemoteAgent {
    robot: RobotLink,
    grid: HostGrid,
    config: tutelage_core::Config,
    mirror: Box<Planner<f32, CELLS>>,
    /// How many instructions the robot holds: those it had, and this pendant's, at most the
    /// limit.
    buffered: u32,
    /// The robot's instruction NLL, as it reported it at the handshake or the last episode's
    /// end.
    nll: f32,
    limit: u32,
    weights: Weights,
    next: Option<Next>,
    /// Episodes the robot has completed (those it had and this run's).
    episodes: u32,
    journal: Option<Journal>,
    reconnect: Option<Reconnect>,
    /// Where the lines about a lost robot go ([`RemoteAgent::with_log`]).
    log: Option<Log>,
    /// Times the robot went away and the run went on with it.
    pub reconnections: u32,
}

impl RemoteAgent {
    /// Whether a robot can run `opts` as they are: not if they follow instructions or set an
    /// eligibility trace, which the protocol cannot carry ([`PendantError::Unsupported`]), nor
    /// if they prepopulate ([`PendantError::PrepopulateUnavailable`]) or ask for episodes
    /// longer than the wire carries ([`PendantError::MaxSteps`]).
    /// [`RemoteAgent::connect`] checks it first; a caller may check before it opens a link.
    pub fn supports(opts: &RunOptions) -> Result<(), PendantError> {
        if opts.follow_instructions {
            return Err(PendantError::Unsupported(Unsupported::FollowInstructions));
        }
        if opts.trace != Trace::OFF {
            return Err(PendantError::Unsupported(Unsupported::Trace));
        }
        if !opts.grid.features().is_colours() {
            return Err(PendantError::Unsupported(Unsupported::DeclaredWorld));
        }
        if opts.prepopulate {
            return Err(PendantError::PrepopulateUnavailable);
        }
        if u16::try_from(opts.max_steps).is_err() {
            return Err(PendantError::MaxSteps {
                max_steps: opts.max_steps,
            });
        }
        Ok(())
    }

    /// Greets the robot and sets it up for `opts`: a new robot, or with [`Start::Reset`] any
    /// robot, is reset with the run's seed and given the world, the hyper-parameters, the buffer
    /// limit and the episode length; a robot that holds teaching is continued from it
    /// ([`Start::Continue`]), which needs its world, settings and teachers to be the run's
    /// ([`PendantError::OtherRun`] otherwise, the robot unchanged). Options a robot cannot run
    /// are refused before anything is sent ([`RemoteAgent::supports`]).
    pub fn connect(
        mut robot: RobotLink,
        opts: &RunOptions,
        start: Start,
    ) -> Result<(Self, Connected), PendantError> {
        Self::supports(opts)?;
        let hello = robot.hello()?;
        let FromRobot::Hello {
            max_cells,
            buffer_capacity,
            episodes,
            buffered,
            instruction_nll,
            ..
        } = hello
        else {
            return Err(PendantError::Unexpected { answer: hello });
        };
        let grid = opts.grid;
        if grid.len() > usize::from(max_cells) {
            return Err(PendantError::RobotTooSmall {
                max_cells,
                cells: grid.len(),
            });
        }
        let too_small = PendantError::RobotBufferTooSmall {
            capacity: buffer_capacity,
            buffer: opts.buffer,
        };
        let limit = match u32::try_from(opts.buffer) {
            Ok(limit) if limit <= buffer_capacity => limit,
            _ => return Err(too_small),
        };
        opts.check()?;
        let max_steps = u16::try_from(opts.max_steps).map_err(|_| PendantError::MaxSteps {
            max_steps: opts.max_steps,
        })?;
        let settings =
            Settings::new(opts.hyper, limit, max_steps).map_err(PendantError::Settings)?;
        let wanted = WireHyper::from(settings);
        let too_large = PendantError::WorldTooLarge {
            rows: grid.rows(),
            cols: grid.cols(),
        };
        let (Ok(rows), Ok(cols)) = (u8::try_from(grid.rows()), u8::try_from(grid.cols())) else {
            return Err(too_large);
        };
        let held = robot.weights()?;
        let mut found = Connected {
            episodes,
            buffered,
            taught_weights: held.iter().any(|w| w.to_bits() != 0),
            continued: false,
        };
        let (weights, episodes, buffered, nll) = match start {
            Start::Continue { teachers } if found.held_teaching() => {
                let theirs = robot.hyper()?;
                let (rows, cols, crc) = robot.world()?;
                let differences = differences(
                    &theirs,
                    WorldId::new(rows, cols, crc),
                    &wanted,
                    &grid,
                    teachers,
                );
                if !differences.is_empty() {
                    return Err(PendantError::OtherRun {
                        episodes,
                        buffered,
                        differences,
                    });
                }
                found.continued = true;
                (held, episodes, buffered, instruction_nll)
            }
            _ => {
                robot.end_abandoned_episode()?;
                robot.reset(opts.seed)?;
                let cells: Vec<u8> = grid.kinds().to_vec();
                robot.load_world(rows, cols, &cells)?;
                robot.set_hyper(wanted)?;
                // An empty buffer's NLL.
                ([0.0; 5], 0, 0, 0.0)
            }
        };
        let config = *opts.hyper.plan();
        let mut mirror = Box::new(Planner::new());
        mirror
            .solve_by(HostKernel::PROCESS, &grid, &crate::widen(&weights), &config)
            .map_err(PendantError::Mirror)?;
        let agent = RemoteAgent {
            robot,
            grid,
            config,
            mirror,
            buffered,
            nll,
            limit,
            weights,
            next: None,
            episodes,
            journal: None,
            reconnect: None,
            log: None,
            reconnections: 0,
        };
        Ok((agent, found))
    }

    /// Waits for a robot that goes away in the middle of the run and goes on with it (see the
    /// module docs).
    pub fn with_reconnect(mut self, reconnect: Reconnect) -> Self {
        self.reconnect = Some(reconnect);
        self
    }

    /// Says what happens when the robot goes away, a line at a time, through `log` (e.g. to
    /// standard error): that the robot was lost, each reconnection attempt's outcome, and what
    /// was taught again.
    pub fn with_log(mut self, log: impl FnMut(&str) + Send + 'static) -> Self {
        self.log = Some(Box::new(log));
        self
    }

    fn say(&mut self, line: &str) {
        if let Some(log) = self.log.as_mut() {
            log(line);
        }
    }

    /// Episodes the robot has completed.
    pub fn episodes(&self) -> u32 {
        self.episodes
    }

    /// Continues, between episodes, with a robot that restarted or is reached over a new
    /// link: it must have restored exactly what this pendant has seen acknowledged (the
    /// episodes it ended, the instructions buffered and the weights), as a robot that saves
    /// after every episode has. A robot that lost more, or holds something else, is refused and
    /// the old link is kept.
    pub fn reconnect(&mut self, robot: RobotLink) -> Result<(), PendantError> {
        if matches!(self.next, Some(Next::Proposal { .. })) {
            return Err(PendantError::EpisodeRunning);
        }
        self.journal = None;
        self.resume_with(robot, None).map(|_| ())
    }

    /// Whether `robot` (greeted, with `episodes` completed) is the robot this pendant lost,
    /// still running the episode where the pendant left it: its outstanding proposal is this
    /// pendant's, or the next one if `pending` feedback was applied before its answer was lost.
    fn still_running(
        &self,
        robot: &mut RobotLink,
        episodes: u32,
        pending: Option<(Said, bool)>,
    ) -> Result<bool, PendantError> {
        let Some(Next::Proposal { seq, .. }) = self.next else {
            return Ok(false);
        };
        if self.journal.is_none() || episodes != self.episodes {
            return Ok(false);
        }
        match robot.feedback(0, Said::NOTHING) {
            Err(PendantError::Refused {
                code: ErrorCode::BadSequence,
                seq: outstanding,
                ..
            }) => Ok(outstanding == seq || pending.is_some() && outstanding == seq.wrapping_add(1)),
            Err(PendantError::Refused {
                code: ErrorCode::NoEpisode,
                ..
            }) => Ok(false),
            Err(e) => Err(e),
            Ok((_, next)) => Err(PendantError::EpisodeDisagrees { next }),
        }
    }

    /// Greets `robot`, checks it holds what was acknowledged at the last episode's end, teaches
    /// the running episode again (the journal), and keeps it. `pending`: the feedback whose
    /// answer was lost, if the robot may have completed its episode with it before it went
    /// away.
    fn resume_with(
        &mut self,
        mut robot: RobotLink,
        pending: Option<(Said, bool)>,
    ) -> Result<(Resumed, String), PendantError> {
        let hello = robot.hello()?;
        let FromRobot::Hello {
            episodes,
            buffered,
            instruction_nll,
            ..
        } = hello
        else {
            return Err(PendantError::Unexpected { answer: hello });
        };
        let (weights, at_start) = match &self.journal {
            Some(j) => (j.weights, j.buffered),
            None => (self.weights, self.buffered),
        };
        let episode = self.episodes.wrapping_add(1);
        // The link failed, not the robot: it runs the episode on from where it was.
        if self.still_running(&mut robot, episodes, pending)? {
            self.keep(robot);
            return Ok((
                Resumed::Replayed,
                format!(
                    "the robot is back, still in episode {episode} where this pendant left it \
                     (it did not restart): nothing to teach again"
                ),
            ));
        }
        // The robot saved the episode's end (with the pending feedback, the episode's last)
        // and went away before its answer arrived.
        if let Some((said, true)) = pending
            && episodes == episode
        {
            let instructed = u32::from(matches!(said.feedback, WireFeedback::Instruction(_)));
            if buffered == self.buffered.saturating_add(instructed).min(self.limit) {
                let weights = robot.weights()?;
                self.keep(robot);
                return Ok((
                    Resumed::EpisodeEnded {
                        weights,
                        instruction_nll,
                    },
                    format!(
                        "the robot is back with {episodes} episodes and {buffered} instructions: \
                         it had ended episode {episode} with the feedback whose answer was lost, \
                         nothing to teach again"
                    ),
                ));
            }
        }
        if (episodes, buffered) != (self.episodes, at_start) {
            return Err(PendantError::RestoredProgress {
                episodes,
                buffered,
                taught_episodes: self.episodes,
                taught: at_start,
            });
        }
        let restored = robot.weights()?;
        if restored.map(f32::to_bits) != weights.map(f32::to_bits) {
            return Err(PendantError::RestoredWeights {
                robot: restored,
                pendant: weights,
            });
        }
        let mut said = format!(
            "the robot is back with the {episodes} episodes and {buffered} instructions \
             acknowledged before"
        );
        match &self.journal {
            Some(j) => {
                let first = robot.start_episode(j.start)?;
                if first != j.first {
                    return Err(PendantError::ReplayDiffers { step: 0 });
                }
                let mut seq = proposal_seq(&first);
                for (step, (said, weights, next)) in j.steps.iter().enumerate() {
                    let (w, n) = robot.feedback(seq, *said)?;
                    if w.map(f32::to_bits) != *weights || n != *next {
                        return Err(PendantError::ReplayDiffers { step: step + 1 });
                    }
                    seq = proposal_seq(&n);
                }
                let instructions = j
                    .steps
                    .iter()
                    .filter(|(s, ..)| matches!(s.feedback, WireFeedback::Instruction(_)))
                    .count();
                said.push_str(&format!(
                    "; taught the {} steps of episode {episode} it had lost again ({instructions} \
                     instructions), each answered as before",
                    j.steps.len()
                ));
            }
            None => said.push_str(": nothing to teach again (it was lost between episodes)"),
        }
        self.keep(robot);
        Ok((Resumed::Replayed, said))
    }

    /// Goes on with `robot`, which replaces the link that was lost (its counts carried over).
    fn keep(&mut self, mut robot: RobotLink) {
        robot.count_on_from(&self.robot);
        self.robot = robot;
    }

    /// After `cause`, waits for the robot and resumes with it (see [`RemoteAgent::resume_with`]),
    /// or gives up: without [`RemoteAgent::with_reconnect`], for an error that is not the robot
    /// gone, or after `within`.
    fn recover(
        &mut self,
        cause: PendantError,
        pending: Option<(Said, bool)>,
    ) -> Result<Resumed, PendantError> {
        let gone = cause.is_link_closed() || matches!(cause, PendantError::NoAnswer { .. });
        let Some(within) = self.reconnect.as_ref().map(|r| r.within).filter(|_| gone) else {
            return Err(cause);
        };
        // The old link is of no more use; a robot that serves one link at a time (and answers
        // the next one Busy) must see it closed.
        self.robot.close();
        let (episode, steps) = (
            self.episodes.wrapping_add(1),
            self.journal.as_ref().map_or(0, |j| j.steps.len()),
        );
        let at = match self.next {
            Some(Next::Proposal { .. }) => format!("in episode {episode}, after {steps} steps"),
            _ => format!("before episode {episode}"),
        };
        self.say(&format!(
            "lost the robot {at} ({}): waiting up to {} s for it to come back",
            chain(&cause),
            within.as_secs()
        ));
        let lost = Instant::now();
        let deadline = lost + within;
        let mut wait = Duration::from_millis(50);
        let mut last = cause;
        let mut attempt = 0;
        while Instant::now() < deadline {
            attempt += 1;
            let opened = match self.reconnect.as_mut() {
                Some(r) => (r.open)(),
                None => return Err(last),
            };
            let outcome = opened.and_then(|robot| self.resume_with(robot, pending));
            let after = lost.elapsed().as_secs_f32();
            match outcome {
                Ok((resumed, said)) => {
                    self.reconnections += 1;
                    self.say(&format!(
                        "reconnection attempt {attempt} ({after:.1} s after losing it): {said}"
                    ));
                    return Ok(resumed);
                }
                Err(e) if e.is_link_closed() || e.is_unreachable() || e.is_busy() => {
                    self.say(&format!(
                        "reconnection attempt {attempt} ({after:.1} s after losing it): {}",
                        chain(&e)
                    ));
                    last = e;
                }
                Err(e) => return Err(e),
            }
            std::thread::sleep(wait.min(deadline.saturating_duration_since(Instant::now())));
            wait = (wait * 2).min(Duration::from_secs(2));
        }
        Err(PendantError::Gone {
            within,
            last: Box::new(last),
        })
    }

    /// The link's client (retransmission counts, shutdown).
    pub fn robot(&mut self) -> &mut RobotLink {
        &mut self.robot
    }

    /// The link's client, back.
    pub fn into_robot(self) -> RobotLink {
        self.robot
    }

    fn start(&mut self, start: usize) -> Result<Next, PendantError> {
        match self.robot.start_episode(start) {
            // An episode that another pendant started and left: play it out without feedback.
            Err(PendantError::Refused {
                code: ErrorCode::EpisodeRunning,
                ..
            }) => {
                self.robot.end_abandoned_episode()?;
                self.robot.start_episode(start)
            }
            other => other,
        }
    }
}

/// An error and its causes, as one line.
fn chain(e: &dyn std::error::Error) -> String {
    let mut line = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        line.push_str(": ");
        line.push_str(&s.to_string());
        source = s.source();
    }
    line
}

/// How a robot that came back was resumed.
enum Resumed {
    /// The interrupted episode was taught again up to where it was, or was still running
    /// there.
    Replayed,
    /// The robot had completed the episode with the feedback whose answer was lost; these are
    /// its weights after it, and the NLL it greeted with after its restart.
    EpisodeEnded {
        weights: Weights,
        instruction_nll: f32,
    },
}

fn proposal_seq(next: &Next) -> u32 {
    match next {
        Next::Proposal { seq, .. } => *seq,
        Next::End { .. } => 0,
    }
}

impl Agent for RemoteAgent {
    type Error = PendantError;

    fn begin_episode(&mut self, start: usize) -> Result<(), PendantError> {
        self.journal = None;
        let first = match self.start(start) {
            Ok(first) => first,
            Err(cause) => {
                self.recover(cause, None)?;
                self.start(start)?
            }
        };
        self.journal = Some(Journal {
            start,
            first,
            weights: self.weights,
            buffered: self.buffered,
            steps: Vec::new(),
        });
        self.next = Some(first);
        Ok(())
    }

    fn announce(&mut self, s: usize) -> Result<Action, PendantError> {
        match self.next {
            Some(Next::Proposal { state, action, .. }) if state == s => Ok(action),
            next => Err(PendantError::Elsewhere { state: s, next }),
        }
    }

    fn learn(
        &mut self,
        _s: usize,
        _announced: Action,
        feedback: Option<Feedback>,
        by: Teacher,
        last: bool,
    ) -> Result<(), PendantError> {
        let Some(Next::Proposal { seq, .. }) = self.next else {
            return Err(PendantError::NoProposal);
        };
        let wire = match feedback {
            Some(Feedback::Instruction { action }) => WireFeedback::Instruction(action.0 as u8),
            Some(Feedback::Score { value }) => WireFeedback::Score(value),
            Some(Feedback::None) | None => WireFeedback::Nothing,
        };
        let said = Said {
            feedback: wire,
            teacher: by.id(),
        };
        let (weights, next) = match self.robot.feedback(seq, said) {
            Ok(answer) => answer,
            Err(cause) => match self.recover(cause, Some((said, last)))? {
                // Taught again up to this step, or still there: send it again (a robot that
                // had applied it repeats its answers).
                Resumed::Replayed => self.robot.feedback(seq, said)?,
                Resumed::EpisodeEnded {
                    weights,
                    instruction_nll,
                } => {
                    // The robot's own end-of-episode metrics were lost with its answer: its
                    // policy is the mirror's of these weights, its NLL the one it greeted with.
                    self.mirror(weights)?;
                    let m = measure(&self.grid, &self.mirror).map_err(PendantError::Mirror)?;
                    (
                        weights,
                        Next::End {
                            steps: 0,
                            reached_goal: false,
                            goal_success: m.goal_success,
                            violations: m.violations,
                            instruction_nll,
                        },
                    )
                }
            },
        };
        if let Some(Feedback::Instruction { .. }) = feedback {
            self.buffered = self.buffered.saturating_add(1).min(self.limit);
        }
        if weights.map(f32::to_bits) != self.weights.map(f32::to_bits) {
            self.mirror(weights)?;
        }
        if let Some(j) = self.journal.as_mut() {
            j.steps.push((said, weights.map(f32::to_bits), next));
        }
        match (next, last) {
            (Next::Proposal { .. }, false) => {}
            (
                Next::End {
                    goal_success,
                    violations,
                    instruction_nll,
                    ..
                },
                true,
            ) => {
                self.episodes = self.episodes.wrapping_add(1);
                self.nll = instruction_nll;
                self.journal = None;
                let m = measure(&self.grid, &self.mirror).map_err(PendantError::Mirror)?;
                if (m.goal_success.to_bits(), m.violations.to_bits())
                    != (goal_success.to_bits(), violations.to_bits())
                {
                    return Err(PendantError::MetricsDiffer {
                        robot: (goal_success, violations),
                        mirror: (m.goal_success, m.violations),
                    });
                }
            }
            (next, _) => return Err(PendantError::EpisodeDisagrees { next }),
        }
        self.next = Some(next);
        Ok(())
    }

    fn set_teachers(&mut self, teachers: usize) -> Result<(), PendantError> {
        let mut h = self.robot.hyper()?;
        let wanted = u8::try_from(teachers).map_err(|_| PendantError::Teachers { teachers })?;
        // The same number keeps a continued robot's fits.
        if h.teachers != wanted {
            h.teachers = wanted;
            self.robot.set_hyper(h).map_err(|e| match e {
                PendantError::Refused {
                    code: ErrorCode::BadHyper,
                    ..
                } => PendantError::Teachers { teachers },
                e => e,
            })?;
        }
        Ok(())
    }

    fn fits(&mut self) -> Result<Vec<crate::Weights>, PendantError> {
        let (teachers, first) = self.robot.fit(0)?;
        if teachers <= 1 {
            return Ok(Vec::new());
        }
        let mut fits = vec![crate::widen(&first)];
        for t in 1..teachers {
            fits.push(crate::widen(&self.robot.fit(t)?.1));
        }
        Ok(fits)
    }

    fn prepopulate(&mut self, _s: usize, _a: Action) -> Result<(), PendantError> {
        Err(PendantError::PrepopulateUnavailable)
    }

    fn policy(&self) -> &Planner<f32, CELLS> {
        &self.mirror
    }

    fn weights(&self) -> crate::Weights {
        crate::widen(&self.weights)
    }

    /// The robot's own, as it reported it at the last episode's end (the run reads it then).
    fn instruction_nll(&self) -> f32 {
        self.nll
    }

    fn status(&self) -> Option<String> {
        let r = &self.robot;
        Some(format!(
            "link: {} retransmissions ({} answers came late), {} reconnections",
            r.retransmissions, r.late, self.reconnections
        ))
    }
}

impl RemoteAgent {
    /// Mirrors the robot's policy for its new `weights`.
    fn mirror(&mut self, weights: Weights) -> Result<(), PendantError> {
        self.weights = weights;
        self.mirror
            .solve_by(
                HostKernel::PROCESS,
                &self.grid,
                &crate::widen(&weights),
                &self.config,
            )
            .map_err(PendantError::Mirror)
    }
}
