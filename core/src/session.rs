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
//! ```
//!
//! An episode is exactly a training episode of SPEC.md: feedback on the announced action is
//! applied, then the robot takes the announced action; the episode ends on entering a goal cell
//! or after `max_steps` steps, and the metrics of the policy are reported.
//!
//! Every message that cannot be carried out gets [`FromRobot::Error`] and changes nothing.
//! Sequence numbers make feedback idempotent: a feedback for the outstanding proposal is
//! applied once; a repeat of the last applied feedback is answered with the same replies again
//! (so a pendant may retransmit when an answer is lost) and any other number is refused.

use crate::learn::{Hyper, Learner};
use crate::metrics;
use crate::plan::Config;
use crate::random::{Stream, StreamRng};
use crate::wire::{
    self, ErrorCode, FrameError, FromRobot, ToRobot, VERSION, WireFeedback, WireHyper,
};
use crate::world::{Action, Colour, Grid};
use heapless::Vec;

/// The answers to one message: at most two frames.
pub type Replies = Vec<FromRobot, 2>;

/// Default step limit of an episode (SPEC.md: 100).
pub const DEFAULT_MAX_STEPS: u16 = 100;

#[derive(Clone, Copy, Debug)]
struct Episode {
    state: u16,
    steps: u16,
    action: Action,
}

/// The robot's session state machine for grids of up to `N` cells and `B` buffered
/// instructions.
#[derive(Debug)]
pub struct Session<const N: usize, const B: usize> {
    learner: Learner<N, B, StreamRng>,
    greeted: bool,
    max_steps: u16,
    episodes: u32,
    episode: Option<Episode>,
    /// Sequence number of the latest proposal (0 before the first).
    seq: u32,
    /// The last applied feedback's number and answers, repeated for a duplicate.
    last: Option<(u32, Replies)>,
    shut_down: bool,
    /// Bumped by every change of the state a snapshot holds.
    revision: u32,
    /// Authenticated sessions opened in the robot's lifetime (saved in snapshots, so that
    /// session numbers never repeat); 0 without authentication.
    sessions: u32,
    /// With a pairing key: the authentication of every frame in and out.
    #[cfg(feature = "auth")]
    auth: Option<crate::wire::auth::Channel>,
}

fn one(msg: FromRobot) -> Replies {
    let mut r = Replies::new();
    let _ = r.push(msg);
    r
}

fn error(code: ErrorCode) -> Replies {
    one(FromRobot::Error { code, seq: 0 })
}

impl<const N: usize, const B: usize> Session<N, B> {
    /// A session on `grid` with hyper-parameters `hyper`, as after `Reset { seed }`.
    pub fn new(grid: Grid<N>, hyper: Hyper, seed: u64) -> Self {
        let mut session = Self::new_unsolved(hyper, seed);
        // Zero weights always solve; should it fail, `load` reports it on the next world.
        let _ = session.learner.set_grid(grid);
        session
    }

    /// A session built without running code, so that it can initialise a `static` (no copy
    /// of it is ever made on the stack). Its world is a single goal cell until [`Session::load`]
    /// gives it a real one; until then it proposes nothing.
    pub const fn new_unsolved(hyper: Hyper, seed: u64) -> Self {
        Session {
            learner: Learner::new_unsolved(
                Grid::goal_only(),
                hyper,
                StreamRng::new(seed, Stream::Learner),
            ),
            greeted: false,
            max_steps: DEFAULT_MAX_STEPS,
            episodes: 0,
            episode: None,
            seq: 0,
            last: None,
            shut_down: false,
            revision: 0,
            sessions: 0,
            #[cfg(feature = "auth")]
            auth: None,
        }
    }

    /// Loads `grid` (between episodes), as a pendant's `LoadWorld` does: the buffer is
    /// cleared and the policy solved.
    pub fn load(&mut self, grid: Grid<N>) -> Result<(), ErrorCode> {
        if self.episode.is_some() {
            return Err(ErrorCode::EpisodeRunning);
        }
        self.learner
            .set_grid(grid)
            .map_err(|_| ErrorCode::Diverged)?;
        self.touch();
        Ok(())
    }

