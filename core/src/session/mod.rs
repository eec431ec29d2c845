//! The robot's side of a teaching session: frames in, frames out, no I/O.
//!
//! A [`Session`] owns a [`Learner`] and its world. It answers each pendant message with up to
//! two robot messages ([`Replies`]):
//!
//! ```text
//! Hello            -> Hello                      (must come first; versions must match)
//! Shutdown         -> Done                       (the robot stops serving)
//! Reset / LoadWorld / SetHyper -> Done           (between episodes)
//! StartEpisode s   -> Proposal(seq, s, a)        (a = the learner's greedy action at s;
//!                                                 repeated as long as no feedback came)
//! Feedback(seq, f) -> Ack(seq, weights), then Proposal(seq + 1, s', a') or EpisodeEnd
//! GetHyper / GetWeights / GetFit / GetWorld -> Hyper / Weights / Fit / World
//! ```
//!
//! An episode is exactly a training episode (docs/model.md, "Episodes and runs"): feedback on
//! the announced action is applied, then the robot takes the announced action; the episode ends
//! on entering a goal cell or after `max_steps` steps, and the metrics of the policy are
//! reported.
//!
//! Every message that cannot be carried out gets [`FromRobot::Error`] and changes nothing.
//! Sequence numbers make feedback idempotent: a feedback for the outstanding proposal is
//! applied once; a repeat of the last applied feedback is answered with the same replies again
//! (so a pendant may retransmit when an answer is lost) and any other number is refused.

mod settings;

pub use settings::{Settings, SettingsError};

use crate::buffer::Instruction;
use crate::learn::{Hyper, LearnError, Learner, Weights};
use crate::metrics;
use crate::random::{Stream, StreamRng};
use crate::teachers::{Fit, Fits, MAX_TEACHERS, Teacher};
use crate::wire::{self, ErrorCode, FrameError, FromRobot, ToRobot, VERSION, WireFeedback};
use crate::world::{Action, Colour, Grid};
use heapless::Vec;
use rand_xorshift::XorShiftRng;

/// The answers to one message: at most two frames.
pub type Replies = Vec<FromRobot, 2>;

/// Default step limit of an episode (docs/model.md, "Episodes": 100).
pub const DEFAULT_MAX_STEPS: u16 = 100;

/// The running episode, if `running`. (A flag, not an `Option<Episode>`: that one's `None`
/// would not be zero bytes, see [`StaticSession`].)
#[derive(Clone, Copy, Debug)]
struct Episode {
    running: bool,
    state: u16,
    steps: u16,
    action: Action,
}

impl Episode {
    const NONE: Episode = Episode {
        running: false,
        state: 0,
        steps: 0,
        action: Action::Up,
    };
}

/// The answers to the last applied feedback, repeated for a duplicate of it, if `applied`. (A
/// flag, not an `Option<(u32, Replies)>`: that one's `None` would not be zero bytes, see
/// [`StaticSession`].)
#[derive(Clone, Debug)]
struct LastFeedback {
    applied: bool,
    seq: u32,
    replies: Replies,
}

impl LastFeedback {
    const NONE: LastFeedback = LastFeedback {
        applied: false,
        seq: 0,
        replies: Replies::new(),
    };

    /// The answers to feedback number `seq`, if it was the last applied.
    fn to(&self, seq: u32) -> Option<&Replies> {
        (self.applied && self.seq == seq).then_some(&self.replies)
    }
}

/// The learner stream a zeroed session holds until it is booted: all zero bytes.
const ZERO_STREAM: StreamRng = StreamRng::new(0, Stream::Learner);

/// A session's authentication: none, or every frame through a channel. (Not an
/// `Option<Channel>`, whose `None` would not be zero bytes, see [`StaticSession`].)
#[cfg(feature = "auth")]
#[derive(Debug)]
struct Auth {
    on: bool,
    channel: crate::wire::auth::Channel,
}

/// Everything a robot keeps across a restart, as one plain value: what a snapshot stores
/// ([`Session::state`] gives it, [`Session::restore`] takes it back).
///
/// The instructions are an iterator (oldest first), so that neither side copies the buffer:
/// [`Session::state`] reads them from the session, a snapshot from its record.
#[derive(Clone, Debug)]
pub struct State<const N: usize, I> {
    /// The world.
    pub grid: Grid<N>,
    /// Hyper-parameters, buffer limit and episode length.
    pub settings: Settings,
    /// Reward weights.
    pub weights: Weights,
    /// The learner's random stream: what it draws next.
    pub rng: XorShiftRng,
    /// Episodes completed since the last reset.
    pub episodes: u32,
    /// Sequence number of the latest proposal (0 before the first).
    pub seq: u32,
    /// Authenticated sessions opened in the robot's lifetime (see [`Session::sessions`]).
    pub sessions: u32,
    /// The teachers' fits (none with one teacher), their random streams as states.
    pub fits: Fits<XorShiftRng>,
    /// The buffered instructions, oldest first.
    pub instructions: I,
}

/// The robot's session state machine for grids of up to `N` cells and `B` buffered
/// instructions.
#[derive(Debug)]
pub struct Session<const N: usize, const B: usize> {
    learner: Learner<N, B, StreamRng>,
    greeted: bool,
    max_steps: u16,
    episodes: u32,
    episode: Episode,
    /// Sequence number of the latest proposal (0 before the first).
    seq: u32,
    /// The last applied feedback's number and answers, repeated for a duplicate.
    last: LastFeedback,
    shut_down: bool,
    /// Bumped by every change of the state a snapshot holds.
    revision: u32,
    /// Authenticated sessions opened in the robot's lifetime (saved in snapshots, so that
    /// session numbers never repeat); 0 without authentication.
    sessions: u32,
    /// With a pairing key: the authentication of every frame in and out.
    #[cfg(feature = "auth")]
    auth: Auth,
}

fn one(msg: FromRobot) -> Replies {
    let mut r = Replies::new();
    let pushed = r.push(msg);
    debug_assert!(pushed.is_ok(), "an empty Replies has room for one");
    r
}

fn error(code: ErrorCode) -> Replies {
    one(FromRobot::Error { code, seq: 0 })
}

