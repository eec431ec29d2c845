//! The example bytes of docs/protocol.md are the bytes the code produces.
//!
//! Each example is a table row `| name | payload | frame |` (hex, space-separated). To print
//! the rows after a deliberate protocol change: `PRINT_WIRE_VECTORS=1 cargo test -p tests
//! --test wire_vectors -- --nocapture`.

use tutelage_core::wire::{
    self, Decoder, ErrorCode, FromRobot, MAX_BODY, MAX_FRAME, ToRobot, VERSION, WireFeedback,
    WireHyper,
};

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn hyper() -> WireHyper {
    tutelage_core::Settings::new(tutelage_core::Hyper::PAPER, 10_000, 100)
        .unwrap()
        .into()
}

fn row<T: serde::Serialize>(name: &str, msg: &T) -> (String, Vec<u8>) {
    let payload = postcard::to_allocvec(msg).unwrap();
    let mut frame = [0u8; MAX_FRAME];
    let n = wire::write_message(msg, &mut frame).unwrap();
    (
        format!("| {name} | `{}` | `{}` |", hex(&payload), hex(&frame[..n])),
        frame[..n].to_vec(),
    )
}

fn examples() -> Vec<(String, Vec<u8>)> {
    let world: Vec<u8> = "0011000224".bytes().map(|b| b - b'0').collect();
    vec![
        row("Hello", &ToRobot::Hello { version: VERSION }),
        row("Reset", &ToRobot::Reset { seed: 42 }),
        row(
            "LoadWorld",
            &ToRobot::LoadWorld {
                rows: 1,
                cols: 10,
                cells: &world,
            },
        ),
        row("GetHyper", &ToRobot::GetHyper),
        row("SetHyper", &ToRobot::SetHyper(hyper())),
        row("StartEpisode", &ToRobot::StartEpisode { start: 40 }),
        row(
            "Feedback (instruction Right)",
            &ToRobot::Feedback {
                seq: 1,
                feedback: WireFeedback::Instruction(1),
            },
        ),
        row(
            "Feedback (score -2)",
            &ToRobot::Feedback {
                seq: 2,
                feedback: WireFeedback::Score(-2.0),
            },
        ),
        row(
            "Feedback (nothing)",
            &ToRobot::Feedback {
                seq: 3,
                feedback: WireFeedback::Nothing,
            },
        ),
        row("GetWeights", &ToRobot::GetWeights),
        row("Shutdown", &ToRobot::Shutdown),
        row(
            "Hello (robot)",
            &FromRobot::Hello {
                version: VERSION,
                max_cells: 64,
                buffer_capacity: 2048,
                episodes: 0,
                buffered: 0,
            },
        ),
        row("Done", &FromRobot::Done),
        row("Hyper", &FromRobot::Hyper(hyper())),
        row(
            "Proposal",
            &FromRobot::Proposal {
                seq: 1,
                state: 40,
                action: 0,
            },
        ),
        row(
            "Ack",
            &FromRobot::Ack {
                seq: 1,
                weights: [0.5, -0.25, 0.0, -1.0, 2.0],
            },
        ),
        row(
            "EpisodeEnd",
            &FromRobot::EpisodeEnd {
                episode: 1,
                steps: 12,
                reached_goal: true,
                goal_success: 0.5,
                violations: 0.25,
            },
        ),
        row("Weights", &FromRobot::Weights([0.0, 0.0, 0.0, 0.0, 1.0])),
        row(
            "Error",
            &FromRobot::Error {
                code: ErrorCode::BadSequence,
                seq: 2,
            },
        ),
    ]
}

#[test]
fn protocol_doc_shows_the_real_bytes() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/protocol.md"))
        .expect("docs/protocol.md");
    let print = std::env::var_os("PRINT_WIRE_VECTORS").is_some();
    let mut missing = Vec::new();
    for (line, _) in examples() {
        if print {
            println!("{line}");
        }
        if !doc.lines().any(|l| l.trim() == line) {
            missing.push(line);
        }
    }
    assert!(
        missing.is_empty(),
        "docs/protocol.md lacks these rows (or shows other bytes):\n{}",
        missing.join("\n")
    );
}

#[test]
fn example_frames_decode_to_their_messages() {
    for (line, frame) in examples() {
        let mut d = Decoder::<MAX_BODY>::new();
        let mut payloads = 0;
        for &b in &frame {
            if let Some(r) = d.feed(b) {
                let p = r.unwrap();
                let ok = wire::decode_to_robot(p).is_ok() || wire::decode_from_robot(p).is_ok();
                assert!(ok, "{line}");
                payloads += 1;
            }
        }
        assert_eq!(payloads, 1, "{line}");
    }
}
