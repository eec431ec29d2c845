//! The pendant's side of a link: a client of the robot on the other side
//! ([`RobotLink`], `client.rs`: framing, authentication, adaptive retransmission, `rto.rs`)
//! and that robot as the learner of a run ([`RemoteAgent`], `agent.rs`: continue or reset, the
//! mirror of its policy, waiting for a robot that restarts).
//!
//! Every error names the request it concerns as a [`Request`], and a robot's refusal says
//! what its [`ErrorCode`] means for the user (docs/protocol.md, "Error codes").

mod agent;
mod client;
pub mod rto;

pub use agent::{Connected, Difference, Reconnect, RemoteAgent, Said, Start, WorldId};
pub use client::{RobotLink, STALL_EVERY, Stall};

use crate::link::LinkError;
use crate::run::RunError;
use std::fmt;
use std::io::ErrorKind;
use std::time::Duration;
use tutelage_core::wire::auth::AuthError;
use tutelage_core::wire::{ErrorCode, FromRobot, ToRobot, WireError, WireFeedback, WireHyper};
use tutelage_core::{Action, PlanError, SettingsError, Weights};

/// A request the pendant sent, as its errors name it: the message, without a world's cells.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Request {
    /// The handshake.
    Hello {
        /// The pendant's protocol version.
        version: u16,
    },
    /// Forget everything learned.
    Reset {
        /// The run's seed.
        seed: u64,
    },
    /// A new world.
    LoadWorld {
        /// Rows.
        rows: u8,
        /// Columns.
        cols: u8,
    },
    /// Ask for the settings.
    GetHyper,
    /// New settings.
    SetHyper(WireHyper),
    /// Start an episode.
    StartEpisode {
        /// The start state.
        start: u16,
    },
    /// Feedback on a proposal.
    Feedback {
        /// The proposal's sequence number.
        seq: u32,
        /// The feedback.
        feedback: WireFeedback,
        /// Who gave it.
        teacher: u8,
    },
    /// Ask for the weights.
    GetWeights,
    /// End the session.
    Shutdown,
    /// Ask for a teacher's fit.
    GetFit {
        /// The teacher.
        teacher: u8,
    },
    /// Ask which world it holds.
    GetWorld,
}

impl From<&ToRobot<'_>> for Request {
    fn from(msg: &ToRobot<'_>) -> Self {
        match *msg {
            ToRobot::Hello { version } => Request::Hello { version },
            ToRobot::Reset { seed } => Request::Reset { seed },
            ToRobot::LoadWorld { rows, cols, .. } => Request::LoadWorld { rows, cols },
            ToRobot::GetHyper => Request::GetHyper,
            ToRobot::SetHyper(h) => Request::SetHyper(h),
            ToRobot::StartEpisode { start } => Request::StartEpisode { start },
            ToRobot::Feedback {
                seq,
                feedback,
                teacher,
            } => Request::Feedback {
                seq,
                feedback,
                teacher,
            },
            ToRobot::GetWeights => Request::GetWeights,
            ToRobot::Shutdown => Request::Shutdown,
            ToRobot::GetFit { teacher } => Request::GetFit { teacher },
            ToRobot::GetWorld => Request::GetWorld,
        }
    }
}

impl fmt::Display for Request {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Request::Hello { version } => write!(f, "the handshake (protocol version {version})"),
            Request::Reset { seed } => write!(f, "the reset (seed {seed})"),
            Request::LoadWorld { rows, cols } => write!(f, "the world of {rows} x {cols} cells"),
            Request::GetHyper => f.write_str("the request for its settings"),
            Request::SetHyper(h) => write!(f, "the settings {h:?}"),
            Request::StartEpisode { start } => write!(f, "the start of an episode at {start}"),
            Request::Feedback {
                seq,
                feedback,
                teacher,
            } => write!(
                f,
                "the feedback {feedback:?} of teacher {teacher} on proposal {seq}"
            ),
            Request::GetWeights => f.write_str("the request for its weights"),
            Request::Shutdown => f.write_str("the shutdown"),
            Request::GetFit { teacher } => write!(f, "the request for teacher {teacher}'s fit"),
            Request::GetWorld => f.write_str("the request for its world"),
        }
    }
}

