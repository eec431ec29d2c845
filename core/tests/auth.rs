//! Authenticated frames (feature `auth`) between a pendant and a robot: the handshake, and the
//! forgeries, tampering, replays and reorderings the channel must refuse.
//!
//! The robot here is the real [`Session`] behind a [`Channel`], wired the way the firmware is
//! meant to be: every decoded frame is opened, a refused one is answered with the error's code,
//! and the handshake count is "persisted" before anything is sent after a handshake.
#![cfg(feature = "auth")]

use proptest::prelude::*;
use serde::Serialize;
use tutelage_core::wire::auth::{
    self, AuthError, Channel, Key, MAX_SEALED_BODY, MAX_SEALED_FRAME, MAX_SEALED_PAYLOAD, TRAILER,
};
use tutelage_core::wire::{
    self, Decoder, ErrorCode, FromRobot, MAX_PAYLOAD, MAX_WIRE_CELLS, ToRobot, VERSION,
    WireFeedback, write_frame,
};
use tutelage_core::{Grid, Hyper, Session, Slots};

mod flash;

const NONCE: u32 = 0x1234_5678;

fn key() -> Key {
    Key::new(core::array::from_fn(|i| i as u8))
}

fn other_key() -> Key {
    Key::new([0x5a; auth::KEY_LEN])
}

/// The sealed frame of `msg` on the wire.
fn frame_of<T: Serialize>(msg: &T, ch: &mut Channel) -> Vec<u8> {
    let mut out = [0u8; MAX_SEALED_FRAME];
    let n = auth::write_sealed(msg, ch, &mut out).unwrap();
    out[..n].to_vec()
}

/// The payload of `msg`, sealed (no framing).
fn sealed_of<T: Serialize>(msg: &T, ch: &mut Channel) -> Vec<u8> {
    let mut buf = [0u8; MAX_SEALED_PAYLOAD];
    let n = auth::seal_message(msg, ch, &mut buf).unwrap();
    buf[..n].to_vec()
}

/// The payloads (or frame errors) of the frames in `bytes`.
fn deframe(bytes: &[u8]) -> Vec<Result<Vec<u8>, wire::FrameError>> {
    let mut d = Decoder::<MAX_SEALED_BODY>::new();
    bytes
        .iter()
        .filter_map(|&b| d.feed(b).map(|r| r.map(<[u8]>::to_vec)))
        .collect()
}

/// The payload of the single good frame in `bytes`.
fn payload_of(bytes: &[u8]) -> Vec<u8> {
    let mut frames = deframe(bytes);
    assert_eq!(frames.len(), 1);
    frames.pop().unwrap().unwrap()
}

/// A payload framed again with a correct CRC: what an attacker who changed bytes would send.
fn reframe(payload: &[u8]) -> Vec<u8> {
    let mut out = [0u8; MAX_SEALED_FRAME + 16];
    let n = write_frame(payload, &mut out).unwrap();
    out[..n].to_vec()
}

/// The robot: a session behind a channel, and the handshake count it persisted.
struct RobotEnd {
    session: Session<50, 256>,
    ch: Channel,
    persisted: u32,
}

impl RobotEnd {
    fn new(sessions: u32) -> Self {
        RobotEnd {
            session: Session::new(Grid::builtin(1).unwrap(), Hyper::default(), 1),
            ch: Channel::robot(key(), sessions),
            persisted: sessions,
        }
    }

    /// Answers every frame in `bytes` as the firmware would; returns the answer frames.
    fn serve(&mut self, bytes: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        for frame in deframe(bytes) {
            let replies = match frame {
                Err(e) => self.session.handle_frame(Err(e)),
                Ok(payload) => match self.ch.open(&payload) {
                    Ok(opened) => {
                        if opened.handshake {
                            // Stored before any answer leaves, so no number is used twice.
                            self.persisted = self.ch.sessions();
                        }
                        self.session.handle_frame(Ok(opened.message))
                    }
                    Err(e) => {
                        let mut r = tutelage_core::Replies::new();
                        let _ = r.push(FromRobot::Error {
                            code: e.code(),
                            seq: 0,
                        });
                        r
                    }
                },
            };
            for reply in &replies {
                out.extend(frame_of(reply, &mut self.ch));
            }
        }
        out
    }
}

/// What the pendant reads from `bytes`: each frame's message or why it was refused.
fn receive(ch: &mut Channel, bytes: &[u8]) -> Vec<Result<FromRobot, AuthError>> {
    deframe(bytes)
        .into_iter()
        .map(|p| {
            let p = p.unwrap();
            let opened = ch.open(&p)?;
            Ok(wire::decode_from_robot(opened.message).unwrap())
        })
        .collect()
}

/// A pendant and a robot after the handshake (session 1).
fn connected() -> (Channel, RobotEnd) {
    let mut pendant = Channel::pendant(key());
    let mut robot = RobotEnd::new(0);
    pendant.begin(NONCE);
    let answer = robot.serve(&frame_of(
        &ToRobot::Hello { version: VERSION },
        &mut pendant,
    ));
    let got = receive(&mut pendant, &answer);
    assert!(matches!(got[..], [Ok(FromRobot::Hello { .. })]), "{got:?}");
    assert_eq!((pendant.session(), robot.ch.session()), (1, 1));
    (pendant, robot)
}

