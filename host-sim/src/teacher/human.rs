//! A person teaching at the terminal, the JSON-lines log of what they gave, and its replay.
//!
//! The terminal shows the grid (`.` white, `B` blue, `O` orange, `Y` yellow, `G` green, `@` the
//! robot), the robot's planned action, and reads one line: `w a s d x` instruct up, left,
//! down, right, stay; a number (e.g. `-2` .. `2`) scores the planned action; an empty line
//! gives no feedback; `?` shows help; `q` (or the end of the input) ends the session cleanly.
//! Anything else gets a one-line hint and the question again.
//!
//! The log (`--log FILE`) starts with a header line `{"header": {...}}` describing the run
//! (seed, world, options), then one line per step the teacher was asked:
//! `{"episode":0,"step":3,"state":12,"announced":"right","feedback":{"kind":"score","value":1.0}}`
//! (`"feedback":null` marks the `q` that ended the session). `--replay FILE` answers from such
//! a log: the run must have the same header and reach the same states with the same announced
//! actions, which a seeded run does bit for bit; any difference is an error naming the line.
//! The human teacher draws no random numbers.

use super::{Feedback, Reply, Teach, View, action_name};
use crate::HostGrid;
use anyhow::{Context, bail};
use rand_core::Rng;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{BufRead, BufWriter, Write};
use std::path::Path;
use tutelage_core::world::{Action, Colour};

/// One logged step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LogEntry {
    /// Episode, from 0.
    pub episode: usize,
    /// Step within the episode, from 0.
    pub step: usize,
    /// The robot's state.
    pub state: usize,
    /// The action it announced.
    pub announced: super::ActionName,
    /// The feedback given, or `null` for the `q` that ended the session.
    pub feedback: Option<Feedback>,
}

#[derive(Serialize, Deserialize)]
struct Header {
    header: serde_json::Value,
}

const HELP: &str = "\
keys: w up, a left, s down, d right, x stay (instruct the robot to do that instead)
      a number such as -2, -1, 0, 1, 2 (score the action the robot plans)
      Enter (no feedback: the robot just moves), ? (this help), q (end the session)";

const HINT: &str = "w a s d x instruct, a number scores, Enter skips, ? help, q quits";

/// The interactive teacher.
pub struct Human<I: BufRead, O: Write> {
    input: I,
    output: O,
    log: Option<BufWriter<File>>,
}

impl<I: BufRead, O: Write> Human<I, O> {
    /// A teacher reading `input` and drawing on `output`; with `log`, every reply is appended
    /// to that file, which starts with `header`.
    pub fn new(
        input: I,
        output: O,
        log: Option<&Path>,
        header: &serde_json::Value,
    ) -> anyhow::Result<Self> {
        let log = match log {
            Some(path) => {
                let file = File::create(path)
                    .with_context(|| format!("cannot create log {}", path.display()))?;
                let mut w = BufWriter::new(file);
                serde_json::to_writer(
                    &mut w,
                    &Header {
                        header: header.clone(),
                    },
                )?;
                writeln!(w)?;
                w.flush()?;
                Some(w)
            }
            None => None,
        };
        Ok(Human { input, output, log })
    }

    fn show(&mut self, view: &View<'_>) -> std::io::Result<()> {
        let o = &mut self.output;
        writeln!(o)?;
        let grid = view.grid;
        for r in 0..grid.rows() {
            let row: String = (0..grid.cols())
                .map(|c| {
                    let s = r * grid.cols() + c;
                    if s == view.state {
                        '@'
                    } else {
                        colour_char(grid.colour(s).unwrap_or(Colour::White))
                    }
                })
                .collect();
            writeln!(o, "  {row}")?;
        }
        let (r, c) = grid.position(view.state);
        writeln!(
            o,
            "episode {}, step {}: the robot at row {r}, column {c} plans {} ({})",
            view.episode + 1,
            view.step + 1,
            action_name(view.announced),
            view.announced.arrow()
        )
    }

    fn log(&mut self, view: &View<'_>, feedback: Option<Feedback>) -> anyhow::Result<()> {
        if let Some(w) = &mut self.log {
            let entry = LogEntry {
                episode: view.episode,
                step: view.step,
                state: view.state,
                announced: super::ActionName(view.announced),
                feedback,
            };
            serde_json::to_writer(&mut *w, &entry)?;
            writeln!(w)?;
            w.flush()?;
        }
        Ok(())
    }
}

/// The letter a grid cell is drawn with.
pub fn colour_char(c: Colour) -> char {
    match c {
        Colour::White => '.',
        Colour::Blue => 'B',
        Colour::Orange => 'O',
        Colour::Yellow => 'Y',
        Colour::Green => 'G',
    }
}

/// What one line of input means.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Key {
    /// Feedback to give.
    Give(Feedback),
    /// Show the help.
    Help,
    /// End the session.
    Quit,
    /// Not understood.
    Bad,
}

/// Reads one line of the human's input.
pub fn parse_key(line: &str) -> Key {
    let line = line.trim();
    let instruct = |a| Key::Give(Feedback::instruct(a));
    match line {
        "" => Key::Give(Feedback::None),
        "?" | "h" | "help" => Key::Help,
        "q" | "quit" => Key::Quit,
        "w" => instruct(Action::Up),
        "a" => instruct(Action::Left),
        "s" => instruct(Action::Down),
        "d" => instruct(Action::Right),
        "x" => instruct(Action::Stay),
        _ => match line.parse::<f32>() {
            Ok(f) if f.is_finite() => Key::Give(Feedback::score(f)),
            _ => Key::Bad,
        },
    }
}

