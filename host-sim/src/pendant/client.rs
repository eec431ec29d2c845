//! [`RobotLink`]: the pendant's client of a robot across a link. It frames (and, with a
//! key, seals) each request, sends it again when no answer comes within the adaptive
//! retransmission timeout ([`super::rto`]) or at once when the robot says it could not read
//! the frame, and keeps the answers that belong to the request. The robot's sequence numbers
//! make every retransmission safe.

use super::Said;
use super::rto::RetransmitTimer;
use super::{Next, PendantError, Request, to_next};
use crate::link::Link;
use std::io::ErrorKind;
use std::time::{Duration, Instant};
use tutelage_core::wire::auth::{self, Channel, Key, MAX_SEALED_BODY, MAX_SEALED_FRAME, TRAILER};
use tutelage_core::wire::{
    self, Decoder, ErrorCode, FromRobot, ToRobot, VERSION, WireFeedback, WireHyper,
};

/// How often the pendant says that answers are being lost: each time this much time has gone
/// to waits that ended without an answer.
pub const STALL_EVERY: Duration = Duration::from_secs(5);

/// What [`RobotLink::report_stalls`] reports: time lost waiting for answers that did not come,
/// since the last report.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stall {
    /// Time spent in waits that ended without an answer.
    pub lost: Duration,
    /// Requests that went unanswered in that time (each then sent again, or given up).
    pub unanswered: u64,
    /// Frames the robot said it could not read in that time (each sent again at once).
    pub garbled: u64,
    /// How long the pendant waits for an answer now.
    pub timeout: Duration,
    /// The request that went unanswered last.
    pub request: Request,
}

impl std::fmt::Display for Stall {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "link: {:.1} s lost waiting for answers that did not come ({} requests unanswered",
            self.lost.as_secs_f64(),
            self.unanswered
        )?;
        if self.garbled > 0 {
            write!(f, ", {} frames garbled", self.garbled)?;
        }
        write!(
            f,
            "); the wait for an answer is {:.2} s now; last unanswered: {}",
            self.timeout.as_secs_f64(),
            self.request
        )
    }
}

/// What is called with each [`Stall`].
type StallReport = Box<dyn FnMut(&Stall) + Send>;

/// The waits that ended without an answer since the last [`Stall`] report.
#[derive(Default)]
struct StallWatch {
    every: Duration,
    report: Option<StallReport>,
    lost: Duration,
    unanswered: u64,
    /// [`RobotLink::garbled`] at the last report.
    garbled_before: u64,
}

impl StallWatch {
    /// A wait of `waited` for `request` ended without an answer; `garbled` is the link's count
    /// so far, `timeout` the next wait.
    fn timed_out(&mut self, waited: Duration, garbled: u64, timeout: Duration, request: Request) {
        let Some(report) = self.report.as_mut() else {
            return;
        };
        self.lost += waited;
        self.unanswered += 1;
        if self.lost >= self.every {
            report(&Stall {
                lost: self.lost,
                unanswered: self.unanswered,
                garbled: garbled.saturating_sub(self.garbled_before),
                timeout,
                request,
            });
            self.lost = Duration::ZERO;
            self.unanswered = 0;
            self.garbled_before = garbled;
        }
    }
}

