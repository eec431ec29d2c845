//! Both ends of a link: the robot's serving loop, and the pendant's client for a robot on the
//! other side.

use crate::link::Link;
use anyhow::{Context, bail};
use std::io::{ErrorKind, Read, Write};
use std::time::{Duration, Instant};
use tutelage_core::session::Session;
use tutelage_core::wire::{
    self, Decoder, ErrorCode, FromRobot, MAX_BODY, MAX_FRAME, ToRobot, VERSION, WireFeedback,
    WireHyper,
};
use tutelage_core::world::Action;

/// Cells of a host robot's grid: the most a world on the wire can have.
pub const ROBOT_CELLS: usize = wire::MAX_WIRE_CELLS;
/// Instruction capacity of a host robot: more than the 10,000 a paper run can give.
pub const ROBOT_BUFFER: usize = 16_384;

/// The session a host robot runs.
pub type HostSession = Session<ROBOT_CELLS, ROBOT_BUFFER>;

/// Serves `session` over `link` until the link closes or the pendant shuts the session down:
/// every frame in, its answers out.
/// Returns the number of frames answered.
pub fn serve(link: &mut dyn Link, session: &mut HostSession) -> anyhow::Result<u64> {
    link.set_timeout(None)?;
    let mut decoder = Decoder::<MAX_BODY>::new();
    let mut buf = [0u8; 512];
    let mut out = [0u8; MAX_FRAME];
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
                for reply in session.handle_frame(frame) {
                    let len = wire::encode(&reply, &mut out)?;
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
    decoder: Decoder<MAX_BODY>,
    timeout: Duration,
    retries: u32,
    /// Frames retransmitted so far.
    pub retransmissions: u64,
    /// Error frames received so far (including refused retransmissions).
    pub errors: u64,
}

impl RemoteRobot {
    /// Wraps `link`; each request waits `timeout` for its answer and is sent at most
    /// `1 + retries` times.
    pub fn new(link: Box<dyn Link>, timeout: Duration, retries: u32) -> Self {
        RemoteRobot {
            link,
            decoder: Decoder::new(),
            timeout,
            retries,
            retransmissions: 0,
            errors: 0,
        }
    }

    fn send(&mut self, msg: &ToRobot<'_>) -> anyhow::Result<()> {
        let mut out = [0u8; MAX_FRAME + 1];
        // A leading delimiter flushes whatever partial frame the robot holds.
        let len = wire::encode(msg, &mut out[1..])?;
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
            if let Some(Ok(payload)) = self.decoder.feed(byte[0])
                && let Ok(msg) = wire::decode_from_robot(payload)
            {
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
        for attempt in 0..=self.retries {
            if attempt > 0 {
                self.retransmissions += 1;
            }
            self.send(msg)?;
            let deadline = Instant::now() + self.timeout;
            let mut got = Vec::new();
            while let Some(reply) = self.receive(deadline)? {
                if let FromRobot::Error { code, seq } = reply {
                    self.errors += 1;
                    match code {
                        // The robot could not read a frame (ours, garbled on the way): send
                        // again now rather than wait for the timeout.
                        ErrorCode::BadCrc
                        | ErrorCode::BadFrame
                        | ErrorCode::Oversize
                        | ErrorCode::Malformed
                        | ErrorCode::UnknownMessage => break,
                        // A retransmitted feedback whose answers were only delayed is refused
                        // as out of sequence; the answers themselves are on their way.
                        ErrorCode::BadSequence if attempt > 0 => continue,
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
        bail!(
            "no answer from the robot to {msg:?} after {} attempts",
            self.retries + 1
        )
    }

    /// Handshake. Returns the robot's `Hello`.
    pub fn hello(&mut self) -> anyhow::Result<FromRobot> {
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

    /// Ends the session: the robot stops serving. A link that closes before the answer
    /// arrives (the robot stopped after an answer that was lost) counts as done.
    pub fn shutdown(&mut self) -> anyhow::Result<()> {
        match self.command(&ToRobot::Shutdown) {
            Err(e) if e.to_string().contains("closed the link") => Ok(()),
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
            serve(link.as_mut(), &mut session).unwrap();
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
            .set_hyper(WireHyper {
                gamma: 0.9,
                beta: 10.0,
                horizon: 50,
                alpha: 0.001,
                steps: 100,
                batch: 100,
                buffer_limit: 10_000,
                max_steps: 20,
            })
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