/// The pendant sends `msg` and reads the answers.
fn ask(
    pendant: &mut Channel,
    robot: &mut RobotEnd,
    msg: &ToRobot<'_>,
) -> Vec<Result<FromRobot, AuthError>> {
    let bytes = frame_of(msg, pendant);
    let answer = robot.serve(&bytes);
    receive(pendant, &answer)
}

fn refused(code: ErrorCode) -> Vec<Result<FromRobot, AuthError>> {
    vec![Ok(FromRobot::Error { code, seq: 0 })]
}

#[test]
fn handshake_and_a_taught_episode_step() {
    let mut pendant = Channel::pendant(key());
    let mut robot = RobotEnd::new(0);
    // Before its handshake a pendant can neither send nor read.
    let mut buf = [0u8; MAX_SEALED_PAYLOAD];
    assert_eq!(pendant.seal(&mut buf, 1), Err(AuthError::NoSession));
    pendant.begin(NONCE);
    let hello = frame_of(&ToRobot::Hello { version: VERSION }, &mut pendant);
    let opened_payload = payload_of(&hello);
    assert_eq!(opened_payload.len(), 2 + TRAILER);
    let answer = robot.serve(&hello);
    assert_eq!(robot.persisted, 1);
    let got = receive(&mut pendant, &answer);
    assert!(
        matches!(
            got[..],
            [Ok(FromRobot::Hello {
                version: VERSION,
                max_cells: 50,
                ..
            })]
        ),
        "{got:?}"
    );
    assert_eq!((pendant.session(), robot.ch.session()), (1, 1));

    assert_eq!(
        ask(&mut pendant, &mut robot, &ToRobot::Reset { seed: 7 }),
        vec![Ok(FromRobot::Done)]
    );
    let got = ask(
        &mut pendant,
        &mut robot,
        &ToRobot::StartEpisode { start: 18 },
    );
    let Ok(FromRobot::Proposal { seq, state: 18, .. }) = got[0] else {
        panic!("{got:?}")
    };
    let feedback = ToRobot::Feedback {
        seq,
        feedback: WireFeedback::Instruction(1),
        teacher: 0,
    };
    let got = ask(&mut pendant, &mut robot, &feedback);
    assert_eq!(got.len(), 2, "{got:?}");
    assert!(matches!(got[0], Ok(FromRobot::Ack { seq: s, .. }) if s == seq));
    // A retransmission is sealed again (a new counter), so the session's own duplicate
    // handling answers it, as without authentication.
    let again = ask(&mut pendant, &mut robot, &feedback);
    assert_eq!(again, got);
    let got = ask(&mut pendant, &mut robot, &ToRobot::GetWeights);
    assert!(
        matches!(got[..], [Ok(FromRobot::Weights(w))] if w.iter().any(|&x| x != 0.0)),
        "{got:?}"
    );
}

#[test]
fn a_frame_sealed_with_another_key_is_refused_and_changes_nothing() {
    let (mut pendant, mut robot) = connected();
    // A forger that knows everything but the key, in step with the real session.
    let mut forger = Channel::pendant(other_key());
    let mut fake_robot = Channel::robot(other_key(), 0);
    forger.begin(NONCE);
    let hello = sealed_of(&ToRobot::Hello { version: VERSION }, &mut forger);
    fake_robot.open(&hello).unwrap();
    forger
        .open(&sealed_of(&FromRobot::Done, &mut fake_robot))
        .unwrap();
    assert_eq!(forger.session(), robot.ch.session());

    let forged = frame_of(&ToRobot::Reset { seed: 9 }, &mut forger);
    assert_eq!(robot.ch.open(&payload_of(&forged)), Err(AuthError::BadTag));
    assert_eq!(
        receive(&mut pendant, &robot.serve(&forged)),
        refused(ErrorCode::Unauthenticated)
    );
    // Its handshake is refused too: no new session.
    forger.begin(NONCE + 1);
    let hello = frame_of(&ToRobot::Hello { version: VERSION }, &mut forger);
    assert_eq!(robot.ch.open(&payload_of(&hello)), Err(AuthError::BadTag));
    assert_eq!((robot.ch.session(), robot.ch.sessions()), (1, 1));
    // The genuine pendant's next frame (its counter 1) is still good.
    assert!(matches!(
        ask(&mut pendant, &mut robot, &ToRobot::GetHyper)[..],
        [Ok(FromRobot::Hyper(_))]
    ));
    assert!(matches!(
        ask(&mut pendant, &mut robot, &ToRobot::Reset { seed: 9 })[..],
        [Ok(FromRobot::Done)]
    ));
    // And a robot answer forged with another key is refused by the pendant.
    let fake = frame_of(&FromRobot::Done, &mut fake_robot);
    assert_eq!(receive(&mut pendant, &fake), vec![Err(AuthError::BadTag)]);
}

