// The decoder-and-session harness shared by the cargo-fuzz target (fuzz_targets/decoder.rs)
// and the bounded property test (core/tests/decoder_fuzz.rs), both of which `include!` it.

use tutelage_core::wire::{self, Decoder, FromRobot, MAX_BODY, MAX_FRAME, ToRobot, VERSION};
use tutelage_core::{Config, Grid, Hyper, Session};

type FuzzSession = Session<64, 128>;

/// The robots' hyper-parameters: the paper's planner at horizon 10 instead of 50, one gradient
/// step per instruction on a batch of one instead of 100 on 100. What is fuzzed is the decoder
/// and the session's state machine, not the learning: with the paper's values an input cut
/// from a recorded session spends ~10 ms learning, and the fuzzer ran 100 inputs a second.
pub fn hyper() -> Hyper {
    let plan = Config::new(0.9, 10.0, 10).expect("a valid planner");
    Hyper::new(plan, 0.001, 1, 1).expect("valid hyper-parameters")
}

fn send(
    robot: &mut FuzzSession,
    decoder: &mut Decoder<MAX_BODY>,
    msg: &ToRobot<'_>,
) -> Vec<FromRobot> {
    let mut buf = [0u8; MAX_FRAME];
    let n = wire::write_message(msg, &mut buf).expect("encodes");
    let mut out = Vec::new();
    for &b in &buf[..n] {
        if let Some(frame) = decoder.feed(b) {
            out.extend(robot.handle_frame(frame));
        }
    }
    out
}

/// What a garbage frame must not change.
fn state(robot: &FuzzSession) -> ([u32; 5], usize, u32, bool) {
    let l = robot.learner();
    (
        l.weights().map(f32::to_bits),
        l.buffer().len(),
        robot.episodes(),
        robot.in_episode(),
    )
}

/// Feeds `data` to a greeted robot in the middle of an episode. Never panics; every frame gets
/// an answer; frames that fail to decode change nothing; afterwards a delimiter and a valid
/// frame are understood again. Returns the robot, for tests that check what valid frames did.
pub fn exercise(data: &[u8]) -> FuzzSession {
    let mut robot = FuzzSession::new(Grid::builtin(1).expect("world 1"), hyper(), 1);
    let mut decoder = Decoder::<MAX_BODY>::new();
    let hello = send(
        &mut robot,
        &mut decoder,
        &ToRobot::Hello { version: VERSION },
    );
    assert!(matches!(hello[..], [FromRobot::Hello { .. }]));
    let start = send(
        &mut robot,
        &mut decoder,
        &ToRobot::StartEpisode { start: 40 },
    );
    assert!(matches!(start[..], [FromRobot::Proposal { .. }]));

    for &b in data {
        if let Some(frame) = decoder.feed(b) {
            let garbage = frame.is_err();
            let before = state(&robot);
            let replies = robot.handle_frame(frame);
            assert!(!replies.is_empty());
            if garbage {
                assert!(matches!(replies[..], [FromRobot::Error { .. }]));
                assert_eq!(state(&robot), before);
            }
        }
    }

    let _ = decoder.feed(0);
    let weights = send(&mut robot, &mut decoder, &ToRobot::GetWeights);
    assert_eq!(
        weights[..],
        [FromRobot::Weights(*robot.learner().weights())]
    );
    robot
}

/// Feeds `data` to a keyed robot (feature `auth`) with an open session, mid-episode. Never
/// panics; every frame gets an answer; no frame changes anything (none carries a valid tag:
/// forging one is the fuzzer's 2^-128 chance); afterwards the paired pendant's next frame is
/// understood.
#[cfg(feature = "auth")]
pub fn exercise_keyed(data: &[u8]) {
    use tutelage_core::wire::auth::{self, Channel, Key, MAX_SEALED_BODY, MAX_SEALED_FRAME};
    let key = || Key::new([7; auth::KEY_LEN]);
    let mut robot = FuzzSession::new(Grid::builtin(1).expect("world 1"), hyper(), 1);
    robot.require_key(key());
    let mut pendant = Channel::pendant(key());
    pendant.begin(0x0bad_cafe);
    let mut decoder = Decoder::<MAX_SEALED_BODY>::new();
    let mut ask = |robot: &mut FuzzSession, pendant: &mut Channel, msg: &ToRobot<'_>| {
        let mut buf = [0u8; MAX_SEALED_FRAME];
        let n = auth::write_sealed(msg, pendant, &mut buf).expect("seals");
        let mut out = Vec::new();
        for &b in &buf[..n] {
            if let Some(frame) = decoder.feed(b) {
                out.extend(robot.handle_frame(frame));
            }
        }
        out
    };
    let hello = ask(
        &mut robot,
        &mut pendant,
        &ToRobot::Hello { version: VERSION },
    );
    assert!(matches!(hello[..], [FromRobot::Hello { .. }]));
    let start = ask(
        &mut robot,
        &mut pendant,
        &ToRobot::StartEpisode { start: 40 },
    );
    assert!(matches!(start[..], [FromRobot::Proposal { .. }]));

    let mut random = Decoder::<MAX_SEALED_BODY>::new();
    let before = (state(&robot), robot.revision(), robot.sessions());
    for &b in data {
        if let Some(frame) = random.feed(b) {
            let replies = robot.handle_frame(frame);
            assert!(matches!(replies[..], [FromRobot::Error { .. }]));
        }
    }
    assert_eq!((state(&robot), robot.revision(), robot.sessions()), before);
    let weights = ask(&mut robot, &mut pendant, &ToRobot::GetWeights);
    assert_eq!(
        weights[..],
        [FromRobot::Weights(*robot.learner().weights())]
    );
}