/// The pendant's view of a robot across a link. Requests are retransmitted when no answer
/// arrives in time; the robot's sequence numbers make that safe.
pub struct RobotLink {
    link: Box<dyn Link>,
    decoder: Decoder<MAX_SEALED_BODY>,
    /// With a pairing key: the authentication of every frame.
    channel: Option<Channel>,
    /// Round trips of instruction updates (the robot learns for a while before it answers)
    /// and of everything else, measured apart.
    timers: [RetransmitTimer; 2],
    retries: u32,
    /// The first answer of the last exchange that was sent again after a timeout, and how
    /// many more copies of it the robot may still send (one for each copy of the request it
    /// got beyond the first): a copy that comes is an answer that came late.
    echo: Option<(FromRobot, u32)>,
    /// Frames retransmitted so far (after a timeout, or at once after a garbled frame).
    pub retransmissions: u64,
    /// Of those, the ones sent after a timeout.
    pub timeouts: u64,
    /// Answers that came after their request had been sent again: the robot had answered the
    /// earlier copy, only slowly (its answer was not lost, the wait was too short). Counted
    /// as their copies arrive; `retransmissions - late` were sent after lost (or garbled)
    /// frames.
    pub late: u64,
    /// Error frames that were not the answer to a request: the robot's word that it could not
    /// read a frame, and late or duplicated copies of earlier answers. A refusal that answers
    /// the request is returned as [`PendantError::Refused`] and not counted here, so a clean
    /// link's expected refusals (the probe for an abandoned episode: `NoEpisode`) count nothing.
    pub errors: u64,
    /// Of those, the robot's word that it could not read a frame (bad CRC or COBS, oversize,
    /// malformed, unknown, unauthenticated): what a clean link never gives.
    pub garbled: u64,
    /// Frames that failed authentication (another key, tampered, replayed, stale).
    pub rejected: u64,
    /// Says when waits for answers that do not come pile up.
    stall: StallWatch,
}

/// A link that is closed: what a [`RobotLink`] holds after [`RobotLink::close`].
struct Closed;

impl std::io::Read for Closed {
    fn read(&mut self, _: &mut [u8]) -> std::io::Result<usize> {
        Ok(0)
    }
}

impl std::io::Write for Closed {
    fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
        Err(ErrorKind::BrokenPipe.into())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Link for Closed {
    fn set_timeout(&mut self, _: Option<Duration>) -> std::io::Result<()> {
        Ok(())
    }
}

impl RobotLink {
    /// Wraps `link`. A request waits for its answer as long as the retransmission timer says
    /// (measured round trips, doubled after each timeout, at most `max_wait`), and is sent at
    /// most `1 + retries` times after timeouts.
    pub fn new(link: Box<dyn Link>, max_wait: Duration, retries: u32) -> Self {
        RobotLink {
            link,
            decoder: Decoder::new(),
            channel: None,
            timers: [RetransmitTimer::new(max_wait); 2],
            retries,
            echo: None,
            retransmissions: 0,
            timeouts: 0,
            late: 0,
            errors: 0,
            garbled: 0,
            rejected: 0,
            stall: StallWatch::default(),
        }
    }

    /// Calls `report` each time another `every` has been spent waiting for answers that did
    /// not come (timeouts, summed across requests): a lossy link or a robot that went quiet is
    /// said, with how many requests went unanswered and the wait now. The pendant prints it
    /// every [`STALL_EVERY`].
    pub fn report_stalls(
        mut self,
        every: Duration,
        report: impl FnMut(&Stall) + Send + 'static,
    ) -> Self {
        self.stall.every = every;
        self.stall.report = Some(Box::new(report));
        self
    }