/// Every change of every byte of a sealed frame: on the wire (the frame layer or the channel
/// refuses it) and in the payload with the CRC made right again (the channel refuses it).
#[test]
fn every_tampered_byte_is_refused() {
    let (mut pendant, mut robot) = connected();
    let good = frame_of(&ToRobot::StartEpisode { start: 18 }, &mut pendant);
    let payload = payload_of(&good);
    for i in 0..good.len() {
        for mask in [0x01, 0x10, 0x80, 0xFF] {
            let mut bad = good.clone();
            bad[i] ^= mask;
            bad.push(0);
            for p in deframe(&bad).into_iter().flatten() {
                assert!(robot.ch.open(&p).is_err(), "wire byte {i} ^ {mask:#x}");
            }
        }
    }
    for i in 0..payload.len() {
        for bit in 0..8 {
            let mut bad = payload.clone();
            bad[i] ^= 1 << bit;
            let frames = deframe(&reframe(&bad));
            assert_eq!(frames.len(), 1);
            let err = robot.ch.open(frames[0].as_ref().unwrap()).unwrap_err();
            // The session bytes name another session (or a handshake, whose tag fails).
            let want = if (payload.len() - TRAILER..payload.len() - TRAILER + 4).contains(&i)
                && bad[payload.len() - TRAILER..][..4] != [0; 4]
            {
                AuthError::WrongSession
            } else {
                AuthError::BadTag
            };
            assert_eq!(err, want, "payload byte {i} bit {bit}");
        }
    }
    // Cut short, or lengthened: refused as well.
    for n in 0..payload.len() {
        assert!(robot.ch.open(&payload[..n]).is_err(), "first {n} bytes");
    }
    let mut longer = payload.clone();
    longer.insert(0, 1);
    assert_eq!(robot.ch.open(&longer), Err(AuthError::BadTag));
    // None of it changed the robot: the untouched frame is accepted.
    assert_eq!(robot.ch.open(&payload).map(|o| o.handshake), Ok(false));

    // The robot's frames, tampered on their way to the pendant.
    let answer = sealed_of(&FromRobot::Done, &mut robot.ch);
    for i in 0..answer.len() {
        for bit in 0..8 {
            let mut bad = answer.clone();
            bad[i] ^= 1 << bit;
            assert!(pendant.open(&bad).is_err(), "answer byte {i} bit {bit}");
        }
    }
    assert!(pendant.open(&answer).is_ok());
}

#[test]
fn a_replayed_frame_is_refused() {
    let (mut pendant, mut robot) = connected();
    let reset = frame_of(&ToRobot::Reset { seed: 3 }, &mut pendant);
    let answer = robot.serve(&reset);
    assert_eq!(receive(&mut pendant, &answer), vec![Ok(FromRobot::Done)]);
    // The same bytes again: the robot refuses them, and says so.
    assert_eq!(robot.ch.open(&payload_of(&reset)), Err(AuthError::Replayed));
    assert_eq!(
        receive(&mut pendant, &robot.serve(&reset)),
        refused(ErrorCode::Replayed)
    );
    // The robot's answer again: the pendant refuses it.
    assert_eq!(
        receive(&mut pendant, &answer),
        vec![Err(AuthError::Replayed)]
    );
}

#[test]
fn reordered_frames_are_refused() {
    let (mut pendant, mut robot) = connected();
    let frames: Vec<Vec<u8>> = (1..=3)
        .map(|seed| payload_of(&frame_of(&ToRobot::Reset { seed }, &mut pendant)))
        .collect();
    assert!(robot.ch.open(&frames[0]).is_ok());
    assert!(robot.ch.open(&frames[2]).is_ok());
    assert_eq!(robot.ch.open(&frames[1]), Err(AuthError::Replayed));
    // Same in the other direction.
    let answers: Vec<Vec<u8>> = (0..3)
        .map(|_| sealed_of(&FromRobot::Done, &mut robot.ch))
        .collect();
    assert!(pendant.open(&answers[0]).is_ok());
    assert!(pendant.open(&answers[2]).is_ok());
    assert_eq!(pendant.open(&answers[1]), Err(AuthError::Replayed));
}

#[test]
fn a_frame_of_an_older_session_is_refused() {
    let (mut pendant, mut robot) = connected();
    let old_request = frame_of(&ToRobot::Reset { seed: 1 }, &mut pendant);
    let old_answer = frame_of(&FromRobot::Done, &mut robot.ch);
    // A new connection: a new nonce, session 2.
    pendant.begin(NONCE ^ 0xFFFF);
    let answer = robot.serve(&frame_of(
        &ToRobot::Hello { version: VERSION },
        &mut pendant,
    ));
    assert!(matches!(
        receive(&mut pendant, &answer)[..],
        [Ok(FromRobot::Hello { .. })]
    ));
    assert_eq!((pendant.session(), robot.ch.session()), (2, 2));
    assert_eq!(
        robot.ch.open(&payload_of(&old_request)),
        Err(AuthError::WrongSession)
    );
    assert_eq!(
        receive(&mut pendant, &robot.serve(&old_request)),
        refused(ErrorCode::Replayed)
    );
    assert_eq!(
        receive(&mut pendant, &old_answer),
        vec![Err(AuthError::WrongSession)]
    );
}

