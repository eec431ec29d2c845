//! The simulated (and the human) teacher: it knows the true world and reward, never the
//! learner's weights.
//!
//! One file per family: [`path_cost`] (`action`, `path-cost`), [`advantage`] (`advantage`,
//! `ranked-advantage`, `policy-advantage`, `policy-ranked-advantage`), [`mix`] (mixtures),
//! [`systematic`] (`correct-mistakes`, `instruct-first:K`, `evaluate-then-instruct`: the kind
//! of feedback chosen by rule), [`disagree`] (teachers with different norms taking turns),
//! [`human`] (a person at the terminal, with a log and its replay) and [`web`] (a person at a
//! browser: what the page may answer and what it means; the server is [`crate::web`]).
//!
//! A simulated teacher is a [`TeacherSpec`] plus per-world tables ([`Tables`], computed once
//! per run, never per step) plus noise:
//!
//! * **Noise** `P` (`--teacher-noise`): with probability `P` the teacher answers a uniformly
//!   random feedback of the same kind instead: a uniformly random action for `action`, a
//!   uniformly random integer in `-2..=2` for the ranked strategies, and for the raw
//!   advantages the teacher's own raw answer for a uniformly random action at the same state
//!   (the same scale as its real answers).
//! * **Random draws** (all from the world-and-teacher stream, never the learner's), in this
//!   order on every step the teacher is asked: a mixture draws one `next_u64` to pick the
//!   strategy (a systematic rule draws nothing); then, if `P > 0`, one `next_u64` decides whether this answer is noisy; a noisy
//!   answer then draws one `below(5)` ([`tutelage_core::below`]). A plain strategy
//!   with `P = 0` draws nothing. Uniform numbers in `[0, 1)` are `(next_u64 >> 11) * 2^-53`.

pub mod advantage;
pub mod disagree;
pub mod human;
pub mod mix;
pub mod path_cost;
pub mod systematic;
pub mod web;

use crate::Weights;
use crate::{CELLS, FEATURES, HostGrid};
use advantage::{Myopic, lookup_state, policy_advantages, policy_ranked, policy_rows};
use mix::Mixture;
use path_cost::PathCosts;
use rand_core::Rng;
use rand_xorshift::XorShiftRng;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;
use systematic::{Chooser, RULE_NAMES, Rule};
use tutelage_core::{Action, Features, NUM_ACTIONS, PlanError, Planner, below};

/// A teacher spec (`--teacher`, a sweep's `teacher`, a mixture) that does not parse.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SpecError {
    /// `human` or `web` inside a mixture.
    #[error("a human teacher (human, web) cannot be mixed with simulated ones")]
    HumanInMixture,
    /// A strategy name that names none.
    #[error("unknown teacher strategy {name:?}: use one of {}", strategy_names())]
    UnknownStrategy {
        /// The name.
        name: String,
    },
    /// A teacher that names none; `mixture_like` if it looks like a mixture without `mix:`.
    #[error(
        "unknown teacher strategy {name:?}: use one of {}{}{}",
        strategy_names(),
        if *mixture_like {
            " (a mixture starts with mix:, e.g. mix:action=0.7,path-cost=0.3)"
        } else {
            ", human, web, mix:A=P,B=Q, disagree:NORM/NORM:TEACHER (e.g. \
             disagree:orange/blue+yellow:path-cost), or a rule: "
        },
        if *mixture_like { "" } else { RULE_NAMES }
    )]
    UnknownTeacher {
        /// The text.
        name: String,
        /// Whether it holds `=` or `,`.
        mixture_like: bool,
    },
    /// `mix:` with nothing after it.
    #[error("a mixture lists strategies with probabilities, e.g. mix:action=0.7,path-cost=0.3")]
    EmptyMixture,
    /// A mixture part without `=`.
    #[error("mixture part {part:?} needs the form STRATEGY=PROBABILITY, e.g. action=0.7")]
    MixturePart {
        /// The part.
        part: String,
    },
    /// A probability that is not a number.
    #[error("the probability of {name:?} ({text:?}) is not a number")]
    ProbabilityNotNumber {
        /// The strategy as written.
        name: String,
        /// The probability as written.
        text: String,
    },
    /// A probability outside `[0, 1]`.
    #[error("the probability of {name:?} must be in [0, 1], got {p}")]
    ProbabilityRange {
        /// The strategy as written.
        name: String,
        /// The probability.
        p: f64,
    },
    /// A strategy listed twice.
    #[error("{name:?} is listed twice in the mixture")]
    ListedTwice {
        /// The strategy as written.
        name: String,
    },
    /// Fewer than two strategies.
    #[error("a mixture needs at least two strategies")]
    TooFewStrategies,
    /// Probabilities that do not sum to 1.
    #[error("the mixture's probabilities must sum to 1, they sum to {}", tidy(*sum))]
    Sum {
        /// Their sum.
        sum: f64,
    },
    /// A `disagree:` teacher that does not parse.
    #[error(transparent)]
    Norm(#[from] disagree::NormError),
    /// `instruct-first:K` with a `K` that is not a whole number.
    #[error("instruct-first:K needs a whole number of episodes K, got {text:?}")]
    InstructFirst {
        /// What stood for `K`.
        text: String,
    },
}

