//! The output folder of `experiment` while its runs go on: checked before the first run,
//! written one finished run at a time, and gone on from when the same command comes again.
//!
//! - **Before the first run** the folder is created and `manifest.json` written (an
//!   unwritable `--out` is an error before any work).
//! - **Each run as it ends** is appended, whole, to `runs.partial.csv` (the rows of
//!   `runs.csv`, in the order the runs end); an interrupted sweep (Ctrl-C, a killed job) loses
//!   only the runs that were going on.
//! - **At the end** `runs.csv` is written in run order (curve, seed) and `runs.partial.csv`
//!   removed; `summary.json` and the plots follow.
//! - **The same command again** (same sweep, shard and build: the manifest says) goes on from
//!   the runs already done, by default, and says so ([`Found::Resumed`]): each run is fixed by
//!   its seed, so the outputs are the bytes of an uninterrupted sweep. A folder whose sweep is
//!   complete is just summarised again.
//! - **A folder holding other results** (another sweep, another shard, another build, or
//!   experiment outputs without a manifest) is refused before anything runs, unless
//!   [`Existing::Replace`] (`--replace`), which removes those outputs first, and only them.

use super::RunResult;
use super::shard::{self, Build, Manifest, Shard, ShardError};
use super::sweep::Sweep;
use std::collections::HashSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The file each run is appended to as it ends.
pub const PARTIAL: &str = "runs.partial.csv";

/// What to do with a folder that holds results already.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Existing {
    /// Go on from the runs of the same sweep done already; refuse other results.
    #[default]
    Resume,
    /// Remove whatever experiment outputs the folder holds, and start over.
    Replace,
}

/// What the folder held.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Found {
    /// No results: a new sweep.
    New,
    /// Runs of this sweep, done already: `done` of `runs` are not run again.
    Resumed {
        /// Runs found done.
        done: usize,
        /// This shard's runs.
        runs: usize,
    },
    /// Other results, removed ([`Existing::Replace`]): the files.
    Replaced {
        /// The files removed.
        removed: Vec<String>,
    },
}

/// Why the folder holds results that are not this sweep's.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Other {
    /// Another sweep's (the first difference found).
    Sweep(String),
    /// Another shard of this sweep, or the whole of it.
    Shard {
        /// The folder's.
        theirs: Shard,
        /// This command's.
        ours: Shard,
    },
    /// This sweep's runs, made by another build (their bits may differ).
    Build(Option<Build>),
    /// Experiment outputs without a readable manifest.
    NoManifest,
}

impl std::fmt::Display for Other {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Other::Sweep(what) => write!(f, "the results of a different sweep ({what})"),
            Other::Shard { theirs, ours } => {
                if theirs.is_whole() {
                    f.write_str("the results of this whole sweep")?;
                } else {
                    write!(
                        f,
                        "the results of shard {}/{} of this sweep",
                        theirs.k, theirs.n
                    )?;
                }
                if ours.is_whole() {
                    f.write_str(", not of the whole sweep")
                } else {
                    write!(f, ", not of shard {}/{}", ours.k, ours.n)
                }
            }
            Other::Build(theirs) => write!(
                f,
                "runs of this sweep made by {}, not by this build, {} (their bits may differ)",
                theirs
                    .as_ref()
                    .map_or_else(|| "an earlier release".to_string(), Build::to_string),
                Build::this()
            ),
            Other::NoManifest => f.write_str(
                "experiment outputs without a readable manifest.json (results of another \
                 sweep, or of none)",
            ),
        }
    }
}