#[test]
fn a_replayed_hello_starts_a_new_session_that_ends_the_old_one() {
    let mut pendant = Channel::pendant(key());
    let mut robot = RobotEnd::new(0);
    // An earlier connection's Hello, recorded by an eavesdropper.
    pendant.begin(NONCE - 1);
    let old_hello = frame_of(&ToRobot::Hello { version: VERSION }, &mut pendant);
    let _ = receive(&mut pendant, &robot.serve(&old_hello));
    pendant.begin(NONCE);
    let hello = frame_of(&ToRobot::Hello { version: VERSION }, &mut pendant);
    let answer = robot.serve(&hello);
    assert_eq!(receive(&mut pendant, &answer).len(), 1);
    assert_eq!(pendant.session(), 2);
    let recorded: Vec<Vec<u8>> = (0..3)
        .map(|seed| frame_of(&ToRobot::Reset { seed }, &mut pendant))
        .collect();
    assert_eq!(receive(&mut pendant, &robot.serve(&recorded[0])).len(), 1);

    // The current session's Hello again is the same handshake: nothing changes.
    let _ = robot.serve(&hello);
    assert_eq!((robot.ch.session(), robot.persisted), (2, 2));
    // An eavesdropper sends the older Hello again: the robot opens session 3.
    let replay_answer = robot.serve(&old_hello);
    assert_eq!((robot.ch.session(), robot.persisted), (3, 3));
    // The old session's frames, recorded or new, are refused from now on...
    for f in &recorded[1..] {
        assert_eq!(robot.ch.open(&payload_of(f)), Err(AuthError::WrongSession));
    }
    assert_eq!(
        ask(&mut pendant, &mut robot, &ToRobot::GetHyper),
        vec![Err(AuthError::WrongSession)],
        "the robot's refusal is sealed in session 3, which the pendant does not accept"
    );
    // ... and the pendant, in session 2, does not accept the robot's session-3 frames.
    assert_eq!(
        receive(&mut pendant, &replay_answer),
        vec![Err(AuthError::WrongSession)]
    );
    // The eavesdropper cannot use session 3: it has no key to seal frames in it.
    // The pendant recovers with a new handshake.
    pendant.begin(NONCE + 1);
    let answer = robot.serve(&frame_of(
        &ToRobot::Hello { version: VERSION },
        &mut pendant,
    ));
    assert_eq!(receive(&mut pendant, &answer).len(), 1);
    assert_eq!(pendant.session(), 4);
}

#[test]
fn the_answer_to_another_nonce_is_refused() {
    let mut robot = RobotEnd::new(0);
    // Another pendant's handshake (or one of this pendant's earlier connections).
    let mut earlier = Channel::pendant(key());
    earlier.begin(NONCE);
    let old_answer = robot.serve(&frame_of(
        &ToRobot::Hello { version: VERSION },
        &mut earlier,
    ));
    let mut pendant = Channel::pendant(key());
    pendant.begin(NONCE.wrapping_add(1));
    assert_eq!(
        receive(&mut pendant, &old_answer),
        vec![Err(AuthError::BadTag)]
    );
    assert_eq!(pendant.session(), 0);
    // Its own answer is accepted.
    let answer = robot.serve(&frame_of(
        &ToRobot::Hello { version: VERSION },
        &mut pendant,
    ));
    assert!(matches!(
        receive(&mut pendant, &answer)[..],
        [Ok(FromRobot::Hello { .. })]
    ));
    assert_eq!(pendant.session(), 2);
}

#[test]
fn the_robot_frames_outside_sessions_are_never_accepted_by_a_pendant() {
    let mut robot = RobotEnd::new(0);
    let mut pendant = Channel::pendant(key());
    assert_eq!(
        receive(&mut pendant, &frame_of(&FromRobot::Done, &mut robot.ch)),
        vec![Err(AuthError::NoSession)]
    );
    pendant.begin(NONCE);
    // A garbled frame, answered before any handshake: session 0.
    let answer = robot.serve(&[0x02, 0x05, 0x00]);
    assert_eq!(
        receive(&mut pendant, &answer),
        vec![Err(AuthError::WrongSession)]
    );
    // A pendant's frame of a session the robot does not have (it restarted).
    let stale = payload_of(&frame_of(&ToRobot::GetHyper, &mut pendant));
    let mut stale = stale;
    let at = stale.len() - TRAILER;
    stale[at] = 1;
    assert_eq!(robot.ch.open(&stale), Err(AuthError::NoSession));
    assert_eq!(AuthError::NoSession.code(), ErrorCode::NoHandshake);
    let answer = robot.serve(&frame_of(
        &ToRobot::Hello { version: VERSION },
        &mut pendant,
    ));
    assert!(matches!(
        receive(&mut pendant, &answer)[..],
        [Ok(FromRobot::Hello { .. })]
    ));
}