/// `x` to at most six decimals, without trailing zeros: a sum of decimal probabilities as the
/// user wrote them (0.9, not 0.8999999999999999).
fn tidy(x: f64) -> String {
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0');
    s.strip_suffix('.').unwrap_or(s).to_string()
}

/// The teachers `--compat-state-index` changes, for messages.
pub const COMPAT_TEACHERS: &str = "the advantage-based teachers (advantage, ranked-advantage, \
     policy-advantage, policy-ranked-advantage, and mixtures or disagree: teachers that use them)";

fn strategy_names() -> String {
    Strategy::ALL.map(|s| s.name()).join(", ")
}

/// Why a teacher could not be built or could not answer.
#[derive(Debug, thiserror::Error)]
pub enum TeachError {
    /// The human spec where a simulated teacher is needed.
    #[error("the human teacher is not simulated")]
    NotSimulated,
    /// A noise probability outside `[0, 1]`.
    #[error("the teacher's noise must be a probability in [0, 1], got {noise}")]
    Noise {
        /// The noise.
        noise: f64,
    },
    /// The true reward's tables could not be solved.
    #[error("cannot solve the true reward for the teacher's tables")]
    Tables(#[source] PlanError),
    /// The learner's policy could not be read.
    #[error("the teacher cannot read the learner's policy")]
    Policy(#[source] PlanError),
    /// Teachers with norms of their own name them by room colour: they need a colour world.
    #[error("teachers who disagree name their norms by room colour: they need a colour world")]
    ColoursOnly,
    /// The person at the terminal, the log or the replay.
    #[error(transparent)]
    Human(#[from] human::HumanError),
    /// A teacher from outside this crate (a Python one, for the `tutelage` package) failed;
    /// its error is the source, which the caller can downcast back.
    #[error("the teacher failed")]
    Foreign(#[source] Box<dyn std::error::Error + Send + Sync>),
}

/// The raw value of a free feature (the paper's white).
const G_FREE: f64 = 0.5631;
/// The raw values of the norms, given in turn in feature order (the paper's blue, orange,
/// yellow).
const G_NORMS: [f64; 3] = [-0.4677, -0.4628, -0.7351];
/// The raw value of the goal (the paper's green).
const G_GOAL: f64 = 1.1025;

/// The ground-truth reward of a world's features, `w* = normalise(g - G_FREE - 0.01)` over its
/// `count` features (unit L2 norm, computed in f64), where `g` gives each feature the raw value
/// of its role: `G_FREE` 0.5631 to a free feature, the goal `G_GOAL` 1.1025, and the norms in
/// feature order the paper's -0.4677, -0.4628, -0.7351 in turn. A colour world's `g` is the
/// paper's `[0.5631, -0.4677, -0.4628, -0.7351, 1.1025]`, so its `w*` is the paper's. The
/// weights beyond `count` are 0.
pub fn true_weights_f64(features: &Features) -> [f64; FEATURES] {
    let count = features.count().min(FEATURES);
    let mut norms = 0;
    let mut shifted = [0.0f64; FEATURES];
    for (f, x) in shifted.iter_mut().enumerate().take(count) {
        let g = if f == features.goal() {
            G_GOAL
        } else if features.is_norm(f) {
            norms += 1;
            G_NORMS[(norms - 1) % G_NORMS.len()]
        } else {
            G_FREE
        };
        *x = g - G_FREE - 0.01;
    }
    let norm = shifted
        .iter()
        .take(count)
        .map(|x| x * x)
        .sum::<f64>()
        .sqrt();
    for x in shifted.iter_mut().take(count) {
        *x /= norm;
    }
    shifted
}

/// [`true_weights_f64`] rounded to f32.
pub fn true_weights(features: &Features) -> Weights {
    true_weights_f64(features).map(|x| x as f32)
}

/// `w . phi(s)` in f64 for the cell `s` of `grid`: the sum of the weights of its features in
/// increasing order (one feature: its weight), 0 for a cell of no features or off the grid.
pub fn cell_reward<W: Copy + Into<f64>>(grid: &HostGrid, w: &[W], s: usize) -> f64 {
    let mask = grid.phi(s).unwrap_or(0);
    let mut sum: Option<f64> = None;
    for (f, &wf) in w.iter().enumerate().take(16) {
        if mask & (1 << f) != 0 {
            let wf: f64 = wf.into();
            sum = Some(sum.map_or(wf, |x| x + wf));
        }
    }
    sum.unwrap_or(0.0)
}

/// One piece of feedback on the agent's announced action.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Feedback {
    /// "At this state, do this action instead": joins the instruction buffer.
    Instruction {
        /// The instructed action.
        action: ActionName,
    },
    /// An evaluative score of the announced action (any finite real).
    Score {
        /// The score.
        value: f32,
    },
    /// No feedback: the agent just moves.
    None,
}

impl Feedback {
    /// An instruction of `a`.
    pub fn instruct(a: Action) -> Self {
        Feedback::Instruction {
            action: ActionName(a),
        }
    }

    /// A score `f`.
    pub fn score(f: f32) -> Self {
        Feedback::Score { value: f }
    }
}

/// An [`Action`] that serialises as its lower-case name (`up`, `right`, `down`, `left`, `stay`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ActionName(pub Action);

/// The lower-case name of an action.
pub fn action_name(a: Action) -> &'static str {
    match a {
        Action::Up => "up",
        Action::Right => "right",
        Action::Down => "down",
        Action::Left => "left",
        Action::Stay => "stay",
    }
}

impl Serialize for ActionName {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(action_name(self.0))
    }
}

impl<'de> Deserialize<'de> for ActionName {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        Action::ALL
            .into_iter()
            .find(|a| action_name(*a) == name)
            .map(ActionName)
            .ok_or_else(|| serde::de::Error::custom(format!("unknown action {name:?}")))
    }
}

