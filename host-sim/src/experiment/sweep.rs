//! What a sweep runs: curves (teacher, gamma, world, noise, ...) times seeds.
//!
//! The paper's Figure 1 panels come from [`panels`]; custom sweeps from a TOML file
//! ([`Sweep::from_toml`]):
//!
//! ```toml
//! seeds = 10          # optional (default 50; --seeds overrides)
//! episodes = 100      # optional (default 100; --episodes overrides)
//!
//! [[curve]]
//! panel = "noise"               # curves of one panel share a plot
//! label = "p(noise) = 0.1"
//! teacher = "mix:action=0.7,path-cost=0.3"
//! gamma = 0.9
//! world = "builtin:1"           # optional, default builtin:1 (or a world file)
//! noise = 0.1                   # optional, default 0
//! compat_state_index = false    # optional
//! request_feedback = false      # optional
//! prepopulate = false           # optional
//! buffer = 16384                # optional instruction-buffer limit
//! ```

use crate::run::{BUFFER_CAPACITY, RunOptions};
use crate::teacher::{TeacherSpec, check_noise};
use crate::world_spec::load_world;
use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};

/// One curve: a teacher and learner set-up, run for every seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Curve {
    /// The panel (plot) it belongs to.
    pub panel: String,
    /// Its legend label.
    pub label: String,
    /// The teacher (`action`, `path-cost`, ..., `mix:...`).
    pub teacher: String,
    /// The learner's discount.
    pub gamma: f32,
    /// The world.
    #[serde(default = "default_world")]
    pub world: String,
    /// Teacher noise probability.
    #[serde(default)]
    pub noise: f64,
    /// Reproduce the reference's state-indexing bug.
    #[serde(default)]
    pub compat_state_index: bool,
    /// Ask for feedback only when needed.
    #[serde(default)]
    pub request_feedback: bool,
    /// Instruct once in every cell first.
    #[serde(default)]
    pub prepopulate: bool,
    /// Instruction-buffer limit.
    #[serde(default = "default_buffer")]
    pub buffer: usize,
}

fn default_world() -> String {
    "builtin:1".into()
}

fn default_buffer() -> usize {
    BUFFER_CAPACITY
}

impl Curve {
    /// A curve on world 1 with the defaults.
    pub fn new(panel: &str, label: &str, teacher: &str, gamma: f32) -> Self {
        Curve {
            panel: panel.into(),
            label: label.into(),
            teacher: teacher.into(),
            gamma,
            world: default_world(),
            noise: 0.0,
            compat_state_index: false,
            request_feedback: false,
            prepopulate: false,
            buffer: BUFFER_CAPACITY,
        }
    }

    /// The parsed teacher (never human).
    pub fn teacher_spec(&self) -> anyhow::Result<TeacherSpec> {
        let spec: TeacherSpec = self
            .teacher
            .parse()
            .map_err(|e: String| anyhow::anyhow!("curve {:?}: {e}", self.label))?;
        if spec == TeacherSpec::Human {
            bail!(
                "curve {:?}: a sweep cannot use the human teacher",
                self.label
            );
        }
        Ok(spec)
    }

    /// The run options of this curve for `seed` over `episodes`.
    pub fn options(&self, seed: u64, episodes: usize) -> anyhow::Result<RunOptions> {
        let grid = load_world(&self.world).with_context(|| format!("curve {:?}", self.label))?;
        let mut o = RunOptions::paper(grid)
            .with_gamma(self.gamma)
            .map_err(|e| anyhow::anyhow!("curve {:?}: {e}", self.label))?;
        o.seed = seed;
        o.episodes = episodes;
        o.request_feedback = self.request_feedback;
        o.prepopulate = self.prepopulate;
        o.buffer = self.buffer;
        Ok(o)
    }

    /// Checks everything that can be checked before running.
    pub fn check(&self) -> anyhow::Result<()> {
        self.teacher_spec()?;
        check_noise(self.noise).with_context(|| format!("curve {:?}", self.label))?;
        self.options(0, 1)?;
        if !(1..=BUFFER_CAPACITY).contains(&self.buffer) {
            bail!(
                "curve {:?}: buffer must be in 1..={BUFFER_CAPACITY}, got {}",
                self.label,
                self.buffer
            );
        }
        Ok(())
    }
}

/// Curves times seeds `0..seeds`, each run `episodes` long.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sweep {
    /// Seeds per curve: `0..seeds`.
    pub seeds: u64,
    /// Episodes per run.
    pub episodes: usize,
    /// The curves, in plot order.
    #[serde(rename = "curve")]
    pub curves: Vec<Curve>,
}

/// The default seeds per curve (the paper's 50).
pub const DEFAULT_SEEDS: u64 = 50;
/// The default episodes per run (the paper's 100).
pub const DEFAULT_EPISODES: usize = 100;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    seeds: Option<u64>,
    episodes: Option<usize>,
    #[serde(default)]
    curve: Vec<Curve>,
}

