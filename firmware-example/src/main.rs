//! tutelage on a Cortex-M4F: the robot session of `tutelage-core`, taught over UART0 by a
//! pendant (`host-sim pendant --link tcp:127.0.0.1:4444 ...` when run under QEMU).
//!
//! All memory is static or on the stack; there is no heap. The panic handler calls a symbol
//! that does not exist, so with LTO the firmware links only if no panic path remains.
//!
//! The whole learning state is saved after every episode (and after every change between
//! episodes: handshake, reset, world, hyper-parameters) into two slots of the board's flash
//! (`tutelage_core::snapshot::Slots`), *before* the answer that reports it is sent; at boot the
//! newest valid snapshot is restored, so a power cut loses at most the running episode. Under
//! QEMU the flash is the host file `tutelage-flash.bin` in QEMU's working directory, or the one
//! named by `flash=PATH` on the command line (`-append flash=PATH`).
//!
//! Started with the command line `bench` (QEMU: `-append bench`), it measures the
//! instructions of the learner's work instead (see `bench.rs`).
//!
//! Built with the feature `auth`, it accepts only frames authenticated with the pairing key
//! compiled in from `TUTELAGE_PAIRING_KEY` (`tutelage_core::wire::auth`); its session count is
//! part of the snapshot, saved before any answer in a new session.
//!
//! Exit codes (semihosting): 0 after the pendant's `Shutdown`, 2 if the built-in world does not
//! fit, 3 if it could not be loaded, 4 if the compiled-in key is not one, 5 if a keyed
//! firmware has no flash (it could not keep its session numbers from repeating).

#![no_std]
#![no_main]

mod bench;
mod flash;
mod semihost;
mod stack;
mod uart;

use cortex_m_rt::entry;
use embedded_io::{Read, Write};
use flash::FileFlash;
use tutelage_core::learn::Hyper;
use tutelage_core::session::Session;
use tutelage_core::snapshot::{self, Autosave, Slots, SnapshotError};
use tutelage_core::wire::Decoder;
use tutelage_core::world::Grid;
use uart::CmsdkUart;

/// Most cells of a world this robot learns on (world 1 has 50).
pub const CELLS: usize = 64;
/// Instructions the robot remembers.
pub const BUFFER: usize = 1024;

/// The robot's session type.
pub type Robot = Session<CELLS, BUFFER>;

const UART0: usize = 0x4000_4000;

/// The longest frame body the robot receives, and the longest frame it sends.
#[cfg(not(feature = "auth"))]
const BODY: usize = tutelage_core::wire::MAX_BODY;
#[cfg(not(feature = "auth"))]
const FRAME: usize = tutelage_core::wire::MAX_FRAME;
#[cfg(feature = "auth")]
const BODY: usize = tutelage_core::wire::auth::MAX_SEALED_BODY;
#[cfg(feature = "auth")]
const FRAME: usize = tutelage_core::wire::auth::MAX_SEALED_FRAME;

/// The robot, built at compile time: no copy of it is ever made on the stack.
static mut ROBOT: Robot = Robot::new_unsolved(Hyper::PAPER, 0);

/// The largest snapshot record of a [`Robot`], in whole flash words.
const RECORD: usize = snapshot::max_record_len(CELLS, BUFFER).next_multiple_of(4);
const _: () = assert!(
    RECORD <= flash::SECTOR as usize,
    "a snapshot must fit its slot"
);

/// Scratch space for encoding and reading snapshots.
static mut SCRATCH: [u8; RECORD] = [0; RECORD];

/// Where the robot's snapshots live.
struct Store {
    autosave: Autosave<FileFlash>,
    scratch: &'static mut [u8; RECORD],
}

impl Store {
    /// Opens the flash at `path` and restores the newest snapshot into `robot`, if any.
    fn open(path: &[u8], robot: &mut Robot, scratch: &'static mut [u8; RECORD]) -> Option<Self> {
        let Ok(slots) = FileFlash::open(path)
            .and_then(|f| Slots::new(f, flash::SECTOR).map_err(|_| flash::FlashError::Io))
        else {
            semihost::print(b"snapshots off: the flash file cannot be opened\n");
            return None;
        };
        let (autosave, restored) = Autosave::restore(slots, robot, &mut scratch[..]);
        match restored {
            Ok(generation) => {
                print_number(b"snapshot restored, generation: ", generation);
                print_number(b"restored episodes: ", robot.episodes());
                print_number(
                    b"restored buffered: ",
                    robot.learner().buffer().len() as u32,
                );
            }
            Err(SnapshotError::NoSnapshot) => semihost::print(b"no snapshot: a new robot\n"),
            Err(e) => {
                semihost::print(b"snapshot not restored, starting anew: ");
                semihost::print(snapshot_error(e));
            }
        }
        Some(Store { autosave, scratch })
    }

