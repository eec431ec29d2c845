//! tutelage on a Cortex-M4F: the robot session of `tutelage-core`, taught over UART0 by a
//! pendant (`host-sim pendant --link tcp:127.0.0.1:4444 ...` when run under QEMU).
//!
//! All memory is static or on the stack; there is no heap. The panic handler calls a symbol
//! that does not exist, so with LTO the firmware links only if no panic path remains.
//!
//! Started with the command line `bench` (QEMU: `-append bench`), it measures the
//! instructions of the learner's work instead (see `bench.rs`).
//!
//! Exit codes (semihosting): 0 after the pendant's `Shutdown`, 2 if the built-in world does not
//! fit, 3 if it could not be loaded.

#![no_std]
#![no_main]

mod bench;
mod semihost;
mod stack;
mod uart;

use cortex_m_rt::entry;
use embedded_io::{Read, Write};
use tutelage_core::learn::Hyper;
use tutelage_core::session::Session;
use tutelage_core::wire::{self, Decoder, MAX_BODY, MAX_FRAME};
use tutelage_core::world::Grid;
use uart::CmsdkUart;

/// Most cells of a world this robot learns on (world 1 has 50).
pub const CELLS: usize = 64;
/// Instructions the robot remembers.
pub const BUFFER: usize = 1024;

/// The robot's session type.
pub type Robot = Session<CELLS, BUFFER>;

const UART0: usize = 0x4000_4000;

/// The robot, built at compile time: no copy of it is ever made on the stack.
static mut ROBOT: Robot = Robot::new_unsolved(Hyper::PAPER, 0);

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
    if semihost::command_line_is(b"bench") {
        if let Some(p) = cortex_m::Peripherals::take() {
            bench::run(p.SYST, robot.learner_mut());
        }
    } else {
        semihost::print(b"tutelage firmware: listening on UART0\n");
        serve(&mut uart, robot);
    }
    let mut line = [0u8; 64];
    let n = semihost::format_number(b"stack peak bytes: ", stack::peak(), &mut line);
    semihost::print(line.get(..n).unwrap_or(&[]));
    semihost::exit(0)
}

/// Answers frames from `link` until the pendant shuts the session down.
fn serve<L: Read + Write>(link: &mut L, robot: &mut Robot) {
    let mut decoder = Decoder::<MAX_BODY>::new();
    let mut out = [0u8; MAX_FRAME];
    let mut byte = [0u8; 1];
    loop {
        if !matches!(link.read(&mut byte), Ok(1)) {
            continue;
        }
        let Some(frame) = decoder.feed(byte[0]) else {
            continue;
        };
        for reply in robot.handle_frame(frame) {
            if let Ok(n) = wire::encode(&reply, &mut out) {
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
