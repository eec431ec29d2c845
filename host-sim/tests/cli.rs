//! The built binary as a user meets it: answers in the documented shape, and one clear line
//! for bad input.

mod common;

use common::{Temp, fails_with, host_sim, stderr};
use std::process::{Command, Stdio};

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
        "--teacher-noise must be a probability in [0, 1], got 2",
    );
    fails_with(
        &["train", "--teacher", "action", "--gamma", "1.5"],
        "error:",
    );
    fails_with(
        &["train", "--teacher", "action", "--buffer", "0"],
        "--buffer must be in 1..=16384, got 0",
    );
    fails_with(
        &["train", "--teacher", "action", "--buffer", "16385"],
        "--buffer must be in 1..=16384, got 16385",
    );
    fails_with(
        &["train", "--teacher", "action", "--world", "builtin:9"],
        "builtin:1, 2 or 3",
    );
    fails_with(
        &["train", "--teacher", "action", "--log", "x.jsonl"],
        "human teacher",
    );
    fails_with(
        &["train", "--teacher", "action", "--episodes", "0"],
        "--episodes must be at least 1",
    );
    fails_with(
        &["train", "--teacher", "action", "--max-steps", "0"],
        "--max-steps must be at least 1",
    );
    // A negative number is a value (out of range), not an unknown flag.
    fails_with(
        &["train", "--teacher", "action", "--gamma", "-0.1"],
        "--gamma: gamma must be in [0, 1]",
    );
    fails_with(
        &["solve", "--weights", "0,0,0,0,1", "--horizon", "70000"],
        "70000 is not in 1..=65535",
    );
    fails_with(
        &["experiment", "--panel", "d"],
        "use a, b, c, all (Figure 1), follow, systematic, traces, disagree, size or norms",
    );
    let e = fails_with(&["experiment", "--shard", "4/3", "--seeds", "1"], "K/N");
    assert!(e.contains("'--shard") && e.contains("got \"4/3\""), "{e}");
    fails_with(
        &["experiment", "--seeds", "0"],
        "--seeds must be at least 1",
    );
    fails_with(
        &["experiment", "--episodes", "0"],
        "--episodes must be at least 1",
    );
    fails_with(
        &["experiment", "--config", "/nonexistent.toml"],
        "cannot read config",
    );
    fails_with(&["merge", "/nonexistent-dir"], "not an experiment output");
    // Refused before the link is opened (nothing listens on port 1).
    fails_with(
        &[
            "pendant",
            "--link",
            "tcp:127.0.0.1:1",
            "--teacher",
            "action",
            "--follow-instructions",
        ],
        "--follow-instructions is for train and experiment",
    );
    fails_with(
        &[
            "pendant",
            "--link",
            "tcp:127.0.0.1:1",
            "--teacher",
            "path-cost",
            "--trace-lambda",
            "0.5",
            "--trace-len",
            "4",
        ],
        "cannot set a trace yet",
    );
    fails_with(
        &["train", "--teacher", "path-cost", "--trace-lambda", "1.5"],
        "--trace-lambda 1.5 --trace-len 1: the trace decay lambda must be in [0, 1]",
    );
    fails_with(
        &["train", "--teacher", "path-cost", "--trace-len", "17"],
        "the trace length must be between 1 and 16",
    );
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

