//! The wire protocol between a teaching pendant and a robot over a serial link.
//!
//! Every message is one frame: its postcard serialisation, then a CRC-32, COBS-encoded and
//! ended by `0x00` (see [`write_frame`] and [`Decoder`]). The pendant sends [`ToRobot`], the
//! robot answers with [`FromRobot`]. `docs/protocol.md` lists every message with example bytes.
//!
//! With the feature `auth`, the module `auth` adds an HMAC tag, a session and a counter to
//! every payload.
//!
//! Limits: a payload is at most [`MAX_PAYLOAD`] bytes, a frame on the wire at most
//! [`MAX_FRAME`] bytes, and a world sent over the link at most [`MAX_WIRE_CELLS`] cells.

#[cfg(feature = "auth")]
pub mod auth;
pub(crate) mod frame;

use core::fmt;
use serde::{Deserialize, Serialize};

pub use frame::{Decoder, FrameError, write_frame};

/// The protocol version both ends announce in their handshake. Version 2 added the teacher of
/// each feedback, the number of teachers in [`WireHyper`], [`ToRobot::GetFit`] and
/// [`ErrorCode::BadTeacher`]; version 3 the robot's instruction NLL in [`FromRobot::Hello`]
/// and [`FromRobot::EpisodeEnd`], and the error codes from [`ErrorCode::NonFiniteWeights`] on;
/// version 4 [`ToRobot::GetWorld`] and [`FromRobot::World`] (so that a pendant that continues
/// a robot can check it holds the run's world) and [`ErrorCode::Busy`].
pub const VERSION: u16 = 4;

/// Most cells a [`ToRobot::LoadWorld`] carries (16 x 16).
pub const MAX_WIRE_CELLS: usize = 256;

/// Largest message payload in bytes (a `LoadWorld` of [`MAX_WIRE_CELLS`] cells fits).
pub const MAX_PAYLOAD: usize = MAX_WIRE_CELLS + 16;

/// Largest frame on the wire, delimiter included.
pub const MAX_FRAME: usize = frame::encoded_len(MAX_PAYLOAD);

/// Receive buffer size for a [`Decoder`]: payload and CRC.
pub const MAX_BODY: usize = MAX_PAYLOAD + frame::CRC_LEN;

/// The robot's settings as they travel on the wire: plain numbers, checked by the robot's
/// session (`session::Settings` converts to and from it), not here.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WireHyper {
    /// Discount factor.
    pub gamma: f32,
    /// Inverse temperature.
    pub beta: f32,
    /// Value iterations per solve.
    pub horizon: u16,
    /// Learning rate.
    pub alpha: f32,
    /// Gradient steps per instruction update.
    pub gradient_steps: u16,
    /// Instruction batch size.
    pub batch: u16,
    /// Instructions kept in the buffer (at most its capacity).
    pub buffer_limit: u32,
    /// Steps after which an episode ends without reaching the goal.
    pub max_steps: u16,
    /// Teachers the robot tells apart, `1..=4` (1: one teacher, no fits; a new number starts
    /// the fits over).
    pub teachers: u8,
}

/// What the teacher says about a proposal.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum WireFeedback {
    /// No feedback: the robot just takes its step.
    Nothing,
    /// "Do this instead": an action index `0..5` (Up, Right, Down, Left, Stay).
    Instruction(u8),
    /// An evaluative score of the proposed action.
    Score(f32),
}

