//! Both ends of a link: the robot's serving loop, and the pendant's client for a robot on the
//! other side.

use crate::flash::FileFlash;
use crate::kernel::HostKernel;
use crate::link::Link;
use crate::run::{Agent, BUFFER_CAPACITY, RunOptions};
use crate::teacher::Feedback;
use crate::{CELLS, HostGrid};
use anyhow::{Context, bail};
use embedded_storage::nor_flash::ReadNorFlash;
use std::io::{ErrorKind, Read, Write};
use std::path::Path;
use std::time::{Duration, Instant};
use tutelage_core::buffer::{Instruction, InstructionBuffer};
use tutelage_core::learn::{Weights, mean_nll};
use tutelage_core::metrics;
use tutelage_core::plan::{Config, Planner};
use tutelage_core::session::Session;
use tutelage_core::snapshot::{self, Autosave, Slots, SnapshotError};
use tutelage_core::wire::auth::{self, Channel, Key, MAX_SEALED_BODY, MAX_SEALED_FRAME};
use tutelage_core::wire::{
    self, Decoder, ErrorCode, FromRobot, ToRobot, VERSION, WireFeedback, WireHyper,
};
use tutelage_core::world::Action;

/// Cells of a host robot's grid: the most a world on the wire can have.
pub const ROBOT_CELLS: usize = wire::MAX_WIRE_CELLS;
/// Instruction capacity of a host robot: more than the 10,000 a paper run can give.
pub const ROBOT_BUFFER: usize = 16_384;

/// The session a host robot runs.
pub type HostSession = Session<ROBOT_CELLS, ROBOT_BUFFER>;

/// A host robot's snapshots: two slots in a file flash, saved as the firmware saves them.
pub struct Store {
    autosave: Autosave<FileFlash>,
    scratch: Vec<u8>,
}

impl Store {
    /// The flash of a host robot: two slots, each large enough for a [`HostSession`].
    pub const SLOT: usize =
        snapshot::max_record_len(ROBOT_CELLS, ROBOT_BUFFER).next_multiple_of(crate::flash::SECTOR);

    /// Opens the flash file at `path` and restores the newest snapshot into `session`. Returns
    /// the store and a line saying what was restored.
    pub fn open(path: &Path, session: &mut HostSession) -> anyhow::Result<(Self, String)> {
        let mut flash = FileFlash::open(path, 2 * Self::SLOT)?;
        // Never overwrite a file that is not ours: each slot starts erased or with a record's
        // magic (a save torn by a power cut included).
        for slot in 0..2 {
            let mut head = [0u8; 4];
            flash
                .read((slot * Self::SLOT) as u32, &mut head)
                .map_err(|e| anyhow::anyhow!("{}: {e:?}", path.display()))?;
            if head != [0xFF; 4] && &head != snapshot::MAGIC {
                bail!(
                    "{} is not a robot's flash file (nothing was changed)",
                    path.display()
                );
            }
        }
        let slots = Slots::new(flash, Self::SLOT as u32)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let mut scratch = vec![0u8; Self::SLOT];
        let (autosave, restored) = Autosave::restore(slots, session, &mut scratch);
        let said = match restored {
            Ok(generation) => format!(
                "restored snapshot {generation} from {}: {} episodes, {} instructions",
                path.display(),
                session.episodes(),
                session.learner().buffer().len()
            ),
            Err(SnapshotError::NoSnapshot) => {
                format!("no snapshot in {}: a new robot", path.display())
            }
            Err(e) => bail!(
                "{}: {e}; move the file away to start a new robot",
                path.display()
            ),
        };
        Ok((Store { autosave, scratch }, said))
    }

    /// Saves `session` if it changed and no episode runs (see [`Autosave::after`]).
    pub fn after(&mut self, session: &HostSession) -> anyhow::Result<()> {
        self.autosave
            .after(session, &mut self.scratch)
            .map(|_| ())
            .map_err(|e| anyhow::anyhow!("cannot save the robot's snapshot: {e}"))
    }
}

