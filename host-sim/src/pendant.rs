//! The pendant's side of a link: a client for a robot on the other side ([`RemoteRobot`]:
//! retransmission, authentication) and that robot as the learner of a run ([`RemoteAgent`]:
//! the mirror of its policy, reconnection).

use crate::link::Link;
use crate::run::{Agent, BUFFER_CAPACITY, RunError, RunOptions};
use crate::teacher::Feedback;
use crate::{CELLS, HostGrid};
use std::io::ErrorKind;
use std::time::{Duration, Instant};
use tutelage_core::buffer::{Instruction, InstructionBuffer};
use tutelage_core::learn::{Weights, mean_nll};
use tutelage_core::metrics;
use tutelage_core::plan::{PlanError, Planner};
use tutelage_core::session::{Settings, SettingsError};
use tutelage_core::wire::auth::{self, AuthError, Channel, Key, MAX_SEALED_BODY, MAX_SEALED_FRAME};
use tutelage_core::wire::{
    self, Decoder, ErrorCode, FromRobot, ToRobot, VERSION, WireError, WireFeedback, WireHyper,
};
use tutelage_core::world::Action;

/// Why the pendant could not teach the robot. Requests are named by their `Debug` text.
#[derive(Debug, thiserror::Error)]
pub enum PendantError {
    /// The robot closed the link (a read returned end of stream).
    #[error("the robot closed the link")]
    LinkClosed,
    /// Reading from or writing to the link failed.
    #[error("the link to the robot failed")]
    Link(#[source] std::io::Error),
    /// A request could not be framed.
    #[error("cannot frame {request}")]
    Encode {
        /// The request.
        request: String,
        /// Why.
        #[source]
        source: WireError,
    },
    /// A request could not be sealed (e.g. the session's counter is used up).
    #[error("cannot seal {request}")]
    Seal {
        /// The request.
        request: String,
        /// Why.
        #[source]
        source: AuthError,
    },
    /// The robot answered a request with an error.
    #[error("the robot refused {request}: {code:?} (seq {seq})")]
    Refused {
        /// The request.
        request: String,
        /// The robot's error code.
        code: ErrorCode,
        /// The sequence number it gave.
        seq: u32,
    },
    /// No usable answer came, however often the request was sent.
    #[error(
        "no answer from the robot to {request} after {attempts} attempts{}",
        if *rejected > 0 {
            format!(
                "; {rejected} frames from it failed authentication: \
                 does it have this pairing key?"
            )
        } else {
            String::new()
        }
    )]
    NoAnswer {
        /// The request.
        request: String,
        /// How often it was sent (not counting immediate resends).
        attempts: u32,
        /// Frames that failed authentication so far.
        rejected: u64,
    },
    /// An answer of the wrong kind.
    #[error("unexpected answer {answer:?}")]
    Unexpected {
        /// The answer.
        answer: FromRobot,
    },
    /// A proposal of an action that does not exist.
    #[error("the robot proposed action {action}")]
    BadAction {
        /// The action's index.
        action: u8,
    },
    /// The world has more cells than the robot holds.
    #[error("the robot holds at most {max_cells} cells; the world has {cells}")]
    RobotTooSmall {
        /// The robot's largest world.
        max_cells: u16,
        /// The world's cells.
        cells: usize,
    },
    /// The run's buffer limit is more than the robot's buffer holds.
    #[error("the robot's buffer holds at most {capacity} instructions, the run asks for {buffer}")]
    RobotBufferTooSmall {
        /// The robot's buffer capacity.
        capacity: u32,
        /// The run's buffer limit.
        buffer: usize,
    },
    /// An episode length the wire cannot carry.
    #[error(
        "episodes of {max_steps} steps are too long for the wire (at most {})",
        u16::MAX
    )]
    MaxSteps {
        /// The episode length.
        max_steps: usize,
    },
    /// A world the wire cannot carry.
    #[error("a world of {rows} x {cols} cells is too large for the wire")]
    WorldTooLarge {
        /// Its rows.
        rows: usize,
        /// Its columns.
        cols: usize,
    },
    /// A state the wire cannot carry.
    #[error("state {state} is too large for the wire")]
    StateTooLarge {
        /// The state.
        state: usize,
    },
    /// The run's options are invalid.
    #[error(transparent)]
    Options(#[from] RunError),
    /// The robot's settings are invalid.
    #[error("the robot's settings are invalid")]
    Settings(#[source] SettingsError),
    /// The pendant could not solve the robot's weights to mirror its policy.
    #[error("cannot mirror the robot's policy")]
    Mirror(#[source] PlanError),
    /// A reconnection during an episode.
    #[error("an episode is running: reconnect between episodes")]
    EpisodeRunning,
    /// A reconnected robot restored other progress than this pendant taught.
    #[error(
        "the robot restored {episodes} episodes and {buffered} instructions; \
         this pendant taught {taught_episodes} and {taught}"
    )]
    RestoredProgress {
        /// Episodes the robot restored.
        episodes: u32,
        /// Instructions it restored.
        buffered: u32,
        /// Episodes this pendant taught.
        taught_episodes: u32,
        /// Instructions this pendant taught (still buffered).
        taught: u32,
    },
    /// A reconnected robot restored other weights than this pendant expects.
    #[error("the robot restored weights {robot:?}; this pendant expects {pendant:?}")]
    RestoredWeights {
        /// The robot's.
        robot: Weights,
        /// The pendant's.
        pendant: Weights,
    },
    /// The robot proposes at another state than the run is at.
    #[error("the robot is not where the run is (state {state}): {next:?}")]
    Elsewhere {
        /// The run's state.
        state: usize,
        /// What the robot last said.
        next: Option<Next>,
    },
    /// Feedback with no proposal to give it on.
    #[error("no proposal to give feedback on")]
    NoProposal,
    /// The robot's metrics differ from the mirror's.
    #[error(
        "the robot's metrics ({}, {}) differ from the mirror's ({}, {})",
        robot.0, robot.1, mirror.0, mirror.1
    )]
    MetricsDiffer {
        /// The robot's goal success and violations.
        robot: (f32, f32),
        /// The mirror's.
        mirror: (f32, f32),
    },
    /// The robot ended an episode the run goes on with, or the other way round.
    #[error("the robot's episode and the run's disagree: {next:?}")]
    EpisodeDisagrees {
        /// What the robot said.
        next: Next,
    },
    /// Prepopulating over a link.
    #[error("prepopulating is not available over a link (the protocol instructs only in episodes)")]
    PrepopulateUnavailable,
}