/// Messages from the pendant to the robot.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ToRobot<'a> {
    /// Handshake; must come first. The robot answers [`FromRobot::Hello`].
    Hello {
        /// The pendant's [`VERSION`].
        version: u16,
    },
    /// Forget everything learned: weights 0, empty buffer, no episode, the learner's random
    /// stream seeded from `seed` (see [`crate::stream_rng`]). Answer: [`FromRobot::Done`].
    Reset {
        /// The run's seed.
        seed: u64,
    },
    /// Replace the world (clears the buffer). `cells` holds `rows * cols` colour digits `0..5`,
    /// row-major. Answer: [`FromRobot::Done`].
    LoadWorld {
        /// Rows.
        rows: u8,
        /// Columns.
        cols: u8,
        /// Colours, row-major.
        #[serde(borrow)]
        cells: &'a [u8],
    },
    /// Ask for the hyper-parameters. Answer: [`FromRobot::Hyper`].
    GetHyper,
    /// Set the hyper-parameters (between episodes). Answer: [`FromRobot::Done`].
    SetHyper(WireHyper),
    /// Start an episode at state `start`. Answer: the first [`FromRobot::Proposal`].
    StartEpisode {
        /// Row-major start state.
        start: u16,
    },
    /// Feedback on the proposal with sequence number `seq`. Answer: [`FromRobot::Ack`] and then
    /// either the next [`FromRobot::Proposal`] or [`FromRobot::EpisodeEnd`]. A repeated
    /// feedback for the last acknowledged proposal is not applied again: the robot repeats its
    /// answer.
    Feedback {
        /// The proposal's sequence number.
        seq: u32,
        /// The feedback.
        feedback: WireFeedback,
        /// Who gave it: `0..teachers` (see [`WireHyper::teachers`]); 0 with one teacher.
        teacher: u8,
    },
    /// Ask for the weights. Answer: [`FromRobot::Weights`].
    GetWeights,
    /// End the session: the robot answers [`FromRobot::Done`] and stops serving (a firmware
    /// exits, a host robot returns).
    Shutdown,
    /// Ask for one teacher's fit. Answer: [`FromRobot::Fit`], or [`ErrorCode::BadTeacher`]
    /// for a teacher outside `0..teachers`.
    GetFit {
        /// The teacher.
        teacher: u8,
    },
    /// Ask which world the robot holds. Answer: [`FromRobot::World`].
    GetWorld,
}

/// Why the robot refused a message. Nothing changed on the robot. On the wire a code is its
/// index in this list (postcard writes variant indices), `BadCrc` = 0; new codes are appended,
/// so that every older code keeps its byte.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ErrorCode {
    /// A frame failed its CRC.
    BadCrc,
    /// A frame was not valid COBS or shorter than its CRC.
    BadFrame,
    /// A frame was longer than [`MAX_FRAME`].
    Oversize,
    /// The payload did not deserialise as a message.
    Malformed,
    /// The message tag is unknown.
    UnknownMessage,
    /// The handshake's protocol version differs from the robot's.
    VersionMismatch,
    /// No handshake yet.
    NoHandshake,
    /// A state outside the world.
    StateOutOfRange,
    /// An action index outside `0..5`.
    BadAction,
    /// A score that is infinite or NaN.
    NonFiniteScore,
    /// Feedback for a proposal other than the outstanding one (stale or from the future).
    BadSequence,
    /// No episode is running.
    NoEpisode,
    /// An episode is running (start another or change settings only between episodes).
    EpisodeRunning,
    /// Hyper-parameters out of range.
    BadHyper,
    /// A world with a bad size, colour or no goal.
    BadWorld,
    /// A feedback's update diverged (the weights became infinite or NaN, or the values
    /// overflowed) and was undone.
    Diverged,
    /// A frame without a valid authentication tag (feature `auth`): another key, tampered,
    /// or too short to carry a tag.
    Unauthenticated,
    /// An authenticated frame of another session or with an old counter (feature `auth`):
    /// replayed, duplicated or reordered.
    Replayed,
    /// Feedback from a teacher outside `0..teachers`.
    BadTeacher,
    /// The learner met weights that are infinite or NaN. A robot keeps its weights finite, so
    /// this says that its state is damaged.
    NonFiniteWeights,
    /// A buffer limit of 0 or above the robot's buffer capacity (its `Hello`'s
    /// `buffer_capacity`).
    BufferLimit,
    /// The robot's weights cannot be solved on the new world or with the new settings: the
    /// values overflow.
    ValuesOverflow,
    /// The robot is teaching another pendant: it serves one link at a time, and answers any
    /// frame on another with this (a host robot listening on TCP does; see docs/protocol.md).
    Busy,
}

