//! A person teaching at the terminal, the JSON-lines log of what they gave, and its replay.
//!
//! The terminal shows the grid (`.` white, `B` blue, `O` orange, `Y` yellow, `G` green, `@` the
//! robot) with a legend of those letters, the robot's planned action, and reads one line:
//! `w a s d x` instruct up, left, down, right, stay; a number in [`SCORE_RANGE`] (`-2` ..
//! `2`) scores the planned action; an empty line gives no feedback; `?` shows help; `q` (or
//! the end of the input) ends the session cleanly. Anything else, a score out of range
//! included, gets a one-line hint and the question again.
//!
//! Both human teachers, this one and the page ([`super::web`]), speak of cells as docs/model.md
//! does: rows and columns count from 0, row 0 the top one, column 0 the left one; both take
//! scores in [`SCORE_RANGE`] only ([`check_score`]), and a replayed log is held to the same
//! range.
//!
//! The log (`--log FILE`) starts with a header line `{"header": {...}}` describing the run
//! (seed, world, options), then one line per step the teacher was asked:
//! `{"episode":0,"step":3,"state":12,"announced":"right","feedback":{"kind":"score","value":1.0}}`
//! (`"feedback":null` marks the `q` that ended the session). The web teacher
//! ([`super::web`]) writes the same lines through the same [`Log`], adding
//! `"ended_episode":true` to the no-feedback lines of an episode its teacher ended; a replay
//! reads that key and needs it not (older logs have none). `--replay FILE` answers from such
//! a log: the run must have the same header and reach the same states with the same announced
//! actions, which a seeded run does bit for bit; any difference is an error naming the line.
//! The human teacher draws no random numbers.

use super::{Feedback, Reply, Teach, TeachError, View, action_name};
use crate::HostGrid;
use rand_xorshift::XorShiftRng;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::fs::File;
use std::io::{self, BufRead, BufWriter, Write};
use std::path::{Path, PathBuf};
use tutelage_core::{Action, Colour};

/// The widest grid the terminal teacher draws.
pub const MAX_COLUMNS: usize = 200;

/// The lowest and highest score a person gives: at the terminal, on the page, in a log.
pub const SCORE_RANGE: (f32, f32) = (-2.0, 2.0);

/// A person's score outside [`SCORE_RANGE`], or not a number.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("a score is a number from -2 to 2, not {value}")]
pub struct ScoreOutOfRange {
    /// The score.
    pub value: f32,
}

/// `value` if it is a score a person may give (in [`SCORE_RANGE`]).
pub fn check_score(value: f32) -> Result<f32, ScoreOutOfRange> {
    if (SCORE_RANGE.0..=SCORE_RANGE.1).contains(&value) {
        Ok(value)
    } else {
        Err(ScoreOutOfRange { value })
    }
}

/// The legend of the terminal's map, and how it numbers the cells.
pub const LEGEND: &str = ". floor, B blue room, O orange room, Y yellow room, G goal, @ the robot \
     (rows and columns count from 0, at the top left)";

/// Why the person at the terminal, the log or its replay failed.
#[derive(Debug, thiserror::Error)]
pub enum HumanError {
    /// Drawing on or reading from the terminal failed.
    #[error("cannot talk to the terminal")]
    Terminal(#[source] io::Error),
    /// The log file could not be created.
    #[error("cannot create log {}", path.display())]
    CreateLog {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: io::Error,
    },
    /// The log file could not be written.
    #[error("cannot write log {}", path.display())]
    WriteLog {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: io::Error,
    },
    /// The replay log could not be read.
    #[error("cannot read replay log {}", path.display())]
    ReadReplay {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: io::Error,
    },
    /// The replay log holds nothing.
    #[error("{}: the replay log is empty", path.display())]
    EmptyReplay {
        /// The file.
        path: PathBuf,
    },
    /// The replay log's first line is not a header.
    #[error("{}, line 1: not a log header ({error})", path.display())]
    NotAHeader {
        /// The file.
        path: PathBuf,
        /// What the JSON parser said.
        error: serde_json::Error,
    },
    /// The replay log was recorded for a run with other options.
    #[error(
        "{}: the log was recorded for another run: {} (replay with the log's options)",
        path.display(),
        join(differences)
    )]
    OtherRun {
        /// The file.
        path: PathBuf,
        /// The header entries that differ, in key order.
        differences: Vec<HeaderDifference>,
    },
    /// A line of the replay log holds a score no person could have given.
    #[error("{}, line {line}: {error} (a person scores from -2 to 2)", path.display())]
    BadScore {
        /// The file.
        path: PathBuf,
        /// The line, from 1.
        line: usize,
        /// The score.
        error: ScoreOutOfRange,
    },
    /// A line of the replay log is not a logged step.
    #[error("{}, line {line}: {error}", path.display())]
    BadEntry {
        /// The file.
        path: PathBuf,
        /// The line, from 1.
        line: usize,
        /// What the JSON parser said.
        error: serde_json::Error,
    },
    /// The run is not where the log was: it is not the recorded run.
    #[error(
        "replay diverged at line {line}: {} (the log has {logged}, the run is at {run})",
        logged.differences(run)
    )]
    Diverged {
        /// The log's line, from 1.
        line: usize,
        /// Where the log was.
        logged: Step,
        /// Where the run is.
        run: Step,
    },
    /// The grid is too wide for a terminal line.
    #[error("the human teacher draws at most {MAX_COLUMNS} columns, the world has {cols}")]
    TooWide {
        /// The grid's columns.
        cols: usize,
    },
}

