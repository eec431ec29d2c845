//! `host-sim study`: the study file's checks, several participants teaching one server at
//! once over HTTP (simulated participants, [`host_sim::study::simulate`]), the server killed
//! with SIGKILL and restarted on the same output losing nothing, bad requests refused with
//! nothing written, and `study report` reproducing every log (or naming the one that does
//! not).

mod common;
#[path = "common/study_server.rs"]
mod study_server;

use common::{Temp, fails_with, host_sim, stderr};
use host_sim::study::simulate::{SimOutcome, Simulated, take_part};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Duration;
use study_server::{Server, lines};

/// A study of two conditions, every participant teaching both (a Latin square), two short
/// episodes each, a question after each episode and two at the end.
const STUDY: &str = r#"
title = "test study"
assignment = "latin-square"

[texts]
welcome = "Welcome."
consent = "We keep your code and your answers."
instructions = "Teach the robot."
thanks = "Thanks."

[[condition]]
name = "instruct"
feedback = ["instruction"]
episodes = 2
max_steps = 8
seed = 40

[[condition]]
name = "both-follow"
teacher = ["follow-instructions"]
episodes = 2
max_steps = 8
seed = 70
seed_rule = "same"

[[questionnaire.episode]]
id = "understood"
text = "It understood me."
kind = "likert"
min = 1
max = 5

[[questionnaire.end]]
id = "effort"
text = "It was tiring."
kind = "likert"
min = 1
max = 7

[[questionnaire.end]]
id = "comments"
text = "Anything else?"
kind = "text"
optional = true
"#;

/// How a simulated participant stops.
#[derive(Clone, Copy)]
enum Stop {
    /// At the end of the study.
    End,
    /// After this many answers.
    After(usize),
    /// At the first questionnaire.
    Questionnaire,
}

fn sim(code: &str, stop: Stop) -> Simulated {
    Simulated {
        code: code.into(),
        teacher: "mix:action=0.5,advantage=0.5".parse().unwrap(),
        think: Duration::from_millis(2),
        stop_after: match stop {
            Stop::After(n) => Some(n),
            _ => None,
        },
        stop_at_questionnaire: matches!(stop, Stop::Questionnaire),
        seed: code.len() as u64 + code.bytes().map(u64::from).sum::<u64>(),
        patience: Duration::from_secs(120),
    }
}

/// Each of `links` (code, link) taught by its simulated participant at once, each stopping
/// as `stops` says.
fn teach_all(links: &[(String, String)], stops: &[Stop]) -> Vec<SimOutcome> {
    let handles: Vec<_> = links
        .iter()
        .cloned()
        .zip(stops.iter().copied())
        .map(|((code, link), stop)| {
            std::thread::spawn(move || take_part(&link, &sim(&code, stop)).unwrap())
        })
        .collect();
    handles.into_iter().map(|h| h.join().unwrap()).collect()
}