/// Messages from the robot to the pendant.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum FromRobot {
    /// Handshake answer.
    Hello {
        /// The robot's [`VERSION`].
        version: u16,
        /// Most cells its grid can hold.
        max_cells: u16,
        /// Capacity of its instruction buffer.
        buffer_capacity: u32,
        /// Episodes completed since the last reset.
        episodes: u32,
        /// Instructions in its buffer.
        buffered: u32,
        /// Mean negative log-likelihood of those instructions under its policy (0 with none),
        /// as [`FromRobot::EpisodeEnd`] reports it.
        instruction_nll: f32,
    },
    /// A command was carried out.
    Done,
    /// The hyper-parameters.
    Hyper(WireHyper),
    /// The robot is at `state` and plans `action`; it waits for feedback on `seq`.
    Proposal {
        /// Sequence number, one more than the previous proposal's.
        seq: u32,
        /// Row-major state.
        state: u16,
        /// Planned action index `0..5`.
        action: u8,
    },
    /// Feedback `seq` was applied; the weights after it.
    Ack {
        /// The feedback's sequence number.
        seq: u32,
        /// Weights after the update.
        weights: [f32; 5],
    },
    /// An episode ended (goal reached or step limit), with the metrics of the robot's policy
    /// after it.
    EpisodeEnd {
        /// Episodes completed, this one included.
        episode: u32,
        /// Steps taken in it.
        steps: u16,
        /// Whether it ended on the goal.
        reached_goal: bool,
        /// Deterministic goal success of the policy.
        goal_success: f32,
        /// Deterministic violations of the policy.
        violations: f32,
        /// Mean negative log-likelihood of the robot's buffered instructions under the policy
        /// (0 with none): `Learner::instruction_nll`, the one a learner in the pendant's
        /// process reports, over every instruction the robot holds (given by this pendant or
        /// an earlier one).
        instruction_nll: f32,
    },
    /// The weights.
    Weights([f32; 5]),
    /// A message was refused.
    Error {
        /// Why.
        code: ErrorCode,
        /// The sequence number concerned (the outstanding one for [`ErrorCode::BadSequence`]),
        /// otherwise 0.
        seq: u32,
    },
    /// One teacher's fit of the reward weights (with one teacher, the joint weights: they
    /// are that teacher's fit).
    Fit {
        /// The teacher.
        teacher: u8,
        /// Teachers the robot tells apart.
        teachers: u8,
        /// The fit's weights.
        weights: [f32; 5],
    },
    /// The world the robot holds: its size and [`world_crc`] of its cells.
    World {
        /// Rows.
        rows: u16,
        /// Columns.
        cols: u16,
        /// CRC-32/ISO-HDLC of the colour digits `0..5`, one byte a cell, row-major.
        crc: u32,
    },
}

/// The digest of a world's cells that [`FromRobot::World`] carries: the CRC-32/ISO-HDLC (the
/// frames' CRC) of its colour digits, one byte a cell, row-major.
pub fn world_crc(cells: impl IntoIterator<Item = u8>) -> u32 {
    let mut digest = frame::CRC32.digest();
    for c in cells {
        digest.update(&[c]);
    }
    digest.finalize()
}

/// Why a message could not be encoded or decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WireError {
    /// Framing failed.
    Frame(FrameError),
    /// The payload does not deserialise.
    Malformed,
    /// The first byte is not a known message tag.
    UnknownMessage,
    /// The message does not fit [`MAX_PAYLOAD`] or the output buffer.
    TooLarge,
    /// The frame could not be sealed (feature `auth`: e.g. the counter is used up).
    #[cfg(feature = "auth")]
    Auth(auth::AuthError),
}

impl From<FrameError> for WireError {
    fn from(e: FrameError) -> Self {
        WireError::Frame(e)
    }
}

impl WireError {
    /// The error code the robot answers this error with.
    pub fn code(self) -> ErrorCode {
        match self {
            WireError::Frame(FrameError::Crc) => ErrorCode::BadCrc,
            WireError::Frame(FrameError::Oversize) => ErrorCode::Oversize,
            WireError::Frame(_) => ErrorCode::BadFrame,
            WireError::Malformed | WireError::TooLarge => ErrorCode::Malformed,
            WireError::UnknownMessage => ErrorCode::UnknownMessage,
            #[cfg(feature = "auth")]
            WireError::Auth(e) => e.code(),
        }
    }
}

impl fmt::Display for WireError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WireError::Frame(e) => e.fmt(f),
            WireError::Malformed => f.write_str("malformed message"),
            WireError::UnknownMessage => f.write_str("unknown message tag"),
            WireError::TooLarge => f.write_str("message too large"),
            #[cfg(feature = "auth")]
            WireError::Auth(e) => e.fmt(f),
        }
    }
}

impl core::error::Error for WireError {}

