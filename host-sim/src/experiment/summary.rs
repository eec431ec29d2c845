//! `summary.json`: one object per curve with `panel`, `label`, `teacher`, `gamma`, `seeds`,
//! `episodes`, and `goal_success` / `violations` objects holding per-episode `mean` and `std`
//! arrays (population standard deviation over the seeds, computed in f64).

use super::RunResult;
use super::sweep::Sweep;
use serde::{Deserialize, Serialize};

/// Results that do not cover their sweep.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SummaryError {
    /// A curve has another number of runs than the sweep has seeds.
    #[error("curve {label:?} has {runs} runs, expected {expected}")]
    Runs {
        /// The curve.
        label: String,
        /// Its runs.
        runs: usize,
        /// The sweep's seeds.
        expected: u64,
    },
    /// A run has another number of episodes than the sweep.
    #[error("curve {label:?}, seed {seed}: {episodes} episodes, expected {expected}")]
    Episodes {
        /// The curve.
        label: String,
        /// The run's seed.
        seed: u64,
        /// Its episodes.
        episodes: usize,
        /// The sweep's.
        expected: usize,
    },
}

/// Per-episode mean and standard deviation over seeds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Band {
    /// Mean per episode.
    pub mean: Vec<f64>,
    /// Population standard deviation per episode.
    pub std: Vec<f64>,
}

/// One curve of the summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurveSummary {
    /// The panel.
    pub panel: String,
    /// The legend label.
    pub label: String,
    /// The teacher.
    pub teacher: String,
    /// The learner's discount.
    pub gamma: f32,
    /// Number of seeds.
    pub seeds: u64,
    /// Episodes per run.
    pub episodes: usize,
    /// Deterministic goal success.
    pub goal_success: Band,
    /// Deterministic violations.
    pub violations: Band,
}

impl CurveSummary {
    /// The final episode's mean goal success and violations.
    pub fn last(&self) -> (f64, f64, f64, f64) {
        let at = |v: &[f64]| v.last().copied().unwrap_or(f64::NAN);
        (
            at(&self.goal_success.mean),
            at(&self.goal_success.std),
            at(&self.violations.mean),
            at(&self.violations.std),
        )
    }
}

fn band(values: &[Vec<f64>]) -> Band {
    // values[seed][episode]
    let seeds = values.len() as f64;
    let episodes = values.first().map_or(0, Vec::len);
    let mut mean = vec![0.0; episodes];
    let mut std = vec![0.0; episodes];
    for e in 0..episodes {
        let m = values.iter().map(|v| v[e]).sum::<f64>() / seeds;
        let var = values.iter().map(|v| (v[e] - m) * (v[e] - m)).sum::<f64>() / seeds;
        mean[e] = m;
        std[e] = var.sqrt();
    }
    Band { mean, std }
}

/// Summarises complete results of `sweep` (every curve, every seed, every episode).
pub fn summarise(sweep: &Sweep, results: &[RunResult]) -> Result<Vec<CurveSummary>, SummaryError> {
    let mut out = Vec::with_capacity(sweep.curves.len());
    for (ci, c) in sweep.curves.iter().enumerate() {
        let runs: Vec<&RunResult> = results.iter().filter(|r| r.curve == ci).collect();
        if runs.len() != sweep.seeds as usize {
            return Err(SummaryError::Runs {
                label: c.label.clone(),
                runs: runs.len(),
                expected: sweep.seeds,
            });
        }
        if let Some(r) = runs.iter().find(|r| r.episodes.len() != sweep.episodes) {
            return Err(SummaryError::Episodes {
                label: c.label.clone(),
                seed: r.seed,
                episodes: r.episodes.len(),
                expected: sweep.episodes,
            });
        }
        let gs: Vec<Vec<f64>> = runs
            .iter()
            .map(|r| {
                r.episodes
                    .iter()
                    .map(|e| f64::from(e.goal_success))
                    .collect()
            })
            .collect();
        let vi: Vec<Vec<f64>> = runs
            .iter()
            .map(|r| r.episodes.iter().map(|e| f64::from(e.violations)).collect())
            .collect();
        out.push(CurveSummary {
            panel: c.panel.clone(),
            label: c.label.clone(),
            teacher: c.teacher.clone(),
            gamma: c.gamma,
            seeds: sweep.seeds,
            episodes: sweep.episodes,
            goal_success: band(&gs),
            violations: band(&vi),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn population_std() {
        let b = band(&[vec![0.0, 1.0], vec![1.0, 1.0]]);
        assert_eq!(b.mean, vec![0.5, 1.0]);
        assert_eq!(b.std, vec![0.5, 0.0]);
    }
}