/// What a robot's error code tells its user: the cause, and what may help.
pub fn meaning(code: ErrorCode) -> &'static str {
    match code {
        ErrorCode::BadCrc => "a frame reached it damaged (bad CRC): the link corrupts bytes",
        ErrorCode::BadFrame => {
            "a frame reached it garbled (not valid COBS): the link corrupts bytes"
        }
        ErrorCode::Oversize => {
            "a frame was longer than it accepts: the link joined or corrupted frames"
        }
        ErrorCode::Malformed => {
            "it could not read the message: the link corrupts bytes, or the two ends speak \
             different protocols"
        }
        ErrorCode::UnknownMessage => {
            "it does not know the message: it speaks another protocol version"
        }
        ErrorCode::VersionMismatch => "it speaks another protocol version",
        ErrorCode::NoHandshake => {
            "it has had no handshake: it restarted, or another pendant's handshake ended this one's \
             session"
        }
        ErrorCode::StateOutOfRange => "the state is not a cell of its world",
        ErrorCode::BadAction => "the action is not one of the five (0 to 4)",
        ErrorCode::NonFiniteScore => "the score is infinite or NaN",
        ErrorCode::BadSequence => {
            "the feedback is not on its outstanding proposal: another pendant teaches it, or an \
             answer was lost"
        }
        ErrorCode::NoEpisode => "no episode is running on it",
        ErrorCode::EpisodeRunning => "an episode is running: this is for between episodes",
        ErrorCode::BadHyper => "a setting is outside the range it accepts",
        ErrorCode::BadWorld => "the world has a bad size or colour, or no goal",
        ErrorCode::Diverged => {
            "the update diverged (the weights would have become infinite or NaN) and was \
             undone: a smaller learning rate may help"
        }
        ErrorCode::Unauthenticated => {
            "the frame failed authentication: the two ends hold different pairing keys, or the \
             link changed the frame"
        }
        ErrorCode::Replayed => "the frame is of another session, or came again",
        ErrorCode::BadTeacher => "the teacher is not one of those it tells apart",
        ErrorCode::NonFiniteWeights => {
            "its weights are infinite or NaN: its state is damaged, and only a reset starts it \
             over"
        }
        ErrorCode::BufferLimit => "the buffer limit is 0, or more than its buffer holds",
        ErrorCode::ValuesOverflow => {
            "its weights cannot be solved on that world or with those settings (the values \
             overflow): a smaller discount or a shorter horizon may help"
        }
        ErrorCode::Busy => "it is teaching another pendant (it serves one at a time)",
    }
}

/// A refusal in words: the code's meaning, and the outstanding proposal for `BadSequence`.
struct Refusal(ErrorCode, u32);

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let Refusal(code, seq) = *self;
        write!(f, "{code:?}: {}", meaning(code))?;
        if code == ErrorCode::BadSequence {
            write!(f, " (the outstanding proposal is {seq})")?;
        }
        Ok(())
    }
}

/// What a robot's protocol cannot do, so that a run asking for it would be another
/// experiment on the robot than the one asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unsupported {
    /// Taking the instructed action after an instruction
    /// ([`crate::run::RunOptions::follow_instructions`]).
    FollowInstructions,
    /// An eligibility trace of scores ([`crate::run::RunOptions::trace`]).
    Trace,
    /// A world that declares features of its own: the protocol carries colour worlds.
    DeclaredWorld,
}

impl fmt::Display for Unsupported {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Unsupported::FollowInstructions => {
                "a robot takes its own announced action: its protocol has no setting to follow \
                 instructions"
            }
            Unsupported::Trace => "the robot's protocol cannot set an eligibility trace",
            Unsupported::DeclaredWorld => {
                "the robot's protocol carries colour worlds only, not a world of declared features"
            }
        })
    }
}