/// Number of [`ToRobot`] variants (tags `0..=10`).
const TO_ROBOT_TAGS: u8 = 11;
/// Number of [`FromRobot`] variants (tags `0..=9`).
const FROM_ROBOT_TAGS: u8 = 10;

/// Serialises `msg` and frames it into `out`; returns the frame's length (delimiter included).
pub fn write_message<T: Serialize>(msg: &T, out: &mut [u8]) -> Result<usize, WireError> {
    let mut payload = [0u8; MAX_PAYLOAD];
    let used = postcard::to_slice(msg, &mut payload)
        .map_err(|_| WireError::TooLarge)?
        .len();
    let payload = payload.get(..used).ok_or(WireError::TooLarge)?;
    frame::write_frame(payload, out).map_err(|_| WireError::TooLarge)
}

fn check_tag(payload: &[u8], tags: u8) -> Result<(), WireError> {
    match payload.first() {
        Some(&t) if t < tags => Ok(()),
        Some(_) => Err(WireError::UnknownMessage),
        None => Err(WireError::Malformed),
    }
}

/// Deserialises a pendant message from a frame's payload. Trailing bytes are an error.
pub fn decode_to_robot(payload: &[u8]) -> Result<ToRobot<'_>, WireError> {
    check_tag(payload, TO_ROBOT_TAGS)?;
    match postcard::take_from_bytes(payload) {
        Ok((msg, [])) => Ok(msg),
        _ => Err(WireError::Malformed),
    }
}

