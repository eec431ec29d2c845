//! tutelage on a Cortex-M4F: the robot session of `tutelage-core`, taught over UART0 by a
//! pendant (`host-sim pendant --link tcp:127.0.0.1:4444 ...` when run under QEMU).
//!
//! All memory is static or on the stack; there is no heap. The panic handler calls a symbol
//! that does not exist, so with LTO the firmware links only if no panic path remains.
//!
//! The serving loop is the core's (`tutelage_core::Server`); this file only wires the
//! board to it: the UART, the flash, where the session lives (`StaticSession`, in `.bss`).
//!
//! The whole learning state is saved after every episode (and after every change between
//! episodes: handshake, reset, world, hyper-parameters) into two slots of the board's flash
//! (`tutelage_core::Slots`), *before* the answer that reports it is sent; at boot the
//! newest valid snapshot is restored, so a power cut loses at most the running episode. A flash
//! that holds no valid snapshot and is not erased (damaged, or another robot's) is never
//! overwritten: the firmware refuses to serve (exit code 6); erase it (delete the file under
//! QEMU) to start a new robot. A save that fails stops the robot without answering (exit code
//! 7): it never reports learning that a power cut could take back. Under QEMU the flash is the
//! host file `tutelage-flash.bin` in QEMU's working directory, or the one named by
//! `flash=PATH` on the command line (`-append flash=PATH`).
//!
//! Started with the command line `bench` (QEMU: `-append bench`), it measures the
//! instructions of the learner's work instead (see `bench.rs`).
//!
//! Built with the feature `small`, it is the robot for a 64 KiB-flash, 20 KiB-RAM part: a
//! `Session<50, 256>` with one teacher, the core's table-less CRC, one interrupt vector and no
//! bench mode (`bench` only says so), laid out as that part (boards/mps2-an386-small/memory.x).
//!
//! Built with the feature `auth`, it accepts only frames authenticated with the pairing key
//! compiled in from `TUTELAGE_PAIRING_KEY` (`tutelage_core::wire::auth`); its session count is
//! part of the snapshot, saved before any answer in a new session.
//!
//! Exit codes (semihosting): 0 after the pendant's `Shutdown`, 2 if the built-in world does not
//! fit, 3 if the robot's or the scratch's `static` was already taken (never: `main` runs once),
//! 4 if the compiled-in key is not one, 5 if a keyed firmware has no flash (it could not keep
//! its session numbers from repeating), 6 if the flash holds something it cannot restore, 7 if
//! a save failed, 8 if an answer could not be framed.

#![no_std]
#![no_main]

#[cfg(not(feature = "small"))]
mod bench;
mod flash;
mod semihost;
mod stack;
mod uart;

use cortex_m_rt::entry;
use flash::FileFlash;
use static_cell::ConstStaticCell;
use tutelage_core::{
    Autosave, Grid, Hyper, Persist, Restored, ServeError, Server, Session, Slots, SnapshotError,
    StaticSession, Stopped, Volatile, max_record_len,
};
use uart::CmsdkUart;

/// Most cells of a world this robot learns on (world 1 has 50).
#[cfg(not(feature = "small"))]
pub const CELLS: usize = 64;
/// Most cells of a world this robot learns on: the built-in worlds' 50, since 14 more cells
/// cost 2,496 bytes of a 16 KiB RAM budget (memory-budget.md).
#[cfg(feature = "small")]
pub const CELLS: usize = 50;
/// Instructions the robot remembers.
#[cfg(not(feature = "small"))]
pub const BUFFER: usize = 1024;
/// Instructions the robot remembers: a quarter of the full build's, 3,072 bytes less RAM and
/// 2,304 less snapshot scratch.
#[cfg(feature = "small")]
pub const BUFFER: usize = 256;

/// The robot's session type.
pub type FirmwareSession = Session<CELLS, BUFFER>;

const UART0: usize = 0x4000_4000;

/// Room for the robot, all zeros: in `.bss`, so the flash carries no image of it, and it is
/// built in place at boot (never copied through the stack). A `ConstStaticCell`, not a `static
/// mut`: taking it once gives the one `&'static mut` with no `unsafe` here, and its flag is a
/// zero byte too.
static ROBOT: ConstStaticCell<StaticSession<CELLS, BUFFER>> =
    ConstStaticCell::new(StaticSession::new());

/// The largest snapshot record of the robot, in whole flash words.
const RECORD: usize = max_record_len(CELLS, BUFFER).next_multiple_of(4);
const _: () = assert!(
    RECORD <= flash::SECTOR as usize,
    "a snapshot must fit its slot"
);

/// Scratch space for encoding and reading snapshots (in `.bss` as [`ROBOT`]).
static SCRATCH: ConstStaticCell<[u8; RECORD]> = ConstStaticCell::new([0; RECORD]);

