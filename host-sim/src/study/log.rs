//! What a study writes to its output directory, and how it is read back (on a restart, and
//! by the report).
//!
//! ```text
//! DIR/study.toml                      the study file as served (a restart must serve the same)
//! DIR/experimenter.token              the experimenter page's token
//! DIR/start.token                     the start page's token
//! DIR/participants/CODE/participant.json
//!                                     code, number (order of arrival), token, blocks
//! DIR/participants/CODE/block-K.jsonl the teaching log of block K (from 1): the web
//!                                     pendant's log, which `train --replay` takes
//! DIR/participants/CODE/responses.jsonl
//!                                     consent, questionnaire answers, each episode's
//!                                     record, blocks done, pauses
//! ```
//!
//! Every line is written and flushed before the page is told it was taken; a line cut off
//! by a killed process (no newline at its end) was never acknowledged and is dropped when
//! the file is opened again ([`repair`]). `participant.json` is replaced whole (written
//! beside it, then renamed), so that it is either the old or the new one.
//!
//! Nothing about the person is written but their code and what the study's questionnaire
//! asks: no name, no address, no browser or network details.

use serde::{Deserialize, Serialize};
use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use super::config::Response;

/// Why the output directory cannot be written or read.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// A file cannot be written.
    #[error("cannot write {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: io::Error,
    },
    /// A file cannot be read.
    #[error("cannot read {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: io::Error,
    },
    /// A file holds something that is not what the study writes.
    #[error("{}, line {line}: {error}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The line, from 1.
        line: usize,
        /// What the JSON parser said.
        error: serde_json::Error,
    },
    /// The directory holds another study.
    #[error(
        "{} holds the output of another study file (its study.toml differs): serve this study into a new directory",
        dir.display()
    )]
    OtherStudy {
        /// The directory.
        dir: PathBuf,
    },
}

/// One participant's fixed facts (`participant.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParticipantRecord {
    /// The code (the participant's name in the study).
    pub code: String,
    /// Order of arrival, from 0: the assignment's and the seed rule's number.
    pub number: usize,
    /// The token of the participant's link.
    pub token: String,
    /// The conditions of the blocks, by name, in order.
    pub blocks: Vec<String>,
}

/// One line of `responses.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ResponseLine {
    /// The participant agreed to the consent text.
    Consent {
        /// Milliseconds since the Unix epoch.
        at_ms: u64,
    },
    /// The questionnaire after an episode.
    Episode {
        /// The block, from 0.
        block: usize,
        /// The episode, from 0.
        episode: usize,
        /// The answers, in the study's item order.
        answers: Vec<(String, Response)>,
        /// Milliseconds from showing the questionnaire to its answer.
        think_ms: u64,
        /// Milliseconds since the Unix epoch.
        at_ms: u64,
    },
    /// The questionnaire at the end.
    End {
        /// The answers, in the study's item order.
        answers: Vec<(String, Response)>,
        /// Milliseconds from showing the questionnaire to its answer.
        think_ms: u64,
        /// Milliseconds since the Unix epoch.
        at_ms: u64,
    },
    /// An episode of a block ended: the run's record of it (goal success, violations,
    /// feedback counts, weights), which the report's replay of the block's log must
    /// reproduce exactly.
    Learnt {
        /// The block, from 0.
        block: usize,
        /// The episode, from 0.
        episode: usize,
        /// The [`crate::run::EpisodeRecord`] as its JSON text: kept as text, so that the
        /// replay's record is compared with it character for character (the shortest
        /// decimal of every float: equal text is equal bits).
        record: String,
    },
    /// A block's run is over (its episodes done, or the session ended).
    BlockDone {
        /// The block, from 0.
        block: usize,
        /// Whether the experimenter ended it (or the participant quit).
        ended: bool,
    },
    /// The experimenter paused (`true`) or resumed (`false`) the session.
    Paused {
        /// Paused or not.
        paused: bool,
        /// Milliseconds since the Unix epoch.
        at_ms: u64,
    },
    /// The experimenter ended the session.
    Ended {
        /// Milliseconds since the Unix epoch.
        at_ms: u64,
    },
}

/// Milliseconds since the Unix epoch (0 on a clock before it).
pub fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// The directory of participant `code` under the output directory `dir`.
pub fn participant_dir(dir: &Path, code: &str) -> PathBuf {
    dir.join("participants").join(code)
}

/// The teaching log of block `block` (from 0) in a participant's directory.
pub fn block_log(pdir: &Path, block: usize) -> PathBuf {
    pdir.join(format!("block-{}.jsonl", block + 1))
}

/// The responses file in a participant's directory.
pub fn responses_file(pdir: &Path) -> PathBuf {
    pdir.join("responses.jsonl")
}

fn write_err(path: &Path) -> impl FnOnce(io::Error) -> LogError + '_ {
    move |source| LogError::Write {
        path: path.to_path_buf(),
        source,
    }
}