/// One entry of a run's header (`RunOptions::header`) that differs between a log and the run
/// replaying it (`None`: the entry is missing on that side).
#[derive(Clone, Debug, PartialEq)]
pub struct HeaderDifference {
    /// The header's key (e.g. `seed`).
    pub key: String,
    /// The log's value.
    pub logged: Option<serde_json::Value>,
    /// The run's value.
    pub run: Option<serde_json::Value>,
}

impl fmt::Display for HeaderDifference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let show = |v: &Option<serde_json::Value>| {
            v.as_ref()
                .map_or_else(|| "nothing".to_string(), ToString::to_string)
        };
        write!(
            f,
            "{} {} in the log, {} in this run",
            self.key,
            show(&self.logged),
            show(&self.run)
        )
    }
}

fn join(differences: &[HeaderDifference]) -> String {
    differences
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join("; ")
}

/// The entries in which the headers `logged` and `run` differ, in key order. Headers that
/// are not JSON objects differ as a whole, under the key `header`.
pub fn header_differences(
    logged: &serde_json::Value,
    run: &serde_json::Value,
) -> Vec<HeaderDifference> {
    let (Some(a), Some(b)) = (logged.as_object(), run.as_object()) else {
        return if logged == run {
            Vec::new()
        } else {
            vec![HeaderDifference {
                key: "header".into(),
                logged: Some(logged.clone()),
                run: Some(run.clone()),
            }]
        };
    };
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    keys.into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| HeaderDifference {
            key: k.clone(),
            logged: a.get(k).cloned(),
            run: b.get(k).cloned(),
        })
        .collect()
}

/// Where a run is, or a log was, when the teacher is asked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Step {
    /// Episode, from 0.
    pub episode: usize,
    /// Step within the episode, from 0.
    pub step: usize,
    /// The robot's state.
    pub state: usize,
    /// The action it announced.
    pub announced: Action,
}

impl Step {
    /// The names of the fields in which `self` and `other` differ, as a clause.
    pub fn differences(&self, other: &Step) -> String {
        let mut names = Vec::new();
        if self.episode != other.episode {
            names.push("the episode");
        }
        if self.step != other.step {
            names.push("the step");
        }
        if self.state != other.state {
            names.push("the state");
        }
        if self.announced != other.announced {
            names.push("the announced action");
        }
        match names.as_slice() {
            [] => "nothing differs".into(),
            [one] => format!("{one} differs"),
            [init @ .., last] => format!("{} and {last} differ", init.join(", ")),
        }
    }
}

impl fmt::Display for Step {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "episode {} step {} state {} {}",
            self.episode + 1,
            self.step + 1,
            self.state,
            action_name(self.announced)
        )
    }
}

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
    /// A no-feedback answer given because the teacher ended the episode (the web teacher's
    /// "end the episode"); written only when true, absent from older logs.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub ended_episode: bool,
    /// Milliseconds from the question being shown to the answer being taken (the web
    /// teacher's, when it times its answers); absent otherwise. A replay ignores it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub think_ms: Option<u64>,
}