/// A simulated teaching strategy (docs/model.md, "The teachers").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Strategy {
    /// `action`: instructs the cheapest action by path cost.
    Action,
    /// `path-cost`: myopic ranked path cost (the reference's "r1_evaluative").
    PathCost,
    /// `advantage`: myopic raw advantage of the true reward.
    Advantage,
    /// `ranked-advantage`: myopic ranked advantage.
    RankedAdvantage,
    /// `policy-advantage`: forward-looking raw advantage of the agent's current policy.
    PolicyAdvantage,
    /// `policy-ranked-advantage`: forward-looking ranked advantage.
    PolicyRankedAdvantage,
}

/// What kind of answer a strategy gives, which decides what its noise looks like.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// An action instruction.
    Instruction,
    /// An integer score in `-2..=2`.
    Ranked,
    /// A real-valued advantage.
    Raw,
}

impl Strategy {
    /// Every strategy, in the order of docs/model.md's table ("The teachers").
    pub const ALL: [Strategy; 6] = [
        Strategy::Action,
        Strategy::PathCost,
        Strategy::Advantage,
        Strategy::RankedAdvantage,
        Strategy::PolicyAdvantage,
        Strategy::PolicyRankedAdvantage,
    ];

    /// The command-line name.
    pub const fn name(self) -> &'static str {
        match self {
            Strategy::Action => "action",
            Strategy::PathCost => "path-cost",
            Strategy::Advantage => "advantage",
            Strategy::RankedAdvantage => "ranked-advantage",
            Strategy::PolicyAdvantage => "policy-advantage",
            Strategy::PolicyRankedAdvantage => "policy-ranked-advantage",
        }
    }

    /// The kind of its answers.
    pub const fn kind(self) -> Kind {
        match self {
            Strategy::Action => Kind::Instruction,
            Strategy::PathCost | Strategy::RankedAdvantage | Strategy::PolicyRankedAdvantage => {
                Kind::Ranked
            }
            Strategy::Advantage | Strategy::PolicyAdvantage => Kind::Raw,
        }
    }

    /// Whether it looks the agent's state up in tables of states, which
    /// `--compat-state-index` changes: the four advantage-based strategies.
    pub const fn reads_state_index(self) -> bool {
        !matches!(self, Strategy::Action | Strategy::PathCost)
    }

    /// Whether it reads the learner's current policy.
    pub const fn needs_policy(self) -> bool {
        matches!(
            self,
            Strategy::PolicyAdvantage | Strategy::PolicyRankedAdvantage
        )
    }
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Strategy {
    type Err = SpecError;
    fn from_str(text: &str) -> Result<Self, SpecError> {
        if text == "human" || text == "web" {
            return Err(SpecError::HumanInMixture);
        }
        Strategy::ALL
            .into_iter()
            .find(|s| s.name() == text)
            .ok_or_else(|| SpecError::UnknownStrategy {
                name: text.to_string(),
            })
    }
}

