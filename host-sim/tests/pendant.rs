//! `host-sim pendant` teaching `host-sim robot` over loopback TCP learns exactly what
//! `host-sim train` learns: the same JSON, bit for bit.

mod common;

use common::{BIN, Temp, fails_with, succeeds};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

/// A `host-sim robot` listening on a free loopback port; killed on drop.
struct Robot {
    child: Child,
    port: u16,
    /// What it said before it listened.
    said: Vec<String>,
}

impl Drop for Robot {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn robot_with(extra: &[&str]) -> Robot {
    let mut child = Command::new(BIN)
        .args(["robot", "--link", "listen:127.0.0.1:0"])
        .args(extra)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let mut said = Vec::new();
    let port = loop {
        let line = lines
            .next()
            .expect("the robot says where it listens")
            .unwrap();
        if let Some(addr) = line.strip_prefix("listening on ") {
            break addr.rsplit(':').next().unwrap().parse().unwrap();
        }
        said.push(line);
    };
    // Keep draining stderr so the robot never blocks on it.
    std::thread::spawn(move || for _ in lines {});
    Robot { child, port, said }
}

fn compare(teacher: &str, extra: &[&str]) {
    compare_with(&[], teacher, extra);
}

/// A pendant run against a robot started with `robot_args` prints what `train` prints.
fn compare_with(robot_args: &[&str], teacher: &str, extra: &[&str]) {
    let common = [
        "--teacher",
        teacher,
        "--episodes",
        "6",
        "--seed",
        "4",
        "--json",
    ];
    let mut train = vec!["train"];
    train.extend(common);
    let want = succeeds(&train);

    let robot = robot_with(robot_args);
    let link = format!("tcp:127.0.0.1:{}", robot.port);
    let mut pendant = vec!["pendant", "--link", &link, "--shutdown"];
    pendant.extend(common);
    pendant.extend(extra);
    let got = succeeds(&pendant);
    assert_eq!(got, want, "{teacher} {extra:?}");
}

#[test]
fn mixed_teacher_over_tcp_is_bit_identical_to_train() {
    compare("mix:action=0.7,path-cost=0.3", &[]);
}

#[test]
fn policy_dependent_teacher_sees_the_robots_policy() {
    compare("policy-ranked-advantage", &[]);
}

#[test]
fn a_faulty_link_changes_nothing() {
    compare(
        "mix:action=0.5,path-cost=0.5",
        &[
            "--link-faults",
            "drop=0.05,corrupt=0.05,dup=0.05,seed=3",
            "--timeout-ms",
            "100",
            "--retries",
            "50",
        ],
    );
}

#[test]
fn a_robot_with_a_flash_restarts_where_it_was() {
    let flash = Temp::new("robot-flash", None);
    let flash_arg = flash.arg();
    let want = succeeds(&[
        "train",
        "--teacher",
        "action",
        "--episodes",
        "3",
        "--seed",
        "2",
        "--json",
    ]);
    let want: serde_json::Value = serde_json::from_str(&want).unwrap();
    let episodes = want["episodes"].as_array().unwrap();
    let taught: u64 = episodes
        .iter()
        .map(|e| e["instructions"].as_u64().unwrap())
        .sum();
    assert!(taught > 0);

    let first = robot_with(&["--flash", flash_arg]);
    assert_eq!(
        first.said,
        [format!("no snapshot in {flash_arg}: a new robot")]
    );
    let link = format!("tcp:127.0.0.1:{}", first.port);
    succeeds(&[
        "pendant",
        "--link",
        &link,
        "--teacher",
        "action",
        "--episodes",
        "3",
        "--seed",
        "2",
        "--shutdown",
    ]);
    drop(first);
    let again = robot_with(&["--flash", flash_arg]);
    let said = &again.said[0];
    assert!(
        said.starts_with("restored snapshot ")
            && said.ends_with(&format!(": 3 episodes, {taught} instructions")),
        "{said}"
    );
    drop(again);
    std::fs::write(&flash.0, b"not a flash image, and longer than none").unwrap();
    fails_with(
        &[
            "robot",
            "--link",
            "listen:127.0.0.1:0",
            "--flash",
            flash_arg,
        ],
        "is not a robot's flash file",
    );
    assert_eq!(
        std::fs::read(&flash.0).unwrap(),
        b"not a flash image, and longer than none",
        "a foreign file is left alone"
    );
}

#[test]
fn what_the_link_cannot_carry_is_named_by_its_flag() {
    let robot = robot_with(&[]);
    let link = format!("tcp:127.0.0.1:{}", robot.port);
    let pendant = |extra: &[&str], want: &str| {
        let mut args = vec!["pendant", "--link", &link, "--teacher", "action"];
        args.extend(["--episodes", "1"]);
        args.extend(extra);
        fails_with(&args, want)
    };
    pendant(
        &["--max-steps", "70000"],
        "error: --max-steps 70000 is too long for the wire (at most 65535)",
    );
    pendant(
        &["--prepopulate"],
        "--prepopulate is not available over a link",
    );
}

#[test]
fn a_missing_robot_is_a_clear_error() {
    let e = fails_with(
        &[
            "pendant",
            "--link",
            "tcp:127.0.0.1:1",
            "--teacher",
            "action",
        ],
        "cannot connect",
    );
    assert!(e.starts_with("error: cannot connect"), "{e}");
}

const KEY: &str = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f\n";

/// `compare` with both ends holding `KEY`, the robot keeping its session count in a flash.
fn compare_authenticated(name: &str, teacher: &str, extra: &[&str]) {
    let key = Temp::new(&format!("{name}-key"), Some(KEY));
    let flash = Temp::new(&format!("{name}-flash"), None);
    let mut pendant = vec!["--key-file", key.arg()];
    pendant.extend(extra);
    compare_with(
        &["--flash", flash.arg(), "--key-file", key.arg()],
        teacher,
        &pendant,
    );
}

#[test]
fn an_authenticated_session_learns_what_train_learns() {
    compare_authenticated("auth", "mix:action=0.7,path-cost=0.3", &[]);
}

#[test]
fn an_authenticated_session_over_a_faulty_link_changes_nothing() {
    compare_authenticated(
        "auth-faults",
        "mix:action=0.5,path-cost=0.5",
        &[
            "--link-faults",
            "drop=0.05,corrupt=0.05,dup=0.05,seed=5",
            "--timeout-ms",
            "100",
            "--retries",
            "50",
        ],
    );
}

#[test]
fn a_pendant_with_another_key_teaches_nothing() {
    let key = Temp::new("robot-key", Some(KEY));
    let other = Temp::new("other-key", Some(&"5a".repeat(32)));
    let flash = Temp::new("other-flash", None);
    let robot = robot_with(&["--flash", flash.arg(), "--key-file", key.arg()]);
    let link = format!("tcp:127.0.0.1:{}", robot.port);
    // A short pendant run that gives up quickly; its standard error.
    let failing = |extra: &[&str], want: &str| {
        let mut args = vec!["pendant", "--link", &link, "--teacher", "action"];
        args.extend(["--episodes", "2", "--timeout-ms", "300", "--retries", "1"]);
        args.extend(extra);
        fails_with(&args, want)
    };
    failing(
        &["--key-file", other.arg()],
        "failed authentication: does it have this pairing key?",
    );
    // A plain pendant is refused too.
    failing(&[], "");
    drop(robot);
    // Nothing was learnt or saved: the flash holds no snapshot.
    let again = robot_with(&["--flash", flash.arg(), "--key-file", key.arg()]);
    assert_eq!(
        again.said,
        [format!("no snapshot in {}: a new robot", flash.arg())]
    );
}

#[test]
fn key_files_are_checked() {
    let short = Temp::new("short-key", Some("abcd"));
    fails_with(
        &[
            "pendant",
            "--link",
            "tcp:127.0.0.1:1",
            "--key-file",
            short.arg(),
        ],
        "not a pairing key",
    );
    // A robot with a key must keep its session numbers somewhere.
    fails_with(
        &[
            "robot",
            "--link",
            "listen:127.0.0.1:0",
            "--key-file",
            short.arg(),
        ],
        "--flash",
    );
}