/// An option that would change nothing is refused, saying why, and one a robot cannot run is
/// refused before the link is opened and left out of `pendant --help` (issue 25, item 6).
#[test]
fn options_that_do_nothing_say_so() {
    // A decay on the default one-step trace, on the command line and in a sweep file.
    fails_with(
        &["train", "--teacher", "path-cost", "--trace-lambda", "0.5"],
        "--trace-lambda 0.5 does nothing with --trace-len 1 (the default",
    );
    let cfg = Temp::new(
        "trace-too-short.toml",
        Some(
            "[[curve]]\npanel = \"x\"\nlabel = \"t\"\nteacher = \"path-cost\"\ngamma = 0.9\ntrace_lambda = 0.5\n",
        ),
    );
    fails_with(
        &["experiment", "--config", cfg.arg(), "--quiet"],
        "curve \"t\": trace_lambda 0.5 does nothing with trace_len 1",
    );
    // The reference's indexing with teachers that never look a state up.
    for teacher in [
        "path-cost",
        "action",
        "correct-mistakes",
        "mix:action=0.5,path-cost=0.5",
    ] {
        fails_with(
            &["train", "--teacher", teacher, "--compat-state-index"],
            &format!("it does nothing to --teacher {teacher}"),
        );
    }
    fails_with(
        &[
            "experiment",
            "--panel",
            "b",
            "--compat-state-index",
            "--seeds",
            "1",
        ],
        "no curve of this sweep has one",
    );
    let cfg = Temp::new(
        "compat-unused.toml",
        Some(
            "[[curve]]\npanel = \"x\"\nlabel = \"c\"\nteacher = \"action\"\ngamma = 0.9\ncompat_state_index = true\n",
        ),
    );
    fails_with(
        &["experiment", "--config", cfg.arg(), "--quiet"],
        "curve \"c\": compat_state_index changes only the advantage-based teachers",
    );
    // A teacher it changes takes it, in a mixture too; a panel with both kinds says how many.
    common::succeeds(&[
        "train",
        "--teacher",
        "mix:ranked-advantage=0.5,path-cost=0.5",
        "--compat-state-index",
        "--episodes",
        "1",
    ]);
    let cfg = Temp::new(
        "compat-some.toml",
        Some(concat!(
            "seeds = 1\nepisodes = 1\n",
            "[[curve]]\npanel = \"x\"\nlabel = \"adv\"\nteacher = \"ranked-advantage\"\ngamma = 0.9\n",
            "[[curve]]\npanel = \"x\"\nlabel = \"pc\"\nteacher = \"path-cost\"\ngamma = 0.9\n",
        )),
    );
    let out = Temp::new("compat-some", None);
    let o = host_sim(&[
        "experiment",
        "--config",
        cfg.arg(),
        "--compat-state-index",
        "--quiet",
        "--out",
        out.arg(),
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("--compat-state-index: changes 1 of the 2 curves"),
        "{err}"
    );

    // What a robot cannot run: refused before the link is opened (nothing listens on port 1).
    for (extra, want) in [
        (
            &["--max-steps", "70000"][..],
            "--max-steps 70000 is too long for the wire (at most 65535)",
        ),
        (
            &["--prepopulate"][..],
            "--prepopulate is not available over a link",
        ),
    ] {
        let mut args = vec![
            "pendant",
            "--link",
            "tcp:127.0.0.1:1",
            "--teacher",
            "action",
        ];
        args.extend(extra);
        fails_with(&args, want);
    }
    // ... and not offered by its help, which train's lists.
    let pendant = common::succeeds(&["pendant", "--help"]);
    let train = common::succeeds(&["train", "--help"]);
    for flag in [
        "--follow-instructions",
        "--trace-lambda",
        "--trace-len",
        "--prepopulate",
    ] {
        assert!(
            !pendant.contains(flag),
            "pendant --help lists {flag}:\n{pendant}"
        );
        assert!(train.contains(flag), "train --help leaves out {flag}");
    }
    assert!(
        pendant.contains("--teacher") && pendant.contains("--reset"),
        "{pendant}"
    );
}

/// After each episode, teachers who disagree are described one by one, the third too, each
/// with its norm, and their fits' distance beside the calibrated threshold of their kind of
/// feedback (issue 25, item 7).
#[test]
fn every_disagreeing_teacher_is_described_after_each_episode() {
    let text = common::succeeds(&[
        "train",
        "--teacher",
        "disagree:orange/blue+yellow/blue:path-cost",
        "--episodes",
        "2",
        "--seed",
        "3",
    ]);
    let lines: Vec<&str> = text
        .lines()
        .filter(|l| l.contains("teachers' fits"))
        .collect();
    assert_eq!(lines.len(), 2, "{text}");
    for l in lines {
        assert!(
            l.contains("taken to disagree above 0.990, calibrated for scores alone"),
            "{l}"
        );
        for norm in [
            "1 (forbids orange) ",
            "2 (forbids blue+yellow) ",
            "3 (forbids blue) ",
        ] {
            assert!(l.contains(norm), "{norm}: {l}");
        }
        assert!(!l.contains("disagree on nothing"), "{l}");
    }
    let mixed = common::succeeds(&[
        "train",
        "--teacher",
        "disagree:orange/blue+yellow:mix:action=0.5,path-cost=0.5",
        "--episodes",
        "1",
    ]);
    assert!(
        mixed.contains("taken to disagree above 0.585, calibrated for instructions"),
        "{mixed}"
    );
}

/// The README and the unknown-teacher error name every teacher, the rules and `disagree:`
/// too; the README states the host's world limit; `experiment --help` points to the sweep
/// file's docs (issue 25, item 11).
#[test]
fn the_docs_and_the_errors_name_every_teacher() {
    let readme = include_str!("../../README.md");
    let teachers = readme
        .split("\nTeachers: ")
        .nth(1)
        .and_then(|t| t.split("\n\n").next())
        .unwrap();
    let e = fails_with(&["train", "--teacher", "walk"], "unknown teacher strategy");
    for name in [
        "action",
        "path-cost",
        "policy-ranked-advantage",
        "mix:",
        "correct-mistakes",
        "instruct-first:K",
        "evaluate-then-instruct",
        "disagree:",
        "human",
        "web",
    ] {
        assert!(
            teachers.contains(name),
            "README's Teachers: leaves out {name}"
        );
        assert!(e.contains(name), "the error leaves out {name}: {e}");
    }
    let cells = host_sim::CELLS;
    let cells = format!("{},{:03}", cells / 1000, cells % 1000);
    assert!(
        readme.contains(&format!("worlds of up to {cells} cells")),
        "README states {cells} cells"
    );
    let help = common::succeeds(&["experiment", "--help"]);
    assert!(help.contains("docs/sweeps.md"), "{help}");
    assert!(!help.contains("experiment::sweep docs"), "{help}");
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
    assert!(out.status.success(), "{}", stderr(&out));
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
    let dir = Temp::new("human", None);
    std::fs::create_dir_all(&dir.0).unwrap();
    let log = dir.0.join("session.jsonl");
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
    // A bad key, help, an instruction, a score, no feedback, a few more, then quit.
    let out = common::with_input(&args, b"jump\n?\nd\n2\n\n-1\nw\n1.5\nx\ns\nq\n");
    assert!(out.status.success(), "{}", stderr(&out));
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
    assert!(replay.status.success(), "{}", stderr(&replay));
    let again: serde_json::Value = serde_json::from_slice(&replay.stdout).unwrap();
    assert_eq!(live, again);

    // Another seed is another run: the replay refuses it.
    let mut args: Vec<&str> = common.to_vec();
    args[6] = "3";
    args.extend(["--replay", log_s]);
    let e = fails_with(&args, "recorded for another run");
    // It names the option that differs, as the flag that sets it, and nothing else.
    assert!(
        e.contains(": --seed 2 in the log, 3 in this run (replay with the log's options)"),
        "{e}"
    );

    // So is one that follows instructions (a key only such runs write in their header).
    let mut args: Vec<&str> = common.to_vec();
    args.extend(["--follow-instructions", "--replay", log_s]);
    let e = fails_with(&args, "recorded for another run");
    assert!(e.contains("--follow-instructions"), "{e}");

    // A log edited to another state is not this run: the replay says what differs.
    let text = std::fs::read_to_string(&log).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut entry: serde_json::Value = serde_json::from_str(&lines[2]).unwrap();
    entry["state"] = (entry["state"].as_u64().unwrap() + 1).into();
    lines[2] = entry.to_string();
    std::fs::write(&log, lines.join("\n") + "\n").unwrap();
    let mut args: Vec<&str> = common.to_vec();
    args.extend(["--replay", log_s]);
    fails_with(&args, "replay diverged at line 3: the state differs (");
}

/// The terminal teacher holds a person to the page's scores, -2 to 2, says why it refuses
/// another, shows what its map letters mean and counts rows and columns from 0 as the page
/// does; a replayed log is held to the same range (issue 25, item 9).
#[test]
fn the_terminal_teacher_takes_what_the_page_takes() {
    let dir = Temp::new("human-range", None);
    std::fs::create_dir_all(&dir.0).unwrap();
    let log = dir.0.join("session.jsonl");
    let log_s = log.to_str().unwrap();
    let run = [
        "train",
        "--teacher",
        "human",
        "--episodes",
        "1",
        "--seed",
        "2",
        "--json",
    ];
    let mut args = run.to_vec();
    args.extend(["--log", log_s]);
    let out = common::with_input(&args, b"9\n1e9\n-2.5\n2\nq\n");
    assert!(out.status.success(), "{}", stderr(&out));
    let screen = stderr(&out);
    for v in ["9", "1000000000", "-2.5"] {
        assert!(
            screen.contains(&format!(
                "not taken: a score is a number from -2 to 2, not {v} ("
            )),
            "{v}: {screen}"
        );
    }
    assert!(
        screen.contains(". floor, B blue room, O orange room, Y yellow room, G goal, @ the robot"),
        "{screen}"
    );
    assert!(screen.contains("rows and columns count from 0"), "{screen}");
    // The state the log names, in world 1's 10 columns, counted from 0.
    let text = std::fs::read_to_string(&log).unwrap();
    let first: serde_json::Value = serde_json::from_str(text.lines().nth(1).unwrap()).unwrap();
    let s = first["state"].as_u64().unwrap();
    assert!(
        screen.contains(&format!(
            "the robot at row {}, column {} plans",
            s / 10,
            s % 10
        )),
        "{screen}"
    );
    // Only the score in range was taken, and logged.
    assert_eq!(
        first["feedback"],
        serde_json::json!({"kind": "score", "value": 2.0})
    );
    assert_eq!(
        text.lines().count(),
        3,
        "header, the score, the quit: {text}"
    );

    // A log edited to a score no person could give is refused on replay, with its line.
    std::fs::write(&log, text.replace("\"value\":2.0", "\"value\":9.0")).unwrap();
    let mut args = run.to_vec();
    args.extend(["--replay", log_s]);
    fails_with(
        &args,
        "line 2: a score is a number from -2 to 2, not 9 (a person scores from -2 to 2)",
    );
}

/// A log's header and a replay's errors print an f32 option as it was given, 0.9, not its
/// widening to f64; a log written with the widened numbers still replays (issue 25, item 12).
#[test]
fn log_headers_and_replay_errors_print_reals_as_given() {
    let dir = Temp::new("reals", None);
    std::fs::create_dir_all(&dir.0).unwrap();
    let log = dir.0.join("session.jsonl");
    let log_s = log.to_str().unwrap();
    let run = ["train", "--teacher", "human", "--episodes", "1", "--json"];
    let mut args = run.to_vec();
    args.extend(["--log", log_s]);
    let live = common::with_input(&args, b"1\n\nq\n");
    assert!(live.status.success(), "{}", stderr(&live));
    let text = std::fs::read_to_string(&log).unwrap();
    let header = text.lines().next().unwrap();
    assert!(
        header.contains("\"gamma\":0.9,") && header.contains("\"alpha\":0.001,"),
        "{header}"
    );
    let mut args = run.to_vec();
    args.extend(["--gamma", "0.5", "--replay", log_s]);
    fails_with(
        &args,
        ": --gamma 0.9 in the log, 0.5 in this run (replay with",
    );
    // As earlier builds wrote it.
    let widened = text
        .replacen("\"gamma\":0.9,", "\"gamma\":0.8999999761581421,", 1)
        .replacen("\"alpha\":0.001,", "\"alpha\":0.0010000000474974513,", 1);
    assert_ne!(widened, text);
    std::fs::write(&log, widened).unwrap();
    let mut args = run.to_vec();
    args.extend(["--replay", log_s]);
    let again = common::host_sim(&args);
    assert!(again.status.success(), "{}", stderr(&again));
    assert_eq!(again.stdout, live.stdout);
}

/// A negative seed is the seed's error, in words, not an unknown flag (issue 25, item 12).
#[test]
fn a_negative_seed_is_a_bad_seed() {
    fails_with(
        &["train", "--teacher", "action", "--seed", "-1"],
        "invalid value '-1' for '--seed <SEED>': a seed is a whole number from 0 to 18446744073709551615",
    );
    fails_with(
        &["experiment", "--seeds", "-1"],
        "invalid value '-1' for '--seeds <SEEDS>': the number of seeds per curve is a whole number",
    );
}

/// A sweep file's own mistakes are the file's: its `seeds = 0` (not `--seeds`), and two
/// curves of one panel with one label (issue 25, item 12).
#[test]
fn a_sweep_file_reports_its_own_mistakes() {
    let curve = "[[curve]]\npanel = \"x\"\nlabel = \"same\"\nteacher = \"action\"\ngamma = 0.9\n";
    let zero = Temp::new("zero-seeds.toml", Some(&format!("seeds = 0\n{curve}")));
    let e = fails_with(
        &["experiment", "--config", zero.arg()],
        "seeds = 0: a sweep needs at least 1 seed",
    );
    assert!(e.contains(zero.arg()) && !e.contains("--seeds"), "{e}");
    let twice = Temp::new("twice.toml", Some(&format!("{curve}{curve}")));
    fails_with(
        &["experiment", "--config", twice.arg(), "--seeds", "1"],
        "two curves of panel \"x\" are labelled \"same\"",
    );
}

#[test]
fn experiment_and_merge_from_the_command_line() {
    let tmp = Temp::new("cli-exp", None);
    let dir = &tmp.0;
    let cfg = dir.join("sweep.toml");
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(
        &cfg,
        "seeds = 2\nepisodes = 2\n[[curve]]\npanel = \"n\"\nlabel = \"noisy\"\nteacher = \"path-cost\"\ngamma = 0.9\nnoise = 0.3\n",
    )
    .unwrap();
    let cfg_s = cfg.to_str().unwrap();
    let s1 = dir.join("s1");
    let s2 = dir.join("s2");
    let m = dir.join("m");
    for (k, d, quiet) in [("1/2", &s1, false), ("2/2", &s2, true)] {
        let mut args = vec![
            "experiment",
            "--config",
            cfg_s,
            "--shard",
            k,
            "--out",
            d.to_str().unwrap(),
        ];
        if quiet {
            args.push("--quiet");
        }
        let out = host_sim(&args);
        let err = stderr(&out);
        assert!(out.status.success(), "{err}");
        // stderr is a pipe here, not a terminal: progress comes as plain lines, the last one
        // when the shard's one run (of the sweep's 2) is done; --quiet prints none.
        assert_eq!(
            err.contains("runs 1/1 done, "),
            !quiet,
            "shard {k}, quiet {quiet}: {err}"
        );
    }
    let out = host_sim(&[
        "merge",
        s1.to_str().unwrap(),
        s2.to_str().unwrap(),
        "--out",
        m.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(String::from_utf8_lossy(&out.stdout).contains("noisy"));
    assert!(m.join("summary.json").exists() && m.join("panel-n.svg").exists());
}

#[test]
fn bench_json_has_the_documented_shape() {
    let out = host_sim(&["bench", "--json", "--quick"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    let v: serde_json::Value = serde_json::from_str(text.trim()).unwrap();
    let obj = v.as_object().unwrap();
    let keys: Vec<&str> = obj.keys().map(String::as_str).collect();
    let mut want = vec![
        "solve_grad_ns",
        "solve_grad_batched_ns",
        "batch_lanes",
        "instruction_update_ns",
        "evaluative_update_ns",
        "evaluative_update_large_w_ns",
        "run_ms",
        "run_episodes",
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
        "solve_grad_batched_ns",
        "instruction_update_ns",
        "evaluative_update_ns",
        "evaluative_update_large_w_ns",
        "run_ms",
    ] {
        assert!(obj[k].as_f64().unwrap() > 0.0, "{k}: {text}");
    }
    assert_eq!(obj["cells"], 50);
    assert_eq!(obj["horizon"], 50);
    assert_eq!(obj["batch_lanes"], 16);
    assert_eq!(obj["run_episodes"], 2, "--quick runs 2 episodes: {text}");
}

/// The table names the episodes the timed run really had, not the full set's 100.
#[test]
fn bench_table_says_how_many_episodes_it_ran() {
    let out = host_sim(&["bench", "--quick"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    let run = text.lines().find(|l| l.contains("full run")).unwrap();
    assert!(run.ends_with("(2 episodes)"), "{text}");
}

#[test]
fn solve_prints_the_documented_json() {
    let o = host_sim(&[
        "solve",
        "--world",
        "builtin:1",
        "--weights",
        "0,-1,-1,-1,1",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (v["rows"].as_u64(), v["cols"].as_u64()),
        (Some(5), Some(10))
    );
    let pi = v["pi"].as_array().unwrap();
    assert_eq!(pi.len(), 50);
    for row in pi {
        let sum: f64 = row
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .sum();
        assert!((sum - 1.0).abs() < 1e-5);
    }
    assert_eq!(v["q"].as_array().unwrap().len(), 50);
    assert_eq!(v["v"].as_array().unwrap().len(), 50);
    let g = &v["grad_log_pi"];
    assert_eq!(g.as_array().unwrap().len(), 50);
    assert_eq!(g[0].as_array().unwrap().len(), 5);
    assert_eq!(g[0][0].as_array().unwrap().len(), 5);
}

#[test]
fn metrics_of_the_true_reward() {
    // w* to 4 decimals, from tests/independent/model_golden.py (docs/model.md, "Golden values").
    let o = host_sim(&[
        "metrics",
        "--weights",
        "-0.0049,-0.5110,-0.5086,-0.6423,0.2599",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // The same script's "greedy(w* rounded to 4 decimals)": goal success 50/50, violations 5/50.
    assert_eq!(v["goal_success"].as_f64(), Some(1.0));
    assert!((v["violations"].as_f64().unwrap() - 0.1).abs() < 1e-6);
}

#[test]
fn bad_input_is_one_clear_line() {
    let ragged = Temp::new("ragged.txt", Some("0004\n000\n"));
    let ragged = ragged.arg();
    let cases: [(&[&str], &str); 6] = [
        (
            &["solve", "--weights", "1,2,3"],
            "expected 5 comma-separated weights",
        ),
        (&["solve", "--weights", "1,2,3,4,x"], "weight 5"),
        (
            &["solve", "--weights", "0,0,0,0,1", "--gamma", "1.5"],
            "gamma",
        ),
        (
            &["solve", "--weights", "0,0,0,0,1", "--world", "builtin:9"],
            "builtin",
        ),
        (
            &["solve", "--weights", "0,0,0,0,1", "--world", ragged],
            "line 2",
        ),
        (
            &[
                "metrics",
                "--weights",
                "0,0,0,0,1",
                "--world",
                "/no/such/file",
            ],
            "cannot read",
        ),
    ];
    for (args, want) in cases {
        fails_with(args, want);
    }
}

#[test]
fn help_lists_the_commands() {
    let o = host_sim(&["--help"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for cmd in ["solve", "metrics", "robot"] {
        assert!(text.contains(cmd), "{text}");
    }
}

/// A reader that goes away (`host-sim ... | head`) ends the command quietly, as Unix tools
/// end: by SIGPIPE (status 141 in a shell) or with success, never with a panic.
#[cfg(unix)]
#[test]
fn a_closed_pipe_ends_a_command_quietly() {
    use std::io::Read;
    use std::os::unix::process::ExitStatusExt;
    for args in [
        &["train", "--teacher", "path-cost", "--episodes", "40"][..],
        &[
            "train",
            "--teacher",
            "path-cost",
            "--episodes",
            "40",
            "--json",
        ][..],
        &["solve", "--weights", "0,-1,-1,-1,1"][..],
    ] {
        let mut child = Command::new(common::BIN)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut first = [0u8; 40];
        child.stdout.take().unwrap().read_exact(&mut first).unwrap();
        // The pipe's reading end is dropped here: later writes find no reader.
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(
            out.status.success() || out.status.signal() == Some(13),
            "{args:?}: {} {err}",
            out.status
        );
    }
}

/// The human teacher's help says what an instruction does (it teaches; the robot still takes
/// the step it announced), and quitting mid-episode counts what was given in that episode.
#[test]
fn a_human_who_quits_mid_episode_is_credited_for_what_they_gave() {
    // Help, one instruction, two scores, quit.
    let out = common::with_input(
        &[
            "train",
            "--teacher",
            "human",
            "--episodes",
            "3",
            "--seed",
            "2",
        ],
        b"?\nd\n1\n-1\nq\n",
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let screen = stderr(&out);
    assert!(
        screen.contains("still takes the step it announced"),
        "{screen}"
    );
    let printed = String::from_utf8_lossy(&out.stdout);
    assert!(
        printed.contains("effort: 1 instructions, 2 non-zero scores, asked on 4 steps"),
        "{printed}"
    );
    assert!(
        printed.contains("session ended by the teacher after 0 episodes and part of another"),
        "{printed}"
    );
}

/// `solve`'s text keeps V's columns apart at any width and prints what its help promises: Q and
/// d log pi / dw of every cell.
#[test]
fn solve_text_shows_v_q_and_the_gradient() {
    let text = common::succeeds(&["solve", "--weights", "1000,-1,-1,-1,1"]);
    let v: Vec<&str> = text.split("V:\n").nth(1).unwrap().lines().take(5).collect();
    for row in &v {
        let numbers: Vec<f64> = row.split_whitespace().map(|x| x.parse().unwrap()).collect();
        assert_eq!(numbers.len(), 10, "{row}");
        assert!(numbers.iter().all(|&x| x > 1000.0), "{row}");
    }
    assert_eq!(text.matches("       Q ").count(), 50, "{text}");
    assert_eq!(text.matches("dlogpi(").count(), 250);
}

/// `solve`'s per-cell columns line up, at any weights: every label in one column, every number
/// ending where the one above it ends (issue 25, item 12).
#[test]
fn solve_text_columns_line_up() {
    for weights in ["0,-1,-1,-1,1", "1000,-1,-1,-1,1", "-3,-90,-90,-90,90"] {
        let text = common::succeeds(&["solve", "--weights", weights]);
        let block: Vec<&str> = text
            .split("orange yellow green\n")
            .nth(1)
            .unwrap()
            .lines()
            .collect();
        assert_eq!(block.len(), 50 * 7, "{text}");
        // Where each of the line's five numbers ends.
        let ends = |l: &str| -> Vec<usize> {
            let b = l.as_bytes();
            let e: Vec<usize> = (0..b.len())
                .filter(|&i| b[i] != b' ' && (i + 1 == b.len() || b[i + 1] == b' '))
                .collect();
            e[e.len() - 5..].to_vec()
        };
        let first = ends(block[0]);
        for l in &block {
            assert_eq!(ends(l), first, "{weights}: {l:?} against {:?}", block[0]);
        }
    }
}

/// The example sweep of docs/sweeps.md runs as documented (here with fewer seeds and
/// episodes), and its curves land in the panels it names.
#[test]
fn the_documented_example_sweep_runs() {
    let config = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../docs/examples/noise-sweep.toml"
    );
    let out = Temp::new("example-sweep", None);
    let printed = common::succeeds(&[
        "experiment",
        "--config",
        config,
        "--seeds",
        "1",
        "--episodes",
        "2",
        "--quiet",
        "--out",
        out.arg(),
    ]);
    for label in ["no noise", "10% noise", "30% noise", "path-cost on world 2"] {
        assert!(printed.contains(label), "{printed}");
    }
    assert!(out.0.join("panel-noise.svg").exists());
    assert!(out.0.join("panel-world_2.svg").exists());
}

/// An experiment's manifest says which build made it, and shards of different builds are not
/// merged (their bits may differ).
#[test]
fn outputs_name_their_build_and_merge_refuses_to_mix_builds() {
    let dir = Temp::new("builds", None);
    let (a, b) = (dir.0.join("a"), dir.0.join("b"));
    for (k, d) in [("1/2", &a), ("2/2", &b)] {
        common::succeeds(&[
            "experiment",
            "--panel",
            "b",
            "--seeds",
            "1",
            "--episodes",
            "1",
            "--shard",
            k,
            "--quiet",
            "--out",
            d.to_str().unwrap(),
        ]);
    }
    let manifest = std::fs::read_to_string(a.join("manifest.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&manifest).unwrap();
    assert_eq!(v["made_by"]["version"], env!("CARGO_PKG_VERSION"));
    assert!(
        v["made_by"]["commit"]
            .as_str()
            .is_some_and(|c| !c.is_empty())
    );
    // Another build's shard.
    let other = manifest.replace(v["made_by"]["commit"].as_str().unwrap(), "0123456789ab");
    std::fs::write(b.join("manifest.json"), other).unwrap();
    let merged = dir.0.join("m");
    fails_with(
        &[
            "merge",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--out",
            merged.to_str().unwrap(),
        ],
        "shards of one sweep must come from one build",
    );
}

/// An `--out` that cannot be written, or that holds another sweep's results, is refused
/// before any run; `--replace` removes the other results (an old plot must not stay beside
/// new runs).
#[test]
fn an_unwritable_or_foreign_out_is_refused_before_any_run() {
    let dir = Temp::new("foreign-out", None);
    std::fs::create_dir_all(&dir.0).unwrap();
    let file = dir.0.join("a-file");
    std::fs::write(&file, "").unwrap();
    let under_a_file = file.join("results");
    let sweep = |panel: &'static str, out: &std::path::Path| {
        vec![
            "experiment".to_string(),
            "--panel".into(),
            panel.into(),
            "--seeds".into(),
            "1".into(),
            "--episodes".into(),
            "1".into(),
            "--out".into(),
            out.to_str().unwrap().into(),
        ]
    };
    let args = sweep("b", &under_a_file);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = host_sim(&args);
    assert!(!o.status.success());
    let err = stderr(&o);
    common::one_error_line(&args, &err, "cannot create");
    // Nothing ran: no progress line, no table.
    assert!(!err.contains("runs "), "{err}");
    assert!(o.stdout.is_empty());

    let out = dir.0.join("results");
    let b = sweep("b", &out);
    let b: Vec<&str> = b.iter().map(String::as_str).collect();
    common::succeeds(&b);
    let c = sweep("c", &out);
    let mut c: Vec<&str> = c.iter().map(String::as_str).collect();
    let e = fails_with(
        &c,
        "holds the results of a different sweep (panels b there, c here): use --replace to \
         replace them, or another --out",
    );
    assert!(e.contains(out.to_str().unwrap()), "{e}");
    assert!(
        out.join("panel-b.svg").exists(),
        "a refusal removes nothing"
    );
    c.push("--replace");
    let o = host_sim(&c);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("--replace: removed manifest.json, panel-b.svg, runs.csv, summary.json from"),
        "{err}"
    );
    assert!(!out.join("panel-b.svg").exists());
    assert!(out.join("panel-c.svg").exists());
}

/// `experiment` killed mid-sweep (SIGKILL; Ctrl-C's SIGINT stops it the same way) keeps every
/// run that had ended; the
/// same command again goes on from them, says so, and writes the bytes of an uninterrupted
/// sweep.
#[cfg(unix)]
#[test]
fn an_interrupted_experiment_goes_on_to_the_same_bytes() {
    let dir = Temp::new("interrupted-cli", None);
    let (cut, whole) = (dir.0.join("cut"), dir.0.join("whole"));
    let args = |out: &std::path::Path| {
        [
            "experiment",
            "--panel",
            "b",
            "--seeds",
            "10",
            "--episodes",
            "20",
            "--out",
            out.to_str().unwrap(),
        ]
        .map(String::from)
    };
    let mut child = Command::new(common::BIN)
        .args(args(&cut))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // A run is 20 rows; the header is one line.
    let partial = cut.join("runs.partial.csv");
    let started = std::time::Instant::now();
    loop {
        let lines = std::fs::read_to_string(&partial).map_or(0, |t| t.lines().count());
        if lines > 2 * 20 {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the sweep ended before it was interrupted"
        );
        assert!(started.elapsed() < std::time::Duration::from_secs(300));
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // SIGKILL, not SIGINT: a shell that starts a job in the background without job control
    // (`.ci/run &`) starts it with SIGINT ignored, and the child would inherit that and finish
    // the sweep; SIGKILL cannot be ignored, and is the harder test of what survives.
    // SAFETY: kill(2) on the child's pid, which has not been waited for yet.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGKILL) }, 0);
    let status = child.wait().unwrap();
    assert!(!status.success());
    assert!(!cut.join("runs.csv").exists(), "it was interrupted");
    let kept = std::fs::read_to_string(&partial).unwrap();
    let done = (kept.lines().count() - 1) / 20;
    assert!((2..40).contains(&done), "{kept}");

    let a = args(&cut);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    let o = host_sim(&a);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains(&format!(
            "holds {done} of the 40 runs of this sweep: going on from them (--replace starts over)"
        )),
        "{err}"
    );
    assert!(!partial.exists());
    let w = args(&whole);
    let w: Vec<&str> = w.iter().map(String::as_str).collect();
    common::succeeds(&w);
    for f in ["manifest.json", "runs.csv", "summary.json", "panel-b.svg"] {
        assert!(
            std::fs::read(cut.join(f)).unwrap() == std::fs::read(whole.join(f)).unwrap(),
            "{f} differs"
        );
    }
}

#[test]
fn a_generated_world_is_written_out_as_a_world_file_that_loads_back() {
    let out = host_sim(&["world", "random:10x10:3"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    let grid = host_sim::HostGrid::parse(&text).unwrap();
    assert_eq!(grid, host_sim::world_gen::generate(10, 10, 3).unwrap());
    // A run on the file is the run on the spec.
    let tmp = Temp::new("world-file", None);
    std::fs::create_dir_all(&tmp.0).unwrap();
    let file = tmp.0.join("w.txt");
    std::fs::write(&file, &text).unwrap();
    let train = |world: &str| {
        let out = host_sim(&[
            "train",
            "--teacher",
            "path-cost",
            "--world",
            world,
            "--episodes",
            "2",
            "--json",
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        out.stdout
    };
    assert_eq!(train("random:10x10:3"), train(file.to_str().unwrap()));
    fails_with(&["world", "random:10x10"], "random:RxC:SEED");
    fails_with(&["world", "random:1x5:0"], "at least 2 rows");
}

/// clap's own errors (a misspelt flag, a missing or bad value) are one line too, in clap's
/// words with its tip and where to look, and exit with 2: the usage block is left out.
#[test]
fn parse_errors_are_one_line_with_the_tip_and_exit_2() {
    let cases: [(&[&str], &str); 4] = [
        (
            &["train", "--teachr", "action"],
            "error: unexpected argument '--teachr' found tip: a similar argument exists: \
             '--teacher' (see --help)",
        ),
        (
            &["solve"],
            "error: the following required arguments were not provided: --weights <WEIGHTS> \
             (see --help)",
        ),
        (
            &["train", "--teacher", "action", "--horizon", "0"],
            "error: invalid value '0' for '--horizon <HORIZON>': 0 is not in 1..=65535 (see \
             --help)",
        ),
        (
            &["robot", "--link", "stdio", "--flash-reset"],
            "error: the following required arguments were not provided: --flash <FLASH> (see \
             --help)",
        ),
    ];
    for (args, want) in cases {
        let o = host_sim(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert_eq!(stderr(&o), format!("{want}\n"), "{args:?}");
        assert!(o.stdout.is_empty(), "{args:?}");
    }
}

/// The table of a quick bench says that its numbers are not comparable, and which flag made
/// them so (the library says the first, the command line the second).
#[test]
fn a_quick_bench_table_names_its_flag() {
    let out = host_sim(&["bench", "--quick"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    let first = text.lines().next().unwrap_or_default();
    assert!(
        first.ends_with("medians of wall-clock time (--quick: smoke-test sizes, not comparable)"),
        "{text}"
    );
}

/// The human teacher's help says what an instruction does in its own words: it names no flag
/// of the command line, which it does not know.
#[test]
fn the_human_help_names_no_flag() {
    let out = common::with_input(
        &["train", "--teacher", "human", "--episodes", "1"],
        b"?\nq\n",
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let screen = stderr(&out);
    let help: Vec<&str> = screen
        .lines()
        .skip_while(|l| !l.contains("keys: w up"))
        .take_while(|l| !l.contains("? this help"))
        .collect();
    assert!(help.len() > 1, "{screen}");
    let help = help.join(" ");
    let words: Vec<&str> = help.split_whitespace().collect();
    assert!(
        words
            .join(" ")
            .contains("unless the run follows instructions"),
        "{screen}"
    );
    assert!(!help.contains("--"), "{screen}");
}
