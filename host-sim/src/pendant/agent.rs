//! [`RemoteAgent`]: a robot across a link as the learner of a run.
//!
//! - **Continue or start over.** A robot that holds teaching (completed episodes, buffered
//!   instructions or weights) is continued from where it is by default: the run adopts its
//!   weights and goes on teaching; its settings must be the run's. Only [`Start::Reset`] erases
//!   it (`Reset`, world, settings), which is also what a run that must equal `train` bit for
//!   bit uses. A new robot is set up the same way in both cases: there is nothing to erase.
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
//!   nothing happened.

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
    /// Go on from the robot's episodes, buffered instructions and weights.
    Continue,
    /// Erase them: `Reset` with the run's seed, then the run's world and settings.
    Reset,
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
    /// ([`Start::Continue`]), which needs its settings to be the run's. Options a robot cannot
    /// run are refused before anything is sent ([`RemoteAgent::supports`]).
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
        let (weights, episodes, buffered, nll) =
            if start == Start::Continue && found.held_teaching() {
                let theirs = robot.hyper()?;
                if bits(&theirs) != bits(&wanted) {
                    return Err(PendantError::SettingsDiffer {
                        robot: Box::new(theirs),
                        run: Box::new(wanted),
                    });
                }
                found.continued = true;
                (held, episodes, buffered, instruction_nll)
            } else {
                robot.end_abandoned_episode()?;
                robot.reset(opts.seed)?;
                let cells: Vec<u8> = grid.cells().iter().map(|c| c.index() as u8).collect();
                robot.load_world(rows, cols, &cells)?;
                robot.set_hyper(wanted)?;
                // An empty buffer's NLL.
                ([0.0; 5], 0, 0, 0.0)
            };
        let config = *opts.hyper.plan();
        let mut mirror = Box::new(Planner::new());
        mirror
            .solve_by(HostKernel::PROCESS, &grid, &weights, &config)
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

    /// Greets `robot`, checks it holds what was acknowledged at the last episode's end, teaches
    /// the running episode again (the journal), and keeps it. `pending`: the feedback whose
    /// answer was lost, if the robot may have completed its episode with it before it went
    /// away.
    fn resume_with(
        &mut self,
        mut robot: RobotLink,
        pending: Option<(Said, bool)>,
    ) -> Result<Resumed, PendantError> {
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
        // The robot saved the episode's end (with the pending feedback, the episode's last)
        // and went away before its answer arrived.
        if let Some((said, true)) = pending
            && episodes == self.episodes.wrapping_add(1)
        {
            let instructed = u32::from(matches!(said.feedback, WireFeedback::Instruction(_)));
            if buffered == self.buffered.saturating_add(instructed).min(self.limit) {
                let weights = robot.weights()?;
                self.robot = robot;
                return Ok(Resumed::EpisodeEnded {
                    weights,
                    instruction_nll,
                });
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
        if let Some(j) = &self.journal {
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
        }
        self.robot = robot;
        Ok(Resumed::Replayed)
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
        let deadline = Instant::now() + within;
        let mut wait = Duration::from_millis(50);
        let mut last = cause;
        while Instant::now() < deadline {
            let opened = match self.reconnect.as_mut() {
                Some(r) => (r.open)(),
                None => return Err(last),
            };
            match opened.and_then(|robot| self.resume_with(robot, pending)) {
                Ok(resumed) => {
                    self.reconnections += 1;
                    return Ok(resumed);
                }
                Err(e) if e.is_link_closed() || e.is_unreachable() => last = e,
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

/// How a robot that came back was resumed.
enum Resumed {
    /// The interrupted episode was taught again up to where it was.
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

/// A `WireHyper`'s fields as bits (floats compared exactly).
fn bits(h: &WireHyper) -> [u32; 8] {
    [
        h.gamma.to_bits(),
        h.beta.to_bits(),
        u32::from(h.horizon),
        h.alpha.to_bits(),
        u32::from(h.gradient_steps),
        u32::from(h.batch),
        h.buffer_limit,
        u32::from(h.max_steps),
    ]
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

    fn fits(&mut self) -> Result<Vec<Weights>, PendantError> {
        let (teachers, first) = self.robot.fit(0)?;
        if teachers <= 1 {
            return Ok(Vec::new());
        }
        let mut fits = vec![first];
        for t in 1..teachers {
            fits.push(self.robot.fit(t)?.1);
        }
        Ok(fits)
    }

    fn prepopulate(&mut self, _s: usize, _a: Action) -> Result<(), PendantError> {
        Err(PendantError::PrepopulateUnavailable)
    }

    fn policy(&self) -> &Planner<f32, CELLS> {
        &self.mirror
    }

    fn weights(&self) -> Weights {
        self.weights
    }

    /// The robot's own, as it reported it at the last episode's end (the run reads it then).
    fn instruction_nll(&self) -> f32 {
        self.nll
    }

    fn status(&self) -> Option<String> {
        let r = &self.robot;
        Some(format!(
            "link: {} retransmissions, {} reconnections",
            r.retransmissions, self.reconnections
        ))
    }
}

impl RemoteAgent {
    /// Mirrors the robot's policy for its new `weights`.
    fn mirror(&mut self, weights: Weights) -> Result<(), PendantError> {
        self.weights = weights;
        self.mirror
            .solve_by(HostKernel::PROCESS, &self.grid, &weights, &self.config)
            .map_err(PendantError::Mirror)
    }
}
