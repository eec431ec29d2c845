// The decoder-and-session harness shared by the cargo-fuzz target (fuzz_targets/decoder.rs)
// and the bounded property test (core/tests/decoder_fuzz.rs), both of which `include!` it.

use tutelage_core::learn::Hyper;
use tutelage_core::session::Session;
use tutelage_core::wire::{self, Decoder, FromRobot, MAX_BODY, MAX_FRAME, ToRobot, VERSION};
use tutelage_core::world::Grid;

type Robot = Session<64, 128>;

fn send(robot: &mut Robot, decoder: &mut Decoder<MAX_BODY>, msg: &ToRobot<'_>) -> Vec<FromRobot> {
    let mut buf = [0u8; MAX_FRAME];
    let n = wire::encode(msg, &mut buf).expect("encodes");
    let mut out = Vec::new();
    for &b in &buf[..n] {
        if let Some(frame) = decoder.feed(b) {
            out.extend(robot.handle_frame(frame));
        }
    }
    out
}

/// What a garbage frame must not change.
fn state(robot: &Robot) -> ([u32; 5], usize, u32, bool) {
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
/// frame are understood again.
pub fn exercise(data: &[u8]) {
    let mut robot = Robot::new(Grid::builtin(1).expect("world 1"), Hyper::default(), 1);
    let mut decoder = Decoder::<MAX_BODY>::new();
    let hello = send(&mut robot, &mut decoder, &ToRobot::Hello { version: VERSION });
    assert!(matches!(hello[..], [FromRobot::Hello { .. }]));
    let start = send(&mut robot, &mut decoder, &ToRobot::StartEpisode { start: 40 });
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
    assert_eq!(weights[..], [FromRobot::Weights(*robot.learner().weights())]);
}
