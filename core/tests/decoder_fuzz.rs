//! The fuzz target's harness (fuzz/harness.rs) as a bounded property test: random and mutated
//! byte streams into the frame decoder and the robot session.

use proptest::prelude::*;

include!("../../fuzz/harness.rs");

/// A valid transcript (feedback frames for the episode started by the harness) to mutate.
fn transcript() -> Vec<u8> {
    use tutelage_core::wire::WireFeedback;
    let mut bytes = Vec::new();
    let mut buf = [0u8; MAX_FRAME];
    for (seq, feedback) in [
        (1, WireFeedback::Score(1.0)),
        (2, WireFeedback::Nothing),
        (2, WireFeedback::Nothing),
        (3, WireFeedback::Score(-2.0)),
    ] {
        let n = wire::write_message(&ToRobot::Feedback { seq, feedback }, &mut buf).unwrap();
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

#[test]
fn clean_transcript_is_applied() {
    exercise(&transcript());
}
