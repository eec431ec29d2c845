//! What a sweep runs: curves (teacher, gamma, world, noise, ...) times seeds.
//!
//! The paper's Figure 1 panels come from [`panels`]; custom sweeps from a TOML file
//! ([`Sweep::from_toml`]; for users: docs/sweeps.md and its example file):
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
//! follow_instructions = false   # optional: take the instructed action after an instruction
//! trace_lambda = 0.0            # optional: a score's eligibility-trace decay, [0, 1]
//! trace_len = 1                 # optional: steps a score's trace reaches, 1..=16
//! buffer = 16384                # optional instruction-buffer limit
//! ```

use crate::run::{BUFFER_CAPACITY, RunOptions};
use crate::teacher::{SpecError, TeacherSpec, check_noise};
use crate::world_spec::{WorldError, load_world};
use serde::{Deserialize, Serialize};
use tutelage_core::{ConfigError, Trace, TraceError};

/// A sweep that cannot be read or cannot run.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The TOML text does not describe a sweep.
    #[error("{}", one_line(.0))]
    Toml(toml::de::Error),
    /// The TOML text lists no curve.
    #[error("the sweep lists no [[curve]]")]
    NoCurveListed,
    /// Zero seeds.
    #[error("a sweep needs at least 1 seed")]
    NoSeeds,
    /// A sweep file's `seeds = 0`.
    #[error("seeds = 0: a sweep needs at least 1 seed")]
    FileNoSeeds,
    /// A sweep file's `episodes = 0`.
    #[error("episodes = 0: a run needs at least 1 episode")]
    FileNoEpisodes,
    /// Two curves of one panel with the same label: the legend and the tables could not tell
    /// them apart.
    #[error(
        "two curves of panel {panel:?} are labelled {label:?}: give each curve of a panel its own \
         label"
    )]
    DuplicateLabel {
        /// The panel.
        panel: String,
        /// The label.
        label: String,
    },
    /// Zero episodes.
    #[error("a run needs at least 1 episode")]
    NoEpisodes,
    /// No curves.
    #[error("the sweep has no curves")]
    NoCurves,
    /// A panel of Figure 1 that does not exist.
    #[error("unknown panel {panel:?}: use {PANELS}")]
    UnknownPanel {
        /// The name.
        panel: String,
    },
    /// A curve's teacher does not parse.
    #[error("curve {label:?}: {error}")]
    Teacher {
        /// The curve.
        label: String,
        /// Why.
        error: SpecError,
    },
    /// A curve names a human teacher (`human` or `web`).
    #[error("curve {label:?}: a sweep cannot use a human teacher (human, web)")]
    HumanTeacher {
        /// The curve.
        label: String,
    },
    /// A curve's world cannot be loaded.
    #[error("curve {label:?}")]
    World {
        /// The curve.
        label: String,
        /// Why.
        #[source]
        source: WorldError,
    },
    /// A curve's discount is out of range.
    #[error("curve {label:?}: {error}")]
    Gamma {
        /// The curve.
        label: String,
        /// Why.
        error: ConfigError,
    },
    /// A curve's noise is not a probability.
    #[error("curve {label:?}: the teacher's noise must be a probability in [0, 1], got {noise}")]
    Noise {
        /// The curve.
        label: String,
        /// The noise.
        noise: f64,
    },
    /// A curve's buffer limit is out of range.
    #[error("curve {label:?}: buffer must be in 1..={max}, got {buffer}")]
    Buffer {
        /// The curve.
        label: String,
        /// The limit.
        buffer: usize,
        /// The largest limit.
        max: usize,
    },
    /// A curve's trace is out of range.
    #[error("curve {label:?}: {error}")]
    Trace {
        /// The curve.
        label: String,
        /// What is wrong.
        error: TraceError,
    },
    /// A curve's trace decay is above 0 on a trace of one step, where it does nothing.
    #[error(
        "curve {label:?}: trace_lambda {lambda} does nothing with trace_len 1 (the default: the \
         scored step alone): give trace_len 2..={}",
        tutelage_core::MAX_TRACE
    )]
    TraceTooShort {
        /// The curve.
        label: String,
        /// The decay.
        lambda: f32,
    },
    /// A curve asks for the reference's state indexing with a teacher it does not change.
    #[error(
        "curve {label:?}: compat_state_index changes only {}: it does nothing to {teacher}",
        crate::teacher::COMPAT_TEACHERS
    )]
    CompatUnused {
        /// The curve.
        label: String,
        /// Its teacher.
        teacher: String,
    },
}

