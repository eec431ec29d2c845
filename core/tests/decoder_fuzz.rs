//! The fuzz target's harness (fuzz/harness.rs) as a bounded property test: random and mutated
//! byte streams into the frame decoder and the robot session; and every input kept in
//! fuzz/regressions/decoder/ (what the fuzzer found) replayed.

use proptest::prelude::*;
use tutelage_core::wire::WireFeedback;

include!("../../fuzz/harness.rs");

/// The feedback of the transcript, for the episode the harness starts: a repeat of feedback 2
/// among them (answered, not applied again).
fn feedbacks() -> [(u32, WireFeedback); 4] {
    [
        (1, WireFeedback::Score(1.0)),
        (2, WireFeedback::Nothing),
        (2, WireFeedback::Nothing),
        (3, WireFeedback::Score(-2.0)),
    ]
}

/// A valid transcript (feedback frames for the episode started by the harness) to mutate.
fn transcript() -> Vec<u8> {
    let mut bytes = Vec::new();
    let mut buf = [0u8; MAX_FRAME];
    for (seq, feedback) in feedbacks() {
        let n = wire::write_message(
            &ToRobot::Feedback {
                seq,
                feedback,
                teacher: 0,
            },
            &mut buf,
        )
        .unwrap();
        bytes.extend_from_slice(&buf[..n]);
    }
    let n = wire::write_message(&ToRobot::GetHyper, &mut buf).unwrap();
    bytes.extend_from_slice(&buf[..n]);
    bytes
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn random_bytes(data in proptest::collection::vec(any::<u8>(), 0..2000)) {
        exercise(&data);
    }

    #[cfg(feature = "auth")]
    #[test]
    fn random_bytes_to_a_keyed_robot(
        data in proptest::collection::vec(prop_oneof![Just(0u8), any::<u8>()], 0..1200)
    ) {
        exercise_keyed(&data);
    }

    #[test]
    fn random_bytes_with_delimiters(
        data in proptest::collection::vec(prop_oneof![Just(0u8), any::<u8>()], 0..600)
    ) {
        exercise(&data);
    }

    #[test]
    fn mutated_transcripts(
        flips in proptest::collection::vec((any::<proptest::sample::Index>(), any::<u8>()), 0..6),
        cut in any::<proptest::sample::Index>(),
    ) {
        let mut data = transcript();
        for (at, x) in flips {
            let i = at.index(data.len());
            data[i] ^= x;
        }
        let end = cut.index(data.len() + 1);
        exercise(&data[..end]);
    }
}

/// The transcript's frames do what its messages do when handed to a session directly (no
/// frames, no decoder): the same weights bit for bit, sequence number, episode count and state
/// revision; and those messages are all accepted and do move the weights, so the comparison is
/// not between two robots that ignored them.
#[test]
fn clean_transcript_is_applied() {
    let framed = exercise(&transcript());

    let mut direct = FuzzSession::new(Grid::builtin(1).unwrap(), hyper(), 1);
    let zero = *direct.learner().weights();
    let hello = direct.handle(&ToRobot::Hello { version: VERSION });
    assert!(matches!(hello[..], [FromRobot::Hello { .. }]));
    let start = direct.handle(&ToRobot::StartEpisode { start: 40 });
    assert!(matches!(start[..], [FromRobot::Proposal { seq: 1, .. }]));
    let mut after_first = None;
    for (seq, feedback) in feedbacks() {
        let replies = direct.handle(&ToRobot::Feedback {
            seq,
            feedback,
            teacher: 0,
        });
        let acked = matches!(
            replies[..],
            [FromRobot::Ack { seq: s, .. }, FromRobot::Proposal { seq: next, .. }]
                if s == seq && next == seq + 1
        );
        assert!(acked, "feedback {seq}: {replies:?}");
        after_first.get_or_insert(*direct.learner().weights());
    }
    let answer = direct.handle(&ToRobot::GetHyper);
    assert!(matches!(answer[..], [FromRobot::Hyper(_)]));
    let weights = *direct.learner().weights();
    assert_ne!(after_first, Some(zero), "a score of 1 moved the weights");
    assert_ne!(after_first, Some(weights), "a score of -2 moved them again");

    assert_eq!(
        framed.learner().weights().map(f32::to_bits),
        weights.map(f32::to_bits)
    );
    assert_eq!(framed.last_seq(), 4);
    assert_eq!(framed.last_seq(), direct.last_seq());
    assert_eq!(framed.episodes(), direct.episodes());
    assert_eq!(framed.in_episode(), direct.in_episode());
    assert_eq!(
        framed.learner().buffer().len(),
        direct.learner().buffer().len()
    );
    assert_eq!(framed.revision(), direct.revision());
}

/// Every input in fuzz/regressions/decoder/ through both of the harness's paths. A crash the
/// fuzzer finds (fuzz/artifacts/decoder/crash-*) is copied there, so it stays fixed.
#[test]
fn fuzz_regressions_replay() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../fuzz/regressions/decoder");
    let mut inputs: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{dir}: {e}"))
        .map(|e| e.unwrap().path())
        .collect();
    inputs.sort();
    assert!(!inputs.is_empty(), "no inputs in {dir}");
    for path in inputs {
        let data = std::fs::read(&path).unwrap();
        // Names the input that fails (the test's output is shown on failure).
        println!("replaying {} ({} bytes)", path.display(), data.len());
        exercise(&data);
        #[cfg(feature = "auth")]
        exercise_keyed(&data);
    }
}
