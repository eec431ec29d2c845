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
use super::{RunResult, finish, summary::CurveSummary};
use crate::run::EpisodeRecord;
use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;
use std::str::FromStr;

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
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        let bad = || format!("--shard takes K/N with 1 <= K <= N, e.g. 3/10; got {text:?}");
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let k: usize = k.trim().parse().map_err(|_| bad())?;
        let n: usize = n.trim().parse().map_err(|_| bad())?;
        if k == 0 || k > n {
            return Err(bad());
        }
        Ok(Shard { k, n })
    }
}

#[derive(Serialize, Deserialize)]
struct Manifest {
    sweep: Sweep,
    shard: Shard,
}

/// The CSV header.
pub const CSV_HEADER: &str = "curve,seed,episode,steps,reached_goal,goal_success,violations,instructions,scores,asked,epic,nll,w_white,w_blue,w_orange,w_yellow,w_green";

/// The CSV text of `results`.
pub fn to_csv(results: &[RunResult]) -> String {
    let mut out = String::from(CSV_HEADER);
    out.push('\n');
    for r in results {
        for e in &r.episodes {
            let _ = write!(
                out,
                "{},{},{},{},{},{},{},{},{},{},{},{}",
                r.curve,
                r.seed,
                e.episode,
                e.steps,
                u8::from(e.reached_goal),
                e.goal_success,
                e.violations,
                e.instructions,
                e.scores,
                e.asked,
                e.epic,
                e.nll
            );
            for w in e.weights {
                let _ = write!(out, ",{w}");
            }
            out.push('\n');
        }
    }
    out
}

