//! Sharding (`--shard K/N`), the per-run CSV rows and the manifest of an output folder, and
//! `merge` of shard outputs.
//!
//! Run `i` of a sweep (curve-major: `i = curve * seeds + seed`) belongs to shard `K/N` when
//! `i mod N = K - 1`. Every output folder holds `manifest.json` (the sweep and the shard) and
//! `runs.csv` (one row per run and episode, sorted by curve, seed, episode). `merge` checks
//! that the folders hold the same sweep and every shard exactly once, and writes the same
//! `runs.csv`, `summary.json` and plots an unsharded run writes: floats are written in Rust's
//! shortest round-trip form, so reading them back gives the same bits.

use super::sweep::Sweep;
use super::{ExperimentError, Report, RunResult, finish};
use crate::run::EpisodeRecord;
use serde::{Deserialize, Serialize, Serializer};
use std::fmt::Display;
use std::io::{self, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// A shard that does not parse, a shard folder that cannot be written or read, or shards that
/// do not make up their sweep.
#[derive(Debug, thiserror::Error)]
pub enum ShardError {
    /// Not `K/N` with `1 <= K <= N`.
    #[error("a shard is K/N with 1 <= K <= N, e.g. 3/10; got {text:?}")]
    Parse {
        /// The text.
        text: String,
    },
    /// The output folder could not be created.
    #[error("cannot create {}", path.display())]
    CreateDir {
        /// The folder.
        path: PathBuf,
        /// Why.
        #[source]
        source: io::Error,
    },
    /// A file could not be written.
    #[error("cannot write {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: io::Error,
    },
    /// The folder has no manifest.
    #[error("cannot read {} (not an experiment output?)", path.display())]
    NoManifest {
        /// The manifest's path.
        path: PathBuf,
        /// Why.
        #[source]
        source: io::Error,
    },
    /// The manifest is not a manifest.
    #[error("{}: {error}", path.display())]
    Manifest {
        /// The manifest's path.
        path: PathBuf,
        /// What the JSON parser said.
        error: serde_json::Error,
    },
    /// A file could not be read.
    #[error("cannot read {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: io::Error,
    },
    /// The CSV file does not start with the header of `runs.csv`.
    #[error("{}: not a runs.csv (unexpected header)", path.display())]
    Header {
        /// The file.
        path: PathBuf,
    },
    /// A row of the CSV file is not a run's episode (`line` from 1, when known).
    #[error("{}{}: {}", path.display(), line.map(|l| format!(", line {l}")).unwrap_or_default(), csv_reason(error))]
    Row {
        /// The file.
        path: PathBuf,
        /// The line.
        line: Option<u64>,
        /// What the CSV reader said.
        error: csv::Error,
    },
    /// `merge` without folders.
    #[error("merge needs at least one shard folder")]
    NoFolders,
    /// A folder of another sweep.
    #[error("{}: holds a different sweep than {}", dir.display(), first.display())]
    DifferentSweep {
        /// The folder.
        dir: PathBuf,
        /// The first folder.
        first: PathBuf,
    },
    /// Shards made by different builds (their bits may differ).
    #[error(
        "{}: made by {}, but {} was made by {} (shards of one sweep must come from one build)",
        dir.display(), describe(theirs), first.display(), describe(ours)
    )]
    OtherBuild {
        /// The folder.
        dir: PathBuf,
        /// Its build.
        theirs: Box<Option<Build>>,
        /// The first folder.
        first: PathBuf,
        /// The first folder's build.
        ours: Box<Option<Build>>,
    },
    /// A shard of another split.
    #[error("{}: shard {k}/{n} does not belong to a split into {split}", dir.display())]
    OtherSplit {
        /// The folder.
        dir: PathBuf,
        /// Its shard.
        k: usize,
        /// Its number of shards.
        n: usize,
        /// The first folder's number of shards.
        split: usize,
    },
    /// A shard given twice.
    #[error("{}: shard {k}/{n} is given twice", dir.display())]
    Twice {
        /// The folder.
        dir: PathBuf,
        /// The shard.
        k: usize,
        /// The number of shards.
        n: usize,
    },
    /// A run that its folder's shard does not own.
    #[error("{}: run (curve {curve}, seed {seed}) is not shard {k}/{n}'s", dir.display())]
    NotTheShards {
        /// The folder.
        dir: PathBuf,
        /// The run's curve.
        curve: usize,
        /// The run's seed.
        seed: u64,
        /// The folder's shard.
        k: usize,
        /// The number of shards.
        n: usize,
    },
    /// Shards not given.
    #[error("shards missing: {}", missing.iter().map(|k| format!("{k}/{n}")).collect::<Vec<_>>().join(", "))]
    Missing {
        /// The missing shards' `K`.
        missing: Vec<usize>,
        /// The number of shards.
        n: usize,
    },
    /// An output folder that holds results this command would mix with its own (the caller
    /// says how to replace them: `--replace` on the command line).
    #[error("{} holds {other}", dir.display())]
    OtherResults {
        /// The folder.
        dir: PathBuf,
        /// What it holds.
        other: super::output::Other,
    },
    /// The shards hold another number of runs than the sweep has.
    #[error("the shards hold {held} runs, the sweep has {runs}")]
    RunCount {
        /// Runs in the shards.
        held: usize,
        /// Runs of the sweep.
        runs: usize,
    },
}

