//! The firmware under QEMU against the same session run on the host: identical messages must
//! give identical answers, bit for bit.
//!
//! Needs `qemu-system-arm` and the release firmware (`./run-tests` builds it). Without them the
//! tests fail, unless `TUTELAGE_SKIP_QEMU=1` is set, which skips them with a message.

use host_sim::link;
use host_sim::remote::{Next, RemoteRobot};
use std::net::TcpListener;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::Duration;
use tutelage_core::learn::Hyper;
use tutelage_core::session::Session;
use tutelage_core::wire::{FromRobot, ToRobot, VERSION, WireFeedback};
use tutelage_core::world::Grid;

/// The firmware binary, or `None` if QEMU tests are explicitly skipped.
fn firmware() -> Option<PathBuf> {
    if std::env::var_os("TUTELAGE_SKIP_QEMU").is_some() {
        eprintln!("TUTELAGE_SKIP_QEMU is set: skipping the QEMU firmware test");
        return None;
    }
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../firmware-example/target/thumbv7em-none-eabihf/release/firmware-example");
    assert!(
        path.exists(),
        "{} is missing: build it with `cargo build --release` in firmware-example/ \
         (./run-tests does), or set TUTELAGE_SKIP_QEMU=1",
        path.display()
    );
    Some(path)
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

fn qemu(binary: &PathBuf) -> Qemu {
    let port = free_port();
    let child = Command::new("qemu-system-arm")
        .args(["-cpu", "cortex-m4", "-machine", "mps2-an386", "-nographic"])
        .args([
            "-monitor",
            "none",
            "-semihosting-config",
            "enable=on,target=native",
        ])
        .arg("-serial")
        .arg(format!("tcp:127.0.0.1:{port},server=on,wait=on"))
        .arg("-kernel")
        .arg(binary)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("qemu-system-arm runs (apt-get install qemu-system-arm)");
    Qemu { child, port }
}

#[test]
fn firmware_and_host_session_agree_bit_for_bit() {
    let Some(binary) = firmware() else { return };
    let vm = qemu(&binary);
    let link = link::open(&format!("tcp:127.0.0.1:{}", vm.port), 0).unwrap();
    let mut robot = RemoteRobot::new(link, Duration::from_secs(60), 0);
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
            buffered: 0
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
        host_next = host.handle(&ToRobot::Feedback { seq, feedback: fb });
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