/// Parses [`to_csv`]'s text back.
pub fn from_csv(text: &str, name: &str) -> anyhow::Result<Vec<RunResult>> {
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == CSV_HEADER => {}
        _ => bail!("{name}: not a runs.csv (unexpected header)"),
    }
    let mut out: Vec<RunResult> = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let row = || format!("{name}, line {}", i + 1);
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 17 {
            bail!("{}: expected 17 fields, found {}", row(), f.len());
        }
        let num = |j: usize| -> anyhow::Result<f64> {
            f[j].parse::<f64>()
                .with_context(|| format!("{}: field {} ({:?}) is not a number", row(), j + 1, f[j]))
        };
        let int = |j: usize| -> anyhow::Result<usize> {
            f[j].parse::<usize>()
                .with_context(|| format!("{}: field {} ({:?}) is not a count", row(), j + 1, f[j]))
        };
        let f32_at = |j: usize| -> anyhow::Result<f32> {
            f[j].parse::<f32>()
                .with_context(|| format!("{}: field {} ({:?}) is not a number", row(), j + 1, f[j]))
        };
        let curve = int(0)?;
        let seed = int(1)? as u64;
        let mut weights = [0.0f32; 5];
        for (k, w) in weights.iter_mut().enumerate() {
            *w = f32_at(12 + k)?;
        }
        let rec = EpisodeRecord {
            episode: int(2)?,
            steps: int(3)?,
            reached_goal: int(4)? != 0,
            goal_success: f32_at(5)?,
            violations: f32_at(6)?,
            instructions: int(7)?,
            scores: int(8)?,
            asked: int(9)?,
            epic: num(10)?,
            nll: f32_at(11)?,
            weights,
        };
        match out.last_mut() {
            Some(r) if r.curve == curve && r.seed == seed => r.episodes.push(rec),
            _ => out.push(RunResult {
                curve,
                seed,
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
    results: &[RunResult],
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let manifest = Manifest {
        sweep: sweep.clone(),
        shard,
    };
    let m = dir.join("manifest.json");
    std::fs::write(&m, serde_json::to_string_pretty(&manifest)? + "\n")
        .with_context(|| format!("cannot write {}", m.display()))?;
    let c = dir.join("runs.csv");
    std::fs::write(&c, to_csv(results)).with_context(|| format!("cannot write {}", c.display()))?;
    Ok(())
}

fn read_dir(dir: &Path) -> anyhow::Result<(Manifest, Vec<RunResult>)> {
    let m = dir.join("manifest.json");
    let text = std::fs::read_to_string(&m)
        .with_context(|| format!("cannot read {} (not an experiment output?)", m.display()))?;
    let manifest: Manifest =
        serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", m.display()))?;
    let c = dir.join("runs.csv");
    let text =
        std::fs::read_to_string(&c).with_context(|| format!("cannot read {}", c.display()))?;
    let results = from_csv(&text, &c.display().to_string())?;
    Ok((manifest, results))
}

/// Merges shard folders into `out`: the sweep's `manifest.json`, `runs.csv`, `summary.json`
/// and plots, as an unsharded run would have written them.
pub fn merge(dirs: &[&Path], out: &Path) -> anyhow::Result<(Sweep, Vec<CurveSummary>)> {
    if dirs.is_empty() {
        bail!("merge needs at least one shard folder");
    }
    let mut sweep: Option<Sweep> = None;
    let mut n = 0;
    let mut seen: Vec<usize> = Vec::new();
    let mut all: Vec<RunResult> = Vec::new();
    for dir in dirs {
        let (m, results) = read_dir(dir)?;
        match &sweep {
            None => {
                n = m.shard.n;
                sweep = Some(m.sweep);
            }
            Some(s) => {
                if *s != m.sweep {
                    bail!(
                        "{}: holds a different sweep than {}",
                        dir.display(),
                        dirs[0].display()
                    );
                }
                if m.shard.n != n {
                    bail!(
                        "{}: shard {}/{} does not belong to a split into {n}",
                        dir.display(),
                        m.shard.k,
                        m.shard.n
                    );
                }
            }
        }
        if seen.contains(&m.shard.k) {
            bail!("{}: shard {}/{n} is given twice", dir.display(), m.shard.k);
        }
        seen.push(m.shard.k);
        let s = sweep.as_ref().unwrap_or_else(|| unreachable!());
        for r in &results {
            let i = r.curve * s.seeds as usize + r.seed as usize;
            if r.curve >= s.curves.len() || r.seed >= s.seeds || !m.shard.owns(i) {
                bail!(
                    "{}: run (curve {}, seed {}) is not shard {}/{n}'s",
                    dir.display(),
                    r.curve,
                    r.seed,
                    m.shard.k
                );
            }
        }
        all.extend(results);
    }
    let sweep = sweep.unwrap_or_else(|| unreachable!());
    let missing: Vec<String> = (1..=n)
        .filter(|k| !seen.contains(k))
        .map(|k| format!("{k}/{n}"))
        .collect();
    if !missing.is_empty() {
        bail!("shards missing: {}", missing.join(", "));
    }
    all.sort_by_key(|r| (r.curve, r.seed));
    if all.len() != sweep.runs() {
        bail!(
            "the shards hold {} runs, the sweep has {}",
            all.len(),
            sweep.runs()
        );
    }
    write_shard(out, &sweep, Shard::WHOLE, &all)?;
    let curves = finish(out, &sweep, &all)?;
    Ok((sweep, curves))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_partition() {
        assert_eq!("3/10".parse::<Shard>(), Ok(Shard { k: 3, n: 10 }));
        for bad in ["0/3", "4/3", "3", "a/b", "1/0", ""] {
            let e = bad.parse::<Shard>().unwrap_err();
            assert!(e.contains("K/N"), "{bad}: {e}");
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
            weights: [0.1, -1.0e-8, 3.3333333, 0.0, -0.0],
            epic: std::f64::consts::PI / 7.0,
            nll: 1.2345679,
        };
        let results = vec![RunResult {
            curve: 2,
            seed: 7,
            episodes: vec![rec.clone(), EpisodeRecord { episode: 2, ..rec }],
        }];
        let text = to_csv(&results);
        assert_eq!(from_csv(&text, "t").unwrap(), results);
        assert!(from_csv("x\n", "t").is_err());
        let bad = format!("{CSV_HEADER}\n1,2,3\n");
        assert!(
            from_csv(&bad, "t")
                .unwrap_err()
                .to_string()
                .contains("line 2")
        );
    }
}
