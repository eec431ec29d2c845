//! The host-sim command line as a user meets it: answers, and one clear line for bad input.

use std::process::{Command, Output};

fn host_sim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_host-sim"))
        .args(args)
        .output()
        .expect("host-sim runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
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
    let dir = std::env::temp_dir().join(format!("tutelage-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ragged = dir.join("ragged.txt");
    std::fs::write(&ragged, "0004\n000\n").unwrap();
    let ragged = ragged.to_str().unwrap().to_owned();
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
            &["solve", "--weights", "0,0,0,0,1", "--world", &ragged],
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
        let o = host_sim(args);
        assert!(!o.status.success(), "{args:?} succeeded");
        let e = stderr(&o);
        assert!(e.starts_with("error: "), "{args:?}: {e}");
        assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
        assert!(e.contains(want), "{args:?}: {e}");
        assert!(!e.contains("panicked"), "{args:?}: {e}");
    }
    std::fs::remove_dir_all(&dir).ok();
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