impl PendantError {
    /// Whether the other end went away: it closed the link, or the link was reset or broken
    /// under a read or a write.
    pub fn is_link_closed(&self) -> bool {
        match self {
            PendantError::LinkClosed => true,
            PendantError::Link(io) => matches!(
                io.kind(),
                ErrorKind::ConnectionReset
                    | ErrorKind::ConnectionAborted
                    | ErrorKind::BrokenPipe
                    | ErrorKind::UnexpectedEof
            ),
            _ => false,
        }
    }
}

/// What follows an acknowledged feedback.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Next {
    /// The robot proposes its next step.
    Proposal {
        /// Sequence number.
        seq: u32,
        /// State.
        state: usize,
        /// Planned action.
        action: Action,
    },
    /// The episode ended.
    End {
        /// Steps in the episode.
        steps: u16,
        /// Whether it ended on the goal.
        reached_goal: bool,
        /// Goal success of the robot's policy.
        goal_success: f32,
        /// Violations of the robot's policy.
        violations: f32,
    },
}

/// The pendant's view of a robot across a link. Requests are retransmitted when no answer
/// arrives in time; the robot's sequence numbers make that safe.
pub struct RemoteRobot {
    link: Box<dyn Link>,
    decoder: Decoder<MAX_SEALED_BODY>,
    /// With a pairing key: the authentication of every frame.
    channel: Option<Channel>,
    timeout: Duration,
    retries: u32,
    /// Frames retransmitted so far.
    pub retransmissions: u64,
    /// Error frames received so far (including refused retransmissions).
    pub errors: u64,
    /// Frames that failed authentication (another key, tampered, replayed, stale).
    pub rejected: u64,
}