/// The code that tells a pendant why the learner refused: one per [`LearnError`], so that the
/// wire says what happened (docs/protocol.md, "Error codes").
fn refusal(e: LearnError) -> ErrorCode {
    match e {
        LearnError::StateOutOfRange => ErrorCode::StateOutOfRange,
        LearnError::NonFiniteScore => ErrorCode::NonFiniteScore,
        LearnError::NonFiniteWeights => ErrorCode::NonFiniteWeights,
        LearnError::Diverged => ErrorCode::Diverged,
        LearnError::BufferLimit => ErrorCode::BufferLimit,
        LearnError::NoSuchTeacher => ErrorCode::BadTeacher,
    }
}

/// [`refusal`] for a new world or new settings, which are only solved, never learnt from: the
/// one way such a solve diverges is values that overflow.
fn unsolvable(e: LearnError) -> ErrorCode {
    match e {
        LearnError::Diverged => ErrorCode::ValuesOverflow,
        e => refusal(e),
    }
}

impl<const N: usize, const B: usize> Session<N, B> {
    /// A session on `grid` with hyper-parameters `hyper`, as after `Reset { seed }`: the
    /// buffer limit is the capacity `B`, episodes last at most [`DEFAULT_MAX_STEPS`] steps.
    pub fn new(grid: Grid<N>, hyper: Hyper, seed: u64) -> Self {
        let mut session = Self::zeroed();
        session.boot(grid, hyper, seed);
        session
    }

    /// All zero bytes: no world, zeroed hyper-parameters (it breaks the learner's invariants
    /// until [`Session::boot`]; only [`StaticSession`] holds one).
    const fn zeroed() -> Self {
        Session {
            learner: Learner::zeroed(ZERO_STREAM, [ZERO_STREAM; MAX_TEACHERS]),
            greeted: false,
            max_steps: 0,
            episodes: 0,
            episode: Episode::NONE,
            seq: 0,
            last: LastFeedback::NONE,
            shut_down: false,
            revision: 0,
            sessions: 0,
            #[cfg(feature = "auth")]
            auth: Auth {
                on: false,
                channel: crate::wire::auth::Channel::placeholder(),
            },
        }
    }

    /// Puts the session in the state of `Session::new(grid, hyper, seed)`, in place.
    fn boot(&mut self, grid: Grid<N>, hyper: Hyper, seed: u64) {
        let limit = u32::try_from(B).unwrap_or(u32::MAX);
        let settings = Settings::unchecked(hyper, limit, DEFAULT_MAX_STEPS);
        // Zero weights always solve and `B` is within the capacity, so this cannot fail; if it
        // did, the session would keep no world and refuse to start episodes.
        let rng = StreamRng::new(seed, Stream::Learner).state();
        let restored = self.restore(State {
            grid,
            settings,
            weights: [0.0; 5],
            fits: Fits::none(&rng),
            rng,
            episodes: 0,
            seq: 0,
            sessions: self.sessions,
            instructions: core::iter::empty(),
        });
        debug_assert!(restored.is_ok(), "a new session failed: {restored:?}");
        self.revision = self.revision.wrapping_add(1);
    }

    /// Loads `grid` (between episodes), as a pendant's `LoadWorld` does: the buffer is
    /// cleared and the policy solved.
    pub fn load(&mut self, grid: Grid<N>) -> Result<(), ErrorCode> {
        if self.episode.running {
            return Err(ErrorCode::EpisodeRunning);
        }
        self.learner.set_grid(grid).map_err(unsolvable)?;
        self.touch();
        Ok(())
    }

    /// A number that changes whenever the state a snapshot holds changes (weights, buffer,
    /// random stream, world, settings, counters). A robot that saved at revision `r` needs to
    /// save again when `revision() != r`; reads (`GetWeights`, repeated answers) leave it
    /// alone. It is not itself saved.
    pub fn revision(&self) -> u32 {
        self.revision
    }

    fn touch(&mut self) {
        self.revision = self.revision.wrapping_add(1);
    }

    /// Whether the pendant has ended the session with [`ToRobot::Shutdown`].
    pub fn is_shut_down(&self) -> bool {
        self.shut_down
    }

    /// The learner (read only: every change goes through a message, so that the protocol's
    /// checks and the snapshot's revision always apply).
    pub fn learner(&self) -> &Learner<N, B, StreamRng> {
        &self.learner
    }

    /// The learner, mutably, for the firmware's benchmark only: changes made here bypass the
    /// protocol's checks and the revision (e.g. mid-episode). Not part of the stable API.
    #[cfg(feature = "bench-hooks")]
    pub fn learner_for_benchmarks(&mut self) -> &mut Learner<N, B, StreamRng> {
        &mut self.learner
    }

    /// The settings: hyper-parameters, buffer limit and episode length.
    pub fn settings(&self) -> Settings {
        let limit = u32::try_from(self.learner.buffer().limit()).unwrap_or(u32::MAX);
        // A booted session holds valid settings (only `StaticSession` holds an unbooted one,
        // and never shows it).
        Settings::unchecked(*self.learner.hyper(), limit, self.max_steps)
    }

    /// Episodes completed since the last reset.
    pub fn episodes(&self) -> u32 {
        self.episodes
    }

    /// Whether an episode is running.
    pub fn in_episode(&self) -> bool {
        self.episode.running
    }

    /// Sequence number of the latest proposal (0 before the first).
    pub fn last_seq(&self) -> u32 {
        self.seq
    }

    /// Authenticated sessions opened in the robot's lifetime (feature `auth`: see
    /// `wire::auth`); 0 without it.
    pub fn sessions(&self) -> u32 {
        self.sessions
    }

    /// Whether frames must be authenticated (`Session::require_key`, feature `auth`).
    pub fn is_keyed(&self) -> bool {
        #[cfg(feature = "auth")]
        if self.auth.on {
            return true;
        }
        false
    }

    /// The longest frame body (payload and CRC) this session accepts: [`wire::MAX_BODY`], or
    /// `wire::auth::MAX_SEALED_BODY` with a key. Frames longer than that are answered
    /// [`ErrorCode::Oversize`] (a receiver sets its decoder's limit to it).
    pub fn max_body(&self) -> usize {
        #[cfg(feature = "auth")]
        if self.auth.on {
            return crate::wire::auth::MAX_SEALED_BODY;
        }
        wire::MAX_BODY
    }