    /// Saves `robot` if it changed since the last save and no episode is running; whether
    /// what the answers will report is in flash.
    fn save_if_changed(&mut self, robot: &Robot) -> bool {
        match self.autosave.after(robot, &mut self.scratch[..]) {
            Ok(_) => true,
            Err(e) => {
                semihost::print(b"snapshot not saved: ");
                semihost::print(snapshot_error(e));
                false
            }
        }
    }
}

fn snapshot_error(e: SnapshotError) -> &'static [u8] {
    match e {
        SnapshotError::TooSmall => b"too small\n",
        SnapshotError::NoSnapshot => b"none\n",
        SnapshotError::Corrupt => b"corrupt\n",
        SnapshotError::Format => b"another format\n",
        SnapshotError::Incompatible => b"does not fit this robot\n",
        SnapshotError::Flash => b"flash error\n",
    }
}

fn print_number(label: &[u8], value: u32) {
    let mut line = [0u8; 64];
    let n = semihost::format_number(label, value, &mut line);
    semihost::print(line.get(..n).unwrap_or(&[]));
}

#[entry]
fn main() -> ! {
    stack::paint();
    // SAFETY: UART0 of the mps2-an386 board, used by nothing else.
    let mut uart = unsafe { CmsdkUart::new(UART0, 16) };
    // SAFETY: the only reference to ROBOT, taken once; no interrupt handler touches it.
    let robot = unsafe { &mut *core::ptr::addr_of_mut!(ROBOT) };
    let Some(grid) = Grid::<CELLS>::builtin(1) else {
        semihost::exit(2)
    };
    if robot.load(grid).is_err() {
        semihost::exit(3)
    }
    #[cfg(feature = "auth")]
    match tutelage_core::wire::auth::Key::from_hex(env!("TUTELAGE_PAIRING_KEY")) {
        Ok(key) => robot.require_key(key),
        Err(_) => semihost::exit(4),
    }
    let mut args = [0u8; 256];
    let mut bench = false;
    let mut flash_path: &[u8] = b"tutelage-flash.bin";
    for word in semihost::arguments(&mut args) {
        if word == b"bench" {
            bench = true;
        } else if let Some(path) = word.strip_prefix(b"flash=") {
            flash_path = path;
        }
    }
    if bench {
        if let Some(p) = cortex_m::Peripherals::take() {
            bench::run(p.SYST, robot.learner_mut());
        }
    } else {
        // SAFETY: the only reference to SCRATCH, taken once.
        let scratch = unsafe { &mut *core::ptr::addr_of_mut!(SCRATCH) };
        let mut store = Store::open(flash_path, robot, scratch);
        if cfg!(feature = "auth") && store.is_none() {
            semihost::exit(5)
        }
        semihost::print(b"tutelage firmware: listening on UART0\n");
        serve(&mut uart, robot, store.as_mut());
    }
    print_number(b"stack peak bytes: ", stack::peak());
    semihost::exit(0)
}

/// Answers frames from `link` until the pendant shuts the session down, saving what changed
/// before answering.
fn serve<L: Read + Write>(link: &mut L, robot: &mut Robot, mut store: Option<&mut Store>) {
    let mut decoder = Decoder::<BODY>::new();
    let mut out = [0u8; FRAME];
    let mut byte = [0u8; 1];
    loop {
        if !matches!(link.read(&mut byte), Ok(1)) {
            continue;
        }
        let Some(frame) = decoder.feed(byte[0]) else {
            continue;
        };
        let replies = robot.handle_frame(frame);
        let durable = store
            .as_deref_mut()
            .is_none_or(|store| store.save_if_changed(robot));
        // A keyed robot never answers in a session whose number is not in flash: after a
        // restart it would open that number again, and recorded frames would be accepted.
        // Unkeyed, it goes on learning (and says so) rather than stop.
        if cfg!(feature = "auth") && !durable {
            continue;
        }
        for reply in replies {
            if let Ok(n) = robot.write_reply(&reply, &mut out) {
                let _ = link.write_all(out.get(..n).unwrap_or(&[]));
            }
        }
        if robot.is_shut_down() {
            return;
        }
    }
}

#[cfg(not(feature = "allow-panics"))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    unsafe extern "C" {
        /// Deliberately undefined: any panic path left in the firmware fails the link.
        fn tutelage_firmware_has_a_panic_path() -> !;
    }
    // SAFETY: never called in a firmware that links.
    unsafe { tutelage_firmware_has_a_panic_path() }
}

/// Only to find a panic path (see README.md): a panic handler that links.
#[cfg(feature = "allow-panics")]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    semihost::exit(101)
}