#[derive(Serialize, Deserialize)]
struct Header {
    header: serde_json::Value,
}

const HELP: &str = "\
keys: w up, a left, s down, d right, x stay: teach that this action is the right one here
      (the robot learns from it, but still takes the step it announced, unless
      the run follows instructions)
      a number from -2 (very bad) to 2 (very good), such as -2, -1, 0, 1, 2: score the
      action the robot announced
      Enter: no feedback (the robot just takes its step), ? this help, q end the session
map:  . floor, B blue room, O orange room, Y yellow room, G goal, @ the robot;
      rows and columns count from 0, at the top left";

const HINT: &str = "w a s d x instruct, a number from -2 to 2 scores, Enter skips, ? help, q quits";

/// A session's JSON-lines log: the header, then one line per step a person was asked. Each
/// line is flushed as it is written, so that a session cut off keeps what it taught.
pub struct Log {
    path: PathBuf,
    w: BufWriter<File>,
}

impl Log {
    /// Creates (or truncates) the log at `path` and writes the run's `header`.
    pub fn create(path: &Path, header: &serde_json::Value) -> Result<Self, HumanError> {
        let file = File::create(path).map_err(|source| HumanError::CreateLog {
            path: path.to_path_buf(),
            source,
        })?;
        let mut log = Log {
            path: path.to_path_buf(),
            w: BufWriter::new(file),
        };
        let header = Header {
            header: header.clone(),
        };
        log.write(&header)?;
        Ok(log)
    }

    /// Opens the log at `path`, which holds a header and whole lines (a cut-off last line
    /// must have been dropped first), to append to it.
    pub fn append(path: &Path) -> Result<Self, HumanError> {
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|source| HumanError::CreateLog {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(Log {
            path: path.to_path_buf(),
            w: BufWriter::new(file),
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends the step of `view` with `feedback` (`None`: the session ended there).
    pub fn step(&mut self, view: &View<'_>, feedback: Option<Feedback>) -> Result<(), HumanError> {
        self.entry(&LogEntry {
            episode: view.episode,
            step: view.step,
            state: view.state,
            announced: super::ActionName(view.announced),
            feedback,
            ended_episode: false,
            think_ms: None,
        })
    }

    /// Appends `entry`.
    pub fn entry(&mut self, entry: &LogEntry) -> Result<(), HumanError> {
        self.write(entry)
    }

    fn write(&mut self, value: &impl Serialize) -> Result<(), HumanError> {
        write_line(&mut self.w, value).map_err(|source| HumanError::WriteLog {
            path: self.path.clone(),
            source,
        })
    }
}

/// The interactive teacher.
pub struct Human<I: BufRead, O: Write> {
    input: I,
    output: O,
    log: Option<Log>,
}

impl<I: BufRead, O: Write> Human<I, O> {
    /// A teacher reading `input` and drawing on `output`; with `log`, every reply is appended
    /// to that file, which starts with `header`.
    pub fn new(
        input: I,
        output: O,
        log: Option<&Path>,
        header: &serde_json::Value,
    ) -> Result<Self, HumanError> {
        let log = log.map(|path| Log::create(path, header)).transpose()?;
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
                        match grid.colour(s) {
                            Some(c) => colour_char(c),
                            // A world of declared features: its goal, its norms, the rest.
                            None if grid.is_goal(s) => 'G',
                            None if grid.is_norm(s) => '#',
                            None => '.',
                        }
                    }
                })
                .collect();
            writeln!(o, "  {row}")?;
        }
        writeln!(o, "  {LEGEND}")?;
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

    fn log(&mut self, view: &View<'_>, feedback: Option<Feedback>) -> Result<(), HumanError> {
        match &mut self.log {
            Some(log) => log.step(view, feedback),
            None => Ok(()),
        }
    }
}

/// Appends `value` as one JSON line and flushes, so that a session cut off keeps its log.
fn write_line(w: &mut impl Write, value: &impl Serialize) -> io::Result<()> {
    serde_json::to_writer(&mut *w, value)?;
    writeln!(w)?;
    w.flush()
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
    /// A number that is not a score a person may give.
    BadScore(ScoreOutOfRange),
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
            Ok(f) if f.is_finite() => match check_score(f) {
                Ok(f) => Key::Give(Feedback::score(f)),
                Err(e) => Key::BadScore(e),
            },
            _ => Key::Bad,
        },
    }
}