/// What a CSV error says, without the reader's own position (the caller gives the line).
fn csv_reason(e: &csv::Error) -> String {
    match e.kind() {
        csv::ErrorKind::UnequalLengths {
            expected_len, len, ..
        } => format!("expected {expected_len} fields, found {len}"),
        csv::ErrorKind::Deserialize { err, .. } => match err.field() {
            Some(j) => format!(
                "field {} ({}): {}",
                j + 1,
                CSV_FIELDS.get(j as usize).unwrap_or(&"?"),
                err.kind()
            ),
            None => err.kind().to_string(),
        },
        _ => e.to_string(),
    }
}

/// Shard `k` of `n` (1-based).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, `1..=n`.
    pub k: usize,
    /// Number of shards.
    pub n: usize,
}

impl Shard {
    /// The whole sweep.
    pub const WHOLE: Shard = Shard { k: 1, n: 1 };

    /// Whether run `i` is this shard's.
    pub fn owns(&self, i: usize) -> bool {
        i % self.n == self.k - 1
    }

    /// Whether this is the whole sweep.
    pub fn is_whole(&self) -> bool {
        self.n == 1
    }
}

impl FromStr for Shard {
    type Err = ShardError;
    fn from_str(text: &str) -> Result<Self, ShardError> {
        let bad = || ShardError::Parse {
            text: text.to_string(),
        };
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let k: usize = k.trim().parse().map_err(|_| bad())?;
        let n: usize = n.trim().parse().map_err(|_| bad())?;
        if k == 0 || k > n {
            return Err(bad());
        }
        Ok(Shard { k, n })
    }
}

/// `manifest.json`: what an output folder holds.
#[derive(Serialize, Deserialize)]
pub(super) struct Manifest {
    pub(super) sweep: Sweep,
    pub(super) shard: Shard,
    /// Which build made the results (absent in outputs of earlier releases).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) made_by: Option<Build>,
}

/// The build that produced an output: host-sim's version and the commit it was built from.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Build {
    /// host-sim's package version.
    pub version: String,
    /// The commit (`-modified` if the sources differed from it).
    pub commit: String,
}

impl Build {
    /// This build.
    pub fn this() -> Self {
        Build {
            version: env!("CARGO_PKG_VERSION").into(),
            commit: env!("TUTELAGE_COMMIT").into(),
        }
    }
}

impl std::fmt::Display for Build {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "host-sim {} (commit {})", self.version, self.commit)
    }
}

/// The columns of `runs.csv`, in order (the fields of its rows).
pub const CSV_FIELDS: [&str; 18] = [
    "curve",
    "seed",
    "episode",
    "steps",
    "reached_goal",
    "goal_success",
    "violations",
    "instructions",
    "scores",
    "asked",
    "epic",
    "nll",
    "w_white",
    "w_blue",
    "w_orange",
    "w_yellow",
    "w_green",
    "fits_apart",
];

/// One row of `runs.csv`: one episode of one run. Floats are written as Rust's `{}` writes
/// them (the shortest text that reads back to the same bits, never in exponent form), as every
/// `runs.csv` so far has them; the csv crate's own float format would write `1.0` and `1e-7`.
/// `reached_goal` is 0 or 1; `fits_apart` is empty for a run with one teacher.
#[derive(Debug, Serialize, Deserialize)]
struct Row {
    curve: usize,
    seed: u64,
    episode: usize,
    steps: usize,
    reached_goal: u8,
    #[serde(serialize_with = "display")]
    goal_success: f32,
    #[serde(serialize_with = "display")]
    violations: f32,
    instructions: usize,
    scores: usize,
    asked: usize,
    #[serde(serialize_with = "display")]
    epic: f64,
    #[serde(serialize_with = "display")]
    nll: f32,
    #[serde(serialize_with = "display")]
    w_white: f32,
    #[serde(serialize_with = "display")]
    w_blue: f32,
    #[serde(serialize_with = "display")]
    w_orange: f32,
    #[serde(serialize_with = "display")]
    w_yellow: f32,
    #[serde(serialize_with = "display")]
    w_green: f32,
    #[serde(serialize_with = "display_some")]
    fits_apart: Option<f64>,
}

