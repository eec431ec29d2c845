//! The example bytes of docs/protocol.md are the bytes the code produces, the bytes an
//! independent encoder produces (tests/independent/wire_vectors.py, Python), and decode to the
//! messages they stand for.
//!
//! Each example is a table row `| name | payload | frame |` (hex, space-separated). To print
//! the rows after a deliberate protocol change: `PRINT_WIRE_VECTORS=1 cargo test -p tests
//! --test wire_vectors -- --nocapture`; the Python script has to be changed to match by hand,
//! from the doc's rules.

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

/// The message an example row stands for.
#[derive(Debug)]
enum Message {
    To(ToRobot<'static>),
    From(FromRobot),
}

struct Example {
    /// The doc's row.
    line: String,
    frame: Vec<u8>,
    message: Message,
}

fn row<T: serde::Serialize>(name: &str, msg: &T, message: Message) -> Example {
    let payload = postcard::to_allocvec(msg).unwrap();
    let mut frame = [0u8; MAX_FRAME];
    let n = wire::write_message(msg, &mut frame).unwrap();
    Example {
        line: format!("| {name} | `{}` | `{}` |", hex(&payload), hex(&frame[..n])),
        frame: frame[..n].to_vec(),
        message,
    }
}

fn to(name: &str, msg: ToRobot<'static>) -> Example {
    row(name, &msg, Message::To(msg))
}

fn from(name: &str, msg: FromRobot) -> Example {
    row(name, &msg, Message::From(msg))
}

/// "0011000224": one row of colour digits.
const WORLD: [u8; 10] = [0, 0, 1, 1, 0, 0, 0, 2, 2, 4];

/// 17 x 1: sixteen white cells and the goal.
const TALL: [u8; 17] = [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 4];

/// 1 x 251: white, then `1 + (i % 4)` for `i` in 1..=250 (its frame ends in a full COBS block).
fn wide() -> &'static [u8] {
    static WIDE: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    WIDE.get_or_init(|| {
        std::iter::once(0)
            .chain((1..251).map(|i| 1 + (i % 4) as u8))
            .collect()
    })
}

fn examples() -> Vec<Example> {
    vec![
        to("Hello", ToRobot::Hello { version: VERSION }),
        to("Reset", ToRobot::Reset { seed: 42 }),
        to(
            "LoadWorld",
            ToRobot::LoadWorld {
                rows: 1,
                cols: 10,
                cells: &WORLD,
            },
        ),
        to("GetHyper", ToRobot::GetHyper),
        to("SetHyper", ToRobot::SetHyper(hyper())),
        to("StartEpisode", ToRobot::StartEpisode { start: 40 }),
        to(
            "Feedback (instruction Right)",
            ToRobot::Feedback {
                seq: 1,
                feedback: WireFeedback::Instruction(1),
                teacher: 0,
            },
        ),
        to(
            "Feedback (score -2)",
            ToRobot::Feedback {
                seq: 2,
                feedback: WireFeedback::Score(-2.0),
                teacher: 0,
            },
        ),
        to(
            "Feedback (nothing)",
            ToRobot::Feedback {
                seq: 3,
                feedback: WireFeedback::Nothing,
                teacher: 0,
            },
        ),
        to(
            "Feedback (score 1 from teacher 1)",
            ToRobot::Feedback {
                seq: 4,
                feedback: WireFeedback::Score(1.0),
                teacher: 1,
            },
        ),
        to("GetWeights", ToRobot::GetWeights),
        to("Shutdown", ToRobot::Shutdown),
        to("GetFit (teacher 1)", ToRobot::GetFit { teacher: 1 }),
        to("GetWorld", ToRobot::GetWorld),
        from(
            "Hello (robot)",
            FromRobot::Hello {
                version: VERSION,
                max_cells: 64,
                buffer_capacity: 2048,
                episodes: 0,
                buffered: 0,
                instruction_nll: 0.0,
            },
        ),
        from("Done", FromRobot::Done),
        from("Hyper", FromRobot::Hyper(hyper())),
        from(
            "Proposal",
            FromRobot::Proposal {
                seq: 1,
                state: 40,
                action: 0,
            },
        ),
        from(
            "Ack",
            FromRobot::Ack {
                seq: 1,
                weights: [0.5, -0.25, 0.0, -1.0, 2.0],
            },
        ),
        from(
            "EpisodeEnd",
            FromRobot::EpisodeEnd {
                episode: 1,
                steps: 12,
                reached_goal: true,
                goal_success: 0.5,
                violations: 0.25,
                instruction_nll: 1.5,
            },
        ),
        from("Weights", FromRobot::Weights([0.0, 0.0, 0.0, 0.0, 1.0])),
        from(
            "Error",
            FromRobot::Error {
                code: ErrorCode::BadSequence,
                seq: 2,
            },
        ),
        from(
            "World",
            FromRobot::World {
                rows: 1,
                cols: WORLD.len() as u16,
                crc: wire::world_crc(WORLD),
            },
        ),
        from(
            "Error (EpisodeRunning: seq 0)",
            FromRobot::Error {
                code: ErrorCode::EpisodeRunning,
                seq: 0,
            },
        ),
        from(
            "Fit (teacher 1 of 2)",
            FromRobot::Fit {
                teacher: 1,
                teachers: 2,
                weights: [0.0, 0.0, -1.0, -1.0, 1.0],
            },
        ),
        from(
            "Error (BadTeacher)",
            FromRobot::Error {
                code: ErrorCode::BadTeacher,
                seq: 0,
            },
        ),
        from(
            "Error (ValuesOverflow)",
            FromRobot::Error {
                code: ErrorCode::ValuesOverflow,
                seq: 0,
            },
        ),
        from(
            "Error (Busy)",
            FromRobot::Error {
                code: ErrorCode::Busy,
                seq: 0,
            },
        ),
        to(
            "LoadWorld 17 x 1",
            ToRobot::LoadWorld {
                rows: 17,
                cols: 1,
                cells: &TALL,
            },
        ),
        to(
            "LoadWorld 1 x 251 (ends in a full COBS block)",
            ToRobot::LoadWorld {
                rows: 1,
                cols: 251,
                cells: wide(),
            },
        ),
    ]
}

