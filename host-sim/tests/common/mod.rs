//! What the command-line tests share: running the built binary, checking that it fails with
//! one clear line, temporary files.
#![allow(dead_code)]

use std::process::{Command, Output, Stdio};

/// The `host-sim` binary of this build.
pub const BIN: &str = env!("CARGO_BIN_EXE_host-sim");

/// Runs `host-sim` with `args` and no standard input.
pub fn host_sim(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("host-sim runs")
}

/// Runs `host-sim` with `args`, typing `input` on its standard input (then closing it).
pub fn with_input(args: &[&str], input: &[u8]) -> Output {
    use std::io::Write;
    let mut child = Command::new(BIN)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("host-sim runs");
    child
        .stdin
        .take()
        .expect("piped")
        .write_all(input)
        .expect("host-sim reads its input");
    child.wait_with_output().expect("host-sim ends")
}

/// Runs `host-sim` with `args`, which must succeed; its standard output.
pub fn succeeds(args: &[&str]) -> String {
    let o = host_sim(args);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    String::from_utf8(o.stdout).expect("UTF-8 output")
}

/// Its standard error as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs `host-sim` with `args`, which must fail with exactly one line on standard error,
/// starting `error: ` and containing `want` (and no panic); returns that line.
pub fn fails_with(args: &[&str], want: &str) -> String {
    let o = host_sim(args);
    assert!(!o.status.success(), "{args:?} succeeded");
    one_error_line(args, &stderr(&o), want)
}

/// Checks that `err` (what `args` printed on standard error) is one `error: ` line that
/// contains `want`.
pub fn one_error_line(args: &[&str], err: &str, want: &str) -> String {
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    let last = err.trim_end().lines().last().unwrap_or_default();
    assert!(last.starts_with("error: "), "{args:?}: {err}");
    assert_eq!(
        err.lines().filter(|l| l.starts_with("error")).count(),
        1,
        "{args:?}: {err}"
    );
    assert!(last.contains(want), "{args:?}: {last}");
    last.to_owned()
}

/// A temporary file (or directory) path, removed on drop.
pub struct Temp(pub std::path::PathBuf);

impl Temp {
    /// A path named after this test process and `name`, holding `contents` if given.
    pub fn new(name: &str, contents: Option<&str>) -> Self {
        let path = std::env::temp_dir().join(format!("tutelage-{}-{name}", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let _ = std::fs::remove_dir_all(&path);
        if let Some(c) = contents {
            std::fs::write(&path, c).unwrap();
        }
        Temp(path)
    }

    /// The path as an argument.
    pub fn arg(&self) -> &str {
        self.0.to_str().expect("UTF-8 temp path")
    }
}

impl Drop for Temp {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A free loopback port (there is a small chance that another process takes it first).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}