#[test]
fn frames_sent_back_to_their_sender_are_refused() {
    let (mut pendant, mut robot) = connected();
    let from_robot = payload_of(&frame_of(&FromRobot::Done, &mut robot.ch));
    assert_eq!(robot.ch.open(&from_robot), Err(AuthError::BadTag));
    let from_pendant = payload_of(&frame_of(&ToRobot::GetHyper, &mut pendant));
    assert_eq!(pendant.open(&from_pendant), Err(AuthError::BadTag));
    // The robot's handshake-like frames (session 0) are not handshakes either.
    let mut fresh = Channel::robot(key(), 0);
    let outside = sealed_of(&FromRobot::Done, &mut fresh);
    assert_eq!(robot.ch.open(&outside), Err(AuthError::BadTag));
    assert_eq!(robot.ch.sessions(), 1);
}

#[test]
fn a_resent_hello_keeps_its_session() {
    let mut pendant = Channel::pendant(key());
    let mut robot = RobotEnd::new(0);
    pendant.begin(NONCE);
    let first = frame_of(&ToRobot::Hello { version: VERSION }, &mut pendant);
    let second = frame_of(&ToRobot::Hello { version: VERSION }, &mut pendant);
    // All handshake frames of one `begin` are alike: resending uses up no counter.
    assert_eq!(first, second);
    let first_answer = robot.serve(&first);
    let second_answer = robot.serve(&second);
    assert_eq!(
        robot.ch.session(),
        1,
        "the same handshake opens one session"
    );
    assert_eq!(robot.persisted, 1);
    // Whichever answer arrives first completes the handshake; the other is a later frame of
    // the same session.
    let mut p = Channel::pendant(key());
    p.begin(NONCE);
    for a in [&first_answer, &second_answer] {
        assert!(matches!(
            receive(&mut p, a)[..],
            [Ok(FromRobot::Hello { .. })]
        ));
    }
    assert_eq!(p.session(), 1);
    // In the other order the older answer comes too late: it is refused as a replay.
    let mut p = Channel::pendant(key());
    p.begin(NONCE);
    assert!(matches!(
        receive(&mut p, &second_answer)[..],
        [Ok(FromRobot::Hello { .. })]
    ));
    assert_eq!(
        receive(&mut p, &first_answer),
        vec![Err(AuthError::Replayed)]
    );
    assert_eq!(p.session(), 1);
    let _ = receive(&mut pendant, &second_answer);
    assert_eq!(pendant.session(), 1);
    assert!(matches!(
        ask(&mut pendant, &mut robot, &ToRobot::GetHyper)[..],
        [Ok(FromRobot::Hyper(_))]
    ));
    // A new nonce is a new session.
    pendant.begin(NONCE + 1);
    let hello = frame_of(&ToRobot::Hello { version: VERSION }, &mut pendant);
    let _ = receive(&mut pendant, &robot.serve(&hello));
    assert_eq!((robot.ch.session(), pendant.session()), (2, 2));
}

#[test]
fn a_restarted_robot_never_reuses_a_session_number() {
    let mut robot = RobotEnd::new(0);
    let mut pendant = Channel::pendant(key());
    let mut recorded = Vec::new();
    for i in 0..3 {
        pendant.begin(NONCE + i);
        let hello = frame_of(&ToRobot::Hello { version: VERSION }, &mut pendant);
        receive(&mut pendant, &robot.serve(&hello));
        recorded = vec![hello];
        recorded.extend((0..3).map(|seed| frame_of(&ToRobot::Reset { seed }, &mut pendant)));
    }
    assert_eq!((robot.ch.session(), robot.persisted), (3, 3));
    // A restart: the robot knows only what it persisted. An eavesdropper replays the last
    // session's Hello (same nonce, so the same challenge) and then its frames.
    let mut restarted = RobotEnd::new(robot.persisted);
    assert_eq!(
        restarted.ch.open(&payload_of(&recorded[1])),
        Err(AuthError::NoSession)
    );
    restarted.serve(&recorded[0]);
    assert_eq!(restarted.ch.session(), 4);
    for f in &recorded[1..] {
        assert_eq!(
            restarted.ch.open(&payload_of(f)),
            Err(AuthError::WrongSession)
        );
        // Relabelled as session 4: the tag covers the session number.
        let mut relabelled = payload_of(f);
        let at = relabelled.len() - TRAILER;
        relabelled[at..at + 4].copy_from_slice(&4u32.to_le_bytes());
        assert_eq!(restarted.ch.open(&relabelled), Err(AuthError::BadTag));
    }
    // Why the count must be persisted before answering: a robot that lost the last handshake
    // would give out session 3 again, and the recorded frames of session 3 would be accepted.
    let mut forgetful = Channel::robot(key(), 2);
    assert!(forgetful.open(&payload_of(&recorded[0])).unwrap().handshake);
    assert_eq!(forgetful.session(), 3);
    assert!(forgetful.open(&payload_of(&recorded[1])).is_ok());
}