    /// Authenticates every frame with the pairing `key` (the robot must have the same one):
    /// each [`RobotLink::hello`] opens a new session with a fresh random nonce, and frames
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
                    request: Request::from(msg),
                    source,
                }
            })?,
            None => {
                wire::write_message(msg, &mut out[1..]).map_err(|source| PendantError::Encode {
                    request: Request::from(msg),
                    source,
                })?
            }
        };
        self.link
            .write_all(&out[..len + 1])
            .and_then(|()| self.link.flush())
            .map_err(PendantError::Link)
    }

    /// The link, back (to reconnect through the same kind of link).
    pub fn into_link(self) -> Box<dyn Link> {
        self.link
    }

    /// Closes the link (a robot that serves one link at a time then serves the next); every
    /// request after it fails as if the robot had closed it.
    pub fn close(&mut self) {
        self.link = Box::new(Closed);
    }

    /// Adds the counts of `earlier` (a link this one replaces) to this one's.
    pub fn count_on_from(&mut self, earlier: &RobotLink) {
        self.retransmissions += earlier.retransmissions;
        self.timeouts += earlier.timeouts;
        self.late += earlier.late;
        self.errors += earlier.errors;
        self.garbled += earlier.garbled;
        self.rejected += earlier.rejected;
    }

    /// Retransmissions sent after frames that were lost or garbled (not after an answer that
    /// only came late).
    pub fn lost(&self) -> u64 {
        self.retransmissions.saturating_sub(self.late)
    }

    /// The smoothed round trip of instruction updates and of other requests, once measured.
    pub fn round_trips(&self) -> [Option<Duration>; 2] {
        self.timers.map(|t| t.srtt())
    }

    /// The next decodable robot message, or `None` at the deadline. A frame that says the two
    /// ends disagree about authentication is an error at once (the pendant would otherwise
    /// retry for minutes in silence).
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
                None => {
                    if wire::decode_from_robot(payload).is_err() && sealed(payload) {
                        // A busy robot with a key refuses with an error sealed outside any
                        // session: it is busy whatever the key.
                        if sealed_refusal(payload) == Some(ErrorCode::Busy) {
                            return Err(PendantError::Busy);
                        }
                        return Err(PendantError::RobotNeedsKey);
                    }
                    payload
                }
                Some(channel) => match channel.open(payload) {
                    Ok(opened) => opened.message,
                    Err(_) => {
                        // Before a session, a robot refuses with an error sealed outside any
                        // session, which no pendant can verify: Unauthenticated means that the
                        // robot holds another key, Busy that it serves another pendant.
                        let refusal = (channel.session() == 0)
                            .then(|| sealed_refusal(payload))
                            .flatten();
                        if refusal == Some(ErrorCode::Busy) {
                            return Err(PendantError::Busy);
                        }
                        self.rejected += 1;
                        if wire::decode_from_robot(payload).is_ok() {
                            return Err(PendantError::RobotHasNoKey);
                        }
                        if refusal == Some(ErrorCode::Unauthenticated) {
                            return Err(PendantError::WrongKey);
                        }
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
        let timer = match msg {
            ToRobot::Feedback {
                feedback: WireFeedback::Instruction(_),
                ..
            } => 0,
            _ => 1,
        };
        let first_sent = Instant::now();
        for attempt in 0..=self.retries {
            if attempt > 0 {
                self.retransmissions += 1;
                self.timeouts += 1;
            }
            self.send(msg)?;
            let sent = Instant::now();
            let deadline = sent + self.timers[timer].timeout();
            let mut got = Vec::new();
            let mut resends = 0;
            while let Some(reply) = self.receive(deadline)? {
                if let FromRobot::Error { code, seq } = reply {
                    // Counted below unless it is this request's answer.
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
                            self.garbled += 1;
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
                        // Only a feedback is answered so: a late copy of the answer to an
                        // earlier feedback (the link duplicated it, or it crossed our resend),
                        // not this request's answer.
                        ErrorCode::BadSequence
                        | ErrorCode::NoEpisode
                        | ErrorCode::BadAction
                        | ErrorCode::NonFiniteScore
                            if !matches!(msg, ToRobot::Feedback { .. }) =>
                        {
                            continue;
                        }
                        _ => {
                            // The answer: the caller's to judge, not an error of the link.
                            self.errors -= 1;
                            return Err(PendantError::Refused {
                                request: Request::from(msg),
                                code,
                                seq,
                            });
                        }
                    }
                }
                match done(&reply, &got) {
                    Some(true) => {
                        got.push(reply);
                        // Karn's rule: only an exchange whose request went out once measures
                        // the round trip; any answer undoes the back-off.
                        if attempt == 0 && resends == 0 {
                            self.timers[timer].sample(first_sent.elapsed());
                        } else {
                            self.timers[timer].answered();
                        }
                        // Sent again after a timeout: the robot answers every copy it got,
                        // so each further copy of this answer is one that came late.
                        self.echo = (attempt > 0).then(|| (got[0], attempt));
                        return Ok(got);
                    }
                    Some(false) => got.push(reply),
                    None => self.late_copy(&reply),
                }
            }
            self.timers[timer].back_off();
            let (garbled, timeout) = (self.garbled, self.timers[timer].timeout());
            self.stall
                .timed_out(sent.elapsed(), garbled, timeout, Request::from(msg));
        }
        Err(PendantError::NoAnswer {
            request: Request::from(msg),
            attempts: self.retries.saturating_add(1),
            rejected: self.rejected,
        })
    }

    /// Counts `reply`, an answer that belongs to no request now, if it is a copy of the last
    /// retransmitted exchange's answer: an answer that came late.
    fn late_copy(&mut self, reply: &FromRobot) {
        if let Some((first, left)) = self.echo.as_mut()
            && *left > 0
            && first == reply
        {
            *left -= 1;
            self.late += 1;
        }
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
        let r = self
            .exchange(&ToRobot::Hello { version: VERSION }, |m, _| {
                matches!(m, FromRobot::Hello { .. }).then_some(true)
            })
            .map_err(|e| match e {
                PendantError::Refused {
                    code: ErrorCode::VersionMismatch,
                    ..
                } => PendantError::VersionMismatch { ours: VERSION },
                PendantError::Refused {
                    code: ErrorCode::Busy,
                    ..
                } => PendantError::Busy,
                e => e,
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

    /// Reads the robot's settings.
    pub fn hyper(&mut self) -> Result<WireHyper, PendantError> {
        let r = self.exchange(&ToRobot::GetHyper, |m, _| {
            matches!(m, FromRobot::Hyper(_)).then_some(true)
        })?;
        match r[0] {
            FromRobot::Hyper(h) => Ok(h),
            answer => Err(PendantError::Unexpected { answer }),
        }
    }

    /// Plays out, without feedback, an episode that was left running (by a pendant that went
    /// away): the robot then takes its announced actions to the episode's end, learning
    /// nothing. Does nothing if no episode runs.
    pub fn end_abandoned_episode(&mut self) -> Result<(), PendantError> {
        // Sequence numbers start at 1: feedback on 0 is answered with the outstanding number,
        // or NoEpisode.
        let mut seq = match self.feedback(0, Said::NOTHING) {
            Err(PendantError::Refused {
                code: ErrorCode::NoEpisode,
                ..
            }) => return Ok(()),
            Err(PendantError::Refused {
                code: ErrorCode::BadSequence,
                seq,
                ..
            }) => seq,
            Err(e) => return Err(e),
            Ok((_, next)) => return Err(PendantError::EpisodeDisagrees { next }),
        };
        loop {
            match self.feedback(seq, Said::NOTHING)?.1 {
                Next::Proposal { seq: next, .. } => seq = next,
                Next::End { .. } => return Ok(()),
            }
        }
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

    /// Reads which world the robot holds: its rows, columns and [`wire::world_crc`].
    pub fn world(&mut self) -> Result<(u16, u16, u32), PendantError> {
        let r = self.exchange(&ToRobot::GetWorld, |m, _| {
            matches!(m, FromRobot::World { .. }).then_some(true)
        })?;
        match r[0] {
            FromRobot::World { rows, cols, crc } => Ok((rows, cols, crc)),
            answer => Err(PendantError::Unexpected { answer }),
        }
    }

    /// Reads teacher `teacher`'s fit: how many teachers the robot tells apart, and the fit's
    /// weights (with one teacher, teacher 0's fit is the joint weights).
    pub fn fit(&mut self, teacher: u8) -> Result<(u8, [f32; 5]), PendantError> {
        let r = self.exchange(&ToRobot::GetFit { teacher }, |m, _| {
            matches!(m, FromRobot::Fit { teacher: t, .. } if *t == teacher).then_some(true)
        })?;
        match r[0] {
            FromRobot::Fit {
                teachers, weights, ..
            } => Ok((teachers, weights)),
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

    /// Sends a teacher's feedback on proposal `seq`; returns the weights after it and what
    /// follows.
    pub fn feedback(
        &mut self,
        seq: u32,
        said: impl Into<Said>,
    ) -> Result<([f32; 5], Next), PendantError> {
        let said = said.into();
        let r = self.exchange(
            &ToRobot::Feedback {
                seq,
                feedback: said.feedback,
                teacher: said.teacher,
            },
            |m, got| match m {
                FromRobot::Ack { seq: s, .. } if *s == seq && got.is_empty() => Some(false),
                FromRobot::Proposal { seq: s, .. }
                    if *s == seq.wrapping_add(1) && !got.is_empty() =>
                {
                    Some(true)
                }
                FromRobot::EpisodeEnd { .. } if !got.is_empty() => Some(true),
                _ => None,
            },
        )?;
        let FromRobot::Ack { weights, .. } = r[0] else {
            return Err(PendantError::Unexpected { answer: r[0] });
        };
        Ok((weights, to_next(&r[1])?))
    }
}

/// Whether `payload` is a sealed robot frame: a message followed by exactly an
/// authentication trailer.
fn sealed(payload: &[u8]) -> bool {
    payload
        .len()
        .checked_sub(TRAILER)
        .and_then(|n| payload.get(..n))
        .is_some_and(|message| wire::decode_from_robot(message).is_ok())
}

/// The code of `payload` if it is a sealed robot frame holding an error (unverified).
fn sealed_refusal(payload: &[u8]) -> Option<ErrorCode> {
    let message = payload.get(..payload.len().checked_sub(TRAILER)?)?;
    match wire::decode_from_robot(message) {
        Ok(FromRobot::Error { code, .. }) => Some(code),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{HostSession, serve};
    use std::net::{TcpListener, TcpStream};
    use tutelage_core::{Action, Grid, Hyper, Settings};

    #[test]
    fn a_reset_or_closed_link_counts_as_the_robot_gone() {
        let io = |kind| PendantError::Link(std::io::Error::from(kind));
        assert!(io(ErrorKind::ConnectionReset).is_link_closed());
        assert!(io(ErrorKind::BrokenPipe).is_link_closed());
        assert!(PendantError::LinkClosed.is_link_closed());
        // Another failure of the link, or a refusal, is not the robot gone.
        assert!(!io(ErrorKind::PermissionDenied).is_link_closed());
        let said = PendantError::Refused {
            request: Request::Shutdown,
            code: ErrorCode::BadSequence,
            seq: 0,
        };
        assert!(!said.is_link_closed());
    }

    fn pair() -> (RobotLink, std::thread::JoinHandle<Box<HostSession>>) {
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
        (RobotLink::new(link, Duration::from_secs(10), 2), robot)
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
    fn lesson(remote: &mut RobotLink) -> Vec<[u32; 5]> {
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
        let mut remote = RobotLink::new(
            Box::new(FaultyLink::new(remote.link, faults)),
            Duration::from_millis(200),
            50,
        );
        let got = lesson(&mut remote);
        assert_eq!(got, want);
        assert!(remote.retransmissions > 0, "the faults did something");
        robot.join().unwrap();
    }

    /// A link on which nothing ever answers: reads wait out their timeout.
    struct Silent(Option<Duration>);

    impl std::io::Read for Silent {
        fn read(&mut self, _: &mut [u8]) -> std::io::Result<usize> {
            std::thread::sleep(self.0.unwrap_or(Duration::from_secs(1)));
            Err(ErrorKind::TimedOut.into())
        }
    }

    impl std::io::Write for Silent {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Link for Silent {
        fn set_timeout(&mut self, timeout: Option<Duration>) -> std::io::Result<()> {
            self.0 = timeout;
            Ok(())
        }
    }

    #[test]
    fn waits_that_end_without_an_answer_are_reported_as_they_pile_up() {
        use std::sync::{Arc, Mutex};
        let stalls = Arc::new(Mutex::new(Vec::new()));
        let seen = Arc::clone(&stalls);
        // Every wait is the floor, 50 ms; a report for each 120 ms lost: after the 3rd, 6th
        // and 9th of the 10 sendings.
        let mut remote = RobotLink::new(Box::new(Silent(None)), RetransmitTimer::MIN, 9)
            .report_stalls(Duration::from_millis(120), move |s| {
                seen.lock().unwrap().push(*s)
            });
        let e = remote.hello().unwrap_err();
        assert!(
            matches!(e, PendantError::NoAnswer { attempts: 10, .. }),
            "{e}"
        );
        let stalls = stalls.lock().unwrap();
        assert_eq!(stalls.len(), 3, "{stalls:?}");
        for s in stalls.iter() {
            assert_eq!(s.unanswered, 3);
            assert!(s.lost >= Duration::from_millis(150), "{s:?}");
            assert_eq!(s.timeout, RetransmitTimer::MIN);
            assert_eq!(s.request, Request::Hello { version: VERSION });
        }
        let text = stalls[0].to_string();
        assert!(
            text.starts_with("link: 0.")
                && text.contains(
                    " s lost waiting for answers that did not come (3 requests unanswered); the \
                     wait for an answer is 0.05 s now; last unanswered: the handshake"
                ),
            "{text}"
        );
        // Without report_stalls, nothing is reported (and nothing breaks).
        let mut quiet = RobotLink::new(Box::new(Silent(None)), RetransmitTimer::MIN, 1);
        assert!(quiet.hello().is_err());
    }

    /// A robot's link whose first answer is held `delay` before it goes out.
    struct SlowFirst {
        inner: TcpStream,
        delay: Option<Duration>,
    }

    impl std::io::Read for SlowFirst {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            self.inner.read(buf)
        }
    }

    impl std::io::Write for SlowFirst {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if let Some(delay) = self.delay.take() {
                std::thread::sleep(delay);
            }
            self.inner.write(buf)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            self.inner.flush()
        }
    }

    impl Link for SlowFirst {
        fn set_timeout(&mut self, timeout: Option<Duration>) -> std::io::Result<()> {
            self.inner.set_read_timeout(timeout)
        }
    }

    /// An answer that comes after the pendant's wait is not a lost frame: the pendant sends
    /// the request again, and counts the answers to the earlier copies as late.
    #[test]
    fn late_answers_are_told_from_lost_frames() {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let robot = std::thread::spawn(move || {
            let (stream, _) = listener.accept().unwrap();
            let mut link = SlowFirst {
                inner: stream,
                delay: Some(Duration::from_millis(350)),
            };
            let mut session = Box::new(HostSession::new(
                Grid::builtin(1).unwrap(),
                Hyper::default(),
                0,
            ));
            serve(&mut link, &mut session, None).unwrap();
        });
        let link = Box::new(TcpStream::connect(addr).unwrap());
        // Waits of at most 100 ms: the first answer, 350 ms late, outlasts a few.
        let mut remote = RobotLink::new(link, Duration::from_millis(100), 20);
        remote.hello().unwrap();
        assert!(remote.timeouts > 0, "the hello was sent again");
        // The copies of the hello's answer come while the pendant waits for the next answer.
        remote.weights().unwrap();
        remote.hyper().unwrap();
        assert_eq!(
            remote.late, remote.retransmissions,
            "every copy was answered"
        );
        assert_eq!(remote.lost(), 0);
        assert_eq!((remote.errors, remote.garbled), (0, 0));
        remote.shutdown().unwrap();
        robot.join().unwrap();
    }

    #[test]
    fn a_late_copy_of_a_feedback_error_is_not_the_answer_to_the_next_command() {
        use crate::faults::{Faults, FaultyLink};
        // Every frame arrives twice: the robot answers the feedback on no episode twice, and
        // the second NoEpisode reaches the pendant while it waits for its Reset's Done.
        let (remote, robot) = pair();
        let faults: Faults = "dup=1,seed=3".parse().unwrap();
        let mut remote = RobotLink::new(
            Box::new(FaultyLink::new(remote.link, faults)),
            Duration::from_secs(10),
            2,
        );
        remote.hello().unwrap();
        remote.end_abandoned_episode().unwrap();
        remote.reset(6).unwrap();
        remote.load_world(1, 2, &[0, 4]).unwrap();
        remote.shutdown().unwrap();
        let session = robot.join().unwrap();
        assert_eq!(session.learner().grid().len(), 2);
    }
}