    /// From now on, accepts only frames authenticated with `key` and seals every answer
    /// ([`Session::write_reply`]); session numbers go on from [`Session::sessions`]. Frames
    /// are then up to [`Session::max_body`] long and answers need up to
    /// `auth::MAX_SEALED_FRAME` bytes.
    ///
    /// A robot with a key must save its snapshot whenever [`Session::revision`] changes after a
    /// handshake, before it sends the answer ([`crate::snapshot::Autosave`] does, even
    /// mid-episode); otherwise a restarted robot could reuse a session number and accept
    /// recorded frames.
    #[cfg(feature = "auth")]
    pub fn require_key(&mut self, key: crate::wire::auth::Key) {
        self.auth = Auth {
            on: true,
            channel: crate::wire::auth::Channel::robot(key, self.sessions),
        };
    }

    /// Frames `reply` into `out` as the pendant expects it: sealed if the session has a key
    /// (`Session::require_key`, feature `auth`), plain otherwise. Returns the frame's length.
    pub fn write_reply(
        &mut self,
        reply: &FromRobot,
        out: &mut [u8],
    ) -> Result<usize, wire::WireError> {
        #[cfg(feature = "auth")]
        if self.auth.on {
            return crate::wire::auth::write_sealed(reply, &mut self.auth.channel, out)
                .map_err(wire::WireError::Auth);
        }
        wire::write_message(reply, out)
    }

    /// Answers one frame's payload, or the error its decoder reported. With a key, the payload
    /// is opened first: a frame that fails authentication is answered with an error and
    /// changes nothing. A payload longer than this session accepts ([`Session::max_body`]) is
    /// answered [`ErrorCode::Oversize`].
    pub fn handle_frame(&mut self, frame: Result<&[u8], FrameError>) -> Replies {
        if let Ok(payload) = frame
            && payload.len() + wire::frame::CRC_LEN > self.max_body()
        {
            return error(ErrorCode::Oversize);
        }
        #[cfg(feature = "auth")]
        let frame = match (self.auth.on, frame) {
            (true, Ok(payload)) => match self.auth.channel.open(payload) {
                Ok(opened) => {
                    if opened.handshake {
                        self.sessions = self.auth.channel.sessions();
                        self.touch();
                    }
                    Ok(opened.message)
                }
                Err(e) => return error(e.code()),
            },
            (_, frame) => frame,
        };
        match frame
            .map_err(wire::WireError::from)
            .and_then(wire::decode_to_robot)
        {
            Ok(msg) => self.handle(&msg),
            Err(e) => error(e.code()),
        }
    }

    /// Answers one message.
    pub fn handle(&mut self, msg: &ToRobot<'_>) -> Replies {
        let result = match *msg {
            ToRobot::Hello { version } => self.hello(version),
            _ if !self.greeted => Err(ErrorCode::NoHandshake),
            ToRobot::Feedback {
                seq,
                feedback,
                teacher,
            } => self.feedback(seq, feedback, teacher),
            ToRobot::GetHyper => Ok(one(FromRobot::Hyper(self.wire_settings()))),
            ToRobot::GetWeights => Ok(one(FromRobot::Weights(*self.learner.weights()))),
            ToRobot::GetFit { teacher } => self.fit(teacher).map(one),
            ToRobot::GetWorld => Ok(one(self.world())),
            // A repeated start whose proposal was lost gets the same proposal again: as long as
            // the episode started at that state and no feedback came.
            ToRobot::StartEpisode { start } => match self.episode {
                Episode {
                    running: true,
                    steps: 0,
                    state,
                    action,
                } if state == start => Ok(one(FromRobot::Proposal {
                    seq: self.seq,
                    state: start,
                    action: action as u8,
                })),
                Episode { running: true, .. } => Err(ErrorCode::EpisodeRunning),
                _ => self.start(start),
            },
            ToRobot::Shutdown => {
                self.shut_down = true;
                Ok(one(FromRobot::Done))
            }
            // Everything below changes what an episode means: only between episodes.
            _ if self.episode.running => Err(ErrorCode::EpisodeRunning),
            ToRobot::Reset { seed } => {
                self.learner.reset(StreamRng::new(seed, Stream::Learner));
                self.episodes = 0;
                self.last = LastFeedback::NONE;
                self.touch();
                Ok(one(FromRobot::Done))
            }
            ToRobot::LoadWorld { rows, cols, cells } => self.load_world(rows, cols, cells),
            ToRobot::SetHyper(h) => self.set_settings(h),
        };
        result.unwrap_or_else(error)
    }

    fn hello(&mut self, version: u16) -> Result<Replies, ErrorCode> {
        if version != VERSION {
            return Err(ErrorCode::VersionMismatch);
        }
        self.greeted = true;
        Ok(one(FromRobot::Hello {
            version: VERSION,
            max_cells: u16::try_from(N).unwrap_or(u16::MAX),
            buffer_capacity: u32::try_from(B).unwrap_or(u32::MAX),
            episodes: self.episodes,
            buffered: u32::try_from(self.learner.buffer().len()).unwrap_or(u32::MAX),
            instruction_nll: self.learner.instruction_nll(),
        }))
    }

