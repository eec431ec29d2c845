//! The built binary: errors are one line and exit non-zero; outputs have the documented shape.

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn host_sim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_host-sim"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

fn fails_with(args: &[&str], want: &str) {
    let out = host_sim(args);
    assert!(!out.status.success(), "{args:?} succeeded");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(want), "{args:?}: {err}");
    if err.starts_with("error: ") && !err.contains("Usage") {
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
    }
}

#[test]
fn bad_input_is_a_one_line_error() {
    fails_with(
        &["train", "--teacher", "walk"],
        "unknown teacher strategy \"walk\"",
    );
    fails_with(
        &["train", "--teacher", "mix:action=0.7,path-cost=0.2"],
        "sum to 1",
    );
    fails_with(&["train", "--teacher", "mix:action=0.7"], "at least two");
    fails_with(
        &["train", "--teacher", "action=0.7,path-cost=0.3"],
        "starts with mix:",
    );
    fails_with(&["train"], "--teacher is required");
    fails_with(
        &["train", "--teacher", "action", "--teacher-noise", "2"],
        "[0, 1]",
    );
    fails_with(
        &["train", "--teacher", "action", "--gamma", "1.5"],
        "error:",
    );
    fails_with(
        &["train", "--teacher", "action", "--buffer", "0"],
        "--buffer",
    );
    fails_with(
        &["train", "--teacher", "action", "--world", "builtin:9"],
        "builtin:1, 2 or 3",
    );
    fails_with(
        &["train", "--teacher", "action", "--log", "x.jsonl"],
        "human teacher",
    );
    fails_with(&["experiment", "--panel", "d"], "use a, b, c or all");
    fails_with(&["experiment", "--shard", "4/3", "--seeds", "1"], "K/N");
    fails_with(
        &["experiment", "--seeds", "0"],
        "--seeds must be at least 1",
    );
    fails_with(
        &["experiment", "--config", "/nonexistent.toml"],
        "cannot read config",
    );
    fails_with(&["merge", "/nonexistent-dir"], "not an experiment output");
    fails_with(
        &[
            "train",
            "--teacher",
            "human",
            "--replay",
            "/nonexistent.jsonl",
        ],
        "cannot read replay log",
    );
}

#[test]
fn train_json_has_the_documented_fields() {
    let out = host_sim(&[
        "train",
        "--teacher",
        "path-cost",
        "--episodes",
        "2",
        "--seed",
        "4",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let eps = v["episodes"].as_array().unwrap();
    assert_eq!(eps.len(), 2);
    for k in [
        "episode",
        "steps",
        "reached_goal",
        "goal_success",
        "violations",
        "instructions",
        "scores",
        "weights",
        "epic",
        "nll",
    ] {
        assert!(eps[0].get(k).is_some(), "{k}");
    }
}

#[test]
fn human_session_logs_and_replays_exactly() {
    let dir = std::env::temp_dir().join(format!("tutelage-human-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("session.jsonl");
    let log_s = log.to_str().unwrap();
    let common = [
        "train",
        "--teacher",
        "human",
        "--episodes",
        "3",
        "--seed",
        "2",
        "--updates",
        "3",
        "--json",
    ];
    let mut args: Vec<&str> = common.to_vec();
    args.extend(["--log", log_s]);
    let mut child = Command::new(env!("CARGO_BIN_EXE_host-sim"))
        .args(&args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // A bad key, help, an instruction, a score, no feedback, a few more, then quit.
    child
        .stdin
        .take()
        .unwrap()
        .write_all(b"jump\n?\nd\n2\n\n-1\nw\n1.5\nx\ns\nq\n")
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let screen = String::from_utf8_lossy(&out.stderr);
    assert!(screen.contains("not understood: \"jump\""), "{screen}");
    assert!(screen.contains("keys: w up"), "{screen}");
    assert!(screen.contains('@'));
    let live: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(live["quit"], true);
    let lines = std::fs::read_to_string(&log).unwrap();
    // Header + 8 feedback lines + the quit.
    assert_eq!(lines.lines().count(), 10, "{lines}");

    let mut args: Vec<&str> = common.to_vec();
    args.extend(["--replay", log_s]);
    let replay = host_sim(&args);
    assert!(
        replay.status.success(),
        "{}",
        String::from_utf8_lossy(&replay.stderr)
    );
    let again: serde_json::Value = serde_json::from_slice(&replay.stdout).unwrap();
    assert_eq!(live, again);

    // Another seed is another run: the replay refuses it.
    let mut args: Vec<&str> = common.to_vec();
    args[6] = "3";
    args.extend(["--replay", log_s]);
    let bad = host_sim(&args);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("recorded for another run"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn experiment_and_merge_from_the_command_line() {
    let dir = std::env::temp_dir().join(format!("tutelage-cli-exp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = dir.join("sweep.toml");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        &cfg,
        "seeds = 2\nepisodes = 2\n[[curve]]\npanel = \"n\"\nlabel = \"noisy\"\nteacher = \"path-cost\"\ngamma = 0.9\nnoise = 0.3\n",
    )
    .unwrap();
    let cfg_s = cfg.to_str().unwrap();
    let s1 = dir.join("s1");
    let s2 = dir.join("s2");
    let m = dir.join("m");
    for (k, d) in [("1/2", &s1), ("2/2", &s2)] {
        let out = host_sim(&[
            "experiment",
            "--config",
            cfg_s,
            "--shard",
            k,
            "--quiet",
            "--out",
            d.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let out = host_sim(&[
        "merge",
        s1.to_str().unwrap(),
        s2.to_str().unwrap(),
        "--out",
        m.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("noisy"));
    assert!(m.join("summary.json").exists() && m.join("panel-n.svg").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bench_json_has_the_documented_shape() {
    let out = host_sim(&["bench", "--json", "--quick"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let v: serde_json::Value = serde_json::from_str(text.trim()).unwrap();
    let obj = v.as_object().unwrap();
    let keys: Vec<&str> = obj.keys().map(String::as_str).collect();
    let mut want = vec![
        "solve_grad_ns",
        "instruction_update_ns",
        "evaluative_update_ns",
        "evaluative_update_large_w_ns",
        "run_ms",
        "cells",
        "horizon",
        "kernel",
    ];
    let mut got = keys.clone();
    got.sort_unstable();
    want.sort_unstable();
    assert_eq!(got, want, "{text}");
    for k in [
        "solve_grad_ns",
        "instruction_update_ns",
        "evaluative_update_ns",
        "evaluative_update_large_w_ns",
        "run_ms",
    ] {
        assert!(obj[k].as_f64().unwrap() > 0.0, "{k}: {text}");
    }
    assert_eq!(obj["cells"], 50);
    assert_eq!(obj["horizon"], 50);
}