/// Deserialises a robot message from a frame's payload. Trailing bytes are an error.
pub fn decode_from_robot(payload: &[u8]) -> Result<FromRobot, WireError> {
    check_tag(payload, FROM_ROBOT_TAGS)?;
    match postcard::take_from_bytes(payload) {
        Ok((msg, [])) => Ok(msg),
        _ => Err(WireError::Malformed),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip_to(msg: ToRobot<'_>) {
        let mut out = [0u8; MAX_FRAME];
        let n = write_message(&msg, &mut out).unwrap();
        let mut d = Decoder::<MAX_BODY>::new();
        let mut got = None;
        for &b in &out[..n] {
            if let Some(r) = d.feed(b) {
                let payload = r.unwrap();
                got = Some(decode_to_robot(payload).unwrap() == msg);
            }
        }
        assert_eq!(got, Some(true), "{msg:?}");
    }

    fn round_trip_from(msg: FromRobot) {
        let mut out = [0u8; MAX_FRAME];
        let n = write_message(&msg, &mut out).unwrap();
        let mut d = Decoder::<MAX_BODY>::new();
        let mut got = None;
        for &b in &out[..n] {
            if let Some(r) = d.feed(b) {
                got = Some(decode_from_robot(r.unwrap()).unwrap());
            }
        }
        assert_eq!(got, Some(msg));
    }

    fn hyper() -> WireHyper {
        WireHyper {
            gamma: 0.9,
            beta: 10.0,
            horizon: 50,
            alpha: 0.001,
            gradient_steps: 100,
            batch: 100,
            buffer_limit: 10_000,
            max_steps: 100,
            teachers: 1,
        }
    }

    #[test]
    fn every_message_round_trips() {
        let cells = [0u8; MAX_WIRE_CELLS];
        for msg in [
            ToRobot::Hello { version: VERSION },
            ToRobot::Reset { seed: u64::MAX },
            ToRobot::LoadWorld {
                rows: 16,
                cols: 16,
                cells: &cells,
            },
            ToRobot::GetHyper,
            ToRobot::SetHyper(hyper()),
            ToRobot::StartEpisode { start: 7 },
            ToRobot::Feedback {
                seq: 3,
                feedback: WireFeedback::Instruction(2),
                teacher: 0,
            },
            ToRobot::Feedback {
                seq: 4,
                feedback: WireFeedback::Score(-1.5),
                teacher: 0,
            },
            ToRobot::Feedback {
                seq: 5,
                feedback: WireFeedback::Nothing,
                teacher: 0,
            },
            ToRobot::GetWeights,
            ToRobot::Shutdown,
            ToRobot::GetFit { teacher: 3 },
            ToRobot::GetWorld,
        ] {
            round_trip_to(msg);
        }
        for msg in [
            FromRobot::Hello {
                version: VERSION,
                max_cells: 50,
                buffer_capacity: 2048,
                episodes: 3,
                buffered: 9,
                instruction_nll: 1.25,
            },
            FromRobot::Done,
            FromRobot::Hyper(hyper()),
            FromRobot::Proposal {
                seq: 1,
                state: 49,
                action: 4,
            },
            FromRobot::Ack {
                seq: 1,
                weights: [0.5, -1.0, 2.0, f32::MIN_POSITIVE, -0.0],
            },
            FromRobot::EpisodeEnd {
                episode: 1,
                steps: 100,
                reached_goal: false,
                goal_success: 0.25,
                violations: 1.5,
                instruction_nll: 0.75,
            },
            FromRobot::Weights([1.0; 5]),
            FromRobot::Error {
                code: ErrorCode::BadSequence,
                seq: 9,
            },
            FromRobot::Error {
                code: ErrorCode::ValuesOverflow,
                seq: 0,
            },
            FromRobot::Error {
                code: ErrorCode::Busy,
                seq: 0,
            },
            FromRobot::World {
                rows: 256,
                cols: 1,
                crc: u32::MAX,
            },
        ] {
            round_trip_from(msg);
        }
    }

    /// Codes are appended: every code keeps the byte it had in the version that added it.
    #[test]
    fn error_codes_keep_their_bytes() {
        for (code, byte) in [
            (ErrorCode::BadCrc, 0u8),
            (ErrorCode::Diverged, 15),
            (ErrorCode::BadTeacher, 18),
            (ErrorCode::NonFiniteWeights, 19),
            (ErrorCode::BufferLimit, 20),
            (ErrorCode::ValuesOverflow, 21),
            (ErrorCode::Busy, 22),
        ] {
            let mut buf = [0u8; 4];
            let used = postcard::to_slice(&FromRobot::Error { code, seq: 0 }, &mut buf).unwrap();
            assert_eq!(used, [7, byte, 0], "{code:?}");
        }
        assert_eq!(decode_from_robot(&[7, 23, 0]), Err(WireError::Malformed));
    }

    /// The digest is the frames' CRC of the colour digits (zlib's `crc32`).
    #[test]
    fn a_worlds_digest_is_the_crc_of_its_digits() {
        assert_eq!(world_crc([]), 0);
        assert_eq!(world_crc(*b"123456789"), 0xCBF4_3926);
        assert_ne!(world_crc([0, 4]), world_crc([4, 0]));
    }

    #[test]
    fn largest_message_fits() {
        let cells = [4u8; MAX_WIRE_CELLS];
        let msg = ToRobot::LoadWorld {
            rows: 16,
            cols: 16,
            cells: &cells,
        };
        let mut out = [0u8; MAX_FRAME];
        let n = write_message(&msg, &mut out).unwrap();
        assert!(n <= MAX_FRAME);
        let too_many = [4u8; MAX_PAYLOAD];
        let msg = ToRobot::LoadWorld {
            rows: 16,
            cols: 16,
            cells: &too_many,
        };
        assert_eq!(write_message(&msg, &mut out), Err(WireError::TooLarge));
    }

    #[test]
    fn bad_payloads_are_errors() {
        assert_eq!(decode_to_robot(&[]), Err(WireError::Malformed));
        assert_eq!(decode_to_robot(&[11]), Err(WireError::UnknownMessage));
        assert_eq!(decode_to_robot(&[10]), Ok(ToRobot::GetWorld));
        assert_eq!(decode_to_robot(&[9, 3]), Ok(ToRobot::GetFit { teacher: 3 }));
        assert_eq!(decode_to_robot(&[0xFF, 1]), Err(WireError::UnknownMessage));
        // Hello without its version.
        assert_eq!(decode_to_robot(&[0]), Err(WireError::Malformed));
        // GetHyper with a trailing byte.
        assert_eq!(decode_to_robot(&[3, 0]), Err(WireError::Malformed));
        assert_eq!(decode_to_robot(&[3]), Ok(ToRobot::GetHyper));
        // Feedback with an unknown feedback kind.
        assert_eq!(decode_to_robot(&[6, 1, 3]), Err(WireError::Malformed));
        assert_eq!(decode_from_robot(&[10]), Err(WireError::UnknownMessage));
        // World without its fields.
        assert_eq!(decode_from_robot(&[9]), Err(WireError::Malformed));
        // Feedback without its teacher (a version-1 pendant's).
        assert_eq!(decode_to_robot(&[6, 1, 0]), Err(WireError::Malformed));
    }
}