fn read_err(path: &Path) -> impl FnOnce(io::Error) -> LogError + '_ {
    move |source| LogError::Read {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `text` to `path` whole: to a file beside it, synced, then renamed over it.
pub fn replace(path: &Path, text: &str) -> Result<(), LogError> {
    let tmp = path.with_extension("tmp");
    let mut f = File::create(&tmp).map_err(write_err(&tmp))?;
    f.write_all(text.as_bytes())
        .and_then(|()| f.sync_all())
        .map_err(write_err(&tmp))?;
    fs::rename(&tmp, path).map_err(write_err(path))
}

/// Prepares `dir` for `study_text`: creates it, or checks that it holds the same study.
pub fn open_dir(dir: &Path, study_text: &str) -> Result<(), LogError> {
    fs::create_dir_all(dir.join("participants")).map_err(write_err(dir))?;
    let study = dir.join("study.toml");
    match fs::read_to_string(&study) {
        Ok(text) if text == study_text => Ok(()),
        Ok(_) => Err(LogError::OtherStudy {
            dir: dir.to_path_buf(),
        }),
        Err(e) if e.kind() == io::ErrorKind::NotFound => replace(&study, study_text),
        Err(e) => Err(read_err(&study)(e)),
    }
}

/// The token kept in `dir`'s file `name`: the one it holds, or `fresh`, written there.
pub fn token(dir: &Path, name: &str, fresh: &str) -> Result<String, LogError> {
    let file = dir.join(name);
    match fs::read_to_string(&file) {
        Ok(t) if !t.trim().is_empty() => Ok(t.trim().to_string()),
        Ok(_) => replace(&file, fresh).map(|()| fresh.to_string()),
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            replace(&file, fresh).map(|()| fresh.to_string())
        }
        Err(e) => Err(read_err(&file)(e)),
    }
}

/// Writes a new participant's directory and record.
pub fn create_participant(dir: &Path, record: &ParticipantRecord) -> Result<(), LogError> {
    let pdir = participant_dir(dir, &record.code);
    fs::create_dir_all(&pdir).map_err(write_err(&pdir))?;
    let text = serde_json::to_string_pretty(record).unwrap_or_default();
    replace(&pdir.join("participant.json"), &text)
}

/// Every participant in `dir`, in order of arrival.
pub fn participants(dir: &Path) -> Result<Vec<ParticipantRecord>, LogError> {
    let root = dir.join("participants");
    let mut out = Vec::new();
    let entries = match fs::read_dir(&root) {
        Ok(e) => e,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(out),
        Err(e) => return Err(read_err(&root)(e)),
    };
    for entry in entries {
        let entry = entry.map_err(read_err(&root))?;
        let file = entry.path().join("participant.json");
        let text = match fs::read_to_string(&file) {
            Ok(t) => t,
            // A directory whose record was never written: the join was not acknowledged.
            Err(e) if e.kind() == io::ErrorKind::NotFound => continue,
            Err(e) => return Err(read_err(&file)(e)),
        };
        let record: ParticipantRecord =
            serde_json::from_str(&text).map_err(|error| LogError::Parse {
                path: file.clone(),
                line: 1,
                error,
            })?;
        out.push(record);
    }
    out.sort_by_key(|r| r.number);
    Ok(out)
}

/// Drops a last line that has no newline (cut off by a killed process: never acknowledged),
/// so that appending goes on from a whole line. A file that does not exist is left so.
pub fn repair(path: &Path) -> Result<(), LogError> {
    let text = match fs::read(path) {
        Ok(t) => t,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(read_err(path)(e)),
    };
    if text.is_empty() || text.ends_with(b"\n") {
        return Ok(());
    }
    let keep = text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let f = OpenOptions::new()
        .write(true)
        .open(path)
        .map_err(write_err(path))?;
    f.set_len(keep as u64).map_err(write_err(path))
}

/// The responses file of a participant, appended line by line.
pub struct Responses {
    path: PathBuf,
    file: File,
}

impl Responses {
    /// Opens (or creates) the file at `path` for appending, after [`repair`].
    pub fn open(path: &Path) -> Result<Responses, LogError> {
        repair(path)?;
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(write_err(path))?;
        Ok(Responses {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Appends `line` in one write, and flushes it to the system before returning.
    pub fn write(&mut self, line: &ResponseLine) -> Result<(), LogError> {
        let mut text = serde_json::to_string(line).unwrap_or_default();
        text.push('\n');
        self.file
            .write_all(text.as_bytes())
            .and_then(|()| self.file.flush())
            .map_err(write_err(&self.path))
    }
}

/// The lines of the responses file at `path` (none if it does not exist).
pub fn read_responses(path: &Path) -> Result<Vec<ResponseLine>, LogError> {
    let text = match fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(read_err(path)(e)),
    };
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        // A cut-off last line was never acknowledged.
        if i + 1 == text.lines().count() && !text.ends_with('\n') {
            break;
        }
        out.push(serde_json::from_str(line).map_err(|error| LogError::Parse {
            path: path.to_path_buf(),
            line: i + 1,
            error,
        })?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cut_off_line_is_dropped_and_appending_goes_on() {
        let dir = std::env::temp_dir().join(format!("tutelage-study-log-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.jsonl");
        fs::write(
            &path,
            "{\"kind\":\"consent\",\"at_ms\":1}\n{\"kind\":\"cons",
        )
        .unwrap();
        assert_eq!(read_responses(&path).unwrap().len(), 1);
        let mut r = Responses::open(&path).unwrap();
        r.write(&ResponseLine::Ended { at_ms: 2 }).unwrap();
        let lines = read_responses(&path).unwrap();
        assert_eq!(
            lines,
            [
                ResponseLine::Consent { at_ms: 1 },
                ResponseLine::Ended { at_ms: 2 }
            ]
        );
        fs::remove_dir_all(&dir).unwrap();
    }
}