impl<I: BufRead, O: Write> Teach for Human<I, O> {
    fn reply(&mut self, view: &View<'_>, _rng: &mut dyn Rng) -> anyhow::Result<Reply> {
        self.show(view)?;
        loop {
            write!(self.output, "feedback (? for help): ")?;
            self.output.flush()?;
            let mut line = String::new();
            let key = if self.input.read_line(&mut line)? == 0 {
                writeln!(self.output)?;
                Key::Quit
            } else {
                parse_key(&line)
            };
            match key {
                Key::Give(f) => {
                    self.log(view, Some(f))?;
                    return Ok(Reply::Give(f));
                }
                Key::Quit => {
                    self.log(view, None)?;
                    return Ok(Reply::Quit);
                }
                Key::Help => writeln!(self.output, "{HELP}")?,
                Key::Bad => writeln!(self.output, "not understood: {:?} ({HINT})", line.trim())?,
            }
        }
    }
}

/// A teacher answering from a log written by [`Human`].
pub struct Replay {
    entries: Vec<(usize, LogEntry)>,
    next: usize,
}

impl Replay {
    /// Reads the log at `path` and checks that it was recorded for a run with `header`.
    pub fn open(path: &Path, header: &serde_json::Value) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read replay log {}", path.display()))?;
        let name = path.display();
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let Some((_, first)) = lines.next() else {
            bail!("{name}: the replay log is empty");
        };
        let logged: Header = serde_json::from_str(first)
            .map_err(|e| anyhow::anyhow!("{name}, line 1: not a log header ({e})"))?;
        if &logged.header != header {
            bail!(
                "{name}: the log was recorded for another run: {} (this run: {}); use the same options",
                logged.header,
                header
            );
        }
        let mut entries = Vec::new();
        for (i, line) in lines {
            let e: LogEntry = serde_json::from_str(line)
                .map_err(|e| anyhow::anyhow!("{name}, line {}: {e}", i + 1))?;
            entries.push((i + 1, e));
        }
        Ok(Replay { entries, next: 0 })
    }
}

impl Teach for Replay {
    fn reply(&mut self, view: &View<'_>, _rng: &mut dyn Rng) -> anyhow::Result<Reply> {
        let Some((line, e)) = self.entries.get(self.next) else {
            // The log ends here: the recorded session ended (or was cut off) at this point.
            return Ok(Reply::Quit);
        };
        self.next += 1;
        if (e.episode, e.step, e.state, e.announced.0)
            != (view.episode, view.step, view.state, view.announced)
        {
            bail!(
                "replay diverged at line {line}: the log has episode {} step {} state {} {}, the run is at episode {} step {} state {} {}",
                e.episode + 1,
                e.step + 1,
                e.state,
                action_name(e.announced.0),
                view.episode + 1,
                view.step + 1,
                view.state,
                action_name(view.announced)
            );
        }
        Ok(match e.feedback {
            Some(f) => Reply::Give(f),
            None => Reply::Quit,
        })
    }
}

/// Checks that a grid can be drawn on a terminal line (at most 200 columns).
pub fn check_drawable(grid: &HostGrid) -> anyhow::Result<()> {
    if grid.cols() > 200 {
        bail!(
            "the human teacher draws at most 200 columns, the world has {}",
            grid.cols()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys() {
        assert_eq!(parse_key("w\n"), Key::Give(Feedback::instruct(Action::Up)));
        assert_eq!(parse_key("a"), Key::Give(Feedback::instruct(Action::Left)));
        assert_eq!(parse_key("s"), Key::Give(Feedback::instruct(Action::Down)));
        assert_eq!(parse_key("d"), Key::Give(Feedback::instruct(Action::Right)));
        assert_eq!(parse_key("x"), Key::Give(Feedback::instruct(Action::Stay)));
        assert_eq!(parse_key(" -2 "), Key::Give(Feedback::score(-2.0)));
        assert_eq!(parse_key("1.5"), Key::Give(Feedback::score(1.5)));
        assert_eq!(parse_key(""), Key::Give(Feedback::None));
        assert_eq!(parse_key("?"), Key::Help);
        assert_eq!(parse_key("q"), Key::Quit);
        assert_eq!(parse_key("inf"), Key::Bad);
        assert_eq!(parse_key("NaN"), Key::Bad);
        assert_eq!(parse_key("jump"), Key::Bad);
    }

    #[test]
    fn feedback_json_shape() {
        let f = Feedback::instruct(Action::Left);
        assert_eq!(
            serde_json::to_string(&f).unwrap(),
            r#"{"kind":"instruction","action":"left"}"#
        );
        assert_eq!(
            serde_json::to_string(&Feedback::score(1.0)).unwrap(),
            r#"{"kind":"score","value":1.0}"#
        );
        let back: Feedback = serde_json::from_str(r#"{"kind":"none"}"#).unwrap();
        assert_eq!(back, Feedback::None);
        assert!(
            serde_json::from_str::<Feedback>(r#"{"kind":"instruction","action":"fly"}"#).is_err()
        );
    }
}
