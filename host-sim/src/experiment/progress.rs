//! How a sweep shows its progress: a bar on a terminal, plain lines elsewhere.
//!
//! A sweep sent to a log file (`> log 2>&1`, a batch job's output) has no terminal to draw a
//! bar on, and a silent hour tells its user nothing. There it prints a line with the runs done,
//! the time elapsed and an estimate of the time left every [`LINE_EVERY`], on a timer (also
//! while no run ends: a sweep of a few long runs says it is alive), and a last line when the
//! sweep ends.
//!
//! Both estimate the time left the same way, from the runs done so far ([`left`]): the bar does
//! not use indicatif's own ETA, a smoothed rate of recent steps that reads 0 before the first
//! run ends and is not meant for a few long steps.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressState, ProgressStyle};
use std::io::{IsTerminal, Write};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The wait between two plain progress lines.
pub const LINE_EVERY: Duration = Duration::from_secs(30);

/// How often the bar is drawn again while no run ends (its clock and estimate move on).
const BAR_TICK: Duration = Duration::from_secs(1);

/// The progress of `total` runs, shown on stderr.
pub struct Progress {
    kind: Kind,
}

enum Kind {
    Hidden,
    Bar(ProgressBar),
    Lines(Lines),
}

/// The plain-line printer: its state, shared with the thread that prints on a timer.
struct Lines {
    shared: Arc<(Mutex<LineState>, Condvar)>,
    timer: Option<JoinHandle<()>>,
}

struct LineState {
    out: Box<dyn Write + Send>,
    total: u64,
    done: u64,
    start: Instant,
    /// The sweep has ended: the timer stops.
    ended: bool,
}

/// Locks `m`; a poisoned lock only means another worker panicked while printing, and the
/// count is still right, so go on with it.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Progress {
    /// No progress shown.
    pub fn hidden() -> Self {
        Self { kind: Kind::Hidden }
    }

    /// A bar when stderr is a terminal, plain lines every [`LINE_EVERY`] when it is not.
    pub fn stderr(total: u64) -> Self {
        if std::io::stderr().is_terminal() {
            Self::bar(total, ProgressDrawTarget::stderr_with_hz(2))
        } else {
            Self::lines(total, Box::new(std::io::stderr()), LINE_EVERY)
        }
    }

    /// A bar drawn on `target`, with the elapsed time and the estimate of [`left`], drawn
    /// again every second while no run ends.
    pub fn bar(total: u64, target: ProgressDrawTarget) -> Self {
        let bar = ProgressBar::with_draw_target(Some(total), target);
        bar.set_style(bar_style());
        bar.enable_steady_tick(BAR_TICK);
        Self {
            kind: Kind::Bar(bar),
        }
    }

    /// Plain lines on `out`, one every `every` (on a timer, from the start), and one at the end.
    pub fn lines(total: u64, out: Box<dyn Write + Send>, every: Duration) -> Self {
        let start = Instant::now();
        let shared = Arc::new((
            Mutex::new(LineState {
                out,
                total,
                done: 0,
                start,
                ended: false,
            }),
            Condvar::new(),
        ));
        let theirs = Arc::clone(&shared);
        // A line at least every millisecond is a busy loop, not progress.
        let every = every.max(Duration::from_millis(1));
        let timer = std::thread::Builder::new()
            .name("progress".into())
            .spawn(move || {
                let (state, wake) = &*theirs;
                let mut next = start + every;
                let mut s = lock(state);
                loop {
                    let now = Instant::now();
                    if s.ended {
                        return;
                    }
                    if now < next {
                        s = wake
                            .wait_timeout(s, next - now)
                            .map_or_else(|e| e.into_inner().0, |(s, _)| s);
                        continue;
                    }
                    if s.done < s.total {
                        let text = line(s.done, s.total, now.duration_since(s.start));
                        // Progress is a courtesy: a closed stderr must not stop the sweep.
                        let _ = writeln!(s.out, "{text}");
                    }
                    next += every;
                }
            })
            // Without a thread there is no timer; the last line still comes.
            .ok();
        Self {
            kind: Kind::Lines(Lines { shared, timer }),
        }
    }

    /// One more run has ended.
    pub fn inc(&self) {
        match &self.kind {
            Kind::Hidden => {}
            Kind::Bar(bar) => bar.inc(1),
            Kind::Lines(lines) => lock(&lines.shared.0).done += 1,
        }
    }

    /// The sweep has ended: clear the bar, or print the last line.
    pub fn finish(&mut self) {
        match &mut self.kind {
            Kind::Hidden => {}
            Kind::Bar(bar) => bar.finish_and_clear(),
            Kind::Lines(lines) => {
                let mut s = lock(&lines.shared.0);
                if !s.ended {
                    let text = line(s.done, s.total, s.start.elapsed());
                    let _ = writeln!(s.out, "{text}");
                }
                drop(s);
                lines.stop();
            }
        }
    }
}

impl Lines {
    /// Stops the timer and waits for its thread.
    fn stop(&mut self) {
        lock(&self.shared.0).ended = true;
        self.shared.1.notify_all();
        if let Some(timer) = self.timer.take() {
            let _ = timer.join();
        }
    }
}

