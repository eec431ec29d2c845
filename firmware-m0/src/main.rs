//! tutelage's core on a Cortex-M0 (QEMU `microbit`: nRF51822, no FPU, 16 KiB of RAM): the
//! example firmware's bench, and a check that the M0's soft-float arithmetic gives the host's
//! bits.
//!
//! It runs the M4 bench's work on world 1 with the paper's hyper-parameters (a solve, an
//! instruction update of 100 steps, an evaluative update), prints the instructions each took
//! (SysTick, under QEMU's `-icount shift=0`) and a hash of what each computed: the policy of
//! every cell after the solve, the weights after each update. `tests/tests/firmware.rs`
//! computes the same hashes on the host and compares. It then prints its stack peak and exits
//! 0 (semihosting); 2 if world 1 does not fit, 3 if the session's `static` or the peripherals
//! were already taken (never: `main` runs once).
//!
//! The session lives in a `StaticSession` in `.bss`, as in the example firmware; the solve is
//! the learner's own (`set_weights`), since a second planner would not fit 16 KiB.

#![no_std]
#![no_main]

#[path = "../../firmware-example/src/stack.rs"]
mod stack;

use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::{entry, exception};
use static_cell::ConstStaticCell;
use tutelage_core::{Action, Grid, Hyper, StaticSession, Stream, StreamRng};

/// World 1's cells.
const CELLS: usize = 50;
/// Instructions the bench's learner can hold (it is told one).
const BUFFER: usize = 16;

static ROBOT: ConstStaticCell<StaticSession<CELLS, BUFFER>> =
    ConstStaticCell::new(StaticSession::new());

const RELOAD: u32 = 0x00FF_FFFF;
/// QEMU clocks the microbit's SysTick at 16 MHz; with `-icount shift=0` an instruction takes
/// 1 ns, so a tick is 62.5 instructions (counts are exact to 63).
const INSTRUCTIONS_PER_TWO_TICKS: u64 = 125;
/// Instructions of the countdown that checks [`INSTRUCTIONS_PER_TWO_TICKS`].
const CALIBRATION: u32 = 10_000_000;
static WRAPS: AtomicU32 = AtomicU32::new(0);

#[exception]
fn SysTick() {
    // thumbv6m has no atomic read-modify-write: a load and a store, which nothing interrupts
    // (only this handler writes).
    WRAPS.store(
        WRAPS.load(Ordering::Relaxed).wrapping_add(1),
        Ordering::Relaxed,
    );
}

/// SysTick ticks since it was started.
fn now() -> u64 {
    // Read wraps around the counter so that a wrap in between is seen.
    loop {
        let w0 = WRAPS.load(Ordering::Relaxed);
        let cvr = SYST::get_current();
        if WRAPS.load(Ordering::Relaxed) == w0 {
            return u64::from(w0) * u64::from(RELOAD + 1) + u64::from(RELOAD - cvr);
        }
    }
}

/// Counts `n` down to 0: two instructions (`subs`, `bne`) an iteration.
#[inline(never)]
fn countdown(mut n: u32) {
    // SAFETY: a loop on one register, no memory.
    unsafe {
        core::arch::asm!("1:", "subs {0}, #1", "bne 1b", inout(reg) n, options(nomem, nostack));
    }
    let _ = n;
}

fn report(label: &[u8], ticks: u64) {
    print_number(label, ticks * INSTRUCTIONS_PER_TWO_TICKS / 2);
}

/// FNV-1a over the bits of `values`, continuing from `hash`.
fn fnv(mut hash: u32, values: &[f32]) -> u32 {
    for v in values {
        for b in v.to_bits().to_le_bytes() {
            hash = (hash ^ u32::from(b)).wrapping_mul(0x0100_0193);
        }
    }
    hash
}

const FNV_START: u32 = 0x811C_9DC5;

/// Prints `text` (ASCII, at most 127 bytes) on the host's console.
fn print(text: &[u8]) {
    let mut buf = [0u8; 128];
    for (b, t) in buf.iter_mut().zip(text.iter().take(127)) {
        *b = *t;
    }
    // SAFETY: SYS_WRITE0 reads a NUL-terminated string; `buf` ends in at least one 0.
    unsafe {
        cortex_m_semihosting::syscall(cortex_m_semihosting::nr::WRITE0, &buf);
    }
}