/// Why the pendant could not teach the robot.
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
        request: Request,
        /// Why.
        #[source]
        source: WireError,
    },
    /// A request could not be sealed (e.g. the session's counter is used up).
    #[error("cannot seal {request}")]
    Seal {
        /// The request.
        request: Request,
        /// Why.
        #[source]
        source: AuthError,
    },
    /// The robot refused the handshake: it speaks another protocol version.
    #[error(
        "the robot speaks another protocol version than this pendant's ({ours}): update the \
         robot's firmware, or use the pendant of the robot's release"
    )]
    VersionMismatch {
        /// This pendant's version.
        ours: u16,
    },
    /// The robot cannot tell this many teachers apart.
    #[error("the robot cannot tell {teachers} teachers apart (at most 4)")]
    Teachers {
        /// How many the run has.
        teachers: usize,
    },
    /// The robot answered a request with an error.
    #[error("the robot refused {request}: {}", Refusal(*code, *seq))]
    Refused {
        /// The request.
        request: Request,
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
        request: Request,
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
    /// The run asks for what a robot cannot do.
    #[error("{0}")]
    Unsupported(Unsupported),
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
    /// The robot seals its frames: it needs the pairing key, and this pendant has none.
    #[error("the robot authenticates its frames and this pendant has no pairing key")]
    RobotNeedsKey,
    /// The robot's frames are plain: it has no key, and this pendant has one.
    #[error("the robot does not authenticate its frames, and this pendant has a pairing key")]
    RobotHasNoKey,
    /// The robot refused the handshake as unauthenticated.
    #[error(
        "the robot refused this pendant's frames as unauthenticated: does it have this pairing \
         key?"
    )]
    WrongKey,
    /// A robot that holds teaching was taught with another world, other settings or another
    /// number of teachers than the run's: continuing it would teach it another run. Found
    /// before anything was taught; the robot is unchanged.
    #[error(
        "the robot holds {episodes} episodes and {buffered} instructions taught with another \
         run than this one: {}; continue it with its run's options, or reset it to start over \
         (erasing what it learnt)",
        differences.iter().map(ToString::to_string).collect::<Vec<_>>().join("; ")
    )]
    OtherRun {
        /// Episodes the robot holds.
        episodes: u32,
        /// Instructions it holds.
        buffered: u32,
        /// What differs.
        differences: Vec<Difference>,
    },
    /// The robot serves another pendant (it answered `Busy`).
    #[error(
        "the robot is teaching another pendant (it serves one at a time): try again when that run is over"
    )]
    Busy,
    /// A restarted robot answered the interrupted episode's feedback otherwise than before.
    #[error("the restarted robot answered step {step} of the interrupted episode otherwise")]
    ReplayDiffers {
        /// The step (0: the episode's start).
        step: usize,
    },
    /// The link to the robot could not be opened.
    #[error("cannot reach the robot")]
    Unreachable(#[source] LinkError),
    /// The robot went away and did not come back.
    #[error("the robot went away and was not back within {} s", within.as_secs())]
    Gone {
        /// How long the pendant waited.
        within: Duration,
        /// The last error while waiting.
        #[source]
        last: Box<PendantError>,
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

    /// Whether the robot answered that it serves another pendant.
    pub fn is_busy(&self) -> bool {
        matches!(self, PendantError::Busy)
    }

    /// Whether the robot could not be reached at all (not there yet, e.g. restarting).
    pub fn is_unreachable(&self) -> bool {
        matches!(
            self,
            PendantError::Unreachable(_) | PendantError::NoAnswer { .. }
        )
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
        /// Mean instruction NLL of the robot's whole buffer under its policy.
        instruction_nll: f32,
    },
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
            instruction_nll,
            ..
        } => Ok(Next::End {
            steps,
            reached_goal,
            goal_success,
            violations,
            instruction_nll,
        }),
        answer => Err(PendantError::Unexpected { answer }),
    }
}