/// A teacher named on the command line or in a sweep's config.
#[derive(Clone, Debug, PartialEq)]
pub enum TeacherSpec {
    /// One simulated strategy.
    Single(Strategy),
    /// A random mixture of simulated strategies, chosen anew on every step.
    Mix(Mixture),
    /// Instructions or scores chosen by a rule (see [`systematic`]).
    Systematic(Rule),
    /// Teachers with different norms taking turns (see [`disagree`]).
    Disagree {
        /// One norm per teacher.
        norms: Vec<disagree::Norm>,
        /// The teacher each of them is.
        inner: Box<TeacherSpec>,
    },
    /// A person at the terminal (see [`human`]).
    Human,
    /// A person at a browser: the web pendant (see [`web`] and [`crate::web`]).
    Web,
}

impl TeacherSpec {
    /// Whether any strategy in it reads the learner's policy.
    pub fn needs_policy(&self) -> bool {
        match self {
            TeacherSpec::Single(s) => s.needs_policy(),
            TeacherSpec::Mix(m) => m.parts().iter().any(|(s, _)| s.needs_policy()),
            TeacherSpec::Disagree { inner, .. } => inner.needs_policy(),
            TeacherSpec::Systematic(_) | TeacherSpec::Human | TeacherSpec::Web => false,
        }
    }

    /// Whether `--compat-state-index` changes it: whether any strategy it can use looks a
    /// state up as the advantage-based teachers do ([`advantage::lookup_state`]). `action`,
    /// `path-cost`, the rules (which choose between those two) and a person do not.
    pub fn reads_state_index(&self) -> bool {
        match self {
            TeacherSpec::Single(s) => s.reads_state_index(),
            TeacherSpec::Mix(m) => m
                .parts()
                .iter()
                .any(|&(s, p)| p > 0.0 && s.reads_state_index()),
            TeacherSpec::Disagree { inner, .. } => inner.reads_state_index(),
            TeacherSpec::Systematic(_) | TeacherSpec::Human | TeacherSpec::Web => false,
        }
    }

    /// Whether it ever gives an action instruction: `action`, a mixture with it, a rule (each
    /// chooses between instructing and scoring), a person. Otherwise it only scores.
    pub fn instructs(&self) -> bool {
        match self {
            TeacherSpec::Single(s) => s.kind() == Kind::Instruction,
            TeacherSpec::Mix(m) => m
                .parts()
                .iter()
                .any(|&(s, p)| p > 0.0 && s.kind() == Kind::Instruction),
            TeacherSpec::Disagree { inner, .. } => inner.instructs(),
            TeacherSpec::Systematic(_) | TeacherSpec::Human | TeacherSpec::Web => true,
        }
    }

    /// Whether a person teaches (`human` or `web`): no simulation, no sweep, no noise.
    pub fn is_person(&self) -> bool {
        matches!(self, TeacherSpec::Human | TeacherSpec::Web)
    }
}

impl FromStr for TeacherSpec {
    type Err = SpecError;
    fn from_str(text: &str) -> Result<Self, SpecError> {
        let text = text.trim();
        if text == "human" {
            return Ok(TeacherSpec::Human);
        }
        if text == "web" {
            return Ok(TeacherSpec::Web);
        }
        if let Some(body) = text.strip_prefix("disagree:") {
            let (norms, inner) = disagree::parse(body)?;
            return Ok(TeacherSpec::Disagree {
                norms,
                inner: Box::new(inner),
            });
        }
        if let Some(body) = text.strip_prefix("mix:") {
            return Ok(TeacherSpec::Mix(Mixture::parse(body)?));
        }
        if let Some(rule) = Rule::parse(text)? {
            return Ok(TeacherSpec::Systematic(rule));
        }
        text.parse::<Strategy>()
            .map(TeacherSpec::Single)
            .map_err(|_| SpecError::UnknownTeacher {
                name: text.to_string(),
                mixture_like: text.contains('=') || text.contains(','),
            })
    }
}