fn protocol_doc() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/protocol.md"))
        .expect("docs/protocol.md")
}

/// The example rows of docs/protocol.md, in order: table rows whose last two cells are
/// backquoted hex bytes (plain and authenticated examples alike).
fn doc_example_rows(doc: &str) -> Vec<String> {
    let is_hex = |cell: &str| {
        let Some(bytes) = cell
            .trim()
            .strip_prefix('`')
            .and_then(|c| c.strip_suffix('`'))
        else {
            return false;
        };
        bytes
            .split(' ')
            .all(|b| b.len() == 2 && b.bytes().all(|c| c.is_ascii_hexdigit()))
    };
    doc.lines()
        .map(str::trim)
        .filter(|l| {
            let cells: Vec<&str> = l.split('|').collect();
            // "| name | payload | frame |" splits into 5, the outer two empty.
            cells.len() == 5 && cells[0].is_empty() && is_hex(cells[2]) && is_hex(cells[3])
        })
        .map(str::to_owned)
        .collect()
}

#[test]
fn protocol_doc_shows_the_real_bytes() {
    let doc = protocol_doc();
    let print = std::env::var_os("PRINT_WIRE_VECTORS").is_some();
    let mut missing = Vec::new();
    for Example { line, .. } in examples() {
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
    for Example {
        line,
        frame,
        message,
    } in examples()
    {
        let mut d = Decoder::<MAX_BODY>::new();
        let mut payloads = 0;
        for &b in &frame {
            if let Some(r) = d.feed(b) {
                let p = r.unwrap();
                match message {
                    Message::To(m) => assert_eq!(wire::decode_to_robot(p), Ok(m), "{line}"),
                    Message::From(m) => assert_eq!(wire::decode_from_robot(p), Ok(m), "{line}"),
                }
                payloads += 1;
            }
        }
        assert_eq!(payloads, 1, "{line}");
    }
}

/// The doc's example rows, plain and authenticated, are exactly what
/// tests/independent/wire_vectors.py computes from the doc's rules with Python's standard
/// library (its own varints, f32 and COBS; zlib's CRC-32; hmac/hashlib), in the same order.
/// Needs `python3`: without it this test fails, saying so.
#[test]
fn an_independent_encoder_gives_the_doc_rows() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/independent/wire_vectors.py");
    let out = std::process::Command::new("python3")
        .arg(script)
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run python3 ({e}): this test needs Python 3 on the PATH to run {script}")
        });
    assert!(
        out.status.success(),
        "{script} failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let computed: Vec<String> = String::from_utf8(out.stdout)
        .expect("UTF-8")
        .lines()
        .map(str::to_owned)
        .collect();
    let doc = doc_example_rows(&protocol_doc());
    assert!(!doc.is_empty(), "no example rows found in docs/protocol.md");
    let only_doc: Vec<&String> = doc.iter().filter(|r| !computed.contains(r)).collect();
    let only_py: Vec<&String> = computed.iter().filter(|r| !doc.contains(r)).collect();
    assert!(
        only_doc.is_empty() && only_py.is_empty(),
        "docs/protocol.md and {script} disagree.\nOnly in the doc:\n{only_doc:#?}\nOnly computed:\n{only_py:#?}"
    );
    assert_eq!(computed, doc, "the same rows, in another order");
}

/// The frame of the doc's example row named `name`.
fn doc_frame(name: &str) -> Vec<u8> {
    let doc = protocol_doc();
    let row = doc
        .lines()
        .find(|l| l.starts_with(&format!("| {name} |")))
        .unwrap_or_else(|| panic!("docs/protocol.md has no row {name:?}"));
    let frame = row.split('|').nth(3).expect("a frame cell");
    frame
        .trim()
        .trim_matches('`')
        .split(' ')
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect()
}

/// Both COBS forms of a body that ends in a full block: the robot takes the other form as the
/// same message, and answers both alike (a robot of 256 cells loads the world).
#[test]
fn both_cobs_forms_of_a_final_full_block_are_accepted() {
    let canonical = doc_frame("LoadWorld 1 x 251 (ends in a full COBS block)");
    let other = doc_frame("LoadWorld 1 x 251 (the other COBS form, also accepted)");
    assert_eq!(other.len(), canonical.len() + 1);
    assert_eq!(&other[other.len() - 2..], &[0x01, 0x00]);
    let mut robot = tutelage_core::Session::<256, 16>::new(
        tutelage_core::Grid::builtin(1).unwrap(),
        tutelage_core::Hyper::PAPER,
        0,
    );
    robot.handle(&ToRobot::Hello { version: VERSION });
    for frame in [&canonical, &other] {
        let mut d = Decoder::<MAX_BODY>::new();
        let mut answers = Vec::new();
        for &b in frame.iter() {
            if let Some(r) = d.feed(b) {
                let payload = r.unwrap();
                assert_eq!(
                    wire::decode_to_robot(payload),
                    Ok(ToRobot::LoadWorld {
                        rows: 1,
                        cols: 251,
                        cells: wide()
                    })
                );
                answers.extend(robot.handle_frame(Ok(payload)));
            }
        }
        assert_eq!(answers, [FromRobot::Done]);
    }
    assert_eq!(robot.learner().grid().len(), 251);
}