    /// A number that changes whenever the state a snapshot holds changes (weights, buffer,
    /// random stream, world, hyper-parameters, counters). A robot that saved at revision `r`
    /// needs to save again when `revision() != r`; reads (`GetWeights`, repeated answers)
    /// leave it alone. It is not itself saved.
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

    /// The learner.
    pub fn learner(&self) -> &Learner<N, B, StreamRng> {
        &self.learner
    }

    /// The learner, mutably: for measurements and for restoring saved state. Changes made here
    /// bypass the protocol's checks (e.g. they may happen mid-episode).
    pub fn learner_mut(&mut self) -> &mut Learner<N, B, StreamRng> {
        &mut self.learner
    }

    /// Episodes completed since the last reset.
    pub fn episodes(&self) -> u32 {
        self.episodes
    }

    /// Whether an episode is running.
    pub fn in_episode(&self) -> bool {
        self.episode.is_some()
    }

    /// Authenticated sessions opened in the robot's lifetime (feature `auth`: see
    /// `wire::auth`); 0 without it.
    pub fn sessions(&self) -> u32 {
        self.sessions
    }

    /// From now on, accepts only frames authenticated with `key` and seals every answer
    /// ([`Session::write_reply`]); session numbers go on from [`Session::sessions`]. Frames are then
    /// received into a `Decoder<{ auth::MAX_SEALED_BODY }>` and answers need up to
    /// `auth::MAX_SEALED_FRAME` bytes.
    ///
    /// A robot with a key must save its snapshot whenever [`Session::revision`] changes after a
    /// handshake, before it sends the answer ([`crate::snapshot::Autosave`] does, even
    /// mid-episode); otherwise a restarted robot could reuse a session number and accept
    /// recorded frames.
    #[cfg(feature = "auth")]
    pub fn require_key(&mut self, key: crate::wire::auth::Key) {
        self.auth = Some(crate::wire::auth::Channel::robot(key, self.sessions));
    }

    /// Frames `reply` into `out` as the pendant expects it: sealed if the session has a key
    /// (`Session::require_key`, feature `auth`), plain otherwise. Returns the frame's length.
    pub fn write_reply(
        &mut self,
        reply: &FromRobot,
        out: &mut [u8],
    ) -> Result<usize, wire::WireError> {
        #[cfg(feature = "auth")]
        if let Some(channel) = self.auth.as_mut() {
            return crate::wire::auth::write_sealed(reply, channel, out)
                .map_err(wire::WireError::Auth);
        }
        wire::write_message(reply, out)
    }

