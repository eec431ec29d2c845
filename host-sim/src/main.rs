//! `host-sim`: see `host-sim --help`.

fn main() -> std::process::ExitCode {
    restore_sigpipe();
    host_sim::cli::main()
}

/// Rust programs start with SIGPIPE ignored, so writing to a pipe whose reader has gone
/// (`host-sim train --json | head -c 100`) fails, and `println!` panics on the failure. A
/// command-line tool should stop quietly instead, as Unix tools do (the shell reports status
/// 141): this puts back the default action, which ends the process at such a write. It runs
/// first thing, before any thread exists.
#[cfg(unix)]
fn restore_sigpipe() {
    // SAFETY: `signal` with SIG_DFL installs no handler of ours; called before any other
    // thread is started, it races with nothing.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(not(unix))]
fn restore_sigpipe() {}