#[test]
fn session_numbers_do_not_wrap() {
    let mut pendant = Channel::pendant(key());
    pendant.begin(NONCE);
    let hello = sealed_of(&ToRobot::Hello { version: VERSION }, &mut pendant);
    let mut robot = Channel::robot(key(), u32::MAX - 1);
    assert!(robot.open(&hello).unwrap().handshake);
    assert_eq!(robot.session(), u32::MAX);
    assert!(
        pendant
            .open(&sealed_of(&FromRobot::Done, &mut robot))
            .is_ok()
    );
    // No number left: a new handshake is refused and the current session goes on.
    let mut other = Channel::pendant(key());
    other.begin(NONCE + 1);
    let new_hello = sealed_of(&ToRobot::Hello { version: VERSION }, &mut other);
    assert_eq!(robot.open(&new_hello), Err(AuthError::Exhausted));
    assert_eq!((robot.session(), robot.sessions()), (u32::MAX, u32::MAX));
    assert_eq!(AuthError::Exhausted.code(), ErrorCode::NoHandshake);
    let msg = sealed_of(&ToRobot::GetHyper, &mut pendant);
    assert!(robot.open(&msg).is_ok());
}

#[test]
fn sizes_and_buffers() {
    // The numbers docs/protocol.md gives.
    assert_eq!(
        (
            MAX_SEALED_PAYLOAD,
            MAX_SEALED_BODY,
            MAX_SEALED_FRAME,
            TRAILER
        ),
        (296, 300, 303, 24)
    );
    let mut pendant = Channel::pendant(key());
    pendant.begin(NONCE);
    let cells = [4u8; MAX_WIRE_CELLS];
    let largest = ToRobot::LoadWorld {
        rows: 16,
        cols: 16,
        cells: &cells,
    };
    let bytes = frame_of(&largest, &mut pendant);
    assert!(bytes.len() <= MAX_SEALED_FRAME);
    let p = payload_of(&bytes);
    assert!(p.len() <= MAX_SEALED_PAYLOAD);
    let mut robot = Channel::robot(key(), 0);
    let opened = robot.open(&p).unwrap();
    assert_eq!(wire::decode_to_robot(opened.message), Ok(largest));

    let too_many = [4u8; MAX_PAYLOAD];
    let over = ToRobot::LoadWorld {
        rows: 16,
        cols: 16,
        cells: &too_many,
    };
    let mut out = [0u8; MAX_SEALED_FRAME];
    assert_eq!(
        auth::write_sealed(&over, &mut pendant, &mut out),
        Err(AuthError::TooLarge)
    );
    let mut buf = [0u8; MAX_SEALED_PAYLOAD];
    assert_eq!(
        auth::seal_message(&over, &mut pendant, &mut buf),
        Err(AuthError::TooLarge)
    );
    // Buffers too small for the frame or the trailer; nothing is used up.
    let mut session = Channel::robot(key(), 0);
    session.open(&p).unwrap();
    let mut small = [0u8; 20];
    assert_eq!(
        auth::write_sealed(&FromRobot::Done, &mut session, &mut small),
        Err(AuthError::BufferTooSmall)
    );
    let mut small = [0u8; TRAILER];
    assert_eq!(
        auth::seal_message(&FromRobot::Done, &mut session, &mut small),
        Err(AuthError::BufferTooSmall)
    );
    assert_eq!(session.seal(&mut small, 1), Err(AuthError::BufferTooSmall));
    assert_eq!(session.seal(&mut small, 99), Err(AuthError::BufferTooSmall));
    assert_eq!(
        session.seal(&mut small, usize::MAX),
        Err(AuthError::BufferTooSmall)
    );
    // The first frame that fits carries counter 1.
    let done = sealed_of(&FromRobot::Done, &mut session);
    assert_eq!(&done[5..9], &1u32.to_le_bytes());
    assert_eq!(session.seal(&mut buf, 0), Ok(TRAILER));
    assert_eq!(&buf[4..8], &2u32.to_le_bytes());
}

#[test]
fn error_codes_on_the_wire() {
    for (e, code, byte) in [
        (AuthError::Short, ErrorCode::Unauthenticated, 16),
        (AuthError::BadTag, ErrorCode::Unauthenticated, 16),
        (AuthError::WrongSession, ErrorCode::Replayed, 17),
        (AuthError::Replayed, ErrorCode::Replayed, 17),
    ] {
        assert_eq!(e.code(), code);
        let mut out = [0u8; 8];
        let n = postcard::to_slice(&FromRobot::Error { code, seq: 0 }, &mut out)
            .unwrap()
            .len();
        assert_eq!(&out[..n], &[7, byte, 0]);
    }
}