impl Drop for Lines {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The bar: `00:01:10 [=====>    ] 3/12 runs, ETA 00:03:30`.
fn bar_style() -> ProgressStyle {
    ProgressStyle::with_template("{elapsed_precise} [{wide_bar}] {pos}/{len} runs, ETA {left}")
        .map(|style| {
            style.with_key(
                "left",
                |state: &ProgressState, w: &mut dyn std::fmt::Write| {
                    let total = state.len().unwrap_or(0);
                    let _ = w.write_str(&eta(state.pos(), total, state.elapsed()));
                },
            )
        })
        .unwrap_or_else(|_| ProgressStyle::default_bar())
}

/// The bar's estimate: `HH:MM:SS` left, or `unknown` before the first run ends.
fn eta(done: u64, total: u64, elapsed: Duration) -> String {
    match left(done, total, elapsed) {
        None => "unknown".into(),
        Some(d) => {
            let s = d.as_secs();
            format!("{:02}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
        }
    }
}

/// The time left if the runs left cost what the runs done cost on average (`elapsed` per
/// `done`): `None` before the first run ends, zero when all have.
pub fn left(done: u64, total: u64, elapsed: Duration) -> Option<Duration> {
    if done >= total {
        Some(Duration::ZERO)
    } else if done == 0 {
        None
    } else {
        Some(Duration::from_secs_f64(
            elapsed.as_secs_f64() * (total - done) as f64 / done as f64,
        ))
    }
}

/// `runs 130/650 done, 2m 10s elapsed, about 8m 40s left` (the estimate of [`left`]).
pub fn line(done: u64, total: u64, elapsed: Duration) -> String {
    let head = format!("runs {done}/{total} done, {} elapsed", clock(elapsed));
    match left(done, total, elapsed) {
        _ if done >= total => head,
        None => format!("{head}, time left unknown"),
        Some(left) => format!("{head}, about {} left", clock(left)),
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
        assert_eq!(eta(1, 4, Duration::from_secs(20)), "00:01:00");
        assert_eq!(eta(0, 4, Duration::from_secs(20)), "unknown");
        assert_eq!(eta(3, 4, Duration::from_secs(3 * 3725)), "01:02:05");
    }

    /// Lines come on their timer, also while no run ends (a few long runs), and the last one
    /// when the sweep ends.
    #[test]
    fn lines_come_on_a_timer_while_no_run_ends() {
        let out = Shared::default();
        let mut p = Progress::lines(3, Box::new(out.clone()), Duration::from_millis(40));
        std::thread::sleep(Duration::from_millis(300));
        let early = out.text();
        let n = early.lines().count();
        // About 7; at least a few on a loaded machine.
        assert!(n >= 3, "{early}");
        assert!(
            early
                .lines()
                .all(|l| l == "runs 0/3 done, 0s elapsed, time left unknown"),
            "{early}"
        );
        p.inc();
        std::thread::sleep(Duration::from_millis(150));
        p.inc();
        p.inc();
        p.finish();
        let text = out.text();
        assert!(
            text.lines().any(|l| l.starts_with("runs 1/3 done")),
            "{text}"
        );
        assert!(text.ends_with("runs 3/3 done, 0s elapsed\n"), "{text}");
        // Nothing after the end.
        std::thread::sleep(Duration::from_millis(100));
        assert_eq!(out.text(), text);
    }

    #[test]
    fn with_a_long_interval_only_the_last_line_comes_and_finish_does_not_wait() {
        let quiet = Shared::default();
        let started = Instant::now();
        let mut p = Progress::lines(3, Box::new(quiet.clone()), Duration::from_secs(3600));
        for _ in 0..3 {
            p.inc();
        }
        p.finish();
        assert!(started.elapsed() < Duration::from_secs(5));
        let text = quiet.text();
        assert_eq!(text.lines().count(), 1, "{text}");
        assert!(text.starts_with("runs 3/3 done"), "{text}");
        // Dropped without finish (a sweep that failed): the timer stops, nothing more.
        let dropped = Shared::default();
        drop(Progress::lines(
            3,
            Box::new(dropped.clone()),
            Duration::from_secs(3600),
        ));
        assert_eq!(dropped.text(), "");
    }

    /// A terminal that keeps what is drawn on it.
    #[derive(Clone, Debug, Default)]
    struct Screen(Arc<Mutex<Vec<String>>>);

    impl indicatif::TermLike for Screen {
        fn width(&self) -> u16 {
            80
        }
        fn move_cursor_up(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn move_cursor_down(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn move_cursor_right(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn move_cursor_left(&self, _: usize) -> std::io::Result<()> {
            Ok(())
        }
        fn write_line(&self, s: &str) -> std::io::Result<()> {
            self.0.lock().unwrap().push(s.to_string());
            Ok(())
        }
        fn write_str(&self, s: &str) -> std::io::Result<()> {
            self.write_line(s)
        }
        fn clear_line(&self) -> std::io::Result<()> {
            Ok(())
        }
        fn flush(&self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// The bar's ETA is the runs done's average cost times the runs left: one run of four
    /// done after 20 s leaves a minute (indicatif's own ETA read 00:00:00 here, and before the
    /// first run ended).
    #[test]
    fn the_bar_estimates_from_the_runs_done() {
        let screen = Screen::default();
        let p = Progress::bar(4, ProgressDrawTarget::term_like(Box::new(screen.clone())));
        let Kind::Bar(bar) = &p.kind else {
            panic!("a bar")
        };
        bar.abandon();
        let before = screen.0.lock().unwrap().concat();
        assert!(before.contains("0/4 runs, ETA unknown"), "{before:?}");

        let screen = Screen::default();
        let p = Progress::bar(4, ProgressDrawTarget::term_like(Box::new(screen.clone())));
        let Kind::Bar(bar) = &p.kind else {
            panic!("a bar")
        };
        bar.disable_steady_tick();
        let bar = bar.clone().with_elapsed(Duration::from_secs(20));
        bar.inc(1);
        bar.abandon();
        let drawn = screen.0.lock().unwrap().concat();
        assert!(drawn.contains("00:00:20 ["), "{drawn:?}");
        assert!(drawn.contains("1/4 runs, ETA 00:01:00"), "{drawn:?}");
    }
}