fn snapshot_error(e: SnapshotError) -> &'static [u8] {
    match e {
        SnapshotError::TooSmall => b"too small\n",
        SnapshotError::NotErased => {
            b"no valid snapshot and not erased: refusing to overwrite it (delete the file for a new robot)\n"
        }
        SnapshotError::Corrupt => b"corrupt\n",
        SnapshotError::Format => b"another format: refusing to overwrite it\n",
        SnapshotError::Incompatible => b"does not fit this robot: refusing to overwrite it\n",
        SnapshotError::Flash => b"flash error\n",
        _ => b"unknown error\n",
    }
}

// The small build keeps one copy of it rather than one per call (its flash).
#[cfg_attr(feature = "small", inline(never))]
fn print_number(label: &[u8], value: u32) {
    let mut line = [0u8; 64];
    let n = semihost::format_number(label, value, &mut line);
    semihost::print(line.get(..n).unwrap_or(&[]));
}

/// Opens the flash and restores the newest snapshot into `robot`; exits (code 6) if the flash
/// holds something it cannot restore. `None` if there is no flash file.
fn open_store(
    path: &[u8],
    robot: &mut FirmwareSession,
    scratch: &'static mut [u8; RECORD],
) -> Option<Autosave<FileFlash, &'static mut [u8]>> {
    let Ok(slots) = FileFlash::open(path)
        .and_then(|f| Slots::new(f, flash::SECTOR).map_err(|_| flash::FlashError::Io))
    else {
        semihost::print(b"snapshots off: the flash file cannot be opened\n");
        return None;
    };
    match Autosave::open(slots, &mut scratch[..], robot) {
        Ok((store, Restored::Snapshot { generation })) => {
            print_number(b"snapshot restored, generation: ", generation);
            print_number(b"restored episodes: ", robot.episodes());
            print_number(
                b"restored buffered: ",
                robot.learner().buffer().len() as u32,
            );
            Some(store)
        }
        Ok((store, Restored::Blank)) => {
            semihost::print(b"no snapshot: a new robot\n");
            Some(store)
        }
        Err(e) => {
            semihost::print(b"snapshot not restored: ");
            semihost::print(snapshot_error(e));
            semihost::exit(6)
        }
    }
}

#[entry]
fn main() -> ! {
    stack::paint();
    // SAFETY: UART0 of the mps2-an386 board, used by nothing else.
    let uart = unsafe { CmsdkUart::new(UART0, 16) };
    let Some(grid) = Grid::<CELLS>::builtin(1) else {
        semihost::exit(2)
    };
    // `main` runs once, so neither is taken yet (`take` would be a panic path).
    let (Some(cell), Some(scratch)) = (ROBOT.try_take(), SCRATCH.try_take()) else {
        semihost::exit(3)
    };
    let robot = cell.boot(grid, Hyper::PAPER, 0);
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
        #[cfg(not(feature = "small"))]
        if let Some(p) = cortex_m::Peripherals::take() {
            bench::run(p.SYST, robot.learner_for_benchmarks());
        }
        #[cfg(feature = "small")]
        semihost::print(b"no bench mode in the small build\n");
        print_number(b"stack peak bytes: ", stack::peak());
        semihost::exit(0)
    }
    let store = open_store(flash_path, robot, scratch);
    if cfg!(feature = "auth") && store.is_none() {
        semihost::exit(5)
    }
    semihost::print(b"tutelage firmware: listening on UART0\n");
    // One robot type for both cases (a second one would take its own stack frame).
    let (mut store, mut volatile) = (store, Volatile);
    let persist: &mut dyn Persist<CELLS, BUFFER> = match store.as_mut() {
        Some(store) => store,
        None => &mut volatile,
    };
    let served = Server::new(robot, uart, persist).serve();
    let code = match served {
        Ok(Stopped::Shutdown | Stopped::LinkClosed) => 0,
        Err(ServeError::Save(e)) => {
            semihost::print(b"snapshot not saved, stopping without answering: ");
            semihost::print(snapshot_error(e));
            7
        }
        Err(ServeError::Reply(_)) => 8,
        // The UART never fails.
        Err(ServeError::Link(never)) => match never {},
    };
    print_number(b"stack peak bytes: ", stack::peak());
    semihost::exit(code)
}

/// The small build's interrupt vectors. It enables no interrupt, so it needs none; one entry, as
/// cortex-m-rt's link.x asks, instead of the generic build's 240 (956 bytes of flash). A port
/// that enables interrupts lists its part's here (a device crate does).
#[cfg(feature = "small")]
#[unsafe(link_section = ".vector_table.interrupts")]
#[unsafe(no_mangle)]
pub static __INTERRUPTS: [unsafe extern "C" fn(); 1] = [DefaultHandler];

#[cfg(feature = "small")]
unsafe extern "C" {
    /// cortex-m-rt's handler of unexpected exceptions and interrupts (link.x provides it).
    fn DefaultHandler();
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
