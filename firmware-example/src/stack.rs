//! Peak stack measurement by painting: fill the unused stack with a pattern at start-up, and
//! later find the deepest word that no longer holds it.

use core::ptr::{addr_of, addr_of_mut, read_volatile, write_volatile};

const PAINT: u32 = 0xDEAD_BEEF;
/// Words just below the painter's own frame that it leaves alone.
const MARGIN: usize = 64;

unsafe extern "C" {
    /// Start of the free RAM above .bss (cortex-m-rt's link.x).
    static mut __sheap: u32;
    /// Initial stack pointer, the top of RAM (cortex-m-rt's link.x).
    static _stack_start: u32;
}

fn bottom() -> usize {
    // Only the symbol's address is taken (safe code): it marks a place and holds no value.
    addr_of_mut!(__sheap) as usize
}

fn top() -> usize {
    // As in `bottom`: the address of the symbol, never its contents.
    addr_of!(_stack_start) as usize
}

/// Paints the stack from the end of .bss up to a little below the current stack pointer.
#[inline(never)]
pub fn paint() {
    let sp = cortex_m::register::msp::read() as usize;
    let end = sp.saturating_sub(MARGIN * 4);
    let mut p = bottom();
    while p < end {
        // SAFETY: [__sheap, sp) is RAM that holds neither data nor live stack frames.
        unsafe { write_volatile(p as *mut u32, PAINT) };
        p += 4;
    }
}

/// The most stack used since [`paint`], in bytes.
pub fn peak() -> u32 {
    let mut p = bottom();
    let top = top();
    while p < top {
        // SAFETY: reads within RAM.
        if unsafe { read_volatile(p as *const u32) } != PAINT {
            break;
        }
        p += 4;
    }
    (top - p) as u32
}