    /// The state a snapshot keeps (see [`State`]).
    pub fn state(&self) -> State<N, impl Iterator<Item = Instruction> + Clone + '_> {
        State {
            grid: *self.learner.grid(),
            settings: self.settings(),
            weights: *self.learner.weights(),
            rng: self.learner.rng().state(),
            episodes: self.episodes,
            seq: self.seq,
            sessions: self.sessions,
            // Cannot fail: the learner's fits are valid.
            fits: Fits::from_fits(
                self.learner.fits().iter().map(|f| Fit {
                    weights: f.weights,
                    rng: f.rng.state(),
                }),
                &self.learner.rng().state(),
            )
            .unwrap_or_else(|_| {
                debug_assert!(false, "the learner's fits are valid");
                Fits::none(&self.learner.rng().state())
            }),
            instructions: self.learner.buffer().iter(),
        }
    }

    /// Puts back a saved state: the learner as [`Learner::restore`], the settings and the
    /// counters. The session then waits for a new handshake, with no episode running; its key
    /// (if any) stays, its session numbers go on from `state.sessions`. On error nothing
    /// changes; instructions beyond the buffer limit are dropped oldest first.
    pub fn restore<I>(&mut self, state: State<N, I>) -> Result<(), LearnError>
    where
        I: Iterator<Item = Instruction> + Clone,
    {
        let limit = usize::try_from(state.settings.buffer_limit()).unwrap_or(usize::MAX);
        let fits = Fits::from_fits(
            state.fits.iter().map(|f| Fit {
                weights: f.weights,
                rng: StreamRng::from_state(f.rng.clone()),
            }),
            &StreamRng::from_state(state.rng.clone()),
        )
        .map_err(|_| LearnError::NoSuchTeacher)?;
        if !fits.all_finite() {
            return Err(LearnError::NonFiniteWeights);
        }
        self.learner.restore(
            state.grid,
            *state.settings.hyper(),
            state.weights,
            StreamRng::from_state(state.rng),
            limit,
            state.instructions,
        )?;
        // Cannot fail: checked above.
        let set = self.learner.set_fits(fits);
        debug_assert!(set.is_ok(), "the fits were checked above: {set:?}");
        self.max_steps = state.settings.max_steps();
        self.episodes = state.episodes;
        self.seq = state.seq;
        self.episode = Episode::NONE;
        self.last = LastFeedback::NONE;
        self.greeted = false;
        self.shut_down = false;
        self.sessions = state.sessions;
        #[cfg(feature = "auth")]
        if self.auth.on {
            self.auth.channel.restart(state.sessions);
        }
        Ok(())
    }

    /// The settings as the wire carries them, with the number of teachers.
    fn wire_settings(&self) -> wire::WireHyper {
        wire::WireHyper {
            teachers: u8::try_from(self.learner.teachers()).unwrap_or(1),
            ..self.settings().into()
        }
    }

    /// The world's size and digest, as [`FromRobot::World`] carries them.
    fn world(&self) -> FromRobot {
        let grid = self.learner.grid();
        FromRobot::World {
            rows: u16::try_from(grid.rows()).unwrap_or(u16::MAX),
            cols: u16::try_from(grid.cols()).unwrap_or(u16::MAX),
            crc: wire::world_crc(grid.kinds().iter().copied()),
        }
    }

    fn fit(&self, teacher: u8) -> Result<FromRobot, ErrorCode> {
        let t = Teacher::new(teacher).ok_or(ErrorCode::BadTeacher)?;
        let weights = match self.learner.fits().get(t) {
            Some(fit) => fit.weights,
            None if t == Teacher::FIRST => *self.learner.weights(),
            None => return Err(ErrorCode::BadTeacher),
        };
        Ok(FromRobot::Fit {
            teacher,
            teachers: u8::try_from(self.learner.teachers()).unwrap_or(1),
            weights,
        })
    }

    fn set_settings(&mut self, w: wire::WireHyper) -> Result<Replies, ErrorCode> {
        let settings = Settings::try_from(w).map_err(|e| match e {
            SettingsError::BufferLimit => ErrorCode::BufferLimit,
            SettingsError::Hyper(_) | SettingsError::MaxSteps => ErrorCode::BadHyper,
        })?;
        let limit = match usize::try_from(settings.buffer_limit()) {
            Ok(limit) if limit <= B => limit,
            _ => return Err(ErrorCode::BufferLimit),
        };
        if !(1..=MAX_TEACHERS).contains(&usize::from(w.teachers)) {
            return Err(ErrorCode::BadHyper);
        }
        self.learner
            .set_hyper(*settings.hyper())
            .map_err(unsolvable)?;
        // Cannot fail: the limit and the number of teachers were checked above.
        let limited = self.learner.set_buffer_limit(limit);
        debug_assert!(limited.is_ok(), "the limit was checked above: {limited:?}");
        let taught = self.learner.set_teachers(usize::from(w.teachers));
        debug_assert!(
            taught.is_ok(),
            "the teachers were checked above: {taught:?}"
        );
        self.max_steps = settings.max_steps();
        self.touch();
        Ok(one(FromRobot::Done))
    }

    fn load_world(&mut self, rows: u8, cols: u8, cells: &[u8]) -> Result<Replies, ErrorCode> {
        let mut colours = [Colour::White; N];
        if cells.len() > N {
            return Err(ErrorCode::BadWorld);
        }
        for (c, &d) in colours.iter_mut().zip(cells) {
            *c = Colour::from_index(usize::from(d)).ok_or(ErrorCode::BadWorld)?;
        }
        let grid = Grid::new(
            usize::from(rows),
            usize::from(cols),
            colours.get(..cells.len()).unwrap_or(&[]),
        )
        .map_err(|_| ErrorCode::BadWorld)?;
        self.load(grid)?;
        Ok(one(FromRobot::Done))
    }

    fn propose(&mut self, state: u16, steps: u16) -> Result<FromRobot, ErrorCode> {
        let action = self.learner.act(usize::from(state)).map_err(refusal)?;
        self.seq = self.seq.wrapping_add(1);
        self.touch();
        self.episode = Episode {
            running: true,
            state,
            steps,
            action,
        };
        Ok(FromRobot::Proposal {
            seq: self.seq,
            state,
            action: action as u8,
        })
    }

    fn start(&mut self, start: u16) -> Result<Replies, ErrorCode> {
        Ok(one(self.propose(start, 0)?))
    }

    fn feedback(
        &mut self,
        seq: u32,
        feedback: WireFeedback,
        teacher: u8,
    ) -> Result<Replies, ErrorCode> {
        if let Some(replies) = self.last.to(seq) {
            return Ok(replies.clone());
        }
        let ep = self.episode;
        if !ep.running {
            return Err(ErrorCode::NoEpisode);
        }
        if seq != self.seq {
            return Ok(one(FromRobot::Error {
                code: ErrorCode::BadSequence,
                seq: self.seq,
            }));
        }
        let s = usize::from(ep.state);
        let t = Teacher::new(teacher)
            .filter(|t| t.index() < self.learner.teachers())
            .ok_or(ErrorCode::BadTeacher)?;
        let applied = match feedback {
            WireFeedback::Nothing => Ok(()),
            WireFeedback::Instruction(a) => match Action::from_index(usize::from(a)) {
                Some(a) => self.learner.instruct_by(t, s, a).map_err(refusal),
                None => Err(ErrorCode::BadAction),
            },
            WireFeedback::Score(f) if !f.is_finite() => Err(ErrorCode::NonFiniteScore),
            WireFeedback::Score(f) => self.learner.score_by(t, s, ep.action, f).map_err(refusal),
        };
        applied?;
        self.touch();

        let mut replies = one(FromRobot::Ack {
            seq,
            weights: *self.learner.weights(),
        });
        let grid = *self.learner.grid();
        let next = grid.next(s, ep.action);
        let steps = ep.steps.saturating_add(1);
        let reached_goal = grid.is_goal(next);
        let follow = if reached_goal || steps >= self.max_steps {
            self.episode = Episode::NONE;
            self.episodes = self.episodes.wrapping_add(1);
            // Cannot fail: after a successful update the learner's policy is solved.
            let m = metrics::measure(&grid, self.learner.policy());
            debug_assert!(m.is_ok(), "the policy of an updated learner is solved");
            let m = m.unwrap_or_default();
            FromRobot::EpisodeEnd {
                episode: self.episodes,
                steps,
                reached_goal,
                goal_success: m.goal_success,
                violations: m.violations,
                instruction_nll: self.learner.instruction_nll(),
            }
        } else {
            // `next` is a cell of the grid, so it fits in u16 and proposing cannot fail.
            let proposal = u16::try_from(next)
                .map_err(|_| ErrorCode::StateOutOfRange)
                .and_then(|next| self.propose(next, steps));
            debug_assert!(
                proposal.is_ok(),
                "the next cell of a grid cell is a grid cell"
            );
            match proposal {
                Ok(p) => p,
                Err(code) => FromRobot::Error { code, seq: 0 },
            }
        };
        let pushed = replies.push(follow);
        debug_assert!(pushed.is_ok(), "the Ack and its follow-up are two replies");
        self.last = LastFeedback {
            applied: true,
            seq,
            replies: replies.clone(),
        };
        Ok(replies)
    }
}

