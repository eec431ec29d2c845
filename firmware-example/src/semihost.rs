//! The few semihosting calls the firmware makes: print a line on the host, read its command
//! line, read and write a host file (the snapshot flash), exit with a code.
//! Under QEMU they need `-semihosting-config enable=on,target=native`. On a board every call
//! needs a debugger that serves semihosting: without one the call's `BKPT 0xAB` escalates to a
//! HardFault, which is why a port drops them (firmware-example/README.md).

use cortex_m_semihosting::debug::Exception;
use cortex_m_semihosting::nr::{self, open as modes};

/// SYS_EXIT_EXTENDED (semihosting 2.0): an exit with a status code, which `nr` lacks
/// (`cortex_m_semihosting::debug::exit` knows only success and failure).
const SYS_EXIT_EXTENDED: usize = 0x20;

/// Prints `text` (ASCII, at most 127 bytes) on the host's console.
// The small build keeps one copy of it rather than one unrolled copy per call (its flash).
#[cfg_attr(feature = "small", inline(never))]
pub fn print(text: &[u8]) {
    let mut buf = [0u8; 128];
    for (b, t) in buf.iter_mut().zip(text.iter().take(127)) {
        *b = *t;
    }
    // SAFETY: SYS_WRITE0 reads a NUL-terminated string; `buf` ends in at least one 0.
    unsafe {
        cortex_m_semihosting::syscall(nr::WRITE0, &buf);
    }
}

/// The words of the program's command line after the first (QEMU passes the kernel's file
/// name and then the `-append` text), read into `buf`. Empty if the host has none.
pub fn arguments(buf: &mut [u8; 256]) -> impl Iterator<Item = &[u8]> {
    let mut block = [buf.as_mut_ptr() as usize, buf.len()];
    // SAFETY: SYS_GET_CMDLINE writes at most block[1] bytes to block[0] and the length back
    // into block[1]; both live until the call returns.
    let failed =
        unsafe { cortex_m_semihosting::syscall1(nr::GET_CMDLINE, block.as_mut_ptr() as usize) }
            != 0;
    let len = if failed { 0 } else { block[1].min(buf.len()) };
    buf.get(..len)
        .unwrap_or(&[])
        .split(|&b| b == b' ')
        .filter(|w| !w.is_empty())
        .skip(1)
}

/// How [`open`] opens a host file.
#[derive(Clone, Copy)]
pub enum Mode {
    /// Read and write an existing file (C `"r+b"`).
    ReadWrite = modes::RW_BINARY as isize,
    /// Create or truncate, then read and write (C `"w+b"`).
    Create = modes::RW_TRUNC_BINARY as isize,
}

/// Opens the host file `path` (at most 127 bytes); returns its handle.
pub fn open(path: &[u8], mode: Mode) -> Option<usize> {
    let mut name = [0u8; 128];
    if path.len() >= name.len() {
        return None;
    }
    for (n, p) in name.iter_mut().zip(path) {
        *n = *p;
    }
    let block = [name.as_ptr() as usize, mode as usize, path.len()];
    // SAFETY: SYS_OPEN reads the NUL-terminated name (`name` ends in at least one 0) and two
    // words; it writes nothing.
    let handle = unsafe { cortex_m_semihosting::syscall(nr::OPEN, &block) };
    (handle != usize::MAX).then_some(handle)
}

/// The length of the open file `handle`.
pub fn file_len(handle: usize) -> Option<usize> {
    // SAFETY: SYS_FLEN takes a one-word block with the handle.
    let len = unsafe { cortex_m_semihosting::syscall(nr::FLEN, &[handle]) };
    (len != usize::MAX).then_some(len)
}

/// Moves the file position of `handle` to `offset`; whether that worked.
pub fn seek(handle: usize, offset: usize) -> bool {
    // SAFETY: SYS_SEEK takes a two-word block: the handle and the absolute position.
    unsafe { cortex_m_semihosting::syscall(nr::SEEK, &[handle, offset]) == 0 }
}

/// Reads exactly `bytes.len()` bytes at the file position; whether that worked.
pub fn read(handle: usize, bytes: &mut [u8]) -> bool {
    let block = [handle, bytes.as_mut_ptr() as usize, bytes.len()];
    // SAFETY: SYS_READ writes at most block[2] bytes to block[1], which `bytes` owns, and
    // returns how many it did not read.
    unsafe { cortex_m_semihosting::syscall(nr::READ, &block) == 0 }
}

/// Writes all of `bytes` at the file position; whether that worked.
pub fn write(handle: usize, bytes: &[u8]) -> bool {
    let block = [handle, bytes.as_ptr() as usize, bytes.len()];
    // SAFETY: SYS_WRITE reads block[2] bytes from block[1] and returns how many it did not
    // write.
    unsafe { cortex_m_semihosting::syscall(nr::WRITE, &block) == 0 }
}

/// Ends the program; QEMU exits with `code`.
pub fn exit(code: u32) -> ! {
    let block = [Exception::ApplicationExit as usize, code as usize];
    // SAFETY: SYS_EXIT_EXTENDED takes a pointer to the two-word block above.
    unsafe {
        cortex_m_semihosting::syscall(SYS_EXIT_EXTENDED, &block);
    }
    // Semihosting needs a host to answer it. QEMU exits here; on a real Cortex-M with no
    // debugger attached the call's `BKPT 0xAB` escalates to a HardFault (cortex-m-rt's default
    // handler spins), so it never returns either. It returns only if a debugger serves the call
    // and lets the program go on (cortex_m_semihosting::debug::exit says the same): stop here.
    loop {
        cortex_m::asm::wfi();
    }
}

/// Writes `label` and then `value` in decimal into `out`; returns the length.
pub fn format_number(label: &[u8], value: u32, out: &mut [u8; 64]) -> usize {
    let mut n = 0;
    for (o, l) in out.iter_mut().zip(label) {
        *o = *l;
        n += 1;
    }
    let mut digits = [0u8; 10];
    let mut v = value;
    let mut k = 0;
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
        if let (Some(o), Some(d)) = (out.get_mut(n), digits.get(i)) {
            *o = *d;
            n += 1;
        }
    }
    if let Some(o) = out.get_mut(n) {
        *o = b'\n';
        n += 1;
    }
    n
}