impl fmt::Display for TeacherSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TeacherSpec::Single(s) => s.fmt(f),
            TeacherSpec::Mix(m) => m.fmt(f),
            TeacherSpec::Systematic(r) => r.fmt(f),
            TeacherSpec::Disagree { norms, inner } => {
                let norms: Vec<String> = norms.iter().map(ToString::to_string).collect();
                write!(f, "disagree:{}:{inner}", norms.join("/"))
            }
            TeacherSpec::Human => f.write_str("human"),
            TeacherSpec::Web => f.write_str("web"),
        }
    }
}

/// What the teacher sees on one step.
pub struct View<'a> {
    /// The world.
    pub grid: &'a HostGrid,
    /// The agent's state.
    pub state: usize,
    /// The action the agent announced.
    pub announced: Action,
    /// The learner's current policy (read only by policy-dependent teachers).
    pub policy: &'a Planner<f32, CELLS>,
    /// Episode number, from 0.
    pub episode: usize,
    /// Step within the episode, from 0.
    pub step: usize,
}

/// A teacher's reply.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reply {
    /// Feedback on the announced action.
    Give(Feedback),
    /// The teacher ends the session (the human's `q`).
    Quit,
}

/// Anything that teaches: simulated strategies, a person, a replayed log.
pub trait Teach {
    /// The teacher's reply on one step. `rng` is the world-and-teacher stream: the run loop's
    /// own generator (not a `dyn Rng`), so that a teacher in another language can be handed a
    /// copy of it and the advanced copy written back, with the same bits as drawing in place.
    fn reply(&mut self, view: &View<'_>, rng: &mut XorShiftRng) -> Result<Reply, TeachError>;

    /// How many teachers speak through it (more than 1: [`disagree`]).
    fn teachers(&self) -> usize {
        1
    }

    /// Which of them gave the last reply, from 0.
    fn last_teacher(&self) -> usize {
        0
    }
}

/// The simulated teacher `spec` names on `grid`: a [`SimTeacher`], or for `disagree:` one per
/// norm taking turns.
pub fn simulated(
    grid: &HostGrid,
    spec: TeacherSpec,
    noise: f64,
    compat: bool,
) -> Result<Box<dyn Teach + Send>, TeachError> {
    Ok(match spec {
        TeacherSpec::Disagree { norms, inner } => Box::new(disagree::Disagreeing::new(
            grid, &norms, &inner, noise, compat,
        )?),
        spec => Box::new(SimTeacher::new(grid, spec, noise, compat)?),
    })
}

/// A uniform number in `[0, 1)` from one `next_u64`.
pub fn unit<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Per-world tables of the policy-independent strategies, computed once.
#[derive(Clone, Debug)]
pub struct Tables {
    /// Path costs and the `action` / `path-cost` answers.
    pub path: PathCosts,
    /// The myopic advantages of the true reward.
    pub myopic: Myopic,
    /// `R*(s)` per state.
    pub r_star: Vec<f64>,
}

impl Tables {
    /// Computes the tables of `grid` for the true reward.
    pub fn new(grid: &HostGrid) -> Result<Self, TeachError> {
        let w = true_weights_f64(grid.features());
        Ok(Tables {
            path: PathCosts::new(grid),
            myopic: Myopic::new(grid, &w).map_err(TeachError::Tables)?,
            r_star: (0..grid.len()).map(|s| cell_reward(grid, &w, s)).collect(),
        })
    }
}

/// A simulated teacher: a strategy, mixture or rule, noise, and the compatibility switch.
pub struct SimTeacher {
    spec: TeacherSpec,
    tables: Tables,
    noise: f64,
    compat: bool,
    chooser: Option<Chooser>,
}

impl SimTeacher {
    /// A simulated teacher for `grid`. `noise` must be in `[0, 1]`; the human spec is refused.
    pub fn new(
        grid: &HostGrid,
        spec: TeacherSpec,
        noise: f64,
        compat: bool,
    ) -> Result<Self, TeachError> {
        if spec.is_person() || matches!(spec, TeacherSpec::Disagree { .. }) {
            return Err(TeachError::NotSimulated);
        }
        check_noise(noise)?;
        let chooser = match spec {
            TeacherSpec::Systematic(rule) => Some(Chooser::new(rule)),
            _ => None,
        };
        Ok(SimTeacher {
            spec,
            tables: Tables::new(grid)?,
            noise,
            compat,
            chooser,
        })
    }

    /// The tables it answers from.
    pub fn tables(&self) -> &Tables {
        &self.tables
    }