    /// Answers one frame's payload, or the error its decoder reported. With a key, the payload
    /// is opened first: a frame that fails authentication is answered with an error and
    /// changes nothing.
    pub fn handle_frame(&mut self, frame: Result<&[u8], FrameError>) -> Replies {
        #[cfg(feature = "auth")]
        let frame = match (self.auth.as_mut(), frame) {
            (Some(channel), Ok(payload)) => match channel.open(payload) {
                Ok(opened) => {
                    if opened.handshake {
                        self.sessions = channel.sessions();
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
            ToRobot::Feedback { seq, feedback } => self.feedback(seq, feedback),
            ToRobot::GetHyper => Ok(one(FromRobot::Hyper(self.wire_hyper()))),
            ToRobot::GetWeights => Ok(one(FromRobot::Weights(*self.learner.weights()))),
            // A repeated start (its proposal was lost) gets the same proposal again.
            ToRobot::StartEpisode { start } => match self.episode {
                Some(ep) if ep.steps == 0 && ep.state == start => Ok(one(FromRobot::Proposal {
                    seq: self.seq,
                    state: start,
                    action: ep.action as u8,
                })),
                Some(_) => Err(ErrorCode::EpisodeRunning),
                None => self.start(start),
            },
            ToRobot::Shutdown => {
                self.shut_down = true;
                Ok(one(FromRobot::Done))
            }
            // Everything below changes what an episode means: only between episodes.
            _ if self.episode.is_some() => Err(ErrorCode::EpisodeRunning),
            ToRobot::Reset { seed } => {
                self.learner.reset(StreamRng::new(seed, Stream::Learner));
                self.episodes = 0;
                self.last = None;
                self.touch();
                Ok(one(FromRobot::Done))
            }
            ToRobot::LoadWorld { rows, cols, cells } => self.load_world(rows, cols, cells),
            ToRobot::SetHyper(h) => self.set_hyper(&h),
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
        }))
    }

    /// Sequence number of the latest proposal (0 before the first).
    pub fn last_seq(&self) -> u32 {
        self.seq
    }

    /// Restores a saved state (see [`crate::snapshot`]): the learner as
    /// [`Learner::restore`], the episode length and the counters. The session then waits for a
    /// new handshake, with no episode running. On error nothing changes.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn restore_parts<I>(
        &mut self,
        grid: Grid<N>,
        hyper: Hyper,
        weights: [f32; 5],
        rng: rand_xorshift::XorShiftRng,
        limit: usize,
        max_steps: u16,
        episodes: u32,
        seq: u32,
        sessions: u32,
        instructions: I,
    ) -> Result<(), crate::learn::LearnError>
    where
        I: Iterator<Item = crate::buffer::Instruction> + Clone,
    {
        if max_steps == 0 {
            return Err(crate::learn::LearnError::BufferLimit);
        }
        self.learner.restore(
            grid,
            hyper,
            weights,
            StreamRng::from_state(rng),
            limit,
            instructions,
        )?;
        self.max_steps = max_steps;
        self.episodes = episodes;
        self.seq = seq;
        self.episode = None;
        self.last = None;
        self.greeted = false;
        self.shut_down = false;
        self.sessions = sessions;
        #[cfg(feature = "auth")]
        if let Some(channel) = self.auth.as_mut() {
            channel.restart(sessions);
        }
        Ok(())
    }

    /// The hyper-parameters as they travel on the wire.
    pub fn wire_hyper(&self) -> WireHyper {
        let limit = u32::try_from(self.learner.buffer().limit()).unwrap_or(u32::MAX);
        WireHyper::new(self.learner.hyper(), limit, self.max_steps)
    }

    fn set_hyper(&mut self, w: &WireHyper) -> Result<Replies, ErrorCode> {
        let plan = Config::new(w.gamma, w.beta, w.horizon).map_err(|_| ErrorCode::BadHyper)?;
        let hyper = Hyper::new(plan, w.alpha, w.gradient_steps, w.batch)
            .map_err(|_| ErrorCode::BadHyper)?;
        let limit = usize::try_from(w.buffer_limit).map_err(|_| ErrorCode::BadHyper)?;
        if limit == 0 || limit > B || w.max_steps == 0 {
            return Err(ErrorCode::BadHyper);
        }
        self.learner
            .set_hyper(hyper)
            .map_err(|_| ErrorCode::Diverged)?;
        // Cannot fail: the limit was checked above.
        let _ = self.learner.set_buffer_limit(limit);
        self.max_steps = w.max_steps;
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
        self.learner
            .set_grid(grid)
            .map_err(|_| ErrorCode::Diverged)?;
        self.touch();
        Ok(one(FromRobot::Done))
    }

    fn propose(&mut self, state: u16, steps: u16) -> Result<FromRobot, ErrorCode> {
        let action = self
            .learner
            .act(usize::from(state))
            .map_err(|_| ErrorCode::StateOutOfRange)?;
        self.seq = self.seq.wrapping_add(1);
        self.touch();
        self.episode = Some(Episode {
            state,
            steps,
            action,
        });
        Ok(FromRobot::Proposal {
            seq: self.seq,
            state,
            action: action as u8,
        })
    }

    fn start(&mut self, start: u16) -> Result<Replies, ErrorCode> {
        Ok(one(self.propose(start, 0)?))
    }