impl RemoteRobot {
    /// Wraps `link`; each request waits `timeout` for its answer and is sent at most
    /// `1 + retries` times.
    pub fn new(link: Box<dyn Link>, timeout: Duration, retries: u32) -> Self {
        RemoteRobot {
            link,
            decoder: Decoder::new(),
            channel: None,
            timeout,
            retries,
            retransmissions: 0,
            errors: 0,
            rejected: 0,
        }
    }

    /// Authenticates every frame with the pairing `key` (the robot must have the same one):
    /// each [`RemoteRobot::hello`] opens a new session with a fresh random nonce, and frames
    /// that fail authentication are dropped (counted in `rejected`).
    pub fn with_key(mut self, key: Key) -> Self {
        self.channel = Some(Channel::pendant(key));
        self
    }

    /// With a key: the authenticated session the robot opened at the last handshake (`None`
    /// before it, or without a key).
    pub fn session(&self) -> Option<u32> {
        self.channel
            .as_ref()
            .map(Channel::session)
            .filter(|&s| s != 0)
    }

    fn send(&mut self, msg: &ToRobot<'_>) -> Result<(), PendantError> {
        let mut out = [0u8; MAX_SEALED_FRAME + 1];
        // A leading delimiter flushes whatever partial frame the robot holds.
        let len = match self.channel.as_mut() {
            // Sealed anew on every send: a retransmission gets a new counter.
            Some(channel) => auth::write_sealed(msg, channel, &mut out[1..]).map_err(|source| {
                PendantError::Seal {
                    request: format!("{msg:?}"),
                    source,
                }
            })?,
            None => {
                wire::write_message(msg, &mut out[1..]).map_err(|source| PendantError::Encode {
                    request: format!("{msg:?}"),
                    source,
                })?
            }
        };
        self.link
            .write_all(&out[..len + 1])
            .and_then(|()| self.link.flush())
            .map_err(PendantError::Link)
    }

    /// The next decodable robot message, or `None` at the deadline.
    fn receive(&mut self, deadline: Instant) -> Result<Option<FromRobot>, PendantError> {
        let mut byte = [0u8; 1];
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            self.link
                .set_timeout(Some(left))
                .map_err(PendantError::Link)?;
            match self.link.read(&mut byte) {
                Ok(0) => return Err(PendantError::LinkClosed),
                Ok(_) => {}
                Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => {
                    return Ok(None);
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(e) => return Err(PendantError::Link(e)),
            }
            let Some(Ok(payload)) = self.decoder.feed(byte[0]) else {
                continue;
            };
            let message = match self.channel.as_mut() {
                None => payload,
                Some(channel) => match channel.open(payload) {
                    Ok(opened) => opened.message,
                    Err(_) => {
                        self.rejected += 1;
                        continue;
                    }
                },
            };
            if let Ok(msg) = wire::decode_from_robot(message) {
                return Ok(Some(msg));
            }
        }
    }