/// Serves `session` over `link` until the link closes or the pendant shuts the session down:
/// every frame in, its answers out (sealed if the session has a key), and with a `store` the
/// session saved (when it changed between episodes, or a session was opened) before the
/// answers go out.
/// Returns the number of frames answered.
pub fn serve(
    link: &mut dyn Link,
    session: &mut HostSession,
    mut store: Option<&mut Store>,
) -> anyhow::Result<u64> {
    link.set_timeout(None)?;
    // Sized for sealed frames; plain ones are shorter.
    let mut decoder = Decoder::<MAX_SEALED_BODY>::new();
    let mut buf = [0u8; 512];
    let mut out = [0u8; MAX_SEALED_FRAME];
    let mut frames = 0;
    loop {
        let n = match link.read(&mut buf) {
            Ok(0) => return Ok(frames),
            Ok(n) => n,
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(e) if e.kind() == ErrorKind::TimedOut || e.kind() == ErrorKind::WouldBlock => {
                continue;
            }
            Err(e) => return Err(e).context("link read failed"),
        };
        for &b in &buf[..n] {
            if let Some(frame) = decoder.feed(b) {
                frames += 1;
                let replies = session.handle_frame(frame);
                if let Some(store) = store.as_deref_mut() {
                    store.after(session)?;
                }
                for reply in replies {
                    let len = session.write_reply(&reply, &mut out)?;
                    link.write_all(&out[..len])?;
                }
                link.flush()?;
                if session.is_shut_down() {
                    return Ok(frames);
                }
            }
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

    fn send(&mut self, msg: &ToRobot<'_>) -> anyhow::Result<()> {
        let mut out = [0u8; MAX_SEALED_FRAME + 1];
        // A leading delimiter flushes whatever partial frame the robot holds.
        let len = match self.channel.as_mut() {
            // Sealed anew on every send: a retransmission gets a new counter.
            Some(channel) => auth::write_sealed(msg, channel, &mut out[1..])
                .map_err(|e| anyhow::anyhow!("cannot seal {msg:?}: {e}"))?,
            None => wire::write_message(msg, &mut out[1..])?,
        };
        self.link.write_all(&out[..len + 1])?;
        self.link.flush()?;
        Ok(())
    }

    /// The next decodable robot message, or `None` at the deadline.
    fn receive(&mut self, deadline: Instant) -> anyhow::Result<Option<FromRobot>> {
        let mut byte = [0u8; 1];
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            self.link.set_timeout(Some(left))?;
            match self.link.read(&mut byte) {
                Ok(0) => bail!("the robot closed the link"),
                Ok(_) => {}
                Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => {
                    return Ok(None);
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(e) => return Err(e).context("link read failed"),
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
    ) -> anyhow::Result<Vec<FromRobot>> {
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
                        _ => bail!("the robot refused {msg:?}: {code:?} (seq {seq})"),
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
        if self.rejected > 0 {
            bail!(
                "no answer from the robot to {msg:?} after {} attempts; {} frames from it \
                 failed authentication: does it have this pairing key?",
                self.retries + 1,
                self.rejected
            )
        }
        bail!(
            "no answer from the robot to {msg:?} after {} attempts",
            self.retries + 1
        )
    }

    /// Handshake (with a key: a new authenticated session). Returns the robot's `Hello`.
    pub fn hello(&mut self) -> anyhow::Result<FromRobot> {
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

    fn command(&mut self, msg: &ToRobot<'_>) -> anyhow::Result<()> {
        self.exchange(msg, |m, _| matches!(m, FromRobot::Done).then_some(true))?;
        Ok(())
    }

    /// Resets the robot's learner with `seed`.
    pub fn reset(&mut self, seed: u64) -> anyhow::Result<()> {
        self.command(&ToRobot::Reset { seed })
    }

    /// Loads a world given as colour digits.
    pub fn load_world(&mut self, rows: u8, cols: u8, cells: &[u8]) -> anyhow::Result<()> {
        self.command(&ToRobot::LoadWorld { rows, cols, cells })
    }

    /// Sets the hyper-parameters.
    pub fn set_hyper(&mut self, hyper: WireHyper) -> anyhow::Result<()> {
        self.command(&ToRobot::SetHyper(hyper))
    }

    /// Reads the robot's weights.
    pub fn weights(&mut self) -> anyhow::Result<[f32; 5]> {
        let r = self.exchange(&ToRobot::GetWeights, |m, _| {
            matches!(m, FromRobot::Weights(_)).then_some(true)
        })?;
        match r[0] {
            FromRobot::Weights(w) => Ok(w),
            _ => bail!("unexpected answer {:?}", r[0]),
        }
    }

    /// Ends the session: the robot stops serving. A link that closes (or is reset) before the
    /// answer arrives (the robot stopped after an answer that was lost) counts as done.
    pub fn shutdown(&mut self) -> anyhow::Result<()> {
        match self.command(&ToRobot::Shutdown) {
            Err(e) if link_closed(&e) => Ok(()),
            other => other,
        }
    }

    /// Starts an episode at `start`; returns the first proposal.
    pub fn start_episode(&mut self, start: usize) -> anyhow::Result<Next> {
        let start = u16::try_from(start).context("start state too large")?;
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
    ) -> anyhow::Result<([f32; 5], Next)> {
        let r = self.exchange(&ToRobot::Feedback { seq, feedback }, |m, got| match m {
            FromRobot::Ack { seq: s, .. } if *s == seq && got.is_empty() => Some(false),
            FromRobot::Proposal { seq: s, .. } if *s == seq.wrapping_add(1) && !got.is_empty() => {
                Some(true)
            }
            FromRobot::EpisodeEnd { .. } if !got.is_empty() => Some(true),
            _ => None,
        })?;
        let FromRobot::Ack { weights, .. } = r[0] else {
            bail!("unexpected answer {:?}", r[0]);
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
    config: Config,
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
    pub fn connect(mut robot: RemoteRobot, opts: &RunOptions) -> anyhow::Result<Self> {
        let hello = robot.hello()?;
        let FromRobot::Hello {
            max_cells,
            buffer_capacity,
            ..
        } = hello
        else {
            bail!("unexpected handshake {hello:?}");
        };
        let grid = opts.grid;
        if grid.len() > usize::from(max_cells) {
            bail!(
                "the robot holds at most {max_cells} cells; the world has {}",
                grid.len()
            );
        }
        if opts.buffer > buffer_capacity as usize {
            bail!(
                "the robot's buffer holds at most {buffer_capacity} instructions: use --buffer {buffer_capacity} or less"
            );
        }
        let max_steps = u16::try_from(opts.max_steps).context("--max-steps too large")?;
        robot.reset(opts.seed)?;
        let cells: Vec<u8> = grid.cells().iter().map(|c| c.index() as u8).collect();
        robot.load_world(
            u8::try_from(grid.rows()).context("too many rows for the wire")?,
            u8::try_from(grid.cols()).context("too many columns for the wire")?,
            &cells,
        )?;
        robot.set_hyper(WireHyper {
            gamma: opts.gamma,
            beta: opts.beta,
            horizon: opts.horizon,
            alpha: opts.alpha,
            gradient_steps: opts.steps,
            batch: opts.batch,
            buffer_limit: u32::try_from(opts.buffer).context("--buffer too large")?,
            max_steps,
        })?;
        let config = Config::new(opts.gamma, opts.beta, opts.horizon)?;
        let mut mirror = Box::new(Planner::new());
        let weights = [0.0; 5];
        mirror.solve_by(HostKernel::PROCESS, &grid, &weights, &config)?;
        let mut buffer = Box::new(InstructionBuffer::new());
        buffer
            .set_limit(opts.buffer)
            .map_err(|_| anyhow::anyhow!("--buffer out of range"))?;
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
    pub fn reconnect(&mut self, mut robot: RemoteRobot) -> anyhow::Result<()> {
        if matches!(self.next, Some(Next::Proposal { .. })) {
            bail!("an episode is running: reconnect between episodes");
        }
        let hello = robot.hello()?;
        let FromRobot::Hello {
            episodes, buffered, ..
        } = hello
        else {
            bail!("unexpected handshake {hello:?}");
        };
        let taught = u32::try_from(self.buffer.len()).unwrap_or(u32::MAX);
        if (episodes, buffered) != (self.episodes, taught) {
            bail!(
                "the robot restored {episodes} episodes and {buffered} instructions; \
                 this pendant taught {} and {taught}",
                self.episodes
            );
        }
        let weights = robot.weights()?;
        if weights.map(f32::to_bits) != self.weights.map(f32::to_bits) {
            bail!(
                "the robot restored weights {weights:?}; this pendant expects {:?}",
                self.weights
            );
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
    fn begin_episode(&mut self, start: usize) -> anyhow::Result<()> {
        self.next = Some(self.robot.start_episode(start)?);
        Ok(())
    }

    fn announce(&mut self, s: usize) -> anyhow::Result<Action> {
        match self.next {
            Some(Next::Proposal { state, action, .. }) if state == s => Ok(action),
            other => bail!("the robot is not where the run is (state {s}): {other:?}"),
        }
    }

    fn learn(
        &mut self,
        s: usize,
        _announced: Action,
        feedback: Option<Feedback>,
        last: bool,
    ) -> anyhow::Result<()> {
        let Some(Next::Proposal { seq, .. }) = self.next else {
            bail!("no proposal to give feedback on");
        };
        let wire = match feedback {
            Some(Feedback::Instruction { action }) => WireFeedback::Instruction(action.0 as u8),
            Some(Feedback::Score { value }) => WireFeedback::Score(value),
            Some(Feedback::None) | None => WireFeedback::Nothing,
        };
        let (weights, next) = self.robot.feedback(seq, wire)?;
        if let Some(Feedback::Instruction { action }) = feedback {
            self.buffer.push(Instruction {
                state: u16::try_from(s).context("state too large")?,
                action: action.0,
            });
        }
        if weights.map(f32::to_bits) != self.weights.map(f32::to_bits) {
            self.weights = weights;
            self.mirror
                .solve_by(HostKernel::PROCESS, &self.grid, &weights, &self.config)?;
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
                let m = metrics::measure(&self.grid, &self.mirror)?;
                if (m.goal_success.to_bits(), m.violations.to_bits())
                    != (goal_success.to_bits(), violations.to_bits())
                {
                    bail!(
                        "the robot's metrics ({goal_success}, {violations}) differ from the mirror's ({}, {})",
                        m.goal_success,
                        m.violations
                    );
                }
            }
            (next, _) => bail!("the robot's episode and the run's disagree: {next:?}"),
        }
        self.next = Some(next);
        Ok(())
    }

    fn prepopulate(&mut self, _s: usize, _a: Action) -> anyhow::Result<()> {
        bail!(
            "--prepopulate is not available over a link (the protocol instructs only in episodes)"
        )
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

/// Whether `e` says the other end went away: it closed the link, or the link was reset or
/// broken under a read or a write.
fn link_closed(e: &anyhow::Error) -> bool {
    e.to_string().contains("closed the link")
        || e.chain().any(|cause| {
            cause.downcast_ref::<std::io::Error>().is_some_and(|io| {
                matches!(
                    io.kind(),
                    ErrorKind::ConnectionReset
                        | ErrorKind::ConnectionAborted
                        | ErrorKind::BrokenPipe
                        | ErrorKind::UnexpectedEof
                )
            })
        })
}

fn to_next(m: &FromRobot) -> anyhow::Result<Next> {
    match *m {
        FromRobot::Proposal { seq, state, action } => Ok(Next::Proposal {
            seq,
            state: usize::from(state),
            action: Action::from_index(usize::from(action))
                .with_context(|| format!("the robot proposed action {action}"))?,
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
        other => bail!("unexpected answer {other:?}"),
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
        use anyhow::Context;
        let reset: anyhow::Result<()> =
            Err(std::io::Error::from(ErrorKind::ConnectionReset)).context("link read failed");
        assert!(link_closed(&reset.unwrap_err()));
        assert!(link_closed(&anyhow::anyhow!("the robot closed the link")));
        let timeout: anyhow::Result<()> =
            Err(std::io::Error::from(ErrorKind::PermissionDenied)).context("link read failed");
        assert!(!link_closed(&timeout.unwrap_err()));
    }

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
            .set_hyper(WireHyper::new(&Hyper::PAPER, 10_000, 20))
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
