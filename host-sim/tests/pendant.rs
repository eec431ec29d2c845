//! `host-sim pendant` teaching `host-sim robot` over loopback TCP learns exactly what
//! `host-sim train` learns: the same JSON, bit for bit.

mod common;

use common::{BIN, Temp, fails_with, free_port, succeeds};
use host_sim::link::Link;
use host_sim::pendant::{PendantError, RemoteAgent, RobotLink, Start, Unsupported};
use host_sim::robot::{HostSession, serve};
use host_sim::run::{self, Agent, LocalAgent, RunOptions};
use std::io::{BufRead, BufReader, Read};
use std::net::{TcpListener, TcpStream};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tutelage_core::Trace;

/// A `host-sim robot` listening on a free loopback port; killed on drop.
struct RobotProcess {
    child: Child,
    port: u16,
    /// What it said before it listened.
    said: Vec<String>,
    /// What it has said since.
    heard: Arc<Mutex<Vec<String>>>,
}

impl RobotProcess {
    /// Waits up to 10 s for the robot to say a line that contains `want`.
    fn hears(&self, want: &str) -> String {
        let started = Instant::now();
        loop {
            let heard = self.heard.lock().unwrap();
            if let Some(line) = heard.iter().find(|l| l.contains(want)) {
                return line.clone();
            }
            assert!(
                started.elapsed() < Duration::from_secs(10),
                "the robot did not say {want:?}: {heard:?}"
            );
            drop(heard);
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for RobotProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn robot_with(extra: &[&str]) -> RobotProcess {
    robot_on("listen:127.0.0.1:0", extra)
}

/// A `host-sim robot` on the link `link` (e.g. `listen:127.0.0.1:PORT`).
fn robot_on(link: &str, extra: &[&str]) -> RobotProcess {
    let mut child = Command::new(BIN)
        .args(["robot", "--link", link])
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
    let heard = Arc::new(Mutex::new(Vec::new()));
    let hearing = Arc::clone(&heard);
    std::thread::spawn(move || {
        for line in lines.map_while(Result::ok) {
            hearing.lock().unwrap().push(line);
        }
    });
    RobotProcess {
        child,
        port,
        said,
        heard,
    }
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

/// Each feedback carries its teacher's id to the robot, which keeps a fit per teacher: the
/// fits it reports after each episode (and their distance) are `train`'s, bit for bit.
#[test]
fn teachers_who_disagree_get_the_robots_fits_of_each() {
    let teacher = "disagree:orange/blue+yellow:mix:action=0.5,path-cost=0.5";
    compare(teacher, &[]);
    let out = succeeds(&[
        "train",
        "--teacher",
        teacher,
        "--episodes",
        "2",
        "--seed",
        "4",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let fits = v["episodes"][1]["fits"].as_array().unwrap();
    assert_eq!(fits.len(), 2, "{out}");
    assert_ne!(fits[0], fits[1]);
}

#[test]
fn policy_dependent_teacher_sees_the_robots_policy() {
    compare("policy-ranked-advantage", &[]);
}

/// With the pendant's default waits: each lost frame costs a retransmission timeout that
/// adapts to the measured round trip (milliseconds on loopback), where a fixed 5-second wait
/// made such a run take minutes (about one exchange in ten loses a frame here).
#[test]
fn a_faulty_link_changes_nothing() {
    let started = std::time::Instant::now();
    compare(
        "mix:action=0.5,path-cost=0.5",
        &["--link-faults", "drop=0.05,corrupt=0.05,dup=0.05,seed=3"],
    );
    assert!(
        started.elapsed() < std::time::Duration::from_secs(90),
        "{:?}",
        started.elapsed()
    );
}

/// The pendant's arguments for a short run of the action teacher with `seed`.
fn lesson(link: &str, episodes: &str, seed: &str) -> Vec<String> {
    [
        "pendant",
        "--link",
        link,
        "--teacher",
        "action",
        "--episodes",
        episodes,
        "--seed",
        seed,
        "--json",
    ]
    .map(String::from)
    .to_vec()
}

/// What `train` prints as JSON for the action teacher over `episodes` with `seed`.
fn train_action(episodes: &str, seed: &str) -> serde_json::Value {
    let out = succeeds(&[
        "train",
        "--teacher",
        "action",
        "--episodes",
        episodes,
        "--seed",
        seed,
        "--json",
    ]);
    serde_json::from_str(&out).unwrap()
}

fn run_pendant(args: &[String]) -> (serde_json::Value, String) {
    let o = Command::new(BIN).args(args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{args:?}: {err}");
    (serde_json::from_slice(&o.stdout).unwrap(), err)
}

fn numbers(v: &serde_json::Value) -> Vec<u64> {
    v["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["episode"].as_u64().unwrap())
        .collect()
}

/// A second pendant goes on from what the robot holds (numbering its episodes after the
/// robot's), a run with other settings is refused without changing anything, and only
/// `--reset` starts the robot over (then the run is `train`'s, bit for bit).
#[test]
fn a_pendant_continues_what_the_robot_holds_and_resets_only_when_told() {
    let flash = Temp::new("continue-flash", None);
    let robot = robot_with(&["--flash", flash.arg()]);
    let link = format!("tcp:127.0.0.1:{}", robot.port);
    let (first, said) = run_pendant(&lesson(&link, "3", "2"));
    assert!(said.contains("a new robot"), "{said}");
    assert_eq!(numbers(&first), [1, 2, 3]);

    let (second, said) = run_pendant(&lesson(&link, "2", "5"));
    assert!(
        said.contains("the robot holds 3 episodes and") && said.contains("continuing"),
        "{said}"
    );
    assert_eq!(numbers(&second), [4, 5]);
    // It started from the first run's weights, not from zero.
    let w = |v: &serde_json::Value, i: usize| v["episodes"][i]["weights"].clone();
    assert_ne!(w(&second, 0), serde_json::json!([0.0, 0.0, 0.0, 0.0, 0.0]));

    let mut other = lesson(&link, "1", "5");
    other.extend(["--gamma".into(), "0.5".into()]);
    let other: Vec<&str> = other.iter().map(String::as_str).collect();
    fails_with(
        &other,
        "taught with other options than this run's: --gamma 0.9 (this run: 0.5)",
    );

    let mut reset = lesson(&link, "3", "2");
    reset.push("--reset".into());
    let (again, said) = run_pendant(&reset);
    assert!(
        said.contains("--reset: erased the robot's 5 episodes"),
        "{said}"
    );
    // Its probe for an abandoned episode is refused (NoEpisode), as expected: that is no
    // error of the link, and a clean link has nothing to report.
    assert!(!said.contains("error answers"), "{said}");
    assert_eq!(again, first, "after --reset, the first run again");
    assert_eq!(train_action("3", "2"), first);
}

/// A flash file with no whole snapshot left (cut at 512 or 4,096 bytes) is not taken for a
/// new robot: it is refused and left as it is, until --flash-reset.
#[test]
fn a_damaged_flash_file_is_refused_untouched() {
    let flash = Temp::new("cut-flash", None);
    let robot = robot_with(&["--flash", flash.arg()]);
    let link = format!("tcp:127.0.0.1:{}", robot.port);
    // Enough instructions (3 bytes each) for both slots' records to be longer than 4 KiB.
    run_pendant(&lesson(&link, "20", "1"));
    drop(robot);
    let whole = std::fs::read(&flash.0).unwrap();
    let record_len =
        |at: usize| 16 + u32::from_le_bytes(whole[at + 8..at + 12].try_into().unwrap());
    let slot = host_sim::robot::SLOT;
    assert!(whole.len() > slot, "both slots were written");
    assert!(
        record_len(0) > 4096 && record_len(slot) > 4096,
        "the cuts leave no whole record"
    );
    for cut in [512, 4096] {
        std::fs::write(&flash.0, &whole[..cut]).unwrap();
        fails_with(
            &[
                "robot",
                "--link",
                "listen:127.0.0.1:0",
                "--flash",
                flash.arg(),
            ],
            "nothing was changed; to start a new robot, delete the file or use --flash-reset",
        );
        assert_eq!(std::fs::read(&flash.0).unwrap(), &whole[..cut], "untouched");
    }
    let reset = robot_with(&["--flash", flash.arg(), "--flash-reset"]);
    assert!(
        reset.said.iter().any(|l| l.contains("no snapshot in")),
        "{:?}",
        reset.said
    );
}

/// The robot dies in the middle of the run (a power cut after 60 frames, in an episode: its
/// running episode is lost) and is started again on its flash; the pendant waits for it, checks what it
/// restored, teaches the lost episode again, and its run equals `train`'s, bit for bit.
#[test]
fn a_robot_that_restarts_mid_run_is_waited_for() {
    let flash = Temp::new("restart-flash", None);
    let listen = format!("listen:127.0.0.1:{}", free_port());
    let link = listen.replace("listen:", "tcp:");
    let mut first = robot_on(
        &listen,
        &["--flash", flash.arg(), "--crash-after-frames", "60"],
    );
    let mut args = lesson(&link, "6", "4");
    args.push("--reset".into());
    let mut pendant = Command::new(BIN)
        .args(&args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let cut = loop {
        if let Some(status) = first.child.try_wait().unwrap() {
            break status;
        }
        if let Some(status) = pendant.try_wait().unwrap() {
            panic!("the pendant ended ({status}) before the robot's power cut");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    assert_eq!(cut.code(), Some(137), "the power cut");
    let again = robot_on(&listen, &["--flash", flash.arg()]);
    assert!(
        again
            .said
            .iter()
            .any(|l| l.starts_with("restored snapshot ")),
        "{:?}",
        again.said
    );
    let out = pendant.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("1 reconnections"), "{err}");
    // What happened is said as it happens: the robot lost, every attempt, what was re-taught.
    let lost = err
        .lines()
        .find(|l| l.starts_with("lost the robot in episode "))
        .unwrap_or_else(|| panic!("{err}"));
    assert!(lost.contains("waiting up to 30 s"), "{lost}");
    let attempts: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("reconnection attempt "))
        .collect();
    let back = attempts.last().unwrap_or_else(|| panic!("{err}"));
    assert!(
        back.contains("the robot is back with the ")
            && back.contains("instructions acknowledged before; taught the ")
            && back.contains(" it had lost again (")
            && back.contains("each answered as before"),
        "{back}"
    );
    // Every attempt before it says why it failed.
    assert!(
        attempts[..attempts.len() - 1]
            .iter()
            .all(|a| a.contains(" after losing it): ") && !a.contains("the robot is back")),
        "{attempts:#?}"
    );
    let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(train_action("6", "4"), got);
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

/// A link on which answers stop coming is said while the pendant waits (a line each time 5 s
/// have gone to waits that ended without an answer), not only when it gives up.
#[test]
fn waits_for_answers_that_do_not_come_are_said_as_they_pile_up() {
    // Something that accepts the connection and never says a word.
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let quiet = std::thread::spawn(move || listener.accept().map(|(stream, _)| stream));
    let link = format!("tcp:127.0.0.1:{port}");
    // Six sendings of the handshake, each waited for a second.
    let out = common::host_sim(&[
        "pendant",
        "--link",
        &link,
        "--teacher",
        "action",
        "--timeout-ms",
        "1000",
        "--retries",
        "5",
    ]);
    let err = common::stderr(&out);
    assert!(!out.status.success(), "{err}");
    let said: Vec<&str> = err.lines().filter(|l| l.starts_with("link: ")).collect();
    assert_eq!(said.len(), 1, "{err}");
    // Five waits of a second (a little more on a busy machine).
    let (lost, rest) = said[0]
        .strip_prefix("link: ")
        .and_then(|l| l.split_once(" s lost"))
        .unwrap_or_else(|| panic!("{err}"));
    let lost: f64 = lost.parse().unwrap();
    assert!((5.0..7.0).contains(&lost), "{err}");
    assert!(
        rest.starts_with(
            " waiting for answers that did not come (5 requests unanswered); the wait for an \
             answer is 1.00 s now; last unanswered: the handshake"
        ),
        "{err}"
    );
    drop(quiet.join());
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
    // A short pendant run; its error line.
    let failing = |extra: &[&str], want: &str| {
        // The default wait and retries: a pendant that only gave up after them took minutes.
        let mut args = vec!["pendant", "--link", &link, "--teacher", "action"];
        args.extend(["--episodes", "2"]);
        args.extend(extra);
        fails_with(&args, want)
    };
    // Both are told at the first refusal, not after minutes of retries.
    let started = std::time::Instant::now();
    failing(
        &["--key-file", other.arg()],
        "refused this pendant's frames as unauthenticated: does it have the pairing key",
    );
    // A plain pendant is refused too, and told why.
    failing(
        &[],
        "the robot authenticates its frames: give this pendant its pairing key",
    );
    assert!(
        started.elapsed() < std::time::Duration::from_secs(30),
        "{:?}",
        started.elapsed()
    );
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

/// The action teacher's run on world 1 for `episodes` with `seed`, within a host robot's
/// buffer.
fn action_run(episodes: usize, seed: u64) -> RunOptions {
    let grid = host_sim::world_spec::load_world("builtin:1").unwrap();
    let mut opts = RunOptions::paper(grid);
    opts.episodes = episodes;
    opts.seed = seed;
    opts.buffer = host_sim::robot::ROBOT_BUFFER;
    opts.max_steps = 40;
    opts
}

fn action_teacher(opts: &RunOptions) -> Box<dyn host_sim::teacher::Teach + Send> {
    host_sim::teacher::simulated(&opts.grid, "action".parse().unwrap(), 0.0, false).unwrap()
}

fn pendant_to(port: u16) -> RobotLink {
    let link: Box<dyn Link> = Box::new(TcpStream::connect(("127.0.0.1", port)).unwrap());
    RobotLink::new(link, Duration::from_secs(30), 3)
}

/// A robot continued by a second pendant reports the NLL of every instruction it holds, the
/// first pendant's included: the second run's records (NLL, weights, metrics) are those of
/// one learner that went through both runs in this process.
#[test]
fn a_continued_robot_reports_the_nll_of_all_it_holds() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    // The robot serves two pendants one after the other, keeping what it learnt.
    let robot = std::thread::spawn(move || {
        let mut session = Box::new(HostSession::new(
            tutelage_core::Grid::builtin(1).unwrap(),
            tutelage_core::Hyper::default(),
            0,
        ));
        for _ in 0..2 {
            let (stream, _) = listener.accept().unwrap();
            let mut link: Box<dyn Link> = Box::new(stream);
            serve(link.as_mut(), &mut session, None).unwrap();
        }
        session
    });
    let first = action_run(3, 2);
    let mut second = action_run(2, 5);
    second.first_episode = 3;

    let (mut agent, found) = RemoteAgent::connect(pendant_to(port), &first, Start::Reset).unwrap();
    assert!(!found.continued);
    let taught =
        run::run_with(&first, &mut agent, &mut *action_teacher(&first), |_, _| {}).unwrap();
    drop(agent);
    let (mut agent, found) =
        RemoteAgent::connect(pendant_to(port), &second, Start::Continue { teachers: 1 }).unwrap();
    assert!(found.continued && found.buffered > 0, "{found:?}");
    let continued = run::run_with(
        &second,
        &mut agent,
        &mut *action_teacher(&second),
        |_, _| {},
    )
    .unwrap();
    agent.robot().shutdown().unwrap();
    let session = robot.join().unwrap();

    let mut local = LocalAgent::new(&first).unwrap();
    let want_taught =
        run::run_with(&first, &mut local, &mut *action_teacher(&first), |_, _| {}).unwrap();
    assert_eq!(taught, want_taught, "the first run is train's");
    let nll_after_first = local.instruction_nll();
    let want = run::run_with(
        &second,
        &mut local,
        &mut *action_teacher(&second),
        |_, _| {},
    )
    .unwrap();
    assert_eq!(continued, want, "the continued run is the one learner's");
    let last = continued.episodes.last().unwrap();
    assert_eq!(
        last.nll.to_bits(),
        session.learner().instruction_nll().to_bits()
    );
    assert_eq!(
        usize::try_from(found.buffered).unwrap(),
        want_taught
            .episodes
            .iter()
            .map(|e| e.instructions)
            .sum::<usize>()
    );
    // The NLL over the second pendant's instructions alone (what a pendant that mirrored only
    // its own buffer reported) is another number.
    assert!(nll_after_first > 0.0);
    let mut alone = LocalAgent::new(&second).unwrap();
    let alone = run::run_with(
        &second,
        &mut alone,
        &mut *action_teacher(&second),
        |_, _| {},
    );
    assert_ne!(
        alone.unwrap().episodes.last().unwrap().nll.to_bits(),
        last.nll.to_bits()
    );
}

/// Options a robot's protocol cannot carry are refused by `RemoteAgent::connect` itself,
/// with a typed error, before anything goes on the link: a library caller cannot run another
/// experiment on the robot than the one it asked for.
#[test]
fn connect_refuses_what_a_robot_cannot_do() {
    let mut follow = action_run(1, 0);
    follow.follow_instructions = true;
    let mut traced = action_run(1, 0);
    traced.trace = Trace::new(0.5, 3).unwrap();
    for (opts, want) in [
        (follow, Unsupported::FollowInstructions),
        (traced, Unsupported::Trace),
    ] {
        assert!(matches!(
            RemoteAgent::supports(&opts),
            Err(PendantError::Unsupported(u)) if u == want
        ));
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let robot = pendant_to(port);
        let (mut stream, _) = listener.accept().unwrap();
        match RemoteAgent::connect(robot, &opts, Start::Reset) {
            Err(PendantError::Unsupported(u)) => assert_eq!(u, want),
            Err(e) => panic!("{want:?}: {e}"),
            Ok(_) => panic!("{want:?} was accepted"),
        }
        // The pendant's end is dropped with the error: the robot got no byte.
        let mut got = Vec::new();
        stream.read_to_end(&mut got).unwrap();
        assert!(got.is_empty(), "{want:?}: {got:?}");
    }
    assert!(RemoteAgent::supports(&action_run(1, 0)).is_ok());
}

/// The arguments of a short pendant run of `teacher` over `link`, then `extra`.
fn pendant_run<'a>(
    link: &'a str,
    teacher: &'a str,
    episodes: &'a str,
    extra: &[&'a str],
) -> Vec<&'a str> {
    let mut args = vec!["pendant", "--link", link, "--teacher", teacher];
    args.extend(["--episodes", episodes]);
    args.extend(extra);
    args
}

/// A robot that holds episodes on world 1 is not continued on world 2 (or with other
/// settings, or another number of teachers): the pendant says what differs, and that --reset
/// starts over, before it teaches anything; the robot holds what it held.
#[test]
fn a_robot_taught_another_world_is_refused_before_any_teaching() {
    let flash = Temp::new("world-flash", None);
    let robot = robot_with(&["--flash", flash.arg()]);
    let link = format!("tcp:127.0.0.1:{}", robot.port);
    succeeds(&pendant_run(&link, "path-cost", "2", &[]));
    let held = std::fs::read(&flash.0).unwrap();

    let e = fails_with(
        &pendant_run(&link, "path-cost", "2", &["--world", "builtin:2"]),
        "--world builtin:1 (this run: builtin:2)",
    );
    assert!(
        e.contains("the robot holds 2 episodes and")
            && e.contains("nothing was taught")
            && e.contains("--reset to start it over"),
        "{e}"
    );
    // Every difference at once, by the flags that set them.
    let e = fails_with(
        &pendant_run(
            &link,
            "path-cost",
            "2",
            &[
                "--world",
                "builtin:2",
                "--gamma",
                "0.5",
                "--max-steps",
                "50",
            ],
        ),
        "--world builtin:1 (this run: builtin:2); --gamma 0.9 (this run: 0.5); --max-steps 100 \
         (this run: 50)",
    );
    assert!(!e.contains("--beta"), "{e}");
    fails_with(
        &pendant_run(&link, "path-cost", "2", &["--buffer", "500"]),
        "--buffer 16384 (this run: 500)",
    );
    // Two teachers told apart, where the robot was taught by one.
    fails_with(
        &pendant_run(
            &link,
            "disagree:orange/blue+yellow:mix:action=0.5,path-cost=0.5",
            "2",
            &[],
        ),
        "a --teacher of 1 teachers told apart (this run's has 2)",
    );
    assert_eq!(
        std::fs::read(&flash.0).unwrap(),
        held,
        "the refused runs changed nothing the robot saves"
    );
    // The robot still holds its 2 episodes: the same run goes on from them.
    let o = common::host_sim(&pendant_run(&link, "path-cost", "1", &["--json"]));
    let said = common::stderr(&o);
    assert!(o.status.success(), "{said}");
    assert!(said.contains("the robot holds 2 episodes and"), "{said}");
    assert!(
        said.contains("--seed 0 draws this run's start cells"),
        "{said}"
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(numbers(&v), [3]);
}

/// Two robots on one flash file: the second is refused with a clear line (with
/// --flash-reset too, which must not erase the first one's file), until the first is gone,
/// even by kill -9 (the OS releases its lock).
#[test]
fn two_robots_cannot_share_a_flash_file() {
    let flash = Temp::new("shared-flash", None);
    let mut first = robot_with(&["--flash", flash.arg()]);
    let link = format!("tcp:127.0.0.1:{}", first.port);
    succeeds(&pendant_run(&link, "action", "1", &[]));
    let held = std::fs::read(&flash.0).unwrap();
    for extra in [&[][..], &["--flash-reset"][..]] {
        let mut args = vec![
            "robot",
            "--link",
            "listen:127.0.0.1:0",
            "--flash",
            flash.arg(),
        ];
        args.extend(extra);
        let e = fails_with(&args, "is in use by another robot");
        assert!(e.contains("give this one its own --flash file"), "{e}");
        assert_eq!(
            std::fs::read(&flash.0).unwrap(),
            held,
            "{extra:?}: untouched"
        );
    }
    // SIGKILL: no exit handler runs.
    first.child.kill().unwrap();
    first.child.wait().unwrap();
    let again = robot_with(&["--flash", flash.arg()]);
    assert!(
        again.said[0].starts_with("restored snapshot ") && again.said[0].contains(": 1 episodes,"),
        "{:?}",
        again.said
    );
}

/// A pendant that comes while the robot teaches another is told so at once (with a key, or
/// without one, by a robot with a key too); once the first is gone, it is served.
#[test]
fn a_busy_robot_says_so_at_once() {
    let key = Temp::new("busy-key", Some(KEY));
    let flash = Temp::new("busy-flash", None);
    for keyed in [false, true] {
        let robot = if keyed {
            robot_with(&["--flash", flash.arg(), "--key-file", key.arg()])
        } else {
            robot_with(&[])
        };
        let link = format!("tcp:127.0.0.1:{}", robot.port);
        let mut first = pendant_to(robot.port);
        if keyed {
            first = first.with_key(tutelage_core::wire::auth::Key::from_hex(KEY.trim()).unwrap());
        }
        first.hello().unwrap();
        let mut tries: Vec<Vec<&str>> = vec![pendant_run(&link, "action", "1", &[])];
        if keyed {
            tries = vec![
                pendant_run(&link, "action", "1", &["--key-file", key.arg()]),
                pendant_run(&link, "action", "1", &[]),
            ];
        }
        for args in &tries {
            let started = Instant::now();
            fails_with(args, "the robot is teaching another pendant");
            assert!(
                started.elapsed() < Duration::from_secs(5),
                "{:?}",
                started.elapsed()
            );
        }
        robot.hears("busy, teaching another pendant");
        // The first pendant was not disturbed.
        first.weights().unwrap();
        drop(first);
        robot.hears("the pendant left after");
        succeeds(&tries[0]);
    }
}

/// A client that connects and says nothing holds the robot only for the robot's
/// --idle-timeout (here 1 s): a pendant in that time is told the robot is busy, one after it is
/// served.
#[test]
fn a_silent_client_is_dropped() {
    let robot = robot_with(&["--idle-timeout", "1"]);
    let link = format!("tcp:127.0.0.1:{}", robot.port);
    let silent = TcpStream::connect(("127.0.0.1", robot.port)).unwrap();
    robot.hears("connected to");
    fails_with(
        &pendant_run(&link, "action", "1", &[]),
        "the robot is teaching another pendant",
    );
    let dropped = robot.hears("dropped the connection from");
    assert!(
        dropped.contains("it said nothing for 1 s (after 0 frames)"),
        "{dropped}"
    );
    succeeds(&pendant_run(&link, "action", "1", &[]));
    drop(silent);
}

/// A teacher that thinks for `nap` before its reply at `(episode, step)`.
struct Slow {
    inner: Box<dyn host_sim::teacher::Teach + Send>,
    at: (usize, usize),
    nap: Duration,
}

impl host_sim::teacher::Teach for Slow {
    fn reply(
        &mut self,
        view: &host_sim::teacher::View<'_>,
        rng: &mut rand_xorshift::XorShiftRng,
    ) -> Result<host_sim::teacher::Reply, host_sim::teacher::TeachError> {
        if (view.episode, view.step) == self.at {
            std::thread::sleep(self.nap);
        }
        self.inner.reply(view, rng)
    }
}

/// A pendant whose teacher thinks longer than the robot waits is dropped in the middle of an
/// episode; it reconnects, finds the robot (which did not restart) still in its episode, and
/// goes on without re-teaching anything: the run is the one of a learner in this process.
#[test]
fn a_pendant_dropped_mid_episode_goes_on_where_it_was() {
    let listener = host_sim::link::Listener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let robot = std::thread::spawn(move || {
        let mut session = Box::new(HostSession::new(
            tutelage_core::Grid::builtin(1).unwrap(),
            tutelage_core::Hyper::default(),
            0,
        ));
        let patience = host_sim::robot::Patience::idle(Duration::from_millis(300));
        let mut said = Vec::new();
        host_sim::robot::serve_listener(
            listener,
            &mut session,
            &mut tutelage_core::Volatile,
            None,
            patience,
            |l| said.push(l.to_string()),
        )
        .unwrap();
        said
    });
    let opts = action_run(2, 7);
    let slow = |opts: &RunOptions| Slow {
        inner: action_teacher(opts),
        at: (0, 2),
        nap: Duration::from_millis(900),
    };
    let log = Arc::new(Mutex::new(Vec::new()));
    let logged = Arc::clone(&log);
    let (agent, _) = RemoteAgent::connect(pendant_to(port), &opts, Start::Reset).unwrap();
    let mut agent = agent
        .with_reconnect(host_sim::pendant::Reconnect {
            open: Box::new(move || Ok(pendant_to(port))),
            within: Duration::from_secs(10),
        })
        .with_log(move |l| logged.lock().unwrap().push(l.to_string()));
    let got = run::run_with(&opts, &mut agent, &mut slow(&opts), |_, _| {}).unwrap();
    assert_eq!(agent.reconnections, 1);
    agent.robot().shutdown().unwrap();
    let said = robot.join().unwrap();
    assert!(
        said.iter()
            .any(|l| l.contains("it said nothing for 300 ms")),
        "{said:?}"
    );
    let log = log.lock().unwrap();
    assert!(
        log.iter()
            .any(|l| l.starts_with("lost the robot in episode 1, after 2 steps")),
        "{log:?}"
    );
    assert!(
        log.iter()
            .any(|l| l.contains("still in episode 1 where this pendant left it")),
        "{log:?}"
    );
    let mut local = LocalAgent::new(&opts).unwrap();
    let want = run::run_with(&opts, &mut local, &mut *action_teacher(&opts), |_, _| {}).unwrap();
    assert_eq!(got, want);
}

/// A robot whose newest snapshot is damaged falls back to the one before and says so: which
/// snapshot was damaged, and what it held that is lost.
#[test]
fn a_damaged_newest_snapshot_is_said_with_what_was_lost() {
    let flash = Temp::new("damaged-newest", None);
    let robot = robot_with(&["--flash", flash.arg()]);
    let link = format!("tcp:127.0.0.1:{}", robot.port);
    succeeds(&pendant_run(&link, "action", "3", &[]));
    drop(robot);
    let mut image = std::fs::read(&flash.0).unwrap();
    let slot = host_sim::robot::SLOT;
    let generation = |at: usize| u32::from_le_bytes(image[at + 4..at + 8].try_into().unwrap());
    let newest = if generation(slot) > generation(0) {
        slot
    } else {
        0
    };
    let g = generation(newest);
    // A byte near the end of its record: the CRC fails, the header still reads.
    let len = 16 + u32::from_le_bytes(image[newest + 8..newest + 12].try_into().unwrap()) as usize;
    image[newest + len - 6] ^= 0x10;
    std::fs::write(&flash.0, &image).unwrap();
    let again = robot_with(&["--flash", flash.arg()]);
    assert!(
        again.said[0].starts_with(&format!("restored snapshot {} ", g - 1)),
        "{:?}",
        again.said
    );
    let damage = &again.said[1];
    assert!(
        damage.contains(&format!(
            "the newest snapshot in {}, {g} by its header, is damaged",
            flash.arg()
        )) && damage.contains(&format!("restored the one before it, {}", g - 1))
            && damage.contains("it says it held 3 episodes and"),
        "{damage}"
    );
}
