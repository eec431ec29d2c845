//! Worlds of more features than the five colours, as a user meets them: a world file that
//! declares its features, `random:RxC:SEED:F`, the weights of `F` features, one clear line for
//! each bad declaration (docs/worlds.md), and the `norms` panel.

mod common;

use common::{Temp, fails_with, host_sim, stderr};

/// The example world of docs/worlds.md.
const WARD: &str = include_str!("../../docs/examples/ward.txt");

fn stdout(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn a_declared_world_is_solved_by_its_feature_names() {
    let ward = Temp::new("ward.txt", Some(WARD));
    let w = ward.0.to_str().unwrap();
    let o = host_sim(&["solve", "--world", w, "--weights", "0,0.1,-1,-1,1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("d log pi(a|s) / dw over floor kitchen quiet stairs dock"),
        "{}",
        stdout(&o)
    );
    let o = host_sim(&[
        "metrics",
        "--world",
        w,
        "--weights",
        "0,0.1,-1,-1,1",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(m["goal_success"].as_f64().unwrap() > 0.0, "{m}");
    // Weights of the wrong length name the world's features.
    fails_with(
        &["metrics", "--world", w, "--weights", "0,1"],
        "expected 5 comma-separated weights (floor,kitchen,quiet,stairs,dock), got 2",
    );
}

#[test]
fn bad_declarations_are_one_line_with_their_place() {
    let cases = [
        (
            "features: a b a\ngoal: b\ncell . a\ncell G b\n---\n.G\n",
            "line 1, column 15: feature \"a\" is named twice",
        ),
        (
            "features: a b\ngoal: b\ncell . a\ncell G b\n---\n.Gx\n",
            "line 6, column 3: 'x' is not a declared cell symbol",
        ),
        (
            &format!(
                "features: {}\ngoal: f0\ncell G f0\n---\nG\n",
                (0..17)
                    .map(|i| format!("f{i}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            ),
            "line 1, column 0: 17 features: this build holds at most 16",
        ),
    ];
    for (i, (text, says)) in cases.iter().enumerate() {
        let file = Temp::new(&format!("bad-{i}.txt"), Some(text));
        fails_with(
            &[
                "metrics",
                "--world",
                file.0.to_str().unwrap(),
                "--weights",
                "0,1",
            ],
            says,
        );
    }
}

#[test]
fn generated_worlds_of_f_features() {
    // Five features are the colour world of the same seed.
    let solve = |world: &str, weights: &str| {
        let o = host_sim(&["solve", "--world", world, "--weights", weights, "--json"]);
        assert!(o.status.success(), "{world}: {}", stderr(&o));
        o.stdout
    };
    let w5 = "0,-1,-1,-1,1";
    assert_eq!(solve("random:12x12:4", w5), solve("random:12x12:4:5", w5));
    // Eight features: the JSON's gradient has eight entries per action.
    let j: serde_json::Value =
        serde_json::from_slice(&solve("random:12x12:4:8", "0,-1,-1,-1,-1,-1,-1,1")).unwrap();
    assert_eq!(j["grad_log_pi"][0][0].as_array().unwrap().len(), 8);
    fails_with(
        &["metrics", "--world", "random:12x12:4:17", "--weights", "0"],
        "5 to 16 features",
    );
    // A learner on it: every episode's weights are the world's eight.
    let o = host_sim(&[
        "train",
        "--world",
        "random:8x8:2:8",
        "--teacher",
        "mix:action=0.7,path-cost=0.3",
        "--episodes",
        "2",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let w = j["episodes"][1]["weights"].as_array().unwrap();
    assert_eq!(w.len(), 8);
    assert!(w.iter().any(|x| x.as_f64().unwrap() != 0.0));
}

#[test]
fn the_norms_panel_runs_every_feature_count() {
    let out = Temp::new("norms-panel", None);
    let o = host_sim(&[
        "experiment",
        "--panel",
        "norms",
        "--seeds",
        "1",
        "--episodes",
        "1",
        "--out",
        out.0.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.0.join("runs.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + 8,
        "a header and one episode of 8 curves:\n{csv}"
    );
    let summary = std::fs::read_to_string(out.0.join("summary.json")).unwrap();
    for f in [5, 8, 12, 16] {
        for teacher in ["path-cost", "A=0.7, E=0.3"] {
            let label = format!("{f} features, {teacher}");
            assert!(
                summary.contains(&label),
                "no {label:?} in summary.json:\n{summary}"
            );
        }
    }
    assert!(out.0.join("panel-norms.svg").exists());
}

#[test]
fn a_robot_carries_colour_worlds_only() {
    let ward = Temp::new("ward-robot.txt", Some(WARD));
    fails_with(
        &[
            "pendant",
            "--link",
            "tcp:127.0.0.1:9",
            "--world",
            ward.0.to_str().unwrap(),
            "--teacher",
            "path-cost",
        ],
        "colour worlds only",
    );
    fails_with(
        &[
            "train",
            "--teacher",
            "web",
            "--world",
            ward.0.to_str().unwrap(),
        ],
        "colour worlds only",
    );
}