fn display<S: Serializer, T: Display>(x: &T, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(x)
}

fn display_some<S: Serializer, T: Display>(x: &Option<T>, s: S) -> Result<S::Ok, S::Error> {
    match x {
        Some(x) => s.collect_str(x),
        None => s.serialize_str(""),
    }
}

impl Row {
    fn new(r: &RunResult, e: &EpisodeRecord) -> Self {
        // The first five features' weights: a colour world's colours (a world of more
        // features keeps only these in runs.csv).
        let w = |f: usize| e.weights.get(f).copied().unwrap_or(0.0);
        let [w_white, w_blue, w_orange, w_yellow, w_green] = [0, 1, 2, 3, 4].map(w);
        Row {
            curve: r.curve,
            seed: r.seed,
            episode: e.episode,
            steps: e.steps,
            reached_goal: u8::from(e.reached_goal),
            goal_success: e.goal_success,
            violations: e.violations,
            instructions: e.instructions,
            scores: e.scores,
            asked: e.asked,
            epic: e.epic,
            nll: e.nll,
            w_white,
            w_blue,
            w_orange,
            w_yellow,
            w_green,
            fits_apart: e.fits_apart,
        }
    }

    fn episode(&self) -> EpisodeRecord {
        EpisodeRecord {
            episode: self.episode,
            steps: self.steps,
            reached_goal: self.reached_goal != 0,
            goal_success: self.goal_success,
            violations: self.violations,
            instructions: self.instructions,
            scores: self.scores,
            asked: self.asked,
            weights: vec![
                self.w_white,
                self.w_blue,
                self.w_orange,
                self.w_yellow,
                self.w_green,
            ],
            epic: self.epic,
            nll: self.nll,
            // The fits' own weights are not in runs.csv, only how far apart they are.
            fits: Vec::new(),
            fits_apart: self.fits_apart,
        }
    }
}

/// Writes `results` as `runs.csv` to `out`: the header (also when there are no results), then
/// one row per run and episode in the order given.
pub fn write_csv(out: impl Write, results: &[RunResult]) -> Result<(), csv::Error> {
    // The header is written by hand: the crate writes it only with a first row.
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(out);
    w.write_record(CSV_FIELDS)?;
    rows(&mut w, results)
}

/// Writes the rows of `results` without the header (what follows a header already written).
pub fn write_rows(out: impl Write, results: &[RunResult]) -> Result<(), csv::Error> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(out);
    rows(&mut w, results)
}

fn rows<W: Write>(w: &mut csv::Writer<W>, results: &[RunResult]) -> Result<(), csv::Error> {
    for r in results {
        for e in &r.episodes {
            w.serialize(Row::new(r, e))?;
        }
    }
    w.flush()?;
    Ok(())
}

/// Reads [`write_csv`]'s text back; `path` names it in errors.
pub fn read_csv(input: impl Read, path: &Path) -> Result<Vec<RunResult>, ShardError> {
    let row_error = |error: csv::Error| ShardError::Row {
        path: path.to_path_buf(),
        line: error.position().map(csv::Position::line),
        error,
    };
    let mut reader = csv::Reader::from_reader(input);
    let header = reader.headers().map_err(row_error)?;
    if !header.iter().eq(CSV_FIELDS) {
        return Err(ShardError::Header {
            path: path.to_path_buf(),
        });
    }
    let mut out: Vec<RunResult> = Vec::new();
    for row in reader.deserialize::<Row>() {
        let row = row.map_err(row_error)?;
        let rec = row.episode();
        match out.last_mut() {
            Some(r) if r.curve == row.curve && r.seed == row.seed => r.episodes.push(rec),
            _ => out.push(RunResult {
                curve: row.curve,
                seed: row.seed,
                episodes: vec![rec],
            }),
        }
    }
    Ok(out)
}

