//! Instruction counts of the learner's work, measured with SysTick.
//!
//! Under QEMU with `-icount shift=0` every instruction takes 1 ns of virtual time, and the
//! mps2 boards clock SysTick at 25 MHz, so one tick is 40 instructions (counts are exact to
//! that granularity and repeatable). On real hardware the same counts are CPU cycles / 1 (the
//! reload runs on the processor clock). Run with `-append bench`.

use crate::semihost;
use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::exception;
use tutelage_core::{Action, Grid, Hyper, Learner, Planner, Stream, StreamRng};

/// Instructions per SysTick tick on QEMU's mps2 with `-icount shift=0`.
const INSTRUCTIONS_PER_TICK: u64 = 40;
const RELOAD: u32 = 0x00FF_FFFF;

static WRAPS: AtomicU32 = AtomicU32::new(0);

#[exception]
fn SysTick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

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

fn report(label: &[u8], ticks: u64) {
    let mut line = [0u8; 64];
    let instructions = ticks * INSTRUCTIONS_PER_TICK;
    let n = semihost::format_number(
        label,
        u32::try_from(instructions).unwrap_or(u32::MAX),
        &mut line,
    );
    semihost::print(line.get(..n).unwrap_or(&[]));
}

/// Measures one gradient solve, one instruction update and one evaluative update on world 1
/// with the paper's hyper-parameters, and prints the instruction counts.
#[inline(never)] // keeps its planner out of the serving firmware's stack frame
pub fn run(mut syst: SYST, learner: &mut Learner<{ crate::CELLS }, { crate::BUFFER }, StreamRng>) {
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(RELOAD);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();

    let Some(grid) = Grid::<{ crate::CELLS }>::builtin(1) else {
        return;
    };
    let weights = [0.1, -0.5, -0.4, -0.6, 0.9];
    // On the stack, so that the serving firmware carries no second planner in RAM.
    let mut planner = Planner::<f32, { crate::CELLS }>::new();

    let t0 = now();
    let _ = planner.solve(&grid, &weights, Hyper::default().plan());
    let t1 = now();
    let _ = planner.solve_with_gradients(&grid, &weights, Hyper::default().plan());
    let t2 = now();
    report(b"solve_instructions: ", t1 - t0);
    report(b"solve_grad_instructions: ", t2 - t1);

    learner.reset(StreamRng::new(0, Stream::Learner));
    let t3 = now();
    let _ = learner.instruct(40, Action::Up);
    let t4 = now();
    let _ = learner.score(41, Action::Right, 1.0);
    let t5 = now();
    report(b"instruction_update_instructions: ", t4 - t3);
    report(b"evaluative_update_instructions: ", t5 - t4);
}