/// Prints `label` and `value` in decimal.
#[inline(never)]
fn print_number(label: &[u8], value: u64) {
    let mut line = [0u8; 96];
    let mut n = 0;
    for (o, l) in line.iter_mut().zip(label) {
        *o = *l;
        n += 1;
    }
    let mut digits = [0u8; 20];
    let (mut v, mut k) = (value, 0);
    loop {
        if let Some(d) = digits.get_mut(k) {
            *d = b'0' + (v % 10) as u8;
        }
        k += 1;
        v /= 10;
        if v == 0 || k == digits.len() {
            break;
        }
    }
    for i in (0..k).rev() {
        if let (Some(o), Some(d)) = (line.get_mut(n), digits.get(i)) {
            *o = *d;
            n += 1;
        }
    }
    if let Some(o) = line.get_mut(n) {
        *o = b'\n';
        n += 1;
    }
    print(line.get(..n).unwrap_or(&[]));
}

/// Ends the program; QEMU exits with `code`.
fn exit(code: u32) -> ! {
    let block = [
        cortex_m_semihosting::debug::Exception::ApplicationExit as usize,
        code as usize,
    ];
    // SAFETY: SYS_EXIT_EXTENDED (0x20, semihosting 2.0, which `nr` lacks) takes a pointer to
    // the two-word block above.
    unsafe {
        cortex_m_semihosting::syscall(0x20, &block);
    }
    // Only a debugger that serves the call and lets the program go on gets here.
    loop {
        cortex_m::asm::wfi();
    }
}

#[entry]
fn main() -> ! {
    stack::paint();
    let (Some(cell), Some(mut p)) = (ROBOT.try_take(), cortex_m::Peripherals::take()) else {
        exit(3)
    };
    let Some(grid) = Grid::<CELLS>::builtin(1) else {
        exit(2)
    };
    p.SYST.set_clock_source(SystClkSource::Core);
    p.SYST.set_reload(RELOAD);
    p.SYST.clear_current();
    p.SYST.enable_interrupt();
    p.SYST.enable_counter();

    // Checks the tick: a countdown of 2 instructions an iteration, 10,000,000 instructions.
    countdown(1_000);
    let t = now();
    countdown(CALIBRATION / 2);
    report(b"calibration_instructions: ", now() - t);

    let learner = cell.boot(grid, Hyper::PAPER, 0).learner_for_benchmarks();
    let t0 = now();
    let solved = learner.set_weights([0.1, -0.5, -0.4, -0.6, 0.9]);
    let t1 = now();
    let mut hash = FNV_START;
    for s in 0..CELLS {
        if let Ok(pi) = learner.policy().pi(s) {
            hash = fnv(hash, &pi);
        }
    }
    report(b"solve_instructions: ", t1 - t0);
    print_number(
        b"solve_hash: ",
        u64::from(if solved.is_ok() { hash } else { 0 }),
    );

    learner.reset(StreamRng::new(0, Stream::Learner));
    let t2 = now();
    let instructed = learner.instruct(40, Action::Up);
    let t3 = now();
    let after_instruction = fnv(FNV_START, learner.weights());
    let scored = learner.score(41, Action::Right, 1.0);
    let t4 = now();
    let after_score = fnv(FNV_START, learner.weights());
    report(b"instruction_update_instructions: ", t3 - t2);
    report(b"evaluative_update_instructions: ", t4 - t3);
    print_number(
        b"instruction_update_hash: ",
        u64::from(if instructed.is_ok() {
            after_instruction
        } else {
            0
        }),
    );
    print_number(
        b"evaluative_update_hash: ",
        u64::from(if scored.is_ok() { after_score } else { 0 }),
    );
    print_number(b"stack peak bytes: ", u64::from(stack::peak()));
    exit(0)
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    unsafe extern "C" {
        /// Deliberately undefined: any panic path left in the image fails the link.
        fn tutelage_firmware_has_a_panic_path() -> !;
    }
    // SAFETY: never called in an image that links.
    unsafe { tutelage_firmware_has_a_panic_path() }
}
