//! The firmware under QEMU against the same session run on the host: identical messages must
//! give identical answers, bit for bit.
//!
//! Needs `qemu-system-arm` and the release firmware (`./run-tests` builds it). Without them the
//! tests fail, unless they are built with `TUTELAGE_SKIP_QEMU=1` set, which marks every one of
//! them ignored (`tests/build.rs`), so that a skipped run says so in its count.

use host_sim::faults::{Faults, FaultyLink};
use host_sim::link::{self, Link};
use host_sim::pendant::{Next, PendantError, RemoteAgent, RobotLink, Start};
use host_sim::run::{self, RunOptions};
use host_sim::teacher::{SimTeacher, Teach, TeacherSpec};
use std::io::{self, Read, Write};
use std::net::TcpListener;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tutelage_core::wire::{FromRobot, ToRobot, VERSION, WireFeedback};
use tutelage_core::{Grid, Hyper, Session};

/// The firmware binary.
fn firmware() -> PathBuf {
    firmware_in("target", "cargo build --release")
}

/// The firmware for a 64 KiB-flash, 20 KiB-RAM part (feature `small`).
fn firmware_small() -> PathBuf {
    firmware_in(
        "target/small",
        "cargo build --release --features small --target-dir target/small",
    )
}

/// The test key the authenticated firmware is built with (./run-tests builds it so); never
/// the key of a real robot.
const TEST_KEY: &str = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f";

/// The firmware built with the feature `auth` and [`TEST_KEY`].
fn firmware_auth() -> PathBuf {
    firmware_in(
        "target/auth",
        "TUTELAGE_PAIRING_KEY=000102..1f cargo build --release --features auth \
         --target-dir target/auth",
    )
}

fn firmware_in(target: &str, build: &str) -> PathBuf {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../firmware-example")
        .join(target)
        .join("thumbv7em-none-eabihf/release/firmware-example");
    assert!(
        path.exists(),
        "{} is missing: build it with `{build}` in firmware-example/ (./run-tests does), or \
         set TUTELAGE_SKIP_QEMU=1",
        path.display()
    );
    path
}

/// QEMU running the firmware with UART0 on a TCP port; killed on drop.
pub struct Qemu {
    child: Child,
    /// The TCP port of UART0.
    pub port: u16,
}

