//! How a sweep shows its progress: a bar on a terminal, plain lines elsewhere.
//!
//! A sweep sent to a log file (`> log 2>&1`, a batch job's output) has no terminal to draw a
//! bar on, and a silent hour tells its user nothing. There it prints a line with the runs done,
//! the time elapsed and an estimate of the time left at most every [`LINE_EVERY`] (when a run
//! ends and the interval has passed), and a last line when the sweep ends.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The longest wait between two plain progress lines (while runs keep ending).
pub const LINE_EVERY: Duration = Duration::from_secs(30);

/// The progress of `total` runs, shown on stderr.
pub struct Progress {
    kind: Kind,
}

enum Kind {
    Hidden,
    Bar(ProgressBar),
    Lines(Mutex<Lines>),
}

/// The plain-line printer's state.
struct Lines {
    out: Box<dyn Write + Send>,
    total: u64,
    done: u64,
    start: Instant,
    last: Instant,
    every: Duration,
}

impl Progress {
    /// No progress shown.
    pub fn hidden() -> Self {
        Self { kind: Kind::Hidden }
    }

    /// A bar when stderr is a terminal, plain lines every [`LINE_EVERY`] when it is not.
    pub fn stderr(total: u64) -> Self {
        if std::io::stderr().is_terminal() {
            let bar =
                ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr_with_hz(2));
            bar.set_style(
                ProgressStyle::with_template(
                    "{elapsed_precise} [{wide_bar}] {pos}/{len} runs, ETA {eta_precise}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            Self {
                kind: Kind::Bar(bar),
            }
        } else {
            Self::lines(total, Box::new(std::io::stderr()), LINE_EVERY)
        }
    }

    /// Plain lines on `out`, at most every `every` (while runs end), and one at the end.
    pub fn lines(total: u64, out: Box<dyn Write + Send>, every: Duration) -> Self {
        let now = Instant::now();
        Self {
            kind: Kind::Lines(Mutex::new(Lines {
                out,
                total,
                done: 0,
                start: now,
                last: now,
                every,
            })),
        }
    }

    /// One more run has ended.
    pub fn inc(&self) {
        match &self.kind {
            Kind::Hidden => {}
            Kind::Bar(bar) => bar.inc(1),
            Kind::Lines(lines) => {
                // A poisoned lock only means another worker panicked while printing; the count
                // is still right, so go on with it.
                let mut l = lines.lock().unwrap_or_else(|e| e.into_inner());
                l.done += 1;
                let now = Instant::now();
                if now.duration_since(l.last) >= l.every && l.done < l.total {
                    l.last = now;
                    let line = line(l.done, l.total, now.duration_since(l.start));
                    // Progress is a courtesy: a closed stderr must not stop the sweep.
                    let _ = writeln!(l.out, "{line}");
                }
            }
        }
    }

    /// The sweep has ended: clear the bar, or print the last line.
    pub fn finish(&self) {
        match &self.kind {
            Kind::Hidden => {}
            Kind::Bar(bar) => bar.finish_and_clear(),
            Kind::Lines(lines) => {
                let mut l = lines.lock().unwrap_or_else(|e| e.into_inner());
                let line = line(l.done, l.total, l.start.elapsed());
                let _ = writeln!(l.out, "{line}");
            }
        }
    }
}

/// `runs 130/650 done, 2m 10s elapsed, about 8m 40s left` (the estimate assumes the runs
/// left cost what the runs done cost on average).
pub fn line(done: u64, total: u64, elapsed: Duration) -> String {
    let head = format!("runs {done}/{total} done, {} elapsed", clock(elapsed));
    if done >= total {
        head
    } else if done == 0 {
        format!("{head}, time left unknown")
    } else {
        let left = elapsed.as_secs_f64() * (total - done) as f64 / done as f64;
        format!(
            "{head}, about {} left",
            clock(Duration::from_secs_f64(left))
        )
    }
}

/// `1h 02m 05s`, `2m 10s` or `7s`, rounded down to the second.
fn clock(d: Duration) -> String {
    let s = d.as_secs();
    let (h, m, s) = (s / 3600, s / 60 % 60, s % 60);
    if h > 0 {
        format!("{h}h {m:02}m {s:02}s")
    } else if m > 0 {
        format!("{m}m {s:02}s")
    } else {
        format!("{s}s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    /// A writer whose bytes the test can read afterwards.
    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);

    impl Write for Shared {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Shared {
        fn text(&self) -> String {
            String::from_utf8(self.0.lock().unwrap().clone()).unwrap()
        }
    }

    #[test]
    fn the_estimate_scales_the_time_per_run_done() {
        assert_eq!(
            line(130, 650, Duration::from_secs(130)),
            "runs 130/650 done, 2m 10s elapsed, about 8m 40s left"
        );
        assert_eq!(
            line(0, 4, Duration::from_millis(900)),
            "runs 0/4 done, 0s elapsed, time left unknown"
        );
        assert_eq!(
            line(4, 4, Duration::from_secs(3725)),
            "runs 4/4 done, 1h 02m 05s elapsed"
        );
    }

    #[test]
    fn lines_wait_for_their_interval_and_the_last_one_always_comes() {
        let out = Shared::default();
        let p = Progress::lines(3, Box::new(out.clone()), Duration::ZERO);
        for _ in 0..3 {
            p.inc();
        }
        p.finish();
        let text = out.text();
        let lines: Vec<&str> = text.lines().collect();
        // A line after runs 1 and 2 (the interval is zero), none for the last run before
        // finish, then the last line.
        assert_eq!(lines.len(), 3, "{text}");
        assert!(lines[0].starts_with("runs 1/3 done"), "{text}");
        assert!(lines[1].starts_with("runs 2/3 done"), "{text}");
        assert!(lines[2].starts_with("runs 3/3 done"), "{text}");

        let quiet = Shared::default();
        let p = Progress::lines(3, Box::new(quiet.clone()), Duration::from_secs(3600));
        for _ in 0..3 {
            p.inc();
        }
        p.finish();
        let text = quiet.text();
        assert_eq!(text.lines().count(), 1, "{text}");
        assert!(text.starts_with("runs 3/3 done"), "{text}");
    }
}