    /// The noiseless answer of `strategy` at `view`'s state about the action `about`: the
    /// announced action, or (for the noise of the raw-score strategies) another action at the
    /// same state.
    fn answer(
        &self,
        strategy: Strategy,
        view: &View<'_>,
        about: Action,
    ) -> Result<Feedback, TeachError> {
        let s = view.state;
        let a = about.index();
        let looked = lookup_state(view.grid, s, self.compat);
        Ok(match strategy {
            Strategy::Action => Feedback::instruct(self.tables.path.best_action(s)),
            Strategy::PathCost => Feedback::score(f32::from(self.tables.path.ranked(s)[a])),
            Strategy::Advantage => Feedback::score(self.tables.myopic.advantage(looked)[a] as f32),
            Strategy::RankedAdvantage => {
                Feedback::score(f32::from(self.tables.myopic.ranked(looked)[a]))
            }
            Strategy::PolicyAdvantage | Strategy::PolicyRankedAdvantage => {
                let pi = policy_rows(view.grid, view.policy).map_err(TeachError::Policy)?;
                let adv = policy_advantages(view.grid, &self.tables.r_star, &pi);
                let row = adv.get(looked).copied().unwrap_or([0.0; NUM_ACTIONS]);
                if strategy == Strategy::PolicyAdvantage {
                    Feedback::score(row[a] as f32)
                } else {
                    Feedback::score(f32::from(policy_ranked(&row)[a]))
                }
            }
        })
    }
}

/// Checks a noise probability.
pub fn check_noise(noise: f64) -> Result<(), TeachError> {
    if !(0.0..=1.0).contains(&noise) {
        return Err(TeachError::Noise { noise });
    }
    Ok(())
}

impl Teach for SimTeacher {
    fn reply(&mut self, view: &View<'_>, rng: &mut XorShiftRng) -> Result<Reply, TeachError> {
        let strategy = match (&self.spec, &self.chooser) {
            (TeacherSpec::Single(s), _) => *s,
            (TeacherSpec::Mix(m), _) => m.pick(unit(rng)),
            (TeacherSpec::Systematic(_), Some(c)) => c.pick(view, &self.tables.path),
            (
                TeacherSpec::Systematic(_)
                | TeacherSpec::Human
                | TeacherSpec::Web
                | TeacherSpec::Disagree { .. },
                _,
            ) => {
                return Err(TeachError::NotSimulated);
            }
        };
        let noisy = self.noise > 0.0 && unit(rng) < self.noise;
        let feedback = if noisy {
            let k = below(rng, NUM_ACTIONS as u32) as usize;
            match strategy.kind() {
                Kind::Instruction => Feedback::instruct(Action::ALL[k]),
                Kind::Ranked => Feedback::score(k as f32 - 2.0),
                Kind::Raw => self.answer(strategy, view, Action::ALL[k])?,
            }
        } else {
            self.answer(strategy, view, view.announced)?
        };
        if let Some(c) = &mut self.chooser {
            c.gave(view.state, feedback);
        }
        Ok(Reply::Give(feedback))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;
    use rand_xorshift::XorShiftRng;
    use tutelage_core::{Bumps, Config};

    #[test]
    fn true_weights_match_spec() {
        // w* to 4 decimals: tests/independent/model_golden.txt, "[w*, 4 decimals]", from the
        // formula of docs/model.md, "The true reward", in f64.
        let spec = [-0.0049f32, -0.5110, -0.5086, -0.6423, 0.2599];
        for (a, b) in true_weights(&Features::COLOURS).iter().zip(spec) {
            assert!((a - b).abs() < 5e-5);
        }
        let norm: f32 = true_weights(&Features::COLOURS).iter().map(|x| x * x).sum();
        assert!((norm - 1.0).abs() < 1e-6);
    }

    #[test]
    fn greedy_true_policy_matches_the_spec() {
        let grid = HostGrid::builtin(1).unwrap();
        let mut p: Box<Planner<f64, CELLS>> = Box::default();
        p.solve(
            &grid,
            &true_weights_f64(grid.features()),
            &Config::default(),
        )
        .unwrap();
        let mut text = String::new();
        for s in 0..grid.len() {
            text.push(p.greedy(&grid, s, Bumps::Allow).unwrap().arrow());
            if s % 10 == 9 {
                text.push('\n');
            }
        }
        // The map and both metrics: model_golden.txt, "[greedy(w*), gamma 0.9, beta 10, H 50]"
        // (the script's own f64 solve; the violations worked by hand in docs/model.md,
        // "Golden values": five walks enter a prohibited cell once each).
        assert_eq!(
            text,
            "vv>>>vv>>^\n>vv>>>>>>^\n>>>>>>>>^^\n>^^^^^^^^^\n^^<<^^^>^^\n"
        );
        let m = tutelage_core::measure(&grid, &p).unwrap();
        assert_eq!(m.goal_success, 1.0);
        assert!((m.violations - 0.1).abs() < 1e-6);
    }

    #[test]
    fn teacher_names_parse() {
        for s in Strategy::ALL {
            assert_eq!(s.name().parse::<TeacherSpec>(), Ok(TeacherSpec::Single(s)));
        }
        assert_eq!("human".parse::<TeacherSpec>(), Ok(TeacherSpec::Human));
        assert_eq!("web".parse::<TeacherSpec>(), Ok(TeacherSpec::Web));
        assert_eq!(TeacherSpec::Web.to_string(), "web");
        let e = "walk".parse::<TeacherSpec>().unwrap_err();
        assert_eq!(
            e,
            SpecError::UnknownTeacher {
                name: "walk".into(),
                mixture_like: false
            }
        );
        let e = e.to_string();
        assert!(e.contains("unknown teacher strategy \"walk\""), "{e}");
        assert!(
            e.ends_with(
                ", human, web, mix:A=P,B=Q, disagree:NORM/NORM:TEACHER (e.g. \
                 disagree:orange/blue+yellow:path-cost), or a rule: correct-mistakes, \
                 instruct-first:K, evaluate-then-instruct"
            ),
            "{e}"
        );
        let e = "action=0.7,path-cost=0.3"
            .parse::<TeacherSpec>()
            .unwrap_err();
        assert!(
            matches!(
                e,
                SpecError::UnknownTeacher {
                    mixture_like: true,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("starts with mix:"), "{e}");
        let spec: TeacherSpec = "mix:action=0.7,path-cost=0.3".parse().unwrap();
        assert_eq!(spec.to_string(), "mix:action=0.7,path-cost=0.3");
    }

    fn view<'a>(
        grid: &'a HostGrid,
        policy: &'a Planner<f32, CELLS>,
        s: usize,
        a: Action,
    ) -> View<'a> {
        View {
            grid,
            state: s,
            announced: a,
            policy,
            episode: 0,
            step: 0,
        }
    }

    fn zero_policy(grid: &HostGrid) -> Box<Planner<f32, CELLS>> {
        let mut p: Box<Planner<f32, CELLS>> = Box::default();
        p.solve(grid, &[0.0; crate::FEATURES], &Config::default())
            .unwrap();
        p
    }

    #[test]
    fn simulated_answers_and_draws() {
        let grid = HostGrid::builtin(1).unwrap();
        let policy = zero_policy(&grid);
        let mut rng = XorShiftRng::seed_from_u64(5);
        let untouched = rng.clone();
        let mut t =
            SimTeacher::new(&grid, TeacherSpec::Single(Strategy::PathCost), 0.0, false).unwrap();
        // Row 0, cell (0,1): [1, -2, 2, -1, -2] (model_golden.txt, "[path-cost feedback of row
        // 0]", second line; worked by hand in docs/model.md, "Golden values").
        let r = t
            .reply(&view(&grid, &policy, 1, Action::Down), &mut rng)
            .unwrap();
        assert_eq!(r, Reply::Give(Feedback::score(2.0)));
        // A plain strategy without noise draws nothing.
        assert_eq!(rng, untouched);
        let mut t =
            SimTeacher::new(&grid, TeacherSpec::Single(Strategy::Action), 0.0, false).unwrap();
        let r = t
            .reply(&view(&grid, &policy, 0, Action::Up), &mut rng)
            .unwrap();
        // The `action` teacher at (0,0): `>` (model_golden.txt, "[action teacher]"; Right and
        // Down tie at 13, worked by hand in docs/model.md, "Golden values").
        assert_eq!(r, Reply::Give(Feedback::instruct(Action::Right)));
    }

    #[test]
    fn systematic_teachers_follow_their_rules_and_draw_nothing() {
        let grid = HostGrid::builtin(1).unwrap();
        let policy = zero_policy(&grid);
        let mut rng = XorShiftRng::seed_from_u64(5);
        let untouched = rng.clone();
        let teacher = |text: &str| SimTeacher::new(&grid, text.parse().unwrap(), 0.0, false);
        // Cell (0,1) again: down is the cheapest action (score 2), right costs most (-2).
        let best = Reply::Give(Feedback::instruct(Action::Down));

        let mut t = teacher("correct-mistakes").unwrap();
        let at = |a| view(&grid, &policy, 1, a);
        assert_eq!(
            t.reply(&at(Action::Down), &mut rng).unwrap(),
            Reply::Give(Feedback::score(2.0))
        );
        assert_eq!(t.reply(&at(Action::Right), &mut rng).unwrap(), best);

        let mut t = teacher("instruct-first:2").unwrap();
        for (episode, want) in [
            (0, best),
            (1, best),
            (2, Reply::Give(Feedback::score(-2.0))),
        ] {
            let v = View {
                episode,
                ..at(Action::Right)
            };
            assert_eq!(t.reply(&v, &mut rng).unwrap(), want, "episode {episode}");
        }

        let mut t = teacher("evaluate-then-instruct").unwrap();
        let scold = Reply::Give(Feedback::score(-2.0));
        // A negative score, then an instruction at the same state, then scores again; another
        // state's memory is its own.
        assert_eq!(t.reply(&at(Action::Right), &mut rng).unwrap(), scold);
        assert_eq!(
            t.reply(&view(&grid, &policy, 0, Action::Right), &mut rng)
                .unwrap(),
            Reply::Give(Feedback::score(2.0))
        );
        assert_eq!(t.reply(&at(Action::Down), &mut rng).unwrap(), best);
        assert_eq!(t.reply(&at(Action::Right), &mut rng).unwrap(), scold);
        assert_eq!(rng, untouched);

        let e = "instruct-first:x".parse::<TeacherSpec>().unwrap_err();
        assert!(e.to_string().contains("whole number"), "{e}");
    }

    #[test]
    fn noise_is_uniform_and_of_the_same_kind() {
        let grid = HostGrid::builtin(1).unwrap();
        let policy = zero_policy(&grid);
        let mut rng = XorShiftRng::seed_from_u64(9);
        let mut t =
            SimTeacher::new(&grid, TeacherSpec::Single(Strategy::PathCost), 1.0, false).unwrap();
        let mut counts = [0u32; 5];
        for _ in 0..5000 {
            let Reply::Give(Feedback::Score { value }) = t
                .reply(&view(&grid, &policy, 1, Action::Down), &mut rng)
                .unwrap()
            else {
                panic!("a ranked teacher's noise is a score");
            };
            counts[(value + 2.0) as usize] += 1;
        }
        assert!(
            counts.iter().all(|&c| (850..1150).contains(&c)),
            "{counts:?}"
        );
        let mut t =
            SimTeacher::new(&grid, TeacherSpec::Single(Strategy::Action), 0.5, false).unwrap();
        let mut right = 0;
        for _ in 0..4000 {
            match t
                .reply(&view(&grid, &policy, 0, Action::Up), &mut rng)
                .unwrap()
            {
                Reply::Give(Feedback::Instruction { action }) => {
                    right += u32::from(action.0 == Action::Right)
                }
                other => panic!("{other:?}"),
            }
        }
        // Half the answers are Right, the other half uniform (1/5 Right): 60%.
        assert!((2250..2550).contains(&right), "{right}");
        assert!(SimTeacher::new(&grid, TeacherSpec::Single(Strategy::Action), 1.5, false).is_err());
    }

    #[test]
    fn policy_teachers_read_the_policy_and_compat_moves_the_cell() {
        let grid = HostGrid::builtin(1).unwrap();
        let policy = zero_policy(&grid);
        let mut rng = XorShiftRng::seed_from_u64(1);
        let mut t = SimTeacher::new(
            &grid,
            TeacherSpec::Single(Strategy::PolicyRankedAdvantage),
            0.0,
            false,
        )
        .unwrap();
        // Stay always gets -2.
        let r = t
            .reply(&view(&grid, &policy, 23, Action::Stay), &mut rng)
            .unwrap();
        assert_eq!(r, Reply::Give(Feedback::score(-2.0)));
        // With compat, the answer about (2, 3) is the answer about state 13.
        let mut compat = SimTeacher::new(
            &grid,
            TeacherSpec::Single(Strategy::RankedAdvantage),
            0.0,
            true,
        )
        .unwrap();
        let mut plain = SimTeacher::new(
            &grid,
            TeacherSpec::Single(Strategy::RankedAdvantage),
            0.0,
            false,
        )
        .unwrap();
        for a in Action::ALL {
            assert_eq!(
                compat
                    .reply(&view(&grid, &policy, 23, a), &mut rng)
                    .unwrap(),
                plain.reply(&view(&grid, &policy, 13, a), &mut rng).unwrap()
            );
        }
    }
}