/// Writes `manifest.json` and `runs.csv` of one shard's results into `dir`.
pub fn write_shard(
    dir: &Path,
    sweep: &Sweep,
    shard: Shard,
    made_by: Option<&Build>,
    results: &[RunResult],
) -> Result<(), ShardError> {
    std::fs::create_dir_all(dir).map_err(|source| ShardError::CreateDir {
        path: dir.to_path_buf(),
        source,
    })?;
    let manifest = Manifest {
        sweep: sweep.clone(),
        shard,
        made_by: made_by.cloned(),
    };
    write_manifest(dir, &manifest)?;
    let write = |path: &Path, source| ShardError::Write {
        path: path.to_path_buf(),
        source,
    };
    let c = dir.join("runs.csv");
    let file = std::fs::File::create(&c).map_err(|e| write(&c, e))?;
    write_csv(BufWriter::new(file), results).map_err(|e| write(&c, e.into()))?;
    Ok(())
}

/// Writes `dir/manifest.json`.
pub(super) fn write_manifest(dir: &Path, manifest: &Manifest) -> Result<(), ShardError> {
    let m = dir.join("manifest.json");
    let write = |source| ShardError::Write {
        path: m.clone(),
        source,
    };
    let json = serde_json::to_string_pretty(manifest).map_err(|e| write(e.into()))?;
    std::fs::write(&m, json + "\n").map_err(write)
}