    /// Sends `msg` and collects answers until `done` says the exchange is complete.
    /// `done` sees each message with the answers so far and returns `Some(true)` when the
    /// exchange is complete, `Some(false)` to keep the message and wait for more, `None` to
    /// ignore it (a stale answer to an earlier retransmission).
    fn exchange(
        &mut self,
        msg: &ToRobot<'_>,
        mut done: impl FnMut(&FromRobot, &[FromRobot]) -> Option<bool>,
    ) -> Result<Vec<FromRobot>, PendantError> {
        // Garbled-frame errors trigger an immediate resend (not waiting for the timeout), at
        // most this many times per attempt: errors may also answer garbage we never sent.
        let max_resends = 4;
        for attempt in 0..=self.retries {
            if attempt > 0 {
                self.retransmissions += 1;
            }
            self.send(msg)?;
            let deadline = Instant::now() + self.timeout;
            let mut got = Vec::new();
            let mut resends = 0;
            while let Some(reply) = self.receive(deadline)? {
                if let FromRobot::Error { code, seq } = reply {
                    self.errors += 1;
                    match code {
                        // The robot could not read a frame (ours, garbled on the way, or
                        // noise): send again now, and keep listening for the answer.
                        ErrorCode::BadCrc
                        | ErrorCode::BadFrame
                        | ErrorCode::Oversize
                        | ErrorCode::Malformed
                        | ErrorCode::UnknownMessage
                        | ErrorCode::Unauthenticated => {
                            if resends < max_resends {
                                resends += 1;
                                self.retransmissions += 1;
                                self.send(msg)?;
                            }
                            continue;
                        }
                        // A repeated feedback whose answers were already on their way is
                        // refused as out of sequence: ignore it.
                        ErrorCode::BadSequence if attempt > 0 || resends > 0 => continue,
                        // A copy of one of our frames (the link duplicated it) came again.
                        ErrorCode::Replayed => continue,
                        _ => {
                            return Err(PendantError::Refused {
                                request: format!("{msg:?}"),
                                code,
                                seq,
                            });
                        }
                    }
                }
                match done(&reply, &got) {
                    Some(true) => {
                        got.push(reply);
                        return Ok(got);
                    }
                    Some(false) => got.push(reply),
                    None => {}
                }
            }
        }
        Err(PendantError::NoAnswer {
            request: format!("{msg:?}"),
            attempts: self.retries.saturating_add(1),
            rejected: self.rejected,
        })
    }

    /// Handshake (with a key: a new authenticated session). Returns the robot's `Hello`.
    pub fn hello(&mut self) -> Result<FromRobot, PendantError> {
        if let Some(channel) = self.channel.as_mut() {
            use std::hash::{BuildHasher, RandomState};
            // RandomState is seeded from the OS's random source; the time makes every call
            // differ within a process.
            let nonce = RandomState::new().hash_one(std::time::SystemTime::now()) as u32;
            channel.begin(nonce);
        }
        let r = self.exchange(&ToRobot::Hello { version: VERSION }, |m, _| {
            matches!(m, FromRobot::Hello { .. }).then_some(true)
        })?;
        Ok(r[0])
    }

    fn command(&mut self, msg: &ToRobot<'_>) -> Result<(), PendantError> {
        self.exchange(msg, |m, _| matches!(m, FromRobot::Done).then_some(true))?;
        Ok(())
    }

    /// Resets the robot's learner with `seed`.
    pub fn reset(&mut self, seed: u64) -> Result<(), PendantError> {
        self.command(&ToRobot::Reset { seed })
    }

    /// Loads a world given as colour digits.
    pub fn load_world(&mut self, rows: u8, cols: u8, cells: &[u8]) -> Result<(), PendantError> {
        self.command(&ToRobot::LoadWorld { rows, cols, cells })
    }

    /// Sets the hyper-parameters.
    pub fn set_hyper(&mut self, hyper: WireHyper) -> Result<(), PendantError> {
        self.command(&ToRobot::SetHyper(hyper))
    }

    /// Reads the robot's weights.
    pub fn weights(&mut self) -> Result<[f32; 5], PendantError> {
        let r = self.exchange(&ToRobot::GetWeights, |m, _| {
            matches!(m, FromRobot::Weights(_)).then_some(true)
        })?;
        match r[0] {
            FromRobot::Weights(w) => Ok(w),
            answer => Err(PendantError::Unexpected { answer }),
        }
    }

    /// Ends the session: the robot stops serving. A link that closes (or is reset) before the
    /// answer arrives (the robot stopped after an answer that was lost) counts as done.
    pub fn shutdown(&mut self) -> Result<(), PendantError> {
        match self.command(&ToRobot::Shutdown) {
            Err(e) if e.is_link_closed() => Ok(()),
            other => other,
        }
    }

    /// Starts an episode at `start`; returns the first proposal.
    pub fn start_episode(&mut self, start: usize) -> Result<Next, PendantError> {
        let start =
            u16::try_from(start).map_err(|_| PendantError::StateTooLarge { state: start })?;
        let r = self.exchange(&ToRobot::StartEpisode { start }, |m, _| match m {
            FromRobot::Proposal { state, .. } if *state == start => Some(true),
            _ => None,
        })?;
        to_next(&r[0])
    }