/// The first difference between the folder's sweep and this one, in words.
fn difference(theirs: &Sweep, ours: &Sweep) -> String {
    let labels = |s: &Sweep| {
        s.curves
            .iter()
            .map(|c| format!("{:?}", c.label))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let panels = |s: &Sweep| {
        let mut p: Vec<&str> = Vec::new();
        for c in &s.curves {
            if !p.contains(&c.panel.as_str()) {
                p.push(&c.panel);
            }
        }
        p.join(", ")
    };
    if panels(theirs) != panels(ours) {
        format!("panels {} there, {} here", panels(theirs), panels(ours))
    } else if theirs.curves.len() != ours.curves.len()
        || theirs
            .curves
            .iter()
            .zip(&ours.curves)
            .any(|(a, b)| a.label != b.label || a.panel != b.panel)
    {
        format!("curves {} there, {} here", labels(theirs), labels(ours))
    } else if theirs.seeds != ours.seeds {
        format!("{} seeds there, {} here", theirs.seeds, ours.seeds)
    } else if theirs.episodes != ours.episodes {
        format!("{} episodes there, {} here", theirs.episodes, ours.episodes)
    } else {
        let curve = theirs
            .curves
            .iter()
            .zip(&ours.curves)
            .find(|(a, b)| a != b)
            .map_or_else(String::new, |(a, _)| format!(" of curve {:?}", a.label));
        format!("other settings{curve}")
    }
}

/// The files of an output folder that `experiment`, `merge` and `--replace` own.
fn is_output(name: &str) -> bool {
    matches!(
        name,
        "manifest.json"
            | "runs.csv"
            | "summary.json"
            | PARTIAL
            | "runs.csv.tmp"
            | "runs.partial.csv.tmp"
    ) || (name.starts_with("panel-") && name.ends_with(".svg"))
}

/// The experiment outputs in `dir`, sorted.
fn outputs(dir: &Path) -> Result<Vec<String>, ShardError> {
    let read = |source| ShardError::Read {
        path: dir.to_path_buf(),
        source,
    };
    let mut names = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(read)? {
        let entry = entry.map_err(read)?;
        if let Some(name) = entry.file_name().to_str()
            && is_output(name)
            && entry.file_type().map_err(read)?.is_file()
        {
            names.push(name.to_string());
        }
    }
    names.sort();
    Ok(names)
}

/// An output folder open for a sweep's runs.
pub struct Output {
    dir: PathBuf,
    done: Vec<RunResult>,
    partial: Mutex<std::fs::File>,
}

impl Output {
    /// Opens `dir` for this build's runs of `shard` of `sweep`: creates it, checks what it
    /// holds (see the module's docs), and writes the manifest and the runs found done (which
    /// also checks that it can be written), all before any run.
    pub fn open(
        dir: &Path,
        sweep: &Sweep,
        shard: Shard,
        existing: Existing,
    ) -> Result<(Self, Found), ShardError> {
        Self::open_as(dir, sweep, shard, Build::this(), existing)
    }

    /// [`Output::open`] for the results of `made_by`.
    pub fn open_as(
        dir: &Path,
        sweep: &Sweep,
        shard: Shard,
        made_by: Build,
        existing: Existing,
    ) -> Result<(Self, Found), ShardError> {
        std::fs::create_dir_all(dir).map_err(|source| ShardError::CreateDir {
            path: dir.to_path_buf(),
            source,
        })?;
        let held = outputs(dir)?;
        let mut found = Found::New;
        let mut done = Vec::new();
        if !held.is_empty() {
            match (existing, Self::compare(dir, sweep, shard, &made_by)) {
                (Existing::Replace, _) => {
                    for name in &held {
                        let path = dir.join(name);
                        std::fs::remove_file(&path)
                            .map_err(|source| ShardError::Write { path, source })?;
                    }
                    found = Found::Replaced { removed: held };
                }
                (Existing::Resume, Err(other)) => {
                    return Err(ShardError::OtherResults {
                        dir: dir.to_path_buf(),
                        other,
                    });
                }
                (Existing::Resume, Ok(())) => {
                    done = done_runs(dir, sweep, shard)?;
                    found = Found::Resumed {
                        done: done.len(),
                        runs: (0..sweep.runs()).filter(|&i| shard.owns(i)).count(),
                    };
                }
            }
        }
        let manifest = Manifest {
            sweep: sweep.clone(),
            shard,
            made_by: Some(made_by),
        };
        shard::write_manifest(dir, &manifest)?;
        // The runs done, written again whole (a run cut short by an interruption is dropped);
        // each run that ends is appended.
        let path = dir.join(PARTIAL);
        write_atomically(&path, |w| shard::write_csv(w, &done))?;
        let partial = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(|source| ShardError::Write { path, source })?;
        let output = Output {
            dir: dir.to_path_buf(),
            done,
            partial: Mutex::new(partial),
        };
        Ok((output, found))
    }

    /// Whether `dir`'s manifest is this sweep's, this shard's and this build's.
    fn compare(dir: &Path, sweep: &Sweep, shard: Shard, made_by: &Build) -> Result<(), Other> {
        let m = shard::read_manifest(dir).map_err(|_| Other::NoManifest)?;
        if m.sweep != *sweep {
            return Err(Other::Sweep(difference(&m.sweep, sweep)));
        }
        if m.shard != shard {
            return Err(Other::Shard {
                theirs: m.shard,
                ours: shard,
            });
        }
        if m.made_by.as_ref() != Some(made_by) {
            return Err(Other::Build(m.made_by));
        }
        Ok(())
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The runs found done when the folder was opened.
    pub fn done(&self) -> &[RunResult] {
        &self.done
    }

    /// Whether run `(curve, seed)` was found done.
    pub fn done_set(&self) -> HashSet<(usize, u64)> {
        self.done.iter().map(|r| (r.curve, r.seed)).collect()
    }

    /// Appends a finished run to `runs.partial.csv`, whole, in one write.
    pub fn record(&self, run: &RunResult) -> Result<(), ShardError> {
        let path = || self.dir.join(PARTIAL);
        let mut rows = Vec::new();
        shard::write_rows(&mut rows, std::slice::from_ref(run)).map_err(|e| ShardError::Write {
            path: path(),
            source: e.into(),
        })?;
        let mut file = self.partial.lock().unwrap_or_else(|e| e.into_inner());
        file.write_all(&rows).map_err(|source| ShardError::Write {
            path: path(),
            source,
        })
    }

    /// All runs have ended: writes `runs.csv` of `results` (every run of the shard, in run
    /// order) and removes `runs.partial.csv`.
    pub fn complete(self, results: &[RunResult]) -> Result<(), ShardError> {
        write_atomically(&self.dir.join("runs.csv"), |w| shard::write_csv(w, results))?;
        let path = self.dir.join(PARTIAL);
        drop(self.partial);
        std::fs::remove_file(&path).map_err(|source| ShardError::Write { path, source })
    }
}

/// Writes `path` through a temporary file renamed over it: a reader (or an interruption)
/// sees the old file or the new one, never a part.
fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<(), csv::Error>,
) -> Result<(), ShardError> {
    let err = |source| ShardError::Write {
        path: path.to_path_buf(),
        source,
    };
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let file = std::fs::File::create(&tmp).map_err(err)?;
    let mut w = std::io::BufWriter::new(file);
    write(&mut w).map_err(|e| err(e.into()))?;
    w.into_inner()
        .map_err(|e| err(e.into_error()))?
        .sync_all()
        .map_err(err)?;
    std::fs::rename(&tmp, path).map_err(err)
}

/// The runs of this sweep's shard that `dir` holds done: all of `runs.csv` if the sweep was
/// completed, else the whole runs of `runs.partial.csv` (a last run cut short, by a last line
/// cut short or missing episodes, is dropped, to run again).
fn done_runs(dir: &Path, sweep: &Sweep, shard: Shard) -> Result<Vec<RunResult>, ShardError> {
    let complete = dir.join("runs.csv");
    let (path, text) = match std::fs::read(&complete) {
        Ok(text) => (complete, text),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let partial = dir.join(PARTIAL);
            match std::fs::read(&partial) {
                Ok(mut text) => {
                    // Only whole lines: an interrupted append leaves a part of one.
                    let whole = text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
                    text.truncate(whole);
                    (partial, text)
                }
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
                Err(source) => {
                    return Err(ShardError::Read {
                        path: partial,
                        source,
                    });
                }
            }
        }
        Err(source) => {
            return Err(ShardError::Read {
                path: complete,
                source,
            });
        }
    };
    if text.is_empty() {
        return Ok(Vec::new());
    }
    let mut runs = shard::read_csv(&text[..], &path)?;
    let mut seen = HashSet::new();
    // A run cut short is run again (and a run written twice counted once).
    runs.retain(|r| r.episodes.len() == sweep.episodes && seen.insert((r.curve, r.seed)));
    for r in &runs {
        // Bounds first: the index of a row's run is only computed for a run of this sweep (a
        // damaged file's huge curve number must not overflow).
        let owned = r.curve < sweep.curves.len()
            && r.seed < sweep.seeds
            && shard.owns(r.curve * sweep.seeds as usize + r.seed as usize);
        if !owned {
            return Err(ShardError::NotTheShards {
                dir: dir.to_path_buf(),
                curve: r.curve,
                seed: r.seed,
                k: shard.k,
                n: shard.n,
            });
        }
    }
    Ok(runs)
}
