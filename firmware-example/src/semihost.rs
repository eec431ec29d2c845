//! The few semihosting calls the firmware makes: print a line on the host, exit with a code.
//! Under QEMU they need `-semihosting-config enable=on,target=native`.

const SYS_WRITE0: usize = 0x04;
const SYS_GET_CMDLINE: usize = 0x15;
const SYS_EXIT_EXTENDED: usize = 0x20;
const ADP_STOPPED_APPLICATION_EXIT: usize = 0x20026;

/// Prints `text` (ASCII, at most 127 bytes) on the host's console.
pub fn print(text: &[u8]) {
    let mut buf = [0u8; 128];
    for (b, t) in buf.iter_mut().zip(text.iter().take(127)) {
        *b = *t;
    }
    // SAFETY: SYS_WRITE0 reads a NUL-terminated string; `buf` ends in at least one 0.
    unsafe {
        cortex_m_semihosting::syscall(SYS_WRITE0, &buf);
    }
}

/// Whether the last word of the program's command line is `word`. (QEMU passes the kernel's
/// file name and then the `-append` text.)
pub fn command_line_is(word: &[u8]) -> bool {
    let mut buf = [0u8; 256];
    let mut block = [buf.as_mut_ptr() as usize, buf.len()];
    // SAFETY: SYS_GET_CMDLINE writes at most block[1] bytes to block[0] and the length back
    // into block[1]; both live until the call returns.
    let failed =
        unsafe { cortex_m_semihosting::syscall1(SYS_GET_CMDLINE, block.as_mut_ptr() as usize) }
            != 0;
    if failed {
        return false;
    }
    let len = block[1].min(buf.len());
    let line = buf.get(..len).unwrap_or(&[]);
    line.split(|&b| b == b' ').rev().find(|w| !w.is_empty()) == Some(word)
}

/// Ends the program; QEMU exits with `code`.
pub fn exit(code: u32) -> ! {
    let block = [ADP_STOPPED_APPLICATION_EXIT, code as usize];
    // SAFETY: SYS_EXIT_EXTENDED takes a pointer to the two-word block above.
    unsafe {
        cortex_m_semihosting::syscall(SYS_EXIT_EXTENDED, &block);
    }
    // Without a debugger attached the call returns: stop here.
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