/// The pendant state of `token`'s session once it waits for the person: asking (`Some`
/// question) or at a questionnaire (`None`).
fn waiting(server: &Server, token: &str, client: &str) -> (Value, bool) {
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    loop {
        let env = server.get("/api/state", &format!("{token}&client={client}"));
        let stage = server.get("/api/study", token)["status"]["stage"]["stage"].clone();
        if env["state"]["phase"] == "asking" || stage == "episode" {
            return (env["state"].clone(), env["state"]["phase"] == "asking");
        }
        assert!(std::time::Instant::now() < deadline, "{env}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn pdir(out: &Path, code: &str) -> PathBuf {
    out.join("participants").join(code)
}

#[test]
fn the_example_study_file_reads() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/examples/study.toml");
    let study = host_sim::study::config::Study::load(&path).unwrap();
    assert_eq!(study.conditions.len(), 2);
    let follows = study.condition("follows").unwrap();
    assert!(follows.run_options(0).follow_instructions);
    assert!(
        !study
            .condition("announced")
            .unwrap()
            .run_options(0)
            .follow_instructions
    );
    // The seed rule: participant k has the condition's seed plus k.
    assert_eq!(follows.run_options(3).seed, 103);
    assert_eq!(study.questionnaire.episode.len(), 1);
    assert_eq!(study.questionnaire.end.len(), 2);
}

/// The example study runs: two simulated participants, one per condition in order of
/// arrival, to the end; the report reproduces both.
#[test]
fn the_example_study_runs_to_its_report() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/examples/study.toml");
    let out = Temp::new("example-study-out", None);
    let server = Server::start(&path, &out.0);
    let links: Vec<(String, String)> = ["A1", "A2"]
        .iter()
        .map(|c| (c.to_string(), server.join(c)))
        .collect();
    let done = teach_all(&links, &[Stop::End; 2]);
    assert!(
        done.iter().all(|o| o.done && o.questionnaires == 3 + 1),
        "{done:?}"
    );
    for (code, condition) in [("A1", "announced"), ("A2", "follows")] {
        let record: Value = serde_json::from_str(
            &std::fs::read_to_string(pdir(&out.0, code).join("participant.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(record["blocks"], json!([condition]), "{code}");
    }
    drop(server);
    let o = host_sim(&["study", "report", out.arg()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(
        text.contains("Every log replays to its learning curve bit for bit (2 blocks)"),
        "{text}"
    );
}

#[test]
fn a_bad_study_file_is_refused_with_one_line_and_nothing_written() {
    let cases = [
        (
            STUDY.replace("title = ", "colour = \"red\"\ntitle = "),
            "unknown field `colour`",
        ),
        (
            STUDY.replace("max_steps = 8\nseed = 40", "max_steps = 8\nsteed = 40"),
            "unknown field `steed`",
        ),
        (
            STUDY.replace(
                "teacher = [\"follow-instructions\"]",
                "teacher = [\"follow-instruction\"]",
            ),
            "condition \"both-follow\": unknown teacher option \"follow-instruction\"",
        ),
        (
            format!("{STUDY}\n[participants]\ncodes = [\"P1\", \"P2\", \"P1\"]\n"),
            "participant code \"P1\" is listed twice",
        ),
        (
            STUDY.replace("min = 1\nmax = 5", "min = 5\nmax = 5"),
            "questionnaire item \"understood\": a likert scale needs min below max",
        ),
        (
            STUDY.replace("feedback = [\"instruction\"]", "feedback = [\"praise\"]"),
            "unknown feedback kind \"praise\"",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        assert_ne!(text, STUDY, "case {i} changes the study");
        let config = Temp::new(&format!("bad-study-{i}.toml"), Some(text));
        let out = Temp::new(&format!("bad-study-out-{i}"), None);
        fails_with(
            &[
                "study",
                "--config",
                config.arg(),
                "--out",
                out.arg(),
                "--listen",
                "127.0.0.1:0",
            ],
            want,
        );
        assert!(!out.0.exists(), "case {i}: nothing is written");
    }
    // The good study is served (the same command, the cases' only difference).
    let config = Temp::new("good-study.toml", Some(STUDY));
    let out = Temp::new("good-study-out", None);
    let server = Server::start(&config.0, &out.0);
    assert!(out.0.join("study.toml").exists(), "{}", server.said);
}

/// Three participants teach at once; the server is killed with SIGKILL in the middle and
/// restarted on the same output: everyone goes on where their logs end, nothing is lost or
/// written twice; bad requests change nothing; the report reproduces every log, and names a
/// log that was tampered with.
#[test]
fn participants_teach_at_once_and_a_killed_server_resumes_every_one() {
    let config = Temp::new("study.toml", Some(STUDY));
    let out = Temp::new("study-out", None);
    let server = Server::start(&config.0, &out.0);
    let codes = ["P1", "P2", "P3"];
    let links: Vec<(String, String)> = codes
        .iter()
        .map(|c| (c.to_string(), server.join(c)))
        .collect();

    // A code taken is refused, and nobody new is written.
    let (status, body) = server.post(
        "/api/join",
        Server::token(&server.start),
        json!({ "code": "P2" }),
    );
    assert_eq!(status, 409, "{body}");
    assert!(
        body.contains("participant code P2 is already taken"),
        "{body}"
    );
    let count = || {
        std::fs::read_dir(out.0.join("participants"))
            .unwrap()
            .count()
    };
    assert_eq!(count(), 3);

    // Assignment by the Latin square of two conditions: rows 0, 1, 0 in order of arrival.
    let want = [
        ["instruct", "both-follow"],
        ["both-follow", "instruct"],
        ["instruct", "both-follow"],
    ];
    for (code, blocks) in codes.iter().zip(want) {
        let record: Value = serde_json::from_str(
            &std::fs::read_to_string(pdir(&out.0, code).join("participant.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(record["blocks"], json!(blocks), "{code}");
    }

    // A request with another participant's token: refused, nothing written for either.
    let p1 = Server::token(&links[0].1).to_string();
    let p2 = Server::token(&links[1].1).to_string();
    let (status, body) = server.post("/api/consent", &p2, json!({ "participant": "P1" }));
    assert_eq!(status, 403, "{body}");
    assert!(
        body.contains("its token is another participant's"),
        "{body}"
    );
    for code in ["P1", "P2"] {
        assert!(lines(&pdir(&out.0, code).join("responses.jsonl")).is_empty());
    }
    // Each sees only their own session.
    assert_eq!(server.get("/api/study", &p1)["code"], "P1");
    assert_eq!(server.get("/api/study", &p2)["code"], "P2");

    // Everyone teaches at once: P1 to the end of its first episode (its questionnaire), the
    // others some of theirs.
    let first = teach_all(
        &links,
        &[Stop::Questionnaire, Stop::After(5), Stop::After(3)],
    );
    assert!(first.iter().all(|o| !o.done));
    let at = server.get("/api/study", &p1);
    assert_eq!(
        at["status"]["stage"],
        json!({"stage": "episode", "block": 0, "episode": 0})
    );

    // A questionnaire answer out of range: refused with the reason, nothing written.
    let responses = pdir(&out.0, "P1").join("responses.jsonl");
    let before = std::fs::read_to_string(&responses).unwrap();
    let (status, body) = server.post(
        "/api/questionnaire",
        &p1,
        json!({ "participant": "P1", "block": 0, "episode": 0, "answers": { "understood": 9 } }),
    );
    assert_eq!(status, 422, "{body}");
    assert!(
        body.contains("understood: an answer is a whole number from 1 to 5, not 9"),
        "{body}"
    );
    assert_eq!(std::fs::read_to_string(&responses).unwrap(), before);
    // A feedback kind the condition does not offer: refused, nothing logged.
    let p2_log = pdir(&out.0, "P2").join("block-1.jsonl");
    let p3 = Server::token(&links[2].1).to_string();
    let p3_log = pdir(&out.0, "P3").join("block-1.jsonl");
    let p3_before = lines(&p3_log).len();
    let (state, asking) = waiting(&server, &p3, "sim-P3");
    if asking {
        let q = state["question"]["id"].as_u64().unwrap();
        let (status, body) = server.post(
            "/api/answer",
            &p3,
            json!({ "client": "sim-P3", "question": q, "input": {"kind": "score", "value": 1} }),
        );
        assert_eq!(status, 422, "{body}");
        assert!(body.contains("this session takes no scores"), "{body}");
    }
    assert_eq!(lines(&p3_log).len(), p3_before);

    // What each log holds when the server is killed.
    let logs: Vec<PathBuf> = codes
        .iter()
        .map(|c| pdir(&out.0, c).join("block-1.jsonl"))
        .collect();
    let held: Vec<Vec<Value>> = logs.iter().map(|l| lines(l)).collect();
    for (o, h) in first.iter().zip(&held) {
        // The header and every answer taken (an ended episode's steps are none).
        assert_eq!(h.len(), 1 + o.answers, "{}", o.code);
    }
    drop(server); // SIGKILL

    let server = Server::start(&config.0, &out.0);
    // The same tokens still work (on the new port: the test listens on any free one), and
    // everyone is where they were.
    let links: Vec<(String, String)> = links
        .iter()
        .map(|(code, link)| {
            let token = Server::token(link);
            let url = format!("http://127.0.0.1:{}/?token={token}", server.port);
            (code.clone(), url)
        })
        .collect();
    // (Its learner is rebuilt first: the stage is "teaching" while its log is replayed.)
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while server.get("/api/study", &p1)["status"]["stage"]["stage"] != "episode" {
        assert!(
            std::time::Instant::now() < deadline,
            "P1 back at its questionnaire"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    for (log, h) in logs.iter().zip(&held) {
        assert_eq!(&lines(log), h, "{}", log.display());
    }
    // P1 answers its questionnaire, twice: the second is refused, written once.
    let answer =
        json!({ "participant": "P1", "block": 0, "episode": 0, "answers": { "understood": 4 } });
    let (status, body) = server.post("/api/questionnaire", &p1, answer.clone());
    assert_eq!(status, 200, "{body}");
    let (status, body) = server.post("/api/questionnaire", &p1, answer);
    assert_eq!(status, 409, "{body}");
    assert!(body.contains("not being asked now"), "{body}");
    let answered = lines(&responses);
    assert_eq!(
        answered.iter().filter(|r| r["kind"] == "episode").count(),
        1
    );
    assert_eq!(
        answered.last().unwrap()["answers"],
        json!([["understood", 4]])
    );
    // Each learner was rebuilt from its log: every logged step learnt once, and the step
    // asked now is the one after the log's last.
    for ((code, link), h) in links.iter().zip(&held) {
        let (state, asking) = waiting(&server, Server::token(link), "x");
        let total = &state["total"];
        let learnt = ["instructions", "scores", "nothing"]
            .iter()
            .map(|k| total[k].as_u64().unwrap())
            .sum::<u64>();
        assert_eq!(learnt as usize, h.len() - 1, "{code}: {state}");
        if asking {
            let last = h.last().unwrap();
            let q = &state["question"];
            let same_episode = q["episode"] == last["episode"];
            let want_step = if same_episode {
                last["step"].as_u64().unwrap() + 1
            } else {
                0
            };
            assert_eq!(q["step"], want_step, "{code}: {state}");
        }
    }
    let (p2_state, p2_asking) = waiting(&server, &p2, "x");

    // The experimenter sees everyone, and pauses P2: P2's answers are refused meanwhile.
    let exp = Server::token(&server.experimenter).to_string();
    let all = server.get("/api/participants", &exp);
    let seen: Vec<&str> = all["participants"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["code"].as_str().unwrap())
        .collect();
    assert_eq!(seen, codes);
    let (status, body) = server.post(
        "/api/control",
        &exp,
        json!({ "participant": "P2", "action": "pause" }),
    );
    assert_eq!(status, 200, "{body}");
    let (status, body) = if p2_asking {
        let q = p2_state["question"]["id"].as_u64().unwrap();
        server.post(
            "/api/answer",
            &p2,
            json!({ "client": "x", "question": q, "input": {"kind": "nothing"} }),
        )
    } else {
        let at = server.get("/api/study", &p2)["status"]["stage"].clone();
        server.post(
            "/api/questionnaire",
            &p2,
            json!({ "participant": "P2", "block": at["block"], "episode": at["episode"], "answers": { "understood": 3 } }),
        )
    };
    assert_eq!(status, 409, "{body}");
    assert!(body.contains("paused"), "{body}");
    assert_eq!(lines(&p2_log).len(), held[1].len());
    // A participant's token does not reach the experimenter's routes.
    let (status, body) = server.request("GET", &format!("/api/participants?token={p1}"), None);
    assert_ne!(status, 200, "{body}");
    server.post(
        "/api/control",
        &exp,
        json!({ "participant": "P2", "action": "resume" }),
    );

    // Everyone teaches to the end.
    let rest = teach_all(&links, &[Stop::End; 3]);
    assert!(rest.iter().all(|o| o.done), "{rest:?}");
    for code in codes {
        for block in 1..=2 {
            let entries = lines(&pdir(&out.0, code).join(format!("block-{block}.jsonl")));
            // Every step once, in order: nothing lost, nothing written twice.
            let steps: Vec<(u64, u64)> = entries[1..]
                .iter()
                .map(|e| (e["episode"].as_u64().unwrap(), e["step"].as_u64().unwrap()))
                .collect();
            let mut sorted = steps.clone();
            sorted.sort();
            sorted.dedup();
            assert_eq!(steps, sorted, "{code} block {block}");
        }
        let responses = lines(&pdir(&out.0, code).join("responses.jsonl"));
        let episodes = responses.iter().filter(|r| r["kind"] == "episode").count();
        assert_eq!(episodes, 4, "{code}: 2 blocks of 2 episodes");
        assert_eq!(responses.iter().filter(|r| r["kind"] == "end").count(), 1);
    }
    drop(server);

    // The report replays every log to the live run's records.
    let o = host_sim(&["study", "report", out.arg()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(
        text.contains("Every log replays to its learning curve bit for bit (6 blocks)"),
        "{text}"
    );
    // Its numbers are the replay's: P2's first block, replayed by `train`.
    let csv = std::fs::read_to_string(out.0.join("report/episodes.csv")).unwrap();
    let replayed = host_sim(&[
        "train",
        "--teacher",
        "human",
        "--replay",
        p2_log.to_str().unwrap(),
        "--episodes",
        "2",
        "--max-steps",
        "8",
        "--seed",
        "70",
        "--follow-instructions",
        "--json",
    ]);
    assert!(replayed.status.success(), "{}", stderr(&replayed));
    let replayed: Value = serde_json::from_slice(&replayed.stdout).unwrap();
    for e in replayed["episodes"].as_array().unwrap() {
        let row = format!(
            "P2,both-follow,1,{},{},{},{},",
            e["episode"], e["steps"], e["goal_success"], e["violations"]
        );
        assert!(csv.contains(&row), "{row} in\n{csv}");
    }

    // A log tampered with: the report names it and fails.
    let p3_second = pdir(&out.0, "P3").join("block-2.jsonl");
    let text = std::fs::read_to_string(&p3_second).unwrap();
    let tampered = text.replacen("\"kind\":\"none\"", "\"kind\":\"score\",\"value\":-2.0", 1);
    let tampered = if tampered == text {
        text.replacen("\"action\":\"up\"", "\"action\":\"down\"", 1)
            .replacen("\"action\":\"left\"", "\"action\":\"right\"", 1)
    } else {
        tampered
    };
    assert_ne!(tampered, text);
    std::fs::write(&p3_second, tampered).unwrap();
    let o = host_sim(&["study", "report", out.arg()]);
    assert!(!o.status.success());
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("participant P3, block 2"), "{said}");
    assert!(!said.contains("participant P1,"), "{said}");
}

/// The experimenter ends a session in the middle of a block: the block's log ends with the
/// quit line, the session is over for the participant, and the report still reproduces it.
#[test]
fn the_experimenter_ends_a_session_and_its_log_says_so() {
    let config = Temp::new("end-study.toml", Some(STUDY));
    let out = Temp::new("end-study-out", None);
    let server = Server::start(&config.0, &out.0);
    let link = server.join("E1");
    let token = Server::token(&link).to_string();
    let taught = take_part(&link, &sim("E1", Stop::After(2))).unwrap();
    assert_eq!(taught.answers, 2);
    let exp = Server::token(&server.experimenter).to_string();
    let (status, body) = server.post(
        "/api/control",
        &exp,
        json!({ "participant": "E1", "action": "end" }),
    );
    assert_eq!(status, 200, "{body}");
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while server.get("/api/study", &token)["status"]["stage"]["stage"] != "done" {
        assert!(std::time::Instant::now() < deadline, "the session ends");
        std::thread::sleep(Duration::from_millis(20));
    }
    let dir = pdir(&out.0, "E1");
    let log = lines(&dir.join("block-1.jsonl"));
    assert_eq!(log.len(), 1 + 2 + 1, "header, two answers, the quit");
    assert_eq!(log.last().unwrap()["feedback"], Value::Null);
    assert!(!dir.join("block-2.jsonl").exists(), "no second block");
    let responses = lines(&dir.join("responses.jsonl"));
    assert!(responses.iter().any(|r| r["kind"] == "ended"));
    assert!(
        responses
            .iter()
            .any(|r| r["kind"] == "block_done" && r["ended"] == true)
    );
    // Over: an answer is refused.
    let (status, body) = server.post("/api/consent", &token, json!({ "participant": "E1" }));
    assert_eq!(status, 410, "{body}");
    drop(server);
    let o = host_sim(&["study", "report", out.arg()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let blocks = std::fs::read_to_string(out.0.join("report/blocks.csv")).unwrap();
    let row: Vec<&str> = blocks.lines().nth(1).unwrap().split(',').collect();
    // No episode completed; the two answers counted; the replay is the live run.
    assert_eq!(
        &row[..7],
        ["E1", "0", "instruct", "1", "0", "NaN", "NaN"],
        "{blocks}"
    );
    let given: usize = row[7..10].iter().map(|n| n.parse::<usize>().unwrap()).sum();
    assert_eq!(given, 2, "{blocks}");
    assert_eq!(row[11], "true", "{blocks}");
}