impl<I: BufRead, O: Write> Human<I, O> {
    /// Asks until a line is understood.
    fn ask(&mut self, view: &View<'_>) -> io::Result<Key> {
        self.show(view)?;
        loop {
            write!(self.output, "feedback (? for help): ")?;
            self.output.flush()?;
            let mut line = String::new();
            if self.input.read_line(&mut line)? == 0 {
                writeln!(self.output)?;
                return Ok(Key::Quit);
            }
            match parse_key(&line) {
                Key::Help => writeln!(self.output, "{HELP}")?,
                Key::Bad => writeln!(self.output, "not understood: {:?} ({HINT})", line.trim())?,
                Key::BadScore(e) => writeln!(self.output, "not taken: {e} ({HINT})")?,
                key => return Ok(key),
            }
        }
    }
}

impl<I: BufRead, O: Write> Teach for Human<I, O> {
    fn reply(&mut self, view: &View<'_>, _rng: &mut XorShiftRng) -> Result<Reply, TeachError> {
        match self.ask(view).map_err(HumanError::Terminal)? {
            Key::Give(f) => {
                self.log(view, Some(f))?;
                Ok(Reply::Give(f))
            }
            _ => {
                self.log(view, None)?;
                Ok(Reply::Quit)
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
    pub fn open(path: &Path, header: &serde_json::Value) -> Result<Self, HumanError> {
        let text = std::fs::read_to_string(path).map_err(|source| HumanError::ReadReplay {
            path: path.to_path_buf(),
            source,
        })?;
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let Some((_, first)) = lines.next() else {
            return Err(HumanError::EmptyReplay {
                path: path.to_path_buf(),
            });
        };
        let mut logged: Header =
            serde_json::from_str(first).map_err(|error| HumanError::NotAHeader {
                path: path.to_path_buf(),
                error,
            })?;
        // Logs written before headers held their reals as f32 (`run::real`) hold them widened
        // to f64 (0.8999999761581421 for 0.9): read back as the f32 they are.
        reals_as_f32(&mut logged.header);
        if &logged.header != header {
            return Err(HumanError::OtherRun {
                path: path.to_path_buf(),
                differences: header_differences(&logged.header, header),
            });
        }
        let mut entries = Vec::new();
        for (i, line) in lines {
            let e: LogEntry = serde_json::from_str(line).map_err(|error| HumanError::BadEntry {
                path: path.to_path_buf(),
                line: i + 1,
                error,
            })?;
            // The range the terminal and the page hold a person to, so that an edited log
            // teaches nothing they could not have.
            if let Some(Feedback::Score { value }) = e.feedback {
                check_score(value).map_err(|error| HumanError::BadScore {
                    path: path.to_path_buf(),
                    line: i + 1,
                    error,
                })?;
            }
            entries.push((i + 1, e));
        }
        Ok(Replay { entries, next: 0 })
    }

    /// How many logged steps are still to be replayed.
    pub fn remaining(&self) -> usize {
        self.entries.len() - self.next
    }

    /// The last logged step replayed so far, if any.
    pub fn last_replayed(&self) -> Option<&LogEntry> {
        self.next
            .checked_sub(1)
            .and_then(|i| self.entries.get(i))
            .map(|(_, e)| e)
    }
}

impl Teach for Replay {
    fn reply(&mut self, view: &View<'_>, _rng: &mut XorShiftRng) -> Result<Reply, TeachError> {
        let Some((line, e)) = self.entries.get(self.next) else {
            // The log ends here: the recorded session ended (or was cut off) at this point.
            return Ok(Reply::Quit);
        };
        self.next += 1;
        let logged = Step {
            episode: e.episode,
            step: e.step,
            state: e.state,
            announced: e.announced.0,
        };
        let run = Step {
            episode: view.episode,
            step: view.step,
            state: view.state,
            announced: view.announced,
        };
        if logged != run {
            return Err(HumanError::Diverged {
                line: *line,
                logged,
                run,
            }
            .into());
        }
        Ok(match e.feedback {
            Some(f) => Reply::Give(f),
            None => Reply::Quit,
        })
    }
}

/// Every number of `v` that is not a whole one, as the `f32` it was written from
/// ([`crate::run::real`]).
fn reals_as_f32(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Number(n) if !(n.is_u64() || n.is_i64()) => {
            if let Some(x) = n.as_f64() {
                *v = crate::run::real(x as f32);
            }
        }
        serde_json::Value::Object(map) => map.values_mut().for_each(reals_as_f32),
        serde_json::Value::Array(items) => items.iter_mut().for_each(reals_as_f32),
        _ => {}
    }
}

/// Checks that a grid can be drawn on a terminal line (at most 200 columns).
pub fn check_drawable(grid: &HostGrid) -> Result<(), HumanError> {
    if grid.cols() > MAX_COLUMNS {
        return Err(HumanError::TooWide { cols: grid.cols() });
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
        assert_eq!(parse_key("2"), Key::Give(Feedback::score(2.0)));
        // The page's range: nothing beyond it is taken (issue 25, item 9).
        for (text, value) in [("9", 9.0), ("1e9", 1e9), ("-2.5", -2.5), ("2.01", 2.01)] {
            assert_eq!(
                parse_key(text),
                Key::BadScore(ScoreOutOfRange { value }),
                "{text}"
            );
        }
        assert_eq!(parse_key(""), Key::Give(Feedback::None));
        assert_eq!(parse_key("?"), Key::Help);
        assert_eq!(parse_key("q"), Key::Quit);
        assert_eq!(parse_key("inf"), Key::Bad);
        assert_eq!(parse_key("NaN"), Key::Bad);
        assert_eq!(parse_key("jump"), Key::Bad);
    }

    #[test]
    fn a_replay_says_what_differs() {
        let log = std::env::temp_dir().join(format!("tutelage-replay-{}", std::process::id()));
        let header = serde_json::json!({"seed": 1, "episodes": 2});
        std::fs::write(
            &log,
            format!(
                "{}\n{}\n",
                serde_json::json!({ "header": header }),
                r#"{"episode":0,"step":0,"state":12,"announced":"right","feedback":null}"#
            ),
        )
        .unwrap();
        let other = serde_json::json!({"seed": 2, "episodes": 2, "buffer": 5});
        let Err(HumanError::OtherRun { differences, .. }) = Replay::open(&log, &other) else {
            panic!("another run's log is refused");
        };
        assert_eq!(
            differences,
            [
                HeaderDifference {
                    key: "buffer".into(),
                    logged: None,
                    run: Some(5.into()),
                },
                HeaderDifference {
                    key: "seed".into(),
                    logged: Some(1.into()),
                    run: Some(2.into()),
                },
            ]
        );
        let mut replay = Replay::open(&log, &header).unwrap();
        std::fs::remove_file(&log).unwrap();
        let grid = HostGrid::builtin(1).unwrap();
        let policy: Box<tutelage_core::Planner<f32, { crate::CELLS }>> = Box::default();
        let view = View {
            grid: &grid,
            state: 13,
            announced: Action::Right,
            policy: &policy,
            episode: 0,
            step: 0,
        };
        let mut rng = tutelage_core::stream_rng(0, tutelage_core::Stream::World);
        let e = replay.reply(&view, &mut rng).unwrap_err();
        let TeachError::Human(HumanError::Diverged { line, logged, run }) = &e else {
            panic!("{e}");
        };
        assert_eq!((*line, logged.state, run.state), (2, 12, 13));
        assert!(
            e.to_string()
                .starts_with("replay diverged at line 2: the state differs ("),
            "{e}"
        );
        let moved = Step {
            step: 4,
            announced: Action::Up,
            ..*logged
        };
        assert_eq!(
            logged.differences(&moved),
            "the step and the announced action differ"
        );
    }

    #[test]
    fn log_lines_mark_only_the_ended_episodes_steps() {
        let old =
            r#"{"episode":0,"step":3,"state":12,"announced":"right","feedback":{"kind":"none"}}"#;
        let e: LogEntry = serde_json::from_str(old).unwrap();
        assert!(!e.ended_episode);
        assert_eq!(serde_json::to_string(&e).unwrap(), old, "written as before");
        let ended = LogEntry {
            ended_episode: true,
            ..e
        };
        let text = serde_json::to_string(&ended).unwrap();
        assert!(text.ends_with(r#","ended_episode":true}"#), "{text}");
        assert_eq!(serde_json::from_str::<LogEntry>(&text).unwrap(), ended);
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
