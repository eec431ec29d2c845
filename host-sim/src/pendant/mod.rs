//! The pendant's side of a link: a client of the robot on the other side
//! ([`RobotLink`], `client.rs`: framing, authentication, adaptive retransmission, `rto.rs`)
//! and that robot as the learner of a run ([`RemoteAgent`], `agent.rs`: continue or reset, the
//! mirror of its policy, waiting for a robot that restarts).

mod agent;
mod client;
pub mod rto;

pub use agent::{Connected, Reconnect, RemoteAgent, Said, Start};
pub use client::RobotLink;

use crate::link::LinkError;
use crate::run::RunError;
use std::io::ErrorKind;
use std::time::Duration;
use tutelage_core::wire::auth::AuthError;
use tutelage_core::wire::{ErrorCode, FromRobot, WireError, WireHyper};
use tutelage_core::{Action, PlanError, SettingsError, Weights};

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
    /// A robot that holds teaching was taught with other settings than the run's.
    #[error("the robot was taught with other settings ({robot:?}) than this run's ({run:?})")]
    SettingsDiffer {
        /// The robot's.
        robot: Box<WireHyper>,
        /// The run's.
        run: Box<WireHyper>,
    },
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