impl Sweep {
    /// Parses a TOML sweep file's text.
    pub fn from_toml(text: &str) -> anyhow::Result<Self> {
        let f: SweepFile = toml::from_str(text).map_err(|e| {
            anyhow::anyhow!(
                "{}",
                e.to_string().trim().replace('\n', " ").replace("  ", " ")
            )
        })?;
        if f.curve.is_empty() {
            bail!("the sweep lists no [[curve]]");
        }
        Ok(Sweep {
            seeds: f.seeds.unwrap_or(DEFAULT_SEEDS),
            episodes: f.episodes.unwrap_or(DEFAULT_EPISODES),
            curves: f.curve,
        })
    }

    /// Checks every curve and the sizes.
    pub fn check(&self) -> anyhow::Result<()> {
        if self.seeds == 0 {
            bail!("--seeds must be at least 1");
        }
        if self.episodes == 0 {
            bail!("--episodes must be at least 1");
        }
        if self.curves.is_empty() {
            bail!("the sweep has no curves");
        }
        for c in &self.curves {
            c.check()?;
        }
        Ok(())
    }

    /// Number of runs: curves times seeds.
    pub fn runs(&self) -> usize {
        self.curves.len() * self.seeds as usize
    }

    /// The `(curve, seed)` of run `i` (curve-major).
    pub fn run_at(&self, i: usize) -> (usize, u64) {
        let s = self.seeds as usize;
        (i / s, (i % s) as u64)
    }
}

/// The agent discounts of panels A and B.
pub const PANEL_GAMMAS: [f32; 4] = [0.1, 0.5, 0.9, 0.99];
/// The probabilities of action feedback in panel C.
pub const PANEL_C_P: [f64; 5] = [0.0, 0.3, 0.5, 0.7, 1.0];

/// The label of a panel-C curve: the paper's "A=0.7, E=0.3".
pub fn panel_c_label(p: f64) -> String {
    format!("A={p}, E={}", ((1.0 - p) * 10.0).round() / 10.0)
}

/// The curves of Figure 1's panels: `"a"`, `"b"`, `"c"` or `"all"`.
pub fn panels(which: &str) -> anyhow::Result<Vec<Curve>> {
    let mut curves = Vec::new();
    let all = which == "all";
    if !all && !["a", "b", "c"].contains(&which) {
        bail!("unknown panel {which:?}: use a, b, c or all");
    }
    if all || which == "a" {
        for g in PANEL_GAMMAS {
            curves.push(Curve::new(
                "a",
                &format!("gamma {g}"),
                "policy-ranked-advantage",
                g,
            ));
        }
    }
    if all || which == "b" {
        for g in PANEL_GAMMAS {
            curves.push(Curve::new("b", &format!("gamma {g}"), "path-cost", g));
        }
    }
    if all || which == "c" {
        for p in PANEL_C_P {
            // The pure cases are the plain teachers (no mixing draws), so p = 0 is panel B's
            // gamma-0.9 curve run for run.
            let teacher = if p == 0.0 {
                "path-cost".to_string()
            } else if p == 1.0 {
                "action".to_string()
            } else {
                format!(
                    "mix:action={p},path-cost={}",
                    ((1.0 - p) * 10.0).round() / 10.0
                )
            };
            curves.push(Curve::new("c", &panel_c_label(p), &teacher, 0.9));
        }
    }
    Ok(curves)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figure_panels() {
        let all = panels("all").unwrap();
        assert_eq!(all.len(), 13);
        for c in &all {
            c.check().unwrap();
        }
        let c = panels("c").unwrap();
        assert_eq!(c[3].teacher, "mix:action=0.7,path-cost=0.3");
        assert_eq!(c[3].label, "A=0.7, E=0.3");
        assert_eq!(c[0].teacher, "path-cost");
        assert_eq!(c[4].teacher, "action");
        assert!(
            panels("d")
                .unwrap_err()
                .to_string()
                .contains("use a, b, c or all")
        );
    }

    #[test]
    fn toml_sweeps() {
        let s = Sweep::from_toml(
            "seeds = 3\n[[curve]]\npanel = \"x\"\nlabel = \"l\"\nteacher = \"action\"\ngamma = 0.5\nnoise = 0.1\n",
        )
        .unwrap();
        assert_eq!(
            (s.seeds, s.episodes, s.curves.len()),
            (3, DEFAULT_EPISODES, 1)
        );
        assert_eq!(s.curves[0].world, "builtin:1");
        assert_eq!(s.curves[0].noise, 0.1);
        s.check().unwrap();
        let e = Sweep::from_toml("[[curve]]\npanel = \"x\"\nlabel = \"l\"\nteacher = \"action\"\ngamma = 0.5\ncolour = 1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("colour"), "{e}");
        assert!(!e.contains('\n'));
        assert!(
            Sweep::from_toml("seeds = 3\n")
                .unwrap_err()
                .to_string()
                .contains("no [[curve]]")
        );
        let bad = Sweep::from_toml(
            "[[curve]]\npanel = \"x\"\nlabel = \"l\"\nteacher = \"fly\"\ngamma = 0.5\n",
        )
        .unwrap();
        assert!(
            bad.check()
                .unwrap_err()
                .to_string()
                .contains("unknown teacher strategy")
        );
    }
}