    fn feedback(&mut self, seq: u32, feedback: WireFeedback) -> Result<Replies, ErrorCode> {
        if let Some((_, replies)) = self.last.as_ref().filter(|(last, _)| *last == seq) {
            return Ok(replies.clone());
        }
        let Some(ep) = self.episode else {
            return Err(ErrorCode::NoEpisode);
        };
        if seq != self.seq {
            return Ok(one(FromRobot::Error {
                code: ErrorCode::BadSequence,
                seq: self.seq,
            }));
        }
        let s = usize::from(ep.state);
        let applied = match feedback {
            WireFeedback::Nothing => Ok(()),
            WireFeedback::Instruction(a) => match Action::from_index(usize::from(a)) {
                Some(a) => self.learner.instruct(s, a).map_err(|_| ErrorCode::Diverged),
                None => Err(ErrorCode::BadAction),
            },
            WireFeedback::Score(f) if !f.is_finite() => Err(ErrorCode::NonFiniteScore),
            WireFeedback::Score(f) => self
                .learner
                .score(s, ep.action, f)
                .map_err(|_| ErrorCode::Diverged),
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
        let reached_goal = grid.colour(next).is_some_and(Colour::is_goal);
        let follow = if reached_goal || steps >= self.max_steps {
            self.episode = None;
            self.episodes = self.episodes.wrapping_add(1);
            let m = metrics::measure(&grid, self.learner.policy()).unwrap_or_default();
            FromRobot::EpisodeEnd {
                episode: self.episodes,
                steps,
                reached_goal,
                goal_success: m.goal_success,
                violations: m.violations,
            }
        } else {
            // `next` is a cell of the grid, so it fits in u16 and proposing cannot fail.
            match self.propose(u16::try_from(next).unwrap_or(0), steps) {
                Ok(p) => p,
                Err(code) => FromRobot::Error { code, seq: 0 },
            }
        };
        let _ = replies.push(follow);
        self.last = Some((seq, replies.clone()));
        Ok(replies)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::Decoder;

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
                buffered: 0
            }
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
    fn feedback_is_applied_once() {
        let mut s = session();
        s.handle(&ToRobot::StartEpisode { start: 40 });
        let fb = ToRobot::Feedback {
            seq: 1,
            feedback: WireFeedback::Score(1.0),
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
        };
        let bad = one(FromRobot::Error {
            code: ErrorCode::BadSequence,
            seq: 2,
        });
        assert_eq!(s.handle(&stale), bad);
        let future = ToRobot::Feedback {
            seq: 9,
            feedback: WireFeedback::Nothing,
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
                    feedback: fb
                }),
                err(code)
            );
        }
        assert_eq!(*s.learner().weights(), w);
        // Still waiting for feedback 1.
        let r = s.handle(&ToRobot::Feedback {
            seq: 1,
            feedback: WireFeedback::Nothing,
        });
        assert!(matches!(r[0], FromRobot::Ack { seq: 1, .. }));
    }

    #[test]
    fn episodes_end_at_the_step_limit_with_metrics() {
        let mut s = session();
        let mut h = s.wire_hyper();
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
                violations: m.violations
            }
        );
        assert!(!s.in_episode());
        assert_eq!(
            s.handle(&ToRobot::Feedback {
                seq: 4,
                feedback: WireFeedback::Nothing
            }),
            err(ErrorCode::NoEpisode)
        );
    }

    #[test]
    fn settings_are_checked() {
        let mut s = session();
        let mut h = s.wire_hyper();
        h.buffer_limit = 257;
        assert_eq!(s.handle(&ToRobot::SetHyper(h)), err(ErrorCode::BadHyper));
        h.buffer_limit = 10;
        h.gamma = 1.5;
        assert_eq!(s.handle(&ToRobot::SetHyper(h)), err(ErrorCode::BadHyper));
        let before = s.handle(&ToRobot::GetHyper);
        assert_eq!(before, one(FromRobot::Hyper(s.wire_hyper())));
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
        });
        assert_eq!(
            s.handle(&ToRobot::Reset { seed: 1 }),
            err(ErrorCode::EpisodeRunning)
        );
        let mut h = s.wire_hyper();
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
        });
        s.handle(&ToRobot::Feedback {
            seq: 1,
            feedback: WireFeedback::Instruction(7),
        });
        changed(&s, false);
        let fb = ToRobot::Feedback {
            seq: 1,
            feedback: WireFeedback::Instruction(1),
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
        s.handle(&ToRobot::SetHyper(s.wire_hyper()));
        changed(&s, true);
        s.handle(&ToRobot::Shutdown);
        changed(&s, false);
    }
}