impl Drop for Qemu {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn qemu_command(binary: &PathBuf) -> Command {
    let mut c = Command::new("qemu-system-arm");
    c.args(["-cpu", "cortex-m4", "-machine", "mps2-an386", "-nographic"])
        .args([
            "-monitor",
            "none",
            "-semihosting-config",
            "enable=on,target=native",
        ])
        .arg("-kernel")
        .arg(binary)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        // QEMU writes the firmware's semihosting console to its standard error.
        .stderr(Stdio::piped());
    c
}

/// A fresh file for the firmware's snapshot flash, removed on drop.
struct Flash(PathBuf);

impl Flash {
    fn new(name: &str) -> Self {
        let path =
            std::env::temp_dir().join(format!("tutelage-flash-{}-{name}", std::process::id()));
        let _ = std::fs::remove_file(&path);
        Flash(path)
    }
}

impl Drop for Flash {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// QEMU with UART0 on a fresh TCP port and the snapshot flash in `flash`.
fn qemu(binary: &PathBuf, flash: &Flash) -> Qemu {
    qemu_on(binary, &flash.0)
}

/// [`qemu`] with the flash file at `flash`.
fn qemu_on(binary: &PathBuf, flash: &std::path::Path) -> Qemu {
    let port = free_port();
    let child = qemu_command(binary)
        .arg("-serial")
        .arg(format!("tcp:127.0.0.1:{port},server=on,wait=on"))
        .arg("-append")
        .arg(format!("flash={}", flash.display()))
        .spawn()
        .expect("qemu-system-arm runs (apt-get install qemu-system-arm)");
    Qemu { child, port }
}

fn connect(vm: &Qemu, timeout: Duration, retries: u32) -> RobotLink {
    let link = link::open(&link::LinkSpec::Tcp(format!("127.0.0.1:{}", vm.port)), 0).unwrap();
    RobotLink::new(link, timeout, retries)
}

impl Qemu {
    /// Waits for the firmware to exit; returns its exit code and what it printed.
    fn finish(mut self) -> (Option<i32>, String) {
        let status = self.child.wait().unwrap();
        let mut out = String::new();
        if let Some(mut s) = self.child.stderr.take() {
            s.read_to_string(&mut out).unwrap();
        }
        (status.code(), out)
    }
}

/// `label N` from the firmware's output.
fn printed(out: &str, label: &str) -> u64 {
    out.lines()
        .find_map(|l| l.strip_prefix(label)?.trim().parse().ok())
        .unwrap_or_else(|| panic!("no {label:?} in the firmware's output:\n{out}"))
}

/// Checks `actual` against memory-budget.md's `key`, within `tolerance` (a fraction).
fn budget(key: &str, actual: u64, tolerance: f64) {
    let doc = memory_budget::measured();
    let Some(&stated) = doc.get(key) else {
        panic!("memory-budget.md lacks `{key} = {actual}`");
    };
    let off = (actual as f64 - stated as f64).abs() / stated.max(1) as f64;
    assert!(
        off <= tolerance,
        "memory-budget.md says {key} = {stated}, measured {actual}: update it"
    );
}

#[path = "memory_budget.rs"]
#[allow(dead_code)]
mod memory_budget;

#[test]
#[cfg_attr(skip_qemu, ignore = "TUTELAGE_SKIP_QEMU is set")]
fn firmware_and_host_session_agree_bit_for_bit() {
    let binary = firmware();
    let flash = Flash::new("agree");
    let vm = qemu(&binary, &flash);
    // Retries: the wait adapts to the round trips measured (quick commands), and a loaded
    // machine can slow QEMU's first score past it; a repeated feedback is answered, not
    // applied again, so retrying changes no bit.
    let mut robot = connect(&vm, Duration::from_secs(60), 3);
    let mut host: Box<Session<64, 1024>> =
        Box::new(Session::new(Grid::builtin(1).unwrap(), Hyper::default(), 0));

    let hello = robot.hello().unwrap();
    assert_eq!(
        hello,
        FromRobot::Hello {
            version: VERSION,
            max_cells: 64,
            buffer_capacity: 1024,
            episodes: 0,
            buffered: 0,
            instruction_nll: 0.0,
        }
    );
    host.handle(&ToRobot::Hello { version: VERSION });
    robot.reset(5).unwrap();
    host.handle(&ToRobot::Reset { seed: 5 });

    let mut next = robot.start_episode(40).unwrap();
    let mut host_next = host.handle(&ToRobot::StartEpisode { start: 40 });
    let feedbacks = [
        WireFeedback::Instruction(1),
        WireFeedback::Score(2.0),
        WireFeedback::Instruction(0),
        WireFeedback::Score(-1.0),
        WireFeedback::Nothing,
        WireFeedback::Instruction(1),
    ];
    for fb in feedbacks {
        let Next::Proposal { seq, state, action } = next else {
            break;
        };
        assert_eq!(
            host_next.last(),
            Some(&FromRobot::Proposal {
                seq,
                state: state as u16,
                action: action as u8
            })
        );
        let (w, n) = robot.feedback(seq, fb).unwrap();
        host_next = host.handle(&ToRobot::Feedback {
            seq,
            feedback: fb,
            teacher: 0,
        });
        assert_eq!(
            host_next[0],
            FromRobot::Ack { seq, weights: w },
            "weights differ after feedback {fb:?}"
        );
        assert_eq!(
            w.map(f32::to_bits),
            host.learner().weights().map(f32::to_bits)
        );
        next = n;
    }
    assert_ne!(robot.weights().unwrap(), [0.0; 5]);
    robot.shutdown().unwrap();
}

/// A build of the firmware, and the run it is taught.
#[derive(Clone, Copy)]
struct Build {
    binary: fn() -> PathBuf,
    /// Its instruction capacity (`BUFFER` in firmware-example/src/main.rs), the run's buffer.
    buffer: usize,
    /// The run's seed and episodes.
    seed: u64,
    episodes: usize,
    /// The prefix of its figures in memory-budget.md.
    budget: &'static str,
}

/// The default build, taught a run of a seed whose mixed 70/30 run escapes its first stuck
/// episodes quickly (86 instructions in 20 episodes), so the tests take seconds, not minutes,
/// under QEMU.
const FULL: Build = Build {
    binary: firmware,
    buffer: 1024,
    seed: 6,
    episodes: 20,
    budget: "firmware",
};

/// The build for a small part (feature `small`), taught a run that overflows its buffer: 288
/// instructions in 4 episodes, so `train --buffer 256` and the firmware both forget the oldest
/// 32.
const SMALL: Build = Build {
    binary: firmware_small,
    buffer: 256,
    seed: 1,
    episodes: 4,
    budget: "firmware_small",
};

fn mixed_run() -> (RunOptions, SimTeacher) {
    let opts = firmware_run(FULL);
    let spec: TeacherSpec = "mix:action=0.7,path-cost=0.3".parse().unwrap();
    let teacher = SimTeacher::new(&opts.grid, spec, 0.0, false).unwrap();
    (opts, teacher)
}

/// The run `build` is taught: world 1, the build's buffer, seed and episodes.
fn firmware_run(build: Build) -> RunOptions {
    let grid = host_sim::world_spec::load_world("builtin:1").unwrap();
    let mut opts = RunOptions::paper(grid);
    opts.episodes = build.episodes;
    opts.seed = build.seed;
    opts.buffer = build.buffer;
    opts
}

/// The run of `build` with the teacher `spec` (any simulated one, several teachers too).
fn run_of(build: Build, spec: &str) -> (RunOptions, Box<dyn Teach + Send>) {
    let opts = firmware_run(build);
    let teacher = host_sim::teacher::simulated(&opts.grid, spec.parse().unwrap(), 0.0, false);
    (opts, teacher.unwrap())
}

/// A link that sends `garbage` once, just before the `nth` frame it writes.
struct Garbler {
    inner: Box<dyn Link>,
    frames: usize,
    nth: usize,
    garbage: Vec<u8>,
}

impl Read for Garbler {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        self.inner.read(buf)
    }
}

impl Write for Garbler {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if self.frames == self.nth {
            let g = std::mem::take(&mut self.garbage);
            self.inner.write_all(&g)?;
        }
        self.frames += buf.iter().filter(|&&b| b == 0).count();
        self.inner.write_all(buf)?;
        Ok(buf.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

impl Link for Garbler {
    fn set_timeout(&mut self, t: Option<Duration>) -> io::Result<()> {
        self.inner.set_timeout(t)
    }
}

/// What stands between the pendant and the firmware in [`teach_firmware`].
enum Between {
    Nothing,
    /// Nothing, and two teachers with different norms instead of the mixed one.
    TwoTeachers,
    /// Garbage once, mid-session.
    Garbage(Vec<u8>),
    /// A faulty link.
    Faults(Faults),
}

/// Teaches `build` the mixed run and checks it learns what `train` (with the build's buffer)
/// learns; returns the pendant's client (its error and retransmission counts).
fn teach_firmware(build: Build, between: Between) -> RobotLink {
    let binary = (build.binary)();
    let spec = match between {
        Between::TwoTeachers => "disagree:orange/blue+yellow:mix:action=0.5,path-cost=0.5",
        _ => "mix:action=0.7,path-cost=0.3",
    };
    let two = matches!(between, Between::TwoTeachers);
    let (opts, mut teacher) = run_of(build, spec);
    let expected = run::run(&opts, &mut *teacher, |_| {}).unwrap();

    let flash = Flash::new(match between {
        Between::Nothing => build.budget,
        Between::TwoTeachers => "teachers",
        Between::Garbage(_) => "garbage",
        Between::Faults(_) => "faults",
    });
    let vm = qemu(&binary, &flash);
    let mut link = link::open(&link::LinkSpec::Tcp(format!("127.0.0.1:{}", vm.port)), 0).unwrap();
    // A lost frame costs one timeout; an instruction update takes a fraction of a second
    // under QEMU, so a shorter timeout would only add harmless repeated answers.
    let (timeout, retries) = match between {
        Between::Nothing | Between::TwoTeachers => (Duration::from_secs(60), 3),
        Between::Garbage(garbage) => {
            link = Box::new(Garbler {
                inner: link,
                frames: 0,
                nth: 60,
                garbage,
            });
            (Duration::from_secs(60), 3)
        }
        Between::Faults(faults) => {
            link = Box::new(FaultyLink::new(link, faults));
            (Duration::from_millis(500), 50)
        }
    };
    let robot = RobotLink::new(link, timeout, retries);
    let mut agent = RemoteAgent::connect(robot, &opts, Start::Reset).unwrap().0;
    let (_, mut teacher) = run_of(build, spec);
    let got = run::run_with(&opts, &mut agent, &mut *teacher, |_, _| {}).unwrap();
    let last = got.episodes.last().unwrap();
    let want = expected.episodes.last().unwrap();
    assert_eq!(
        last.weights.iter().map(|w| w.to_bits()).collect::<Vec<_>>(),
        want.weights.iter().map(|w| w.to_bits()).collect::<Vec<_>>(),
        "final weights: firmware {:?}, host {:?}",
        last.weights,
        want.weights
    );
    assert_eq!(got, expected, "every episode's record is the same");
    if two {
        assert!(
            last.fits.len() == 2 && last.fits[0] != last.fits[1],
            "{:?}",
            last.fits
        );
    }
    assert_eq!(
        (last.goal_success, last.violations),
        (want.goal_success, want.violations)
    );
    agent.robot().shutdown().unwrap();
    let (code, out) = vm.finish();
    assert_eq!(code, Some(0), "the firmware exits 0 after Shutdown:\n{out}");
    // A whole teaching run (instructions, scores, episode ends): the serving stack's peak;
    // with two teachers, each feedback also updates a fit.
    let key = format!(
        "{}.stack_peak{}",
        build.budget,
        if two { "_two_teachers" } else { "" }
    );
    let peak = printed(&out, "stack peak bytes:");
    budget(&key, peak, 0.10);
    if build.budget == SMALL.budget {
        // The part's RAM budget holds with the stack this run measured.
        let section = sections(&binary);
        let ram = section(".data") + section(".bss") + peak;
        assert!(ram <= SMALL_RAM, "RAM {ram} bytes, over {SMALL_RAM}");
    }
    agent.into_robot()
}

/// What the small build may take of a 64 KiB-flash, 20 KiB-RAM part: 48 KiB of flash (the
/// rest holds the two 4 KiB snapshot sectors, with room to spare), 16 KiB of RAM.
const SMALL_FLASH: u64 = 48 * 1024;
/// See [`SMALL_FLASH`].
const SMALL_RAM: u64 = 16 * 1024;

/// The section sizes of `binary` (`arm-none-eabi-size -A`): name -> bytes, 0 if absent.
fn sections(binary: &PathBuf) -> impl Fn(&str) -> u64 {
    let size = Command::new("arm-none-eabi-size")
        .arg("-A")
        .arg(binary)
        .output()
        .expect("arm-none-eabi-size runs (apt-get install binutils-arm-none-eabi)");
    let table = String::from_utf8(size.stdout).unwrap();
    move |name: &str| {
        table
            .lines()
            .find_map(|l| {
                let mut f = l.split_whitespace();
                (f.next() == Some(name)).then(|| f.next()?.parse().ok())?
            })
            .unwrap_or(0)
    }
}

#[test]
#[cfg_attr(skip_qemu, ignore = "TUTELAGE_SKIP_QEMU is set")]
fn firmware_sections_and_work_match_the_budget() {
    let binary = firmware();
    let section = sections(&binary);
    budget("firmware.text", section(".text"), 0.05);
    budget(
        "firmware_auth.text",
        sections(&firmware_auth())(".text"),
        0.05,
    );
    budget("firmware.data", section(".data"), 0.02);
    // Exact, as the type sizes are: the robot and the scratch are all of `.bss` but a few
    // words, so any change in them shows here.
    budget("firmware.bss", section(".bss"), 0.0);
    budget("firmware_auth.bss", sections(&firmware_auth())(".bss"), 0.0);

    let out = qemu_command(&binary)
        .args(["-icount", "shift=0", "-serial", "null", "-append", "bench"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    let out = String::from_utf8(out.stderr).unwrap();
    for (label, key) in [
        ("solve_instructions:", "m4.solve"),
        ("solve_grad_instructions:", "m4.solve_grad"),
        ("instruction_update_instructions:", "m4.instruction_update"),
        ("evaluative_update_instructions:", "m4.evaluative_update"),
    ] {
        budget(key, printed(&out, label), 0.02);
    }
}

/// The small build's sections, and its flash within the part's budget (its RAM with the
/// measured stack is checked by `the_small_firmware_learns_what_train_learns_with_its_buffer`).
#[test]
#[cfg_attr(skip_qemu, ignore = "TUTELAGE_SKIP_QEMU is set")]
fn the_small_firmware_fits_a_small_part() {
    let binary = firmware_small();
    let section = sections(&binary);
    budget("firmware_small.text", section(".text"), 0.05);
    budget("firmware_small.rodata", section(".rodata"), 0.10);
    budget("firmware_small.data", section(".data"), 0.02);
    budget("firmware_small.bss", section(".bss"), 0.0);
    budget("firmware_small.vector_table", section(".vector_table"), 0.0);
    let flash = section(".vector_table") + section(".text") + section(".rodata") + section(".data");
    assert!(
        flash <= SMALL_FLASH,
        "flash {flash} bytes, over {SMALL_FLASH}"
    );
}

#[test]
#[cfg_attr(skip_qemu, ignore = "TUTELAGE_SKIP_QEMU is set")]
fn the_pendant_teaches_the_firmware_what_train_learns() {
    let robot = teach_firmware(FULL, Between::Nothing);
    // A clean link garbles nothing. (Retransmissions may happen: the pendant's wait adapts to
    // the measured round trip, and a slow instruction update on a busy host can outlast it;
    // the robot answers a repeat with the same answers, and the pendant counts the answers to
    // the earlier copies as late, not as lost frames.)
    assert_eq!(
        robot.garbled, 0,
        "{} retransmissions ({} for late answers)",
        robot.retransmissions, robot.late
    );
    assert!(robot.late <= robot.retransmissions);
}

/// The small build (`Session<50, 256>`, one teacher) learns what `train --buffer 256` learns,
/// bit for bit, over the same run as the full build.
#[test]
#[cfg_attr(skip_qemu, ignore = "TUTELAGE_SKIP_QEMU is set")]
fn the_small_firmware_learns_what_train_learns_with_its_buffer() {
    let (opts, mut teacher) = run_of(SMALL, "mix:action=0.7,path-cost=0.3");
    let run = run::run(&opts, &mut *teacher, |_| {}).unwrap();
    let taught: usize = run.episodes.iter().map(|e| e.instructions).sum();
    assert!(
        taught > SMALL.buffer,
        "the run must overflow the buffer: {taught}"
    );
    let robot = teach_firmware(SMALL, Between::Nothing);
    assert_eq!(
        robot.garbled, 0,
        "{} retransmissions",
        robot.retransmissions
    );
}

/// The small build tells no teachers apart (the core's `one-teacher`): it says so in its
/// handshake's capacities, refuses a second teacher, and its one teacher's fit is the joint
/// weights.
#[test]
#[cfg_attr(skip_qemu, ignore = "TUTELAGE_SKIP_QEMU is set")]
fn the_small_firmware_has_one_teacher() {
    let flash = Flash::new("small-one");
    let vm = qemu(&firmware_small(), &flash);
    let mut robot = connect(&vm, Duration::from_secs(60), 3);
    let Ok(FromRobot::Hello {
        max_cells,
        buffer_capacity,
        ..
    }) = robot.hello()
    else {
        panic!("no handshake")
    };
    assert_eq!((max_cells, buffer_capacity), (50, SMALL.buffer as u32));
    let mut hyper = robot.hyper().unwrap();
    assert_eq!(hyper.teachers, 1);
    hyper.teachers = 2;
    let e = robot.set_hyper(hyper).unwrap_err();
    assert!(
        matches!(
            e,
            PendantError::Refused {
                code: tutelage_core::wire::ErrorCode::BadHyper,
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(robot.hyper().unwrap().teachers, 1);
    assert_eq!(robot.fit(0).unwrap(), (1, robot.weights().unwrap()));
    robot.shutdown().unwrap();
    let (code, out) = vm.finish();
    assert_eq!(code, Some(0), "{out}");
}

/// Two teachers with different norms: the firmware keeps a fit per teacher from the teacher
/// id of each feedback, and its fits (read back with `GetFit` after every episode) are
/// `train`'s, bit for bit (teach_firmware compares every episode's record, fits included).
#[test]
#[cfg_attr(skip_qemu, ignore = "TUTELAGE_SKIP_QEMU is set")]
fn two_teachers_get_the_same_fits_on_the_firmware() {
    let robot = teach_firmware(FULL, Between::TwoTeachers);
    assert_eq!(
        robot.garbled, 0,
        "{} retransmissions",
        robot.retransmissions
    );
}

#[test]
#[cfg_attr(skip_qemu, ignore = "TUTELAGE_SKIP_QEMU is set")]
fn a_faulty_link_to_the_firmware_changes_nothing() {
    let faults: Faults = "drop=0.05,corrupt=0.05,dup=0.05,seed=11".parse().unwrap();
    let robot = teach_firmware(FULL, Between::Faults(faults));
    // The faults did happen and were recovered from (teach_firmware checked every record).
    assert!(robot.retransmissions > 10, "{}", robot.retransmissions);
    assert!(robot.errors > 0);
}

#[test]
#[cfg_attr(skip_qemu, ignore = "TUTELAGE_SKIP_QEMU is set")]
fn garbage_mid_session_is_answered_and_changes_nothing() {
    // Random bytes, a frame with a bad CRC, an unknown tag, an oversize frame.
    let mut garbage: Vec<u8> = (0..97u32).map(|i| (i * 37 % 251) as u8 + 1).collect();
    garbage.extend_from_slice(&[0, 0x06, 0x07, 0x2e, 0x7a, 0x66, 0x4d, 0]);
    garbage.extend_from_slice(&[0x06, 0x09, 0x11, 0x22, 0x33, 0x44, 0]);
    garbage.extend(std::iter::repeat_n(0x55u8, 400));
    garbage.push(0);
    // Four garbage frames, four error answers.
    let robot = teach_firmware(FULL, Between::Garbage(garbage));
    assert_eq!(robot.garbled, 4);
}

/// The pendant's link to the firmware that kills QEMU (SIGKILL: no shutdown, no last save)
/// when the pendant sends its `left`-th frame: a power cut in the middle of the run.
struct PowerCut {
    inner: Box<dyn Link>,
    left: u64,
    vm: Arc<Mutex<Option<Qemu>>>,
}

impl Read for PowerCut {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        self.inner.read(buf)
    }
}

impl Write for PowerCut {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if buf.last() == Some(&0) {
            self.left = self.left.saturating_sub(1);
            if self.left == 0 {
                drop(self.vm.lock().unwrap().take());
            }
        }
        self.inner.write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

impl Link for PowerCut {
    fn set_timeout(&mut self, timeout: Option<Duration>) -> io::Result<()> {
        self.inner.set_timeout(timeout)
    }
}

/// QEMU dies in the middle of an episode, after several whole episodes; the pendant waits for
/// the robot to come back (here: it boots the firmware again on the same flash), checks that it
/// restored the last whole episode's snapshot, teaches the lost episode again, and the run
/// ends with exactly the records of an unbroken `train` run.
#[test]
#[cfg_attr(skip_qemu, ignore = "TUTELAGE_SKIP_QEMU is set")]
fn a_killed_firmware_resumes_from_its_last_snapshot() {
    use host_sim::pendant::Reconnect;
    let binary = firmware();
    let (opts, mut teacher) = mixed_run();
    let expected = run::run(&opts, &mut teacher, |_| {}).unwrap();

    let flash = Flash::new("restart");
    let vm = Arc::new(Mutex::new(Some(qemu(&binary, &flash))));
    let port = vm.lock().unwrap().as_ref().unwrap().port;
    let tcp = |port: u16| link::open(&link::LinkSpec::Tcp(format!("127.0.0.1:{port}")), 0);
    // The cut comes at the pendant's frame halfway through the run (one frame per step, one
    // per episode's start, a few to set the robot up): several whole episodes are in the flash
    // by then.
    let frames: usize = expected.episodes.iter().map(|e| e.steps + 1).sum();
    let cut = PowerCut {
        inner: tcp(port).unwrap(),
        left: frames as u64 / 2,
        vm: Arc::clone(&vm),
    };
    let robot = RobotLink::new(Box::new(cut), Duration::from_secs(60), 3);
    let (agent, _) = RemoteAgent::connect(robot, &opts, Start::Reset).unwrap();
    let (booted, binary_again, flash_path) = (Arc::clone(&vm), binary.clone(), flash.0.clone());
    let mut agent = agent.with_reconnect(Reconnect {
        open: Box::new(move || {
            let mut slot = booted.lock().unwrap();
            if slot.is_none() {
                *slot = Some(qemu_on(&binary_again, &flash_path));
            }
            let port = slot.as_ref().map(|vm| vm.port).unwrap_or(0);
            drop(slot);
            let link = tcp(port).map_err(host_sim::pendant::PendantError::Unreachable)?;
            Ok(RobotLink::new(link, Duration::from_secs(60), 3))
        }),
        within: Duration::from_secs(120),
    });
    let (_, mut teacher) = mixed_run();
    let got = run::run_with(&opts, &mut agent, &mut teacher, |_, _| {}).unwrap();
    assert_eq!(agent.reconnections, 1, "QEMU was cut off once");
    // Losing the running episode and carrying on learns exactly what an unbroken run learns.
    assert_eq!(got, expected);

    agent.robot().shutdown().unwrap();
    let vm = vm.lock().unwrap().take().expect("the second QEMU");
    let (code, out) = vm.finish();
    assert_eq!(code, Some(0), "{out}");
    // The second boot restored what the first had saved: whole episodes and their
    // instructions, at most as many as the run has.
    let episodes = printed(&out, "restored episodes:");
    assert!((1..opts.episodes as u64).contains(&episodes), "{out}");
    let buffered: usize = expected.episodes[..episodes as usize]
        .iter()
        .map(|e| e.instructions)
        .sum();
    assert_eq!(
        printed(&out, "restored buffered:"),
        buffered as u64,
        "{out}"
    );
}

#[test]
#[cfg_attr(skip_qemu, ignore = "TUTELAGE_SKIP_QEMU is set")]
fn an_authenticated_firmware_learns_from_its_pendant_only() {
    use tutelage_core::wire::auth::Key;
    let binary = firmware_auth();
    let key = || Key::from_hex(TEST_KEY).unwrap();
    let flash = Flash::new("auth");
    let vm = qemu(&binary, &flash);
    // Strangers first: a plain pendant and one with another key get no answer they can use.
    // Each is told so by the robot's first answer, so a long wait costs nothing when the
    // machine is quick, and a loaded one (QEMU just booted, HMAC emulated) gets its time.
    let mut plain = connect(&vm, Duration::from_secs(10), 1);
    let e = plain.hello().unwrap_err();
    assert!(matches!(e, PendantError::RobotNeedsKey), "{e}");
    drop(plain);
    let mut stranger = connect(&vm, Duration::from_secs(10), 1)
        .with_key(Key::new([0x5a; tutelage_core::wire::auth::KEY_LEN]));
    let e = stranger.hello().unwrap_err();
    assert!(matches!(e, PendantError::WrongKey), "{e}");
    assert!(stranger.rejected > 0);
    drop(stranger);

    let (opts, mut teacher) = mixed_run();
    let expected = run::run(&opts, &mut teacher, |_| {}).unwrap();
    let robot = connect(&vm, Duration::from_secs(60), 3).with_key(key());
    let mut agent = RemoteAgent::connect(robot, &opts, Start::Reset).unwrap().0;
    assert_eq!(agent.robot().session(), Some(1));
    let (_, mut teacher) = mixed_run();
    let got = run::run_with(&opts, &mut agent, &mut teacher, |_, _| {}).unwrap();
    assert_eq!(got, expected, "every episode's record is the same");
    let robot = agent.robot();
    assert_eq!((robot.garbled, robot.rejected), (0, 0));
    robot.shutdown().unwrap();
    let (code, out) = vm.finish();
    assert_eq!(code, Some(0), "{out}");
    budget(
        "firmware_auth.stack_peak",
        printed(&out, "stack peak bytes:"),
        0.10,
    );

    // Booted again: the session count came back from the flash, so the next session is new.
    let vm = qemu(&binary, &flash);
    let mut robot = connect(&vm, Duration::from_secs(60), 3).with_key(key());
    let Ok(FromRobot::Hello { episodes, .. }) = robot.hello() else {
        panic!("no handshake")
    };
    assert_eq!(episodes as usize, opts.episodes);
    assert_eq!(robot.session(), Some(2));
    robot.shutdown().unwrap();
    let (code, out) = vm.finish();
    assert_eq!(code, Some(0), "{out}");
}

/// The Cortex-M0 image (firmware-m0/, QEMU `microbit`).
fn firmware_m0() -> PathBuf {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../firmware-m0/target/thumbv6m-none-eabi/release/firmware-m0");
    assert!(
        path.exists(),
        "{} is missing: build it with `cargo build --release` in firmware-m0/ (./run-tests \
         does), or set TUTELAGE_SKIP_QEMU=1",
        path.display()
    );
    path
}

/// FNV-1a over the bits of `values`, continuing from `hash` (firmware-m0/src/main.rs's).
fn fnv(mut hash: u32, values: &[f32]) -> u32 {
    for v in values {
        for b in v.to_bits().to_le_bytes() {
            hash = (hash ^ u32::from(b)).wrapping_mul(0x0100_0193);
        }
    }
    hash
}

const FNV_START: u32 = 0x811C_9DC5;

/// The M0 (soft float, no FPU) computes the host's bits: the policy of every cell after a
/// solve of world 1, the weights after an instruction update and after an evaluative update
/// (the M4 bench's work); its instruction counts, sections and stack are memory-budget.md's.
#[test]
#[cfg_attr(skip_qemu, ignore = "TUTELAGE_SKIP_QEMU is set")]
fn the_m0_computes_the_hosts_bits_and_its_work_is_the_budgets() {
    use tutelage_core::{Action, Learner, Stream, StreamRng};
    let binary = firmware_m0();
    let out = Command::new("qemu-system-arm")
        .args(["-machine", "microbit", "-nographic", "-monitor", "none"])
        .args(["-semihosting-config", "enable=on,target=native"])
        .args(["-icount", "shift=0", "-kernel"])
        .arg(&binary)
        .stdin(Stdio::null())
        .output()
        .expect("qemu-system-arm runs (apt-get install qemu-system-arm)");
    assert_eq!(out.status.code(), Some(0));
    let out = String::from_utf8(out.stderr).unwrap() + &String::from_utf8(out.stdout).unwrap();

    // The image's learner: world 1, the paper's hyper-parameters, the learner's stream 0.
    let rng = || StreamRng::new(0, Stream::Learner);
    let mut learner: Box<Learner<50, 16, StreamRng>> =
        Box::new(Learner::new(Grid::builtin(1).unwrap(), Hyper::PAPER, rng()));
    learner.set_weights([0.1, -0.5, -0.4, -0.6, 0.9]).unwrap();
    let solved = (0..50).fold(FNV_START, |h, s| fnv(h, &learner.policy().pi(s).unwrap()));
    learner.reset(rng());
    learner.instruct(40, Action::Up).unwrap();
    let instructed = fnv(FNV_START, learner.weights());
    learner.score(41, Action::Right, 1.0).unwrap();
    let scored = fnv(FNV_START, learner.weights());
    assert_eq!(printed(&out, "solve_hash:"), u64::from(solved), "{out}");
    assert_eq!(
        printed(&out, "instruction_update_hash:"),
        u64::from(instructed)
    );
    assert_eq!(printed(&out, "evaluative_update_hash:"), u64::from(scored));

    // A tick is 62.5 instructions: the image's countdown of 10,000,000 says so.
    let calibration = printed(&out, "calibration_instructions:");
    assert!(calibration.abs_diff(10_000_000) <= 63, "{calibration}");
    for (label, key) in [
        ("solve_instructions:", "m0.solve"),
        ("instruction_update_instructions:", "m0.instruction_update"),
        ("evaluative_update_instructions:", "m0.evaluative_update"),
    ] {
        budget(key, printed(&out, label), 0.02);
    }
    budget(
        "firmware_m0.stack_peak",
        printed(&out, "stack peak bytes:"),
        0.10,
    );
    let section = sections(&binary);
    budget("firmware_m0.text", section(".text"), 0.05);
    budget("firmware_m0.bss", section(".bss"), 0.0);
}