/// Reads `dir/manifest.json`.
pub(super) fn read_manifest(dir: &Path) -> Result<Manifest, ShardError> {
    let m = dir.join("manifest.json");
    let text = std::fs::read_to_string(&m).map_err(|source| ShardError::NoManifest {
        path: m.clone(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|error| ShardError::Manifest { path: m, error })
}

fn read_dir(dir: &Path) -> Result<(Manifest, Vec<RunResult>), ShardError> {
    let manifest = read_manifest(dir)?;
    let c = dir.join("runs.csv");
    let file = std::fs::File::open(&c).map_err(|source| ShardError::Read {
        path: c.clone(),
        source,
    })?;
    let results = read_csv(io::BufReader::new(file), &c)?;
    Ok((manifest, results))
}

/// Merges shard folders into `out`: the sweep's `manifest.json`, `runs.csv`, `summary.json`
/// and plots, as an unsharded run would have written them.
pub fn merge(dirs: &[&Path], out: &Path) -> Result<(Sweep, Report), ExperimentError> {
    if dirs.is_empty() {
        return Err(ShardError::NoFolders.into());
    }
    let mut sweep: Option<Sweep> = None;
    let mut made_by: Option<Build> = None;
    let mut n = 0;
    let mut seen: Vec<usize> = Vec::new();
    let mut all: Vec<RunResult> = Vec::new();
    for dir in dirs {
        let (m, results) = read_dir(dir)?;
        let at = dir.to_path_buf();
        match &sweep {
            None => {
                n = m.shard.n;
                sweep = Some(m.sweep);
                made_by = m.made_by;
            }
            Some(s) => {
                if m.made_by != made_by {
                    return Err(ShardError::OtherBuild {
                        dir: at,
                        theirs: Box::new(m.made_by),
                        first: dirs[0].to_path_buf(),
                        ours: Box::new(made_by),
                    }
                    .into());
                }
                if *s != m.sweep {
                    return Err(ShardError::DifferentSweep {
                        dir: at,
                        first: dirs[0].to_path_buf(),
                    }
                    .into());
                }
                if m.shard.n != n {
                    return Err(ShardError::OtherSplit {
                        dir: at,
                        k: m.shard.k,
                        n: m.shard.n,
                        split: n,
                    }
                    .into());
                }
            }
        }
        if seen.contains(&m.shard.k) {
            return Err(ShardError::Twice {
                dir: at,
                k: m.shard.k,
                n,
            }
            .into());
        }
        seen.push(m.shard.k);
        let s = sweep.as_ref().unwrap_or_else(|| unreachable!());
        for r in &results {
            let i = r.curve * s.seeds as usize + r.seed as usize;
            if r.curve >= s.curves.len() || r.seed >= s.seeds || !m.shard.owns(i) {
                return Err(ShardError::NotTheShards {
                    dir: at,
                    curve: r.curve,
                    seed: r.seed,
                    k: m.shard.k,
                    n,
                }
                .into());
            }
        }
        all.extend(results);
    }
    let sweep = sweep.unwrap_or_else(|| unreachable!());
    let missing: Vec<usize> = (1..=n).filter(|k| !seen.contains(k)).collect();
    if !missing.is_empty() {
        return Err(ShardError::Missing { missing, n }.into());
    }
    all.sort_by_key(|r| (r.curve, r.seed));
    if all.len() != sweep.runs() {
        return Err(ShardError::RunCount {
            held: all.len(),
            runs: sweep.runs(),
        }
        .into());
    }
    // Stamped with the shards' build: an unsharded run by that build writes the same.
    write_shard(out, &sweep, Shard::WHOLE, made_by.as_ref(), &all)?;
    let report = finish(out, &sweep, &all)?;
    Ok((sweep, report))
}

fn describe(build: &Option<Build>) -> String {
    build
        .as_ref()
        .map_or_else(|| "an earlier release".to_string(), Build::to_string)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_partition() {
        assert_eq!("3/10".parse::<Shard>().unwrap(), Shard { k: 3, n: 10 });
        for bad in ["0/3", "4/3", "3", "a/b", "1/0", ""] {
            let e = bad.parse::<Shard>().unwrap_err();
            assert!(
                matches!(&e, ShardError::Parse { text } if text == bad),
                "{bad}: {e}"
            );
            assert!(e.to_string().contains("K/N"), "{bad}: {e}");
        }
        let shards: Vec<Shard> = (1..=3).map(|k| Shard { k, n: 3 }).collect();
        for i in 0..20 {
            assert_eq!(shards.iter().filter(|s| s.owns(i)).count(), 1);
        }
    }

    #[test]
    fn csv_round_trips_exactly() {
        let rec = EpisodeRecord {
            episode: 1,
            steps: 17,
            reached_goal: true,
            goal_success: 0.1 + 0.2,
            violations: 1.0 / 3.0,
            instructions: 4,
            scores: 2,
            asked: 17,
            weights: vec![0.1, -1.0e-8, 3.3333333, 0.0, -0.0],
            epic: std::f64::consts::PI / 7.0,
            nll: 1.2345679,
            fits: Vec::new(),
            fits_apart: None,
        };
        let results = vec![RunResult {
            curve: 2,
            seed: 7,
            episodes: vec![
                rec.clone(),
                EpisodeRecord {
                    episode: 2,
                    fits_apart: Some(0.1 + 0.7),
                    ..rec
                },
            ],
        }];
        let mut text = Vec::new();
        write_csv(&mut text, &results).unwrap();
        let t = Path::new("t");
        assert_eq!(read_csv(&text[..], t).unwrap(), results);
        // The format every runs.csv so far has, byte for byte: `{}` floats, 0/1 for the goal.
        let header = CSV_FIELDS.join(",");
        let rows: Vec<String> = results[0]
            .episodes
            .iter()
            .map(|e| {
                let w = e
                    .weights
                    .iter()
                    .map(|w| w.to_string())
                    .collect::<Vec<_>>()
                    .join(",");
                // Empty for one teacher.
                let apart = e.fits_apart.map_or(String::new(), |x| x.to_string());
                format!(
                    "2,7,{},17,1,{},{},4,2,17,{},{},{w},{apart}",
                    e.episode, e.goal_success, e.violations, e.epic, e.nll
                )
            })
            .collect();
        assert_eq!(
            String::from_utf8(text).unwrap(),
            format!("{header}\n{}\n{}\n", rows[0], rows[1])
        );
        // Not the crate's own `0.1,-1e-8,3.3333333,0.0,-0.0`.
        assert!(
            rows[0].ends_with(",0.1,-0.00000001,3.3333333,0,-0,"),
            "{}",
            rows[0]
        );
        let mut empty = Vec::new();
        write_csv(&mut empty, &[]).unwrap();
        assert_eq!(empty, format!("{header}\n").into_bytes());
        assert!(read_csv(&empty[..], t).unwrap().is_empty());
        assert!(matches!(
            read_csv(&b"x\n"[..], t),
            Err(ShardError::Header { .. })
        ));
        let bad = format!("{header}\n1,2,3\n");
        let e = read_csv(bad.as_bytes(), t).unwrap_err();
        assert!(matches!(e, ShardError::Row { line: Some(2), .. }), "{e}");
        assert_eq!(e.to_string(), "t, line 2: expected 18 fields, found 3");
        let bad = format!("{header}\n{}\n", rows[0].replacen("2,7", "2,x", 1));
        let e = read_csv(bad.as_bytes(), t).unwrap_err();
        assert!(
            e.to_string().starts_with("t, line 2: field 2 (seed): "),
            "{e}"
        );
    }

    #[test]
    fn the_header_is_the_rows_fields() {
        // The crate's own header for a row (its field names) is the one written by hand.
        let rec = EpisodeRecord {
            episode: 1,
            steps: 1,
            ..EpisodeRecord::default()
        };
        let r = RunResult {
            curve: 0,
            seed: 0,
            episodes: vec![],
        };
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(Row::new(&r, &rec)).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        assert_eq!(text.lines().next(), Some(CSV_FIELDS.join(",").as_str()));
    }
}
