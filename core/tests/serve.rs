//! The serving loop: it answers exactly what the session answers, saves before it answers,
//! stops on a failed save without answering, and refuses frames longer than the session's
//! limit.

mod flash;

use core::convert::Infallible;
use flash::{SLOT, flash, slots_over};
use tutelage_core::wire::{
    self, Decoder, ErrorCode, FromRobot, MAX_BODY, MAX_FRAME, MAX_PAYLOAD, ToRobot, VERSION,
    WireFeedback,
};
use tutelage_core::{
    Autosave, Grid, Hyper, Restored, ServeError, Server, Session, Slots, SnapshotError, Stopped,
    Volatile,
};

type S = Session<64, 128>;

fn session() -> Box<S> {
    Box::new(S::new(Grid::builtin(1).unwrap(), Hyper::PAPER, 3))
}

/// A link in memory: the pendant's bytes in, the robot's bytes out.
struct Memory {
    input: Vec<u8>,
    at: usize,
    output: Vec<u8>,
}

impl Memory {
    fn new(input: Vec<u8>) -> Self {
        Memory {
            input,
            at: 0,
            output: Vec::new(),
        }
    }
}

impl embedded_io::ErrorType for Memory {
    type Error = Infallible;
}

impl embedded_io::Read for Memory {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Infallible> {
        // A few bytes at a time, so that frames span reads.
        let n = buf.len().min(7).min(self.input.len() - self.at);
        buf[..n].copy_from_slice(&self.input[self.at..self.at + n]);
        self.at += n;
        Ok(n)
    }
}