/// The example conversation of docs/protocol.md, whose bytes were computed with Python's
/// `hmac`, `hashlib` and `zlib` and a separate COBS encoder (not with this crate).
#[test]
fn protocol_doc_shows_the_real_authenticated_bytes() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/protocol.md"))
        .expect("docs/protocol.md");
    let hex = |b: &[u8]| {
        b.iter()
            .map(|b| format!("{b:02x}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let row = |name: &str, bytes: &[u8]| {
        format!(
            "| {name} | `{}` | `{}` |",
            hex(&payload_of(bytes)),
            hex(bytes)
        )
    };
    let mut pendant = Channel::pendant(key());
    let mut robot = Channel::robot(key(), 0);
    pendant.begin(NONCE);
    let robot_hello = FromRobot::Hello {
        version: VERSION,
        max_cells: 64,
        buffer_capacity: 2048,
        episodes: 0,
        buffered: 0,
        instruction_nll: 0.0,
    };
    let hello = frame_of(&ToRobot::Hello { version: VERSION }, &mut pendant);
    robot.open(&payload_of(&hello)).unwrap();
    let answer = frame_of(&robot_hello, &mut robot);
    pendant.open(&payload_of(&answer)).unwrap();
    let reset = frame_of(&ToRobot::Reset { seed: 42 }, &mut pendant);
    let done = frame_of(&FromRobot::Done, &mut robot);
    // A busy robot's refusal, sealed outside any session by a channel that opened none.
    let busy = FromRobot::Error {
        code: tutelage_core::wire::ErrorCode::Busy,
        seq: 0,
    };
    let busy = frame_of(&busy, &mut Channel::robot(key(), 0));
    let rows = [
        row("Hello (pendant, handshake)", &hello),
        row("Hello (robot, session 1)", &answer),
        row("Reset", &reset),
        row("Done", &done),
        row("Error (Busy, outside any session)", &busy),
    ];
    let missing: Vec<&String> = rows
        .iter()
        .filter(|r| !doc.lines().any(|l| l.trim() == r.as_str()))
        .collect();
    assert!(missing.is_empty(), "docs/protocol.md lacks {missing:#?}");
}

/// A message, then a trailer with a chosen session and random counter and tag.
fn forged() -> impl Strategy<Value = Vec<u8>> {
    (
        proptest::collection::vec(any::<u8>(), 0..40),
        prop_oneof![Just(0u32), Just(1u32), any::<u32>()],
        any::<u32>(),
        any::<[u8; 16]>(),
    )
        .prop_map(|(mut m, s, c, t)| {
            m.extend(s.to_le_bytes());
            m.extend(c.to_le_bytes());
            m.extend(t);
            m
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Random payloads (and random trailers on any message) never panic `open` and never
    /// verify, in any state of either end; afterwards the genuine frames still work.
    #[test]
    fn random_payloads_never_verify(
        payloads in proptest::collection::vec(
            prop_oneof![proptest::collection::vec(any::<u8>(), 0..400), forged()],
            1..6,
        )
    ) {
        let mut idle = Channel::pendant(key());
        let mut waiting = Channel::pendant(key());
        waiting.begin(NONCE);
        let mut fresh_robot = Channel::robot(key(), 0);
        let (mut pendant, mut robot) = connected();
        for p in &payloads {
            prop_assert!(idle.open(p).is_err());
            prop_assert!(waiting.open(p).is_err());
            prop_assert!(fresh_robot.open(p).is_err());
            prop_assert!(pendant.open(p).is_err());
            prop_assert!(robot.ch.open(p).is_err());
        }
        prop_assert_eq!(fresh_robot.sessions(), 0);
        prop_assert_eq!(waiting.session(), 0);
        let request = sealed_of(&ToRobot::GetHyper, &mut pendant);
        prop_assert!(robot.ch.open(&request).is_ok());
        let answer = sealed_of(&FromRobot::Done, &mut robot.ch);
        prop_assert!(pendant.open(&answer).is_ok());
    }
}

/// A robot `Session` that authenticates by itself (`Session::require_key`), as the firmware
/// and the host robot run it.
type KeyedSession = Session<50, 64>;

fn keyed_robot() -> Box<KeyedSession> {
    let mut s = Box::new(KeyedSession::new(
        Grid::builtin(1).unwrap(),
        Hyper::default(),
        1,
    ));
    s.require_key(key());
    s
}

/// `robot` answers every frame in `bytes`; the answers' frames.
fn keyed_serve(robot: &mut KeyedSession, bytes: &[u8]) -> Vec<u8> {
    let mut d = Decoder::<MAX_SEALED_BODY>::new();
    let mut out = Vec::new();
    for &b in bytes {
        if let Some(frame) = d.feed(b) {
            for reply in robot.handle_frame(frame) {
                let mut buf = [0u8; MAX_SEALED_FRAME];
                let n = robot.write_reply(&reply, &mut buf).unwrap();
                out.extend_from_slice(&buf[..n]);
            }
        }
    }
    out
}

#[test]
fn a_keyed_session_authenticates_and_its_session_count_survives_a_snapshot() {
    let mut robot = keyed_robot();
    // A plain frame, and one sealed with another key, are refused and change nothing.
    let mut plain = [0u8; 64];
    let n = wire::write_message(&ToRobot::Hello { version: VERSION }, &mut plain).unwrap();
    let revision = robot.revision();
    let mut stranger = Channel::pendant(other_key());
    stranger.begin(NONCE);
    let mut answers = keyed_serve(&mut robot, &plain[..n]);
    answers.extend(keyed_serve(
        &mut robot,
        &frame_of(&ToRobot::Hello { version: VERSION }, &mut stranger),
    ));
    assert_eq!(robot.revision(), revision);
    assert_eq!(robot.sessions(), 0);
    // Its refusals are sealed outside any session: no pendant accepts them.
    assert!(receive(&mut stranger, &answers).iter().all(Result::is_err));

    // The pairing key's handshake opens session 1 and changes the revision (so it is saved).
    let mut pendant = Channel::pendant(key());
    pendant.begin(NONCE);
    let hello = frame_of(&ToRobot::Hello { version: VERSION }, &mut pendant);
    let got = receive(&mut pendant, &keyed_serve(&mut robot, &hello));
    assert!(matches!(got[..], [Ok(FromRobot::Hello { .. })]), "{got:?}");
    assert_eq!(robot.sessions(), 1);
    assert_ne!(robot.revision(), revision);
    let reset = frame_of(&ToRobot::Reset { seed: 3 }, &mut pendant);
    assert_eq!(
        receive(&mut pendant, &keyed_serve(&mut robot, &reset)),
        vec![Ok(FromRobot::Done)]
    );
    // The same frame again is a replay.
    assert_eq!(
        receive(&mut pendant, &keyed_serve(&mut robot, &reset)),
        refused(ErrorCode::Replayed)
    );

    // Restart from a snapshot: the count comes back, so a recorded Hello opens session 2 and
    // the recorded frames of session 1 are refused.
    let mut buf = vec![0u8; flash::SLOT as usize];
    let mut slots = Slots::new(flash::flash(), flash::SLOT).unwrap();
    slots.save(&robot, &mut buf).unwrap();
    let mut restarted = keyed_robot();
    slots.restore(&mut restarted, &mut buf).unwrap();
    assert_eq!(restarted.sessions(), 1);
    let weights = *restarted.learner().weights();
    let _ = keyed_serve(&mut restarted, &hello);
    assert_eq!(restarted.sessions(), 2);
    let mut eavesdropper = Channel::pendant(key());
    eavesdropper.begin(NONCE);
    let answers = keyed_serve(&mut restarted, &reset);
    assert_eq!(
        receive(&mut eavesdropper, &answers),
        vec![Ok(FromRobot::Error {
            code: ErrorCode::Replayed,
            seq: 0
        })],
        "refused as a frame of another session"
    );
    assert_eq!(restarted.learner().weights(), &weights);
}

#[test]
fn a_handshake_mid_episode_is_saved_at_once() {
    use embedded_storage::nor_flash::{ErrorType, NorFlash, NorFlashErrorKind, ReadNorFlash};
    use tutelage_core::{Autosave, Slots};
    /// A RAM flash.
    struct Ram(Vec<u8>);
    impl ErrorType for Ram {
        type Error = NorFlashErrorKind;
    }
    impl ReadNorFlash for Ram {
        const READ_SIZE: usize = 1;
        fn read(&mut self, o: u32, b: &mut [u8]) -> Result<(), Self::Error> {
            b.copy_from_slice(&self.0[o as usize..o as usize + b.len()]);
            Ok(())
        }
        fn capacity(&self) -> usize {
            self.0.len()
        }
    }
    impl NorFlash for Ram {
        const WRITE_SIZE: usize = 4;
        const ERASE_SIZE: usize = 1024;
        fn erase(&mut self, from: u32, to: u32) -> Result<(), Self::Error> {
            self.0[from as usize..to as usize].fill(0xFF);
            Ok(())
        }
        fn write(&mut self, o: u32, b: &[u8]) -> Result<(), Self::Error> {
            self.0[o as usize..o as usize + b.len()].copy_from_slice(b);
            Ok(())
        }
    }
    let mut robot = keyed_robot();
    let mut buf = vec![0u8; 1024];
    let slots = Slots::new(Ram(vec![0xFF; 2048]), 1024).unwrap();
    let (mut keeper, _) = Autosave::open(slots, &mut buf, &mut *robot).unwrap();
    let mut pendant = Channel::pendant(key());
    pendant.begin(NONCE);
    let _ = keyed_serve(
        &mut robot,
        &frame_of(&ToRobot::Hello { version: VERSION }, &mut pendant),
    );
    assert_eq!(keeper.after(&*robot), Ok(Some(1)));
    let _ = keyed_serve(
        &mut robot,
        &frame_of(&ToRobot::StartEpisode { start: 18 }, &mut pendant),
    );
    assert!(robot.in_episode());
    assert_eq!(keeper.after(&*robot), Ok(None), "not mid-episode");
    // Another pendant connects mid-episode: its session number is saved before the answer.
    pendant.begin(NONCE + 1);
    let _ = keyed_serve(
        &mut robot,
        &frame_of(&ToRobot::Hello { version: VERSION }, &mut pendant),
    );
    assert_eq!(robot.sessions(), 2);
    assert_eq!(keeper.after(&*robot), Ok(Some(2)));
    let mut again = keyed_robot();
    let slots = keeper.into_slots();
    let mut buf = vec![0u8; 1024];
    let (_, restored) = Autosave::open(slots, &mut buf, &mut *again).unwrap();
    assert_eq!(
        restored,
        tutelage_core::Restored::Snapshot { generation: 2 }
    );
    assert_eq!(again.sessions(), 2);
}