/// A TOML error as one line.
pub(crate) fn one_line(e: &toml::de::Error) -> String {
    e.to_string().trim().replace('\n', " ").replace("  ", " ")
}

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
    /// Take the instructed action after an instruction ([`RunOptions::follow_instructions`]).
    #[serde(default)]
    pub follow_instructions: bool,
    /// The decay of a score's eligibility trace ([`RunOptions::trace`]).
    #[serde(default)]
    pub trace_lambda: f32,
    /// The steps a score's trace reaches, the scored one included.
    #[serde(default = "default_trace_len")]
    pub trace_len: usize,
}

fn default_trace_len() -> usize {
    1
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
            follow_instructions: false,
            trace_lambda: 0.0,
            trace_len: 1,
        }
    }

    /// The parsed teacher (never a person).
    pub fn teacher_spec(&self) -> Result<TeacherSpec, SweepError> {
        let spec: TeacherSpec = self.teacher.parse().map_err(|error| SweepError::Teacher {
            label: self.label.clone(),
            error,
        })?;
        if spec.is_person() {
            return Err(SweepError::HumanTeacher {
                label: self.label.clone(),
            });
        }
        Ok(spec)
    }

    /// The run options of this curve for `seed` over `episodes`.
    pub fn options(&self, seed: u64, episodes: usize) -> Result<RunOptions, SweepError> {
        let grid = load_world(&self.world).map_err(|source| SweepError::World {
            label: self.label.clone(),
            source,
        })?;
        let mut o = RunOptions::paper(grid)
            .with_gamma(self.gamma)
            .map_err(|error| SweepError::Gamma {
                label: self.label.clone(),
                error,
            })?;
        o.seed = seed;
        o.episodes = episodes;
        o.request_feedback = self.request_feedback;
        o.prepopulate = self.prepopulate;
        o.buffer = self.buffer;
        o.follow_instructions = self.follow_instructions;
        o.trace =
            Trace::new(self.trace_lambda, self.trace_len).map_err(|error| SweepError::Trace {
                label: self.label.clone(),
                error,
            })?;
        Ok(o)
    }

    /// Checks everything that can be checked before running, options that would do nothing
    /// included.
    pub fn check(&self) -> Result<(), SweepError> {
        let spec = self.teacher_spec()?;
        if self.compat_state_index && !spec.reads_state_index() {
            return Err(SweepError::CompatUnused {
                label: self.label.clone(),
                teacher: self.teacher.clone(),
            });
        }
        check_noise(self.noise).map_err(|_| SweepError::Noise {
            label: self.label.clone(),
            noise: self.noise,
        })?;
        let o = self.options(0, 1)?;
        if o.trace.lambda() > 0.0 && o.trace.steps() == 1 {
            return Err(SweepError::TraceTooShort {
                label: self.label.clone(),
                lambda: self.trace_lambda,
            });
        }
        if !(1..=BUFFER_CAPACITY).contains(&self.buffer) {
            return Err(SweepError::Buffer {
                label: self.label.clone(),
                buffer: self.buffer,
                max: BUFFER_CAPACITY,
            });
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
    pub fn from_toml(text: &str) -> Result<Self, SweepError> {
        let f: SweepFile = toml::from_str(text).map_err(SweepError::Toml)?;
        if f.curve.is_empty() {
            return Err(SweepError::NoCurveListed);
        }
        // The file's own zeros are the file's errors (not those of --seeds or --episodes,
        // which override them).
        if f.seeds == Some(0) {
            return Err(SweepError::FileNoSeeds);
        }
        if f.episodes == Some(0) {
            return Err(SweepError::FileNoEpisodes);
        }
        Ok(Sweep {
            seeds: f.seeds.unwrap_or(DEFAULT_SEEDS),
            episodes: f.episodes.unwrap_or(DEFAULT_EPISODES),
            curves: f.curve,
        })
    }

    /// Checks every curve and the sizes.
    pub fn check(&self) -> Result<(), SweepError> {
        if self.seeds == 0 {
            return Err(SweepError::NoSeeds);
        }
        if self.episodes == 0 {
            return Err(SweepError::NoEpisodes);
        }
        if self.curves.is_empty() {
            return Err(SweepError::NoCurves);
        }
        for (i, c) in self.curves.iter().enumerate() {
            c.check()?;
            if self.curves[..i]
                .iter()
                .any(|d| d.panel == c.panel && d.label == c.label)
            {
                return Err(SweepError::DuplicateLabel {
                    panel: c.panel.clone(),
                    label: c.label.clone(),
                });
            }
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

/// The teacher of a panel-C curve: action feedback with probability `p`, else path-cost
/// scores. The pure cases are the plain teachers (no mixing draws), so p = 0 is panel B's
/// gamma-0.9 curve run for run.
fn panel_c_teacher(p: f64) -> String {
    if p == 0.0 {
        "path-cost".to_string()
    } else if p == 1.0 {
        "action".to_string()
    } else {
        format!(
            "mix:action={p},path-cost={}",
            ((1.0 - p) * 10.0).round() / 10.0
        )
    }
}

/// The panels [`panels`] knows: Figure 1's, then those beyond the paper.
pub const PANELS: &str =
    "a, b, c, all (Figure 1), follow, systematic, traces, disagree, size or norms";

/// The curves of a panel: Figure 1's `"a"`, `"b"`, `"c"` or `"all"` (the three), or
/// `"follow"`: panel C's curves that get instructions, each as the paper runs it (the agent
/// takes its announced action) and with [`Curve::follow_instructions`]; or `"systematic"`:
/// the rule-based teachers ([`crate::teacher::systematic`]) beside random mixtures of the same
/// two strategies; `"disagree"`: two teachers taking turns, with the same norm or with
/// different ones ([`crate::teacher::disagree`]), scoring by path cost or mixing in
/// instructions; `"traces"`: panels A and B (gamma 0.9) with score traces of
/// [`TRACE_LEN`] steps and each decay of [`TRACE_LAMBDAS`]; or `"size"`: `path-cost` and an even mixture on generated worlds
/// ([`crate::world_gen`], seed 1) of [`SIZE_PANEL`]'s sizes; or `"norms"`: `path-cost` and the
/// paper's mixture (A=0.7, E=0.3) on a generated 16 x 16 world of each of [`NORMS_PANEL`]'s
/// feature counts (`random:16x16:1:F`: `F - 2` kinds of norm room).
pub fn panels(which: &str) -> Result<Vec<Curve>, SweepError> {
    let mut curves = Vec::new();
    let all = which == "all";
    if !all
        && ![
            "a",
            "b",
            "c",
            "follow",
            "systematic",
            "traces",
            "disagree",
            "size",
            "norms",
        ]
        .contains(&which)
    {
        return Err(SweepError::UnknownPanel {
            panel: which.to_string(),
        });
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
            curves.push(Curve::new("c", &panel_c_label(p), &panel_c_teacher(p), 0.9));
        }
    }
    if which == "follow" {
        for p in PANEL_C_P.into_iter().filter(|&p| p > 0.0) {
            for follow in [false, true] {
                let how = if follow { "follows" } else { "announced" };
                let label = format!("{}, {how}", panel_c_label(p));
                let mut c = Curve::new("follow", &label, &panel_c_teacher(p), 0.9);
                c.follow_instructions = follow;
                curves.push(c);
            }
        }
    }
    if which == "systematic" {
        for p in [0.3, 0.5] {
            let label = format!("random {}", panel_c_label(p));
            curves.push(Curve::new("systematic", &label, &panel_c_teacher(p), 0.9));
        }
        for rule in [
            "correct-mistakes",
            "instruct-first:10",
            "evaluate-then-instruct",
        ] {
            curves.push(Curve::new("systematic", rule, rule, 0.9));
        }
    }
    if which == "traces" {
        for (panel, teacher) in [("A", "policy-ranked-advantage"), ("B", "path-cost")] {
            for lambda in TRACE_LAMBDAS {
                let label = format!("{panel}, lambda {lambda}");
                let mut c = Curve::new("traces", &label, teacher, 0.9);
                if lambda > 0.0 {
                    c.trace_lambda = lambda;
                    c.trace_len = TRACE_LEN;
                }
                curves.push(c);
            }
        }
    }
    if which == "disagree" {
        for (norms, label) in [
            ("blue+orange+yellow/blue+orange+yellow", "agree"),
            ("orange/blue+yellow", "orange | blue+yellow"),
        ] {
            for (name, teacher) in [
                ("path-cost", "path-cost".to_string()),
                ("A=0.5, E=0.5", panel_c_teacher(0.5)),
            ] {
                let spec = format!("disagree:{norms}:{teacher}");
                let c = Curve::new("disagree", &format!("{label}, {name}"), &spec, 0.9);
                curves.push(c);
            }
        }
    }
    if which == "size" {
        for (rows, cols) in SIZE_PANEL {
            for (name, teacher) in [
                ("path-cost", "path-cost".to_string()),
                ("A=0.5, E=0.5", panel_c_teacher(0.5)),
            ] {
                let mut c = Curve::new("size", &format!("{rows}x{cols} {name}"), &teacher, 0.9);
                c.world = format!("random:{rows}x{cols}:1");
                curves.push(c);
            }
        }
    }
    if which == "norms" {
        for f in NORMS_PANEL {
            for (name, teacher) in [
                ("path-cost", "path-cost".to_string()),
                ("A=0.7, E=0.3", panel_c_teacher(0.7)),
            ] {
                let mut c = Curve::new("norms", &format!("{f} features, {name}"), &teacher, 0.9);
                c.world = format!("random:16x16:1:{f}");
                curves.push(c);
            }
        }
    }
    Ok(curves)
}

/// The feature counts of the `norms` panel's worlds (floor, `F - 2` norms, goal).
pub const NORMS_PANEL: [usize; 4] = [5, 8, 12, 16];

/// The trace decays of the `traces` panel.
pub const TRACE_LAMBDAS: [f32; 3] = [0.0, 0.5, 0.9];
/// The trace length of the `traces` panel's curves with a decay above 0.
pub const TRACE_LEN: usize = 8;

/// The world sizes of the `size` panel.
pub const SIZE_PANEL: [(usize, usize); 3] = [(5, 10), (10, 10), (16, 16)];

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
        for c in panels("all").unwrap() {
            assert!(!c.follow_instructions, "{c:?}");
        }
        let follow = panels("follow").unwrap();
        assert_eq!(follow.len(), 8);
        for pair in follow.chunks(2) {
            // Each of panel C's instructed curves twice: as the paper runs it, then following.
            assert_eq!(pair[0].teacher, pair[1].teacher);
            assert!(!pair[0].follow_instructions && pair[1].follow_instructions);
            assert!(
                c.iter()
                    .any(|c| c.teacher == pair[0].teacher && c.teacher != "path-cost")
            );
        }
        let e = panels("d").unwrap_err();
        assert!(
            matches!(&e, SweepError::UnknownPanel { panel } if panel == "d"),
            "{e}"
        );
        assert!(e.to_string().contains(
            "use a, b, c, all (Figure 1), follow, systematic, traces, disagree, size or norms"
        ));
        let traces = panels("traces").unwrap();
        assert_eq!(traces.len(), 6);
        for c in &traces {
            c.check().unwrap();
        }
        // lambda 0 is the paper's update: no trace at all, so those runs are panel A's and B's.
        assert_eq!((traces[0].trace_lambda, traces[0].trace_len), (0.0, 1));
        let disagree = panels("disagree").unwrap();
        assert_eq!(disagree.len(), 4);
        for c in &disagree {
            c.check().unwrap();
        }
        let size = panels("size").unwrap();
        assert_eq!(size.len(), 6);
        for c in &size {
            c.check().unwrap();
        }
        let norms = panels("norms").unwrap();
        assert_eq!(norms.len(), 8);
        for c in &norms {
            c.check().unwrap();
        }
        assert_eq!(norms[2].world, "random:16x16:1:8");
        assert_eq!(norms[3].teacher, "mix:action=0.7,path-cost=0.3");
        let systematic = panels("systematic").unwrap();
        assert_eq!(systematic.len(), 5);
        for c in &systematic {
            c.check().unwrap();
        }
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
            .unwrap_err();
        assert!(matches!(e, SweepError::Toml(_)), "{e}");
        let e = e.to_string();
        assert!(e.contains("colour"), "{e}");
        assert!(!e.contains('\n'));
        assert!(matches!(
            Sweep::from_toml("seeds = 3\n"),
            Err(SweepError::NoCurveListed)
        ));
        let bad = Sweep::from_toml(
            "[[curve]]\npanel = \"x\"\nlabel = \"l\"\nteacher = \"fly\"\ngamma = 0.5\n",
        )
        .unwrap();
        let e = bad.check().unwrap_err();
        assert!(
            matches!(
                &e,
                SweepError::Teacher { label, error: SpecError::UnknownTeacher { name, .. } }
                    if label == "l" && name == "fly"
            ),
            "{e}"
        );
        assert!(e.to_string().contains("unknown teacher strategy"));
        // A file's zero seeds or episodes, and two curves of one panel with one label, are the
        // file's errors (issue 25, item 12).
        let curve = "[[curve]]\npanel = \"x\"\nlabel = \"l\"\nteacher = \"action\"\ngamma = 0.5\n";
        let e = Sweep::from_toml(&format!("seeds = 0\n{curve}")).unwrap_err();
        assert_eq!(e.to_string(), "seeds = 0: a sweep needs at least 1 seed");
        let e = Sweep::from_toml(&format!("episodes = 0\n{curve}")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "episodes = 0: a run needs at least 1 episode"
        );
        let twice = Sweep::from_toml(&format!("{curve}{curve}")).unwrap();
        let e = twice.check().unwrap_err();
        assert!(
            matches!(&e, SweepError::DuplicateLabel { panel, label } if panel == "x" && label == "l"),
            "{e}"
        );
        let other_panel =
            Sweep::from_toml(&format!("{curve}{}", curve.replace("\"x\"", "\"y\""))).unwrap();
        other_panel.check().unwrap();
        let mut zero = s.clone();
        zero.seeds = 0;
        assert!(matches!(zero.check(), Err(SweepError::NoSeeds)));
        zero.seeds = 1;
        zero.curves[0].noise = 1.5;
        assert!(matches!(
            zero.check(),
            Err(SweepError::Noise { noise: 1.5, .. })
        ));
    }
}