impl embedded_io::Write for Memory {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Infallible> {
        self.output.extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> Result<(), Infallible> {
        Ok(())
    }
}

fn frames(msgs: &[ToRobot<'_>]) -> Vec<u8> {
    let mut bytes = Vec::new();
    let mut buf = [0u8; MAX_FRAME];
    for m in msgs {
        let n = wire::write_message(m, &mut buf).unwrap();
        bytes.extend_from_slice(&buf[..n]);
    }
    bytes
}

fn answers(bytes: &[u8]) -> Vec<FromRobot> {
    let mut d = Decoder::<MAX_BODY>::new();
    let mut out = Vec::new();
    for &b in bytes {
        if let Some(frame) = d.feed(b) {
            out.push(wire::decode_from_robot(frame.unwrap()).unwrap());
        }
    }
    out
}

/// A lesson: a handshake, a reset, one episode of 12 steps with instructions, scores and
/// nothing, the weights.
fn lesson() -> Vec<ToRobot<'static>> {
    let mut msgs = vec![
        ToRobot::Hello { version: VERSION },
        ToRobot::Reset { seed: 5 },
        ToRobot::SetHyper(
            tutelage_core::Settings::new(Hyper::PAPER, 128, 12)
                .unwrap()
                .into(),
        ),
        ToRobot::StartEpisode { start: 40 },
    ];
    for seq in 1..=12u32 {
        let feedback = match seq % 3 {
            0 => WireFeedback::Instruction((seq % 5) as u8),
            1 => WireFeedback::Score(1.5),
            _ => WireFeedback::Nothing,
        };
        msgs.push(ToRobot::Feedback {
            seq,
            feedback,
            teacher: 0,
        });
    }
    msgs.push(ToRobot::GetWeights);
    msgs
}

#[test]
fn the_loop_answers_what_the_session_answers() {
    let mut msgs = lesson();
    msgs.push(ToRobot::Shutdown);
    msgs.push(ToRobot::GetWeights); // after Shutdown: not read
    let mut direct = session();
    let want: Vec<FromRobot> = msgs[..msgs.len() - 1]
        .iter()
        .flat_map(|m| direct.handle(m))
        .collect();

    let mut served = session();
    let mut robot = Server::new(&mut *served, Memory::new(frames(&msgs)), Volatile);
    assert_eq!(robot.serve(), Ok(Stopped::Shutdown));
    assert_eq!(robot.frames(), msgs.len() as u64 - 1);
    let (link, _) = robot.into_parts();
    assert_eq!(answers(&link.output), want);
    assert!(
        want.iter()
            .any(|m| matches!(m, FromRobot::EpisodeEnd { .. }))
    );
    assert_eq!(served.learner().weights(), direct.learner().weights());
}

#[test]
fn a_closed_link_ends_the_loop() {
    let mut s = session();
    let mut robot = Server::new(&mut *s, Memory::new(frames(&lesson())), Volatile);
    assert_eq!(robot.serve(), Ok(Stopped::LinkClosed));
    assert_eq!(robot.frames(), lesson().len() as u64);
}

#[test]
fn the_loop_saves_before_it_answers() {
    let mut buf = vec![0u8; SLOT as usize];
    let mut s = session();
    let (keeper, restored) =
        Autosave::open(Slots::new(flash(), SLOT).unwrap(), &mut buf, &mut *s).unwrap();
    assert_eq!(restored, Restored::Blank);
    let mut robot = Server::new(&mut *s, Memory::new(frames(&lesson())), keeper);
    assert_eq!(robot.serve(), Ok(Stopped::LinkClosed));
    let (_, keeper) = robot.into_parts();
    // A robot started on that flash has what the first one had after its episode.
    let mut again = session();
    let mut buf2 = vec![0u8; SLOT as usize];
    let (_, restored) = Autosave::open(keeper.into_slots(), &mut buf2, &mut *again).unwrap();
    assert!(matches!(restored, Restored::Snapshot { .. }));
    assert_eq!(again.episodes(), 1);
    assert_eq!(again.learner().weights(), s.learner().weights());
}

/// Fail-stop: the save that must precede the episode's end fails, so its answers (the Ack of
/// the last feedback and the EpisodeEnd) are never sent, and a robot restarted on the flash
/// comes back as it was before that episode.
#[test]
fn a_failed_save_withholds_the_answers_and_stops_serving() {
    let msgs = lesson();
    let mut buf = vec![0u8; SLOT as usize];
    let mut s = session();
    // Enough power for the saves between episodes (Hello, Reset, SetHyper), not for the save
    // at the episode's end.
    let probe = {
        let mut s = session();
        let mut buf = vec![0u8; SLOT as usize];
        let (keeper, _) = Autosave::open(
            slots_over(vec![0xFF; 2 * SLOT as usize], usize::MAX),
            &mut buf,
            &mut *s,
        )
        .unwrap();
        let mut robot = Server::new(&mut *s, Memory::new(frames(&msgs[..4])), keeper);
        robot.serve().unwrap();
        let (_, keeper) = robot.into_parts();
        usize::MAX - keeper.into_slots().into_inner().budget
    };
    let slots = slots_over(vec![0xFF; 2 * SLOT as usize], probe);
    let (keeper, _) = Autosave::open(slots, &mut buf, &mut *s).unwrap();
    let mut robot = Server::new(&mut *s, Memory::new(frames(&msgs)), keeper);
    assert_eq!(robot.serve(), Err(ServeError::Save(SnapshotError::Flash)));
    let (link, keeper) = robot.into_parts();
    let got = answers(&link.output);
    assert!(
        !got.iter().any(|m| matches!(
            m,
            FromRobot::EpisodeEnd { .. } | FromRobot::Ack { seq: 12, .. }
        )),
        "{got:?}"
    );
    assert!(
        got.iter()
            .any(|m| matches!(m, FromRobot::Ack { seq: 11, .. }))
    );
    // Power back: the last good snapshot (before the episode) is what a restart finds.
    let mut flash = keeper.into_slots().into_inner();
    flash.budget = usize::MAX;
    let mut again = session();
    let mut buf2 = vec![0u8; SLOT as usize];
    let (_, restored) =
        Autosave::open(Slots::new(flash, SLOT).unwrap(), &mut buf2, &mut *again).unwrap();
    assert!(matches!(restored, Restored::Snapshot { .. }));
    assert_eq!(again.episodes(), 0);
    assert_eq!(again.learner().weights(), &[0.0; 5]);
}

/// A frame whose payload has exactly `len` bytes, with a valid CRC.
fn frame_of_payload(len: usize) -> Vec<u8> {
    // Any bytes will do: within the limit the robot reads them (and refuses them as some
    // message it cannot carry out), beyond it it must not.
    let payload: Vec<u8> = (0..len).map(|i| (i % 200) as u8 + 1).collect();
    let mut out = vec![0u8; len + len / 254 + 8];
    let n = wire::write_frame(&payload, &mut out).unwrap();
    out.truncate(n);
    out
}

#[test]
fn frames_longer_than_the_limit_are_oversize_and_no_others() {
    let mut s = session();
    s.handle(&ToRobot::Hello { version: VERSION });
    for len in MAX_PAYLOAD - 8..=MAX_PAYLOAD + 40 {
        let bytes = frame_of_payload(len);
        let mut robot = Server::new(&mut *s, Memory::new(bytes.clone()), Volatile);
        robot.serve().unwrap();
        let (link, _) = robot.into_parts();
        let got = answers(&link.output);
        let oversize = got
            == [FromRobot::Error {
                code: ErrorCode::Oversize,
                seq: 0,
            }];
        assert_eq!(
            oversize,
            len > MAX_PAYLOAD,
            "payload {len} B, frame {} B: {got:?}",
            bytes.len()
        );
        assert_eq!(got.len(), 1, "one answer per frame");
    }
}

#[cfg(feature = "auth")]
#[test]
fn a_keyed_robot_takes_sealed_frames_up_to_their_limit() {
    use tutelage_core::wire::auth::{Key, MAX_SEALED_PAYLOAD};
    let mut s = session();
    s.require_key(Key::new([7; 32]));
    for len in [
        MAX_PAYLOAD + 1,
        MAX_SEALED_PAYLOAD - 1,
        MAX_SEALED_PAYLOAD,
        MAX_SEALED_PAYLOAD + 1,
    ] {
        let payload: Vec<u8> = (0..len).map(|i| (i % 200) as u8 + 1).collect();
        let got = s.handle_frame(Ok(&payload));
        let code = match got.first() {
            Some(FromRobot::Error { code, .. }) => *code,
            other => panic!("{other:?}"),
        };
        // Within the limit the frame is looked at (and refused by the authentication: no
        // handshake yet); beyond it, it is not.
        assert_eq!(
            code == ErrorCode::Oversize,
            len > MAX_SEALED_PAYLOAD,
            "payload {len}: {code:?}"
        );
    }
}