/// Room for a [`Session`] in a `static`, all of whose bytes are zero: a firmware's robot then
/// lives in `.bss`, costing no flash for an initial image (a `Session<64, 1024>` is 16 KB),
/// and is never copied through the stack.
///
/// It holds no usable session until [`StaticSession::boot`], which builds one in place and
/// returns it:
///
/// ```
/// use tutelage_core::{Grid, Hyper, StaticSession};
///
/// static mut ROBOT: StaticSession<64, 1024> = StaticSession::new();
/// # fn main() {
/// // SAFETY: the only reference to ROBOT, taken once at start-up.
/// let cell = unsafe { &mut *core::ptr::addr_of_mut!(ROBOT) };
/// let robot = cell.boot(Grid::builtin(1).unwrap(), Hyper::PAPER, 0);
/// assert_eq!(robot.episodes(), 0);
/// # }
/// ```
#[derive(Debug)]
pub struct StaticSession<const N: usize, const B: usize> {
    session: Session<N, B>,
}

impl<const N: usize, const B: usize> Default for StaticSession<N, B> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize, const B: usize> StaticSession<N, B> {
    /// Empty room, all zero bytes.
    pub const fn new() -> Self {
        StaticSession {
            session: Session::zeroed(),
        }
    }

    /// The session of `Session::new(grid, hyper, seed)`, built in place (again, on a second
    /// call: whatever the session held is replaced).
    pub fn boot(&mut self, grid: Grid<N>, hyper: Hyper, seed: u64) -> &mut Session<N, B> {
        self.session.boot(grid, hyper, seed);
        &mut self.session
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{Decoder, WireHyper};

    type S = Session<64, 256>;

    fn session() -> S {
        let mut s = S::new(Grid::builtin(1).unwrap(), Hyper::default(), 7);
        assert!(matches!(
            s.handle(&ToRobot::Hello { version: VERSION })[0],
            FromRobot::Hello { .. }
        ));
        s
    }

    fn err(code: ErrorCode) -> Replies {
        error(code)
    }

    /// Ends the running episode with `Nothing` feedback, the next proposal being `seq`.
    fn run_out(s: &mut S, mut seq: u32) {
        while s.in_episode() {
            s.handle(&ToRobot::Feedback {
                seq,
                feedback: WireFeedback::Nothing,
                teacher: 0,
            });
            seq += 1;
        }
    }

    #[test]
    fn handshake_comes_first_and_versions_must_match() {
        let mut s = S::new(Grid::builtin(1).unwrap(), Hyper::default(), 7);
        assert_eq!(
            s.handle(&ToRobot::StartEpisode { start: 0 }),
            err(ErrorCode::NoHandshake)
        );
        assert_eq!(
            s.handle(&ToRobot::Hello { version: 99 }),
            err(ErrorCode::VersionMismatch)
        );
        assert_eq!(s.handle(&ToRobot::GetWeights), err(ErrorCode::NoHandshake));
        let r = s.handle(&ToRobot::Hello { version: VERSION });
        assert_eq!(
            r[0],
            FromRobot::Hello {
                version: VERSION,
                max_cells: 64,
                buffer_capacity: 256,
                episodes: 0,
                buffered: 0,
                instruction_nll: 0.0,
            }
        );
    }

    /// `GetWorld` names the world by its size and digest, during an episode too; `LoadWorld`
    /// changes it.
    #[test]
    fn the_world_is_named_by_its_size_and_digest() {
        let mut s = session();
        let grid = Grid::<64>::builtin(1).unwrap();
        let digits = || grid.kinds().iter().copied();
        let want = FromRobot::World {
            rows: grid.rows() as u16,
            cols: grid.cols() as u16,
            crc: wire::world_crc(digits()),
        };
        assert_eq!(s.handle(&ToRobot::GetWorld), one(want));
        s.handle(&ToRobot::StartEpisode { start: 40 });
        assert_eq!(s.handle(&ToRobot::GetWorld), one(want));
        run_out(&mut s, 1);
        assert_eq!(
            s.handle(&ToRobot::LoadWorld {
                rows: 1,
                cols: 2,
                cells: &[0, 4],
            }),
            one(FromRobot::Done)
        );
        assert_eq!(
            s.handle(&ToRobot::GetWorld),
            one(FromRobot::World {
                rows: 1,
                cols: 2,
                crc: wire::world_crc([0, 4]),
            })
        );
    }

    #[test]
    fn an_episode_follows_the_learner() {
        let mut s = session();
        let r = s.handle(&ToRobot::StartEpisode { start: 40 });
        let FromRobot::Proposal { seq, state, action } = r[0] else {
            panic!("{r:?}")
        };
        assert_eq!((seq, state), (1, 40));
        assert_eq!(action, s.learner().act(40).unwrap() as u8);
        // Starting elsewhere while running is refused; the same start again repeats the
        // proposal (its answer may have been lost).
        assert_eq!(
            s.handle(&ToRobot::StartEpisode { start: 0 }),
            err(ErrorCode::EpisodeRunning)
        );
        assert_eq!(s.handle(&ToRobot::StartEpisode { start: 40 }), r);
        let r = s.handle(&ToRobot::Feedback {
            seq: 1,
            feedback: WireFeedback::Instruction(Action::Up as u8),
            teacher: 0,
        });
        assert_eq!(r.len(), 2);
        let FromRobot::Ack { seq: 1, weights } = r[0] else {
            panic!("{r:?}")
        };
        assert_eq!(&weights, s.learner().weights());
        let FromRobot::Proposal { seq: 2, state, .. } = r[1] else {
            panic!("{r:?}")
        };
        // It took its announced action, not the instructed one.
        let expected = s
            .learner()
            .grid()
            .next(40, Action::from_index(action as usize).unwrap());
        assert_eq!(usize::from(state), expected);
        assert_eq!(s.learner().buffer().len(), 1);
    }

    #[test]
    #[cfg_attr(feature = "one-teacher", ignore = "several teachers")]
    fn feedback_names_its_teacher_and_each_teacher_gets_a_fit() {
        let mut s = session();
        let mut w = s.wire_settings();
        assert_eq!(w.teachers, 1);
        assert_eq!(s.handle(&ToRobot::GetHyper), one(FromRobot::Hyper(w)));
        // One teacher: only teacher 0 is heard, and the fits are empty.
        s.handle(&ToRobot::StartEpisode { start: 40 });
        let second = ToRobot::Feedback {
            seq: 1,
            feedback: WireFeedback::Score(1.0),
            teacher: 1,
        };
        assert_eq!(s.handle(&second), err(ErrorCode::BadTeacher));
        // With one teacher, teacher 0's fit is the joint weights; there is no other.
        assert_eq!(
            s.handle(&ToRobot::GetFit { teacher: 0 }),
            one(FromRobot::Fit {
                teacher: 0,
                teachers: 1,
                weights: *s.learner().weights()
            })
        );
        assert_eq!(
            s.handle(&ToRobot::GetFit { teacher: 1 }),
            err(ErrorCode::BadTeacher)
        );
        // Settings between episodes only: end this one by the step limit.
        for bad in [0, 5] {
            let mut x = w;
            x.teachers = bad;
            assert_eq!(
                s.handle(&ToRobot::SetHyper(x)),
                err(ErrorCode::EpisodeRunning)
            );
        }
        w.max_steps = 1;
        let mut s = session();
        s.handle(&ToRobot::SetHyper(w));
        for bad in [0, 5] {
            let x = WireHyper { teachers: bad, ..w };
            assert_eq!(s.handle(&ToRobot::SetHyper(x)), err(ErrorCode::BadHyper));
        }
        w.teachers = 2;
        assert_eq!(s.handle(&ToRobot::SetHyper(w)), one(FromRobot::Done));
        assert_eq!(s.handle(&ToRobot::GetHyper), one(FromRobot::Hyper(w)));
        for (seq, teacher, action) in [(1, 1, Action::Up), (2, 0, Action::Right)] {
            s.handle(&ToRobot::StartEpisode { start: 40 });
            let r = s.handle(&ToRobot::Feedback {
                seq,
                feedback: WireFeedback::Instruction(action as u8),
                teacher,
            });
            assert!(matches!(r[1], FromRobot::EpisodeEnd { .. }), "{r:?}");
        }
        let fits = s.learner().fits().clone();
        let mut got = [[0.0; 5]; 2];
        for (t, row) in got.iter_mut().enumerate() {
            let r = s.handle(&ToRobot::GetFit { teacher: t as u8 });
            let FromRobot::Fit {
                teacher,
                teachers: 2,
                weights,
            } = r[0]
            else {
                panic!("{r:?}")
            };
            assert_eq!(usize::from(teacher), t);
            assert_eq!(
                Some(weights),
                fits.get(Teacher::new(teacher).unwrap()).map(|f| f.weights)
            );
            *row = weights;
        }
        assert_ne!(got[0], [0.0; 5]);
        assert_ne!(got[0], got[1]);
        assert_ne!(
            &got[0],
            s.learner().weights(),
            "a fit, not the joint weights"
        );
        assert_eq!(
            s.handle(&ToRobot::GetFit { teacher: 2 }),
            err(ErrorCode::BadTeacher)
        );
        // A restart keeps the fits and who gave each instruction.
        let mut back = session();
        back.restore(s.state()).unwrap();
        assert_eq!(back.learner().fits(), &fits);
        assert!(
            back.learner()
                .buffer()
                .iter()
                .eq(s.learner().buffer().iter())
        );
        assert_eq!(back.wire_settings().teachers, 2);
    }

    #[test]
    fn feedback_is_applied_once() {
        let mut s = session();
        s.handle(&ToRobot::StartEpisode { start: 40 });
        let fb = ToRobot::Feedback {
            seq: 1,
            feedback: WireFeedback::Score(1.0),
            teacher: 0,
        };
        let first = s.handle(&fb);
        let w = *s.learner().weights();
        let again = s.handle(&fb);
        assert_eq!(first, again);
        assert_eq!(*s.learner().weights(), w);
        // Stale and future numbers are refused with the outstanding one.
        let stale = ToRobot::Feedback {
            seq: 0,
            feedback: WireFeedback::Score(1.0),
            teacher: 0,
        };
        let bad = one(FromRobot::Error {
            code: ErrorCode::BadSequence,
            seq: 2,
        });
        assert_eq!(s.handle(&stale), bad);
        let future = ToRobot::Feedback {
            seq: 9,
            feedback: WireFeedback::Nothing,
            teacher: 0,
        };
        assert_eq!(s.handle(&future), bad);
        assert_eq!(*s.learner().weights(), w);
    }

    #[test]
    fn bad_feedback_changes_nothing() {
        let mut s = session();
        s.handle(&ToRobot::StartEpisode { start: 40 });
        let w = *s.learner().weights();
        for (fb, code) in [
            (WireFeedback::Instruction(5), ErrorCode::BadAction),
            (WireFeedback::Score(f32::NAN), ErrorCode::NonFiniteScore),
            (
                WireFeedback::Score(f32::NEG_INFINITY),
                ErrorCode::NonFiniteScore,
            ),
        ] {
            assert_eq!(
                s.handle(&ToRobot::Feedback {
                    seq: 1,
                    feedback: fb,
                    teacher: 0,
                }),
                err(code)
            );
        }
        assert_eq!(*s.learner().weights(), w);
        // Still waiting for feedback 1.
        let r = s.handle(&ToRobot::Feedback {
            seq: 1,
            feedback: WireFeedback::Nothing,
            teacher: 0,
        });
        assert!(matches!(r[0], FromRobot::Ack { seq: 1, .. }));
    }

    #[test]
    fn episodes_end_at_the_step_limit_with_metrics() {
        let mut s = session();
        let mut h = WireHyper::from(s.settings());
        h.max_steps = 3;
        h.buffer_limit = 256;
        assert_eq!(s.handle(&ToRobot::SetHyper(h)), one(FromRobot::Done));
        assert_eq!(s.handle(&ToRobot::GetHyper), one(FromRobot::Hyper(h)));
        let mut r = s.handle(&ToRobot::StartEpisode { start: 40 });
        let mut last = None;
        for seq in 1..=3 {
            assert!(matches!(r[r.len() - 1], FromRobot::Proposal { .. }));
            r = s.handle(&ToRobot::Feedback {
                seq,
                feedback: WireFeedback::Nothing,
                teacher: 0,
            });
            last = Some(r.clone());
        }
        let last = last.unwrap();
        let m = metrics::measure(s.learner().grid(), s.learner().policy()).unwrap();
        assert_eq!(
            last[1],
            FromRobot::EpisodeEnd {
                episode: 1,
                steps: 3,
                reached_goal: false,
                goal_success: m.goal_success,
                violations: m.violations,
                instruction_nll: 0.0,
            }
        );
        assert!(!s.in_episode());
        assert_eq!(
            s.handle(&ToRobot::Feedback {
                seq: 4,
                feedback: WireFeedback::Nothing,
                teacher: 0,
            }),
            err(ErrorCode::NoEpisode)
        );
    }

    #[test]
    fn settings_are_checked() {
        let mut s = session();
        let mut h = WireHyper::from(s.settings());
        for limit in [0, 257] {
            h.buffer_limit = limit;
            assert_eq!(s.handle(&ToRobot::SetHyper(h)), err(ErrorCode::BufferLimit));
        }
        h.buffer_limit = 10;
        h.gamma = 1.5;
        assert_eq!(s.handle(&ToRobot::SetHyper(h)), err(ErrorCode::BadHyper));
        let before = s.handle(&ToRobot::GetHyper);
        assert_eq!(before, one(FromRobot::Hyper(s.settings().into())));
        for (rows, cols, cells) in [
            (2u8, 2u8, &[0u8, 0, 0, 5][..]),
            (2, 2, &[0, 0, 0][..]),
            (2, 2, &[0, 0, 0, 0][..]),
            (0, 0, &[][..]),
            (9, 9, &[4u8; 81][..]),
        ] {
            assert_eq!(
                s.handle(&ToRobot::LoadWorld { rows, cols, cells }),
                err(ErrorCode::BadWorld)
            );
        }
        assert_eq!(s.learner().grid(), &Grid::builtin(1).unwrap());
        assert_eq!(
            s.handle(&ToRobot::LoadWorld {
                rows: 1,
                cols: 3,
                cells: &[0, 1, 4]
            }),
            one(FromRobot::Done)
        );
        assert_eq!(s.learner().grid().len(), 3);
        assert_eq!(
            s.handle(&ToRobot::StartEpisode { start: 3 }),
            err(ErrorCode::StateOutOfRange)
        );
    }

    /// The robot reports the NLL of every instruction it holds, those of an earlier pendant
    /// included: at every episode's end and at the handshake, with the learner's own function.
    #[test]
    fn episode_ends_and_handshakes_carry_the_nll_of_the_whole_buffer() {
        let mut s = session();
        let mut h = WireHyper::from(s.settings());
        h.max_steps = 2;
        s.handle(&ToRobot::SetHyper(h));
        let mut seq = 0;
        let mut nll = [0.0f32; 2];
        for (episode, start) in [40, 41].into_iter().enumerate() {
            let FromRobot::Proposal { seq: first, .. } =
                s.handle(&ToRobot::StartEpisode { start })[0]
            else {
                panic!("no proposal")
            };
            seq = first;
            loop {
                let r = s.handle(&ToRobot::Feedback {
                    seq,
                    feedback: WireFeedback::Instruction(Action::Right as u8),
                    teacher: 0,
                });
                match r[1] {
                    FromRobot::Proposal { seq: next, .. } => seq = next,
                    FromRobot::EpisodeEnd {
                        instruction_nll, ..
                    } => {
                        nll[episode] = instruction_nll;
                        break;
                    }
                    ref other => panic!("{other:?}"),
                }
            }
        }
        assert_eq!(s.learner().buffer().len(), 4);
        assert_eq!(nll[1].to_bits(), s.learner().instruction_nll().to_bits());
        assert!(nll.iter().all(|&x| x > 0.0), "{nll:?}");
        assert_ne!(nll[0], nll[1], "the second episode's NLL covers all four");
        // A restarted robot greets a new pendant with the same number.
        let mut back = S::new(Grid::builtin(1).unwrap(), Hyper::default(), 9);
        back.restore(s.state()).unwrap();
        let r = back.handle(&ToRobot::Hello { version: VERSION });
        let FromRobot::Hello {
            instruction_nll,
            buffered: 4,
            ..
        } = r[0]
        else {
            panic!("{r:?}")
        };
        assert_eq!(instruction_nll.to_bits(), nll[1].to_bits());
        assert!(seq > 0);
    }

    /// Each refusal of the learner has its own code; a world or settings that the weights
    /// cannot be solved with are refused as such, and change nothing.
    #[test]
    fn learner_refusals_have_their_own_codes() {
        assert_eq!(
            refusal(LearnError::NonFiniteWeights),
            ErrorCode::NonFiniteWeights
        );
        assert_eq!(refusal(LearnError::BufferLimit), ErrorCode::BufferLimit);
        assert_eq!(refusal(LearnError::NoSuchTeacher), ErrorCode::BadTeacher);
        assert_eq!(refusal(LearnError::Diverged), ErrorCode::Diverged);
        assert_eq!(unsolvable(LearnError::Diverged), ErrorCode::ValuesOverflow);
        assert_eq!(
            unsolvable(LearnError::StateOutOfRange),
            ErrorCode::StateOutOfRange
        );
        // Weights that solve with a discount of 0.9 overflow undiscounted over a long horizon.
        let mut s = session();
        let State {
            grid,
            settings,
            rng,
            fits,
            ..
        } = s.state();
        s.restore(State {
            grid,
            settings,
            weights: [1e36; 5],
            rng,
            episodes: 0,
            seq: 0,
            sessions: 0,
            fits,
            instructions: core::iter::empty(),
        })
        .unwrap();
        s.handle(&ToRobot::Hello { version: VERSION });
        let before = s.handle(&ToRobot::GetHyper);
        let mut h = WireHyper::from(s.settings());
        h.gamma = 1.0;
        h.horizon = 1000;
        assert_eq!(
            s.handle(&ToRobot::SetHyper(h)),
            err(ErrorCode::ValuesOverflow)
        );
        assert_eq!(s.handle(&ToRobot::GetHyper), before);
        assert_eq!(s.learner().weights(), &[1e36; 5]);
    }

    #[test]
    fn garbage_frames_get_errors_and_the_next_frame_works() {
        let mut s = session();
        let mut d = Decoder::<{ wire::MAX_BODY }>::new();
        let mut answers = 0;
        for b in [1u8, 2, 3, 0, 0xFF, 0x13, 0, 0x05, 1, 2, 3, 4, 0] {
            if let Some(frame) = d.feed(b) {
                let r = s.handle_frame(frame);
                assert!(matches!(r[0], FromRobot::Error { .. }), "{r:?}");
                answers += 1;
            }
        }
        assert_eq!(answers, 3);
        let mut buf = [0u8; wire::MAX_FRAME];
        let n = wire::write_message(&ToRobot::GetWeights, &mut buf).unwrap();
        let mut got = None;
        for &b in &buf[..n] {
            if let Some(frame) = d.feed(b) {
                got = Some(s.handle_frame(frame));
            }
        }
        assert_eq!(got, Some(one(FromRobot::Weights([0.0; 5]))));
    }

    #[test]
    fn reset_forgets() {
        let mut s = session();
        s.handle(&ToRobot::StartEpisode { start: 40 });
        s.handle(&ToRobot::Feedback {
            seq: 1,
            feedback: WireFeedback::Instruction(0),
            teacher: 0,
        });
        assert_eq!(
            s.handle(&ToRobot::Reset { seed: 1 }),
            err(ErrorCode::EpisodeRunning)
        );
        let mut h = WireHyper::from(s.settings());
        h.max_steps = 1;
        h.buffer_limit = 256;
        // Finish the episode by shortening it is refused too; run it out instead.
        assert_eq!(
            s.handle(&ToRobot::SetHyper(h)),
            err(ErrorCode::EpisodeRunning)
        );
        run_out(&mut s, 2);
        assert_eq!(s.handle(&ToRobot::Reset { seed: 1 }), one(FromRobot::Done));
        assert_eq!(s.learner().weights(), &[0.0; 5]);
        assert_eq!(s.learner().buffer().len(), 0);
        assert_eq!(s.episodes(), 0);
        assert!(!s.is_shut_down());
        assert_eq!(s.handle(&ToRobot::Shutdown), one(FromRobot::Done));
        assert!(s.is_shut_down());
    }

    #[test]
    fn revision_changes_with_saved_state_only() {
        let mut s = session();
        let mut r = s.revision();
        let mut changed = |s: &S, want: bool| {
            assert_eq!(s.revision() != r, want);
            r = s.revision();
        };
        s.handle(&ToRobot::GetWeights);
        s.handle(&ToRobot::GetHyper);
        changed(&s, false);
        s.handle(&ToRobot::StartEpisode { start: 40 });
        changed(&s, true);
        // A repeated start, an unknown sequence number and a refused action change nothing.
        s.handle(&ToRobot::StartEpisode { start: 40 });
        s.handle(&ToRobot::Feedback {
            seq: 9,
            feedback: WireFeedback::Nothing,
            teacher: 0,
        });
        s.handle(&ToRobot::Feedback {
            seq: 1,
            feedback: WireFeedback::Instruction(7),
            teacher: 0,
        });
        changed(&s, false);
        let fb = ToRobot::Feedback {
            seq: 1,
            feedback: WireFeedback::Instruction(1),
            teacher: 0,
        };
        s.handle(&fb);
        changed(&s, true);
        // The duplicate is answered again but not applied again.
        s.handle(&fb);
        changed(&s, false);
        run_out(&mut s, 2);
        changed(&s, true);
        s.handle(&ToRobot::Reset { seed: 3 });
        changed(&s, true);
        s.handle(&ToRobot::SetHyper(s.settings().into()));
        changed(&s, true);
        s.handle(&ToRobot::Shutdown);
        changed(&s, false);
    }
}