    /// Sends feedback on proposal `seq`; returns the weights after it and what follows.
    pub fn feedback(
        &mut self,
        seq: u32,
        feedback: WireFeedback,
    ) -> Result<([f32; 5], Next), PendantError> {
        let r = self.exchange(&ToRobot::Feedback { seq, feedback }, |m, got| match m {
            FromRobot::Ack { seq: s, .. } if *s == seq && got.is_empty() => Some(false),
            FromRobot::Proposal { seq: s, .. } if *s == seq.wrapping_add(1) && !got.is_empty() => {
                Some(true)
            }
            FromRobot::EpisodeEnd { .. } if !got.is_empty() => Some(true),
            _ => None,
        })?;
        let FromRobot::Ack { weights, .. } = r[0] else {
            return Err(PendantError::Unexpected { answer: r[0] });
        };
        Ok((weights, to_next(&r[1])?))
    }
}

/// A robot across a link as the learner of a run ([`crate::run::Agent`]): the pendant's side.
///
/// The pendant mirrors the robot's policy by solving the weights of every acknowledgement with
/// the same code and hyper-parameters (so policy-dependent teachers and the metrics see exactly
/// the robot's policy), and mirrors its buffer (for the NLL). At every episode's end the
/// robot's own metrics must equal the mirror's, bit for bit, or the run stops with an error.
pub struct RemoteAgent {
    robot: RemoteRobot,
    grid: HostGrid,
    config: tutelage_core::plan::Config,
    mirror: Box<Planner<f32, CELLS>>,
    buffer: Box<InstructionBuffer<BUFFER_CAPACITY>>,
    weights: Weights,
    next: Option<Next>,
    /// Episodes the robot has reported ended.
    episodes: u32,
}

impl RemoteAgent {
    /// Greets the robot and sets it up for `opts`: reset with the run's seed, the world, the
    /// hyper-parameters, the buffer limit and the episode length.
    pub fn connect(mut robot: RemoteRobot, opts: &RunOptions) -> Result<Self, PendantError> {
        let hello = robot.hello()?;
        let FromRobot::Hello {
            max_cells,
            buffer_capacity,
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
        let too_large = PendantError::WorldTooLarge {
            rows: grid.rows(),
            cols: grid.cols(),
        };
        let (Ok(rows), Ok(cols)) = (u8::try_from(grid.rows()), u8::try_from(grid.cols())) else {
            return Err(too_large);
        };
        robot.reset(opts.seed)?;
        let cells: Vec<u8> = grid.cells().iter().map(|c| c.index() as u8).collect();
        robot.load_world(rows, cols, &cells)?;
        robot.set_hyper(WireHyper::from(settings))?;
        let config = *opts.hyper.plan();
        let mut mirror = Box::new(Planner::new());
        let weights = [0.0; 5];
        mirror
            .solve(&grid, &weights, &config)
            .map_err(PendantError::Mirror)?;
        let mut buffer = Box::new(InstructionBuffer::new());
        buffer
            .set_limit(opts.buffer)
            .map_err(|_| RunError::BufferLimit {
                limit: opts.buffer,
                max: BUFFER_CAPACITY,
            })?;
        Ok(RemoteAgent {
            robot,
            grid,
            config,
            mirror,
            buffer,
            weights,
            next: None,
            episodes: 0,
        })
    }

    /// Continues, between episodes, with a robot that restarted or is reached over a new
    /// link: it must have restored exactly what this pendant has taught it (the episodes it
    /// ended, the instructions buffered and the weights), as a robot that saves after every
    /// episode has. A robot that lost more, or holds something else, is refused and the old
    /// link is kept.
    pub fn reconnect(&mut self, mut robot: RemoteRobot) -> Result<(), PendantError> {
        if matches!(self.next, Some(Next::Proposal { .. })) {
            return Err(PendantError::EpisodeRunning);
        }
        let hello = robot.hello()?;
        let FromRobot::Hello {
            episodes, buffered, ..
        } = hello
        else {
            return Err(PendantError::Unexpected { answer: hello });
        };
        let taught = u32::try_from(self.buffer.len()).unwrap_or(u32::MAX);
        if (episodes, buffered) != (self.episodes, taught) {
            return Err(PendantError::RestoredProgress {
                episodes,
                buffered,
                taught_episodes: self.episodes,
                taught,
            });
        }
        let weights = robot.weights()?;
        if weights.map(f32::to_bits) != self.weights.map(f32::to_bits) {
            return Err(PendantError::RestoredWeights {
                robot: weights,
                pendant: self.weights,
            });
        }
        self.robot = robot;
        Ok(())
    }

    /// The link's client (retransmission counts, shutdown).
    pub fn robot(&mut self) -> &mut RemoteRobot {
        &mut self.robot
    }

    /// The link's client, back.
    pub fn into_robot(self) -> RemoteRobot {
        self.robot
    }
}

impl Agent for RemoteAgent {
    type Error = PendantError;

    fn begin_episode(&mut self, start: usize) -> Result<(), PendantError> {
        self.next = Some(self.robot.start_episode(start)?);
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
        s: usize,
        _announced: Action,
        feedback: Option<Feedback>,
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
        let (weights, next) = self.robot.feedback(seq, wire)?;
        if let Some(Feedback::Instruction { action }) = feedback {
            self.buffer.push(Instruction {
                state: u16::try_from(s).map_err(|_| PendantError::StateTooLarge { state: s })?,
                action: action.0,
            });
        }
        if weights.map(f32::to_bits) != self.weights.map(f32::to_bits) {
            self.weights = weights;
            self.mirror
                .solve(&self.grid, &weights, &self.config)
                .map_err(PendantError::Mirror)?;
        }
        match (next, last) {
            (Next::Proposal { .. }, false) => {}
            (
                Next::End {
                    goal_success,
                    violations,
                    ..
                },
                true,
            ) => {
                self.episodes = self.episodes.wrapping_add(1);
                let m = metrics::measure(&self.grid, &self.mirror).map_err(PendantError::Mirror)?;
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

    fn prepopulate(&mut self, _s: usize, _a: Action) -> Result<(), PendantError> {
        Err(PendantError::PrepopulateUnavailable)
    }

    fn policy(&self) -> &Planner<f32, CELLS> {
        &self.mirror
    }

    fn weights(&self) -> Weights {
        self.weights
    }

    fn instruction_nll(&self) -> f32 {
        mean_nll(&self.mirror, self.buffer.iter())
    }
}

fn to_next(m: &FromRobot) -> Result<Next, PendantError> {
    match *m {
        FromRobot::Proposal { seq, state, action } => Ok(Next::Proposal {
            seq,
            state: usize::from(state),
            action: Action::from_index(usize::from(action))
                .ok_or(PendantError::BadAction { action })?,
        }),
        FromRobot::EpisodeEnd {
            steps,
            reached_goal,
            goal_success,
            violations,
            ..
        } => Ok(Next::End {
            steps,
            reached_goal,
            goal_success,
            violations,
        }),
        answer => Err(PendantError::Unexpected { answer }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::{TcpListener, TcpStream};
    use tutelage_core::learn::Hyper;
    use tutelage_core::world::Grid;

    #[test]
    fn a_reset_or_closed_link_counts_as_the_robot_gone() {
        let io = |kind| PendantError::Link(std::io::Error::from(kind));
        assert!(io(ErrorKind::ConnectionReset).is_link_closed());
        assert!(io(ErrorKind::BrokenPipe).is_link_closed());
        assert!(PendantError::LinkClosed.is_link_closed());
        // Another failure of the link, or words that say it closed, are not the robot gone.
        assert!(!io(ErrorKind::PermissionDenied).is_link_closed());
        let said = PendantError::Refused {
            request: "the robot closed the link".into(),
            code: ErrorCode::BadSequence,
            seq: 0,
        };
        assert!(!said.is_link_closed());
    }

    use crate::robot::{HostSession, serve};

    fn pair() -> (RemoteRobot, std::thread::JoinHandle<Box<HostSession>>) {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let robot = std::thread::spawn(move || {
            let (stream, _) = listener.accept().unwrap();
            let mut link: Box<dyn Link> = Box::new(stream);
            let mut session = Box::new(HostSession::new(
                Grid::builtin(1).unwrap(),
                Hyper::default(),
                0,
            ));
            serve(link.as_mut(), &mut session, None).unwrap();
            session
        });
        let link = Box::new(TcpStream::connect(addr).unwrap());
        (RemoteRobot::new(link, Duration::from_secs(10), 2), robot)
    }

    #[test]
    fn a_pendant_teaches_a_robot_over_tcp() {
        let (mut remote, robot) = pair();
        assert!(matches!(
            remote.hello().unwrap(),
            FromRobot::Hello {
                version: VERSION,
                ..
            }
        ));
        remote.reset(3).unwrap();
        let Next::Proposal { seq, state, .. } = remote.start_episode(40).unwrap() else {
            panic!("no proposal")
        };
        assert_eq!(state, 40);
        let (w, next) = remote
            .feedback(seq, WireFeedback::Instruction(Action::Up as u8))
            .unwrap();
        assert!(matches!(next, Next::Proposal { .. }));
        assert_ne!(w, [0.0; 5]);
        assert_eq!(remote.weights().unwrap(), w);
        // Out-of-sequence feedback is a clear error.
        let e = remote.feedback(seq + 5, WireFeedback::Nothing).unwrap_err();
        assert!(
            matches!(
                e,
                PendantError::Refused {
                    code: ErrorCode::BadSequence,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("BadSequence"), "{e}");
        remote.shutdown().unwrap();
        let session = robot.join().unwrap();
        assert!(session.is_shut_down());
        assert_eq!(session.learner().weights(), &w);
    }

    /// Teaches two episodes through `remote`; returns the weights after every feedback.
    fn lesson(remote: &mut RemoteRobot) -> Vec<[u32; 5]> {
        remote.hello().unwrap();
        remote.reset(11).unwrap();
        remote
            .set_hyper(Settings::new(Hyper::PAPER, 10_000, 20).unwrap().into())
            .unwrap();
        let mut trace = Vec::new();
        for (episode, start) in [40usize, 41].into_iter().enumerate() {
            let mut next = remote.start_episode(start).unwrap();
            let mut i = 0u32;
            while let Next::Proposal { seq, .. } = next {
                let fb = match (i + episode as u32) % 3 {
                    0 => WireFeedback::Instruction((i % 4) as u8),
                    1 => WireFeedback::Score(1.0),
                    _ => WireFeedback::Nothing,
                };
                let (w, n) = remote.feedback(seq, fb).unwrap();
                trace.push(w.map(f32::to_bits));
                next = n;
                i += 1;
                if i == 12 {
                    break;
                }
            }
            // Run the episode out without feedback.
            while let Next::Proposal { seq, .. } = next {
                next = remote.feedback(seq, WireFeedback::Nothing).unwrap().1;
            }
        }
        remote.shutdown().unwrap();
        trace
    }

    #[test]
    fn a_faulty_link_teaches_the_same_bits() {
        use crate::faults::{Faults, FaultyLink};
        let (mut clean, robot) = pair();
        let want = lesson(&mut clean);
        robot.join().unwrap();

        // The pendant's link drops, corrupts and duplicates 5% of the frames each, both ways.
        let (remote, robot) = pair();
        let faults: Faults = "drop=0.05,corrupt=0.05,dup=0.05,seed=1".parse().unwrap();
        let mut remote = RemoteRobot::new(
            Box::new(FaultyLink::new(remote.link, faults)),
            Duration::from_millis(200),
            50,
        );
        let got = lesson(&mut remote);
        assert_eq!(got, want);
        assert!(remote.retransmissions > 0, "the faults did something");
        robot.join().unwrap();
    }
}
