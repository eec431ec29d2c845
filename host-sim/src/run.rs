//! One training run: a learner, a world and a teacher, episode after episode (docs/model.md,
//! "Feedback and updates" and "Episodes and runs").
//!
//! Each step: the learner announces its greedy action (`Learner::act`, border bumps filtered,
//! ties to the lowest index); the teacher is asked about it (always, or with
//! `request_feedback` only while the learner's own deterministic goal success is below 1 or
//! its violations above 0.02); an instruction is learnt with `Learner::instruct`, a score with
//! `Learner::score` (of the announced action); then the agent takes the *announced* action
//! (with [`RunOptions::follow_instructions`], the instructed one after an instruction).
//! An episode ends on entering a goal cell or after `max_steps` (100) steps; the metrics, the
//! EPIC distance to the true reward and the mean NLL of the buffered instructions are recorded
//! after every episode. The buffer persists across episodes.
//!
//! # Random streams
//!
//! The learner owns `stream_rng(seed, Stream::Learner)` and uses it only to sample instruction
//! batches. Whoever plays the world and the teacher owns `stream_rng(seed, Stream::World)`, and
//! the learner never sees it. Its draws, in order:
//!
//! 1. at the start of every episode, one [`below`]`(number of white cells)` picks the start
//!    cell among the white cells in state order;
//! 2. on every step on which the teacher is asked, the teacher's own draws (see
//!    [`crate::teacher`]): a mixture's `next_u64`, then the noise coin's `next_u64` if the
//!    noise is above 0, then a `below(5)` for a noisy answer. Steps on which the teacher is
//!    not asked draw nothing.
//!
//! So a robot running the learner and a pendant running world and teacher over a serial link
//! reproduce a host-sim run bit for bit from the seed, as long as the pendant sees the same
//! announced actions (and, for the policy-dependent teachers, the robot's policy).
//!
//! `prepopulate`: before the first episode, the `action` teacher (noiseless, no random draws)
//! instructs once in every cell in state order, each with a full `Learner::instruct`; these
//! count in [`Outcome::prepopulated`], not in the episodes' effort.

use crate::Weights;
use crate::epic;
use crate::teacher::path_cost::PathCosts;
use crate::teacher::{Feedback, Reply, Teach, TeachError, View, true_weights};
use crate::{CELLS, HostGrid};
use rand_xorshift::XorShiftRng;
use serde::Serialize;
use tutelage_core::{
    Action, Config, Hyper, LearnError, Learner, PlanError, Planner, Stream, Teacher, Trace, below,
    measure, stream_rng,
};

/// Capacity of the host's instruction buffer: a 100 x 100-step run (10,000 instructions) plus
/// a prepopulation never evicts anything at the default limit.
pub const BUFFER_CAPACITY: usize = 16_384;

/// Steps per episode before it is cut off.
pub const MAX_STEPS: usize = 100;

/// The learner as the host runs it.
pub type HostLearner =
    Learner<CELLS, BUFFER_CAPACITY, XorShiftRng, crate::kernel::HostKernel, { crate::FEATURES }>;

/// The request-feedback heuristic's thresholds (the reference's): ask while goal success is
/// below 1 or violations above this.
pub const REQUEST_VIOLATIONS: f32 = 0.02;

/// Why a run could not start or stopped. `E` is the agent's error ([`Agent::Error`]); episodes
/// and steps are counted from 1.
#[derive(Debug, thiserror::Error)]
pub enum RunError<E = LearnError> {
    /// The instruction buffer limit is outside `1..=max`.
    #[error("the instruction buffer limit must be in 1..={max}, got {limit}")]
    BufferLimit {
        /// The limit asked for.
        limit: usize,
        /// The largest limit.
        max: usize,
    },
    /// No episode can start.
    #[error(
        "the world has no free cell (white, or of no norm and not the goal) to start an episode on"
    )]
    NoWhiteCell,
    /// A run of no episodes.
    #[error("a run needs at least one episode")]
    NoEpisodes,
    /// Episodes of no steps.
    #[error("an episode needs at least one step")]
    NoSteps,
    /// A trace decay above 0 on a trace of one step, which credits the scored step alone: the
    /// decay would change nothing.
    #[error(
        "a trace decay of {lambda} does nothing on a trace of 1 step (the scored one): a trace \
         needs 2 to {} steps",
        tutelage_core::MAX_TRACE
    )]
    TraceTooShort {
        /// The decay.
        lambda: f32,
    },
    /// The agent failed while being prepopulated.
    #[error("prepopulating cell {cell}")]
    Prepopulate {
        /// The cell.
        cell: usize,
        /// The agent's error.
        #[source]
        source: E,
    },
    /// The agent could not start an episode.
    #[error("episode {episode}: cannot start at cell {start}")]
    Begin {
        /// The episode.
        episode: usize,
        /// The start cell.
        start: usize,
        /// The agent's error.
        #[source]
        source: E,
    },
    /// The agent failed to announce or to learn.
    #[error("episode {episode}, step {step}")]
    Agent {
        /// The episode.
        episode: usize,
        /// The step.
        step: usize,
        /// The agent's error.
        #[source]
        source: E,
    },
    /// The teacher failed.
    #[error("episode {episode}, step {step}")]
    Teacher {
        /// The episode.
        episode: usize,
        /// The step.
        step: usize,
        /// The teacher's error.
        #[source]
        source: TeachError,
    },
    /// The agent could not keep or report the teachers' fits (episode 0: set them up).
    #[error("episode {episode}: the teachers' fits")]
    Fit {
        /// The episode (0: before the first).
        episode: usize,
        /// The agent's error.
        #[source]
        source: E,
    },
    /// The agent's policy could not be measured.
    #[error("episode {episode}: cannot measure the agent's policy")]
    Metrics {
        /// The episode.
        episode: usize,
        /// Why.
        #[source]
        source: PlanError,
    },
}

/// Everything that fixes a run except the teacher.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The world.
    pub grid: HostGrid,
    /// The learner's hyper-parameters (discount, inverse temperature, horizon, learning rate,
    /// gradient steps per instruction update, batch size).
    pub hyper: Hyper,
    /// Episodes.
    pub episodes: usize,
    /// Steps per episode at most.
    pub max_steps: usize,
    /// The run's seed.
    pub seed: u64,
    /// Ask the teacher only when the learner's own metrics are not yet good.
    pub request_feedback: bool,
    /// Instruct once in every cell before the first episode.
    pub prepopulate: bool,
    /// Instruction buffer limit, `1..=BUFFER_CAPACITY`.
    pub buffer: usize,
    /// Episodes the learner completed before this run (a robot that is continued): the run's
    /// episodes are numbered from `first_episode + 1`. 0 for a run from scratch.
    pub first_episode: usize,
    /// After an action instruction the agent takes the instructed action instead of its
    /// announced one (the paper's agent, and the default, takes the announced action). The
    /// learner, the teachers and the metrics are the same either way; only where the agent
    /// goes next changes.
    pub follow_instructions: bool,
    /// The eligibility trace of scores ([`Trace::OFF`]: a score credits only its own step).
    /// The trace holds the announced actions of the episode's steps.
    pub trace: Trace,
}

impl RunOptions {
    /// The paper's run on `grid`: gamma 0.9, beta 10, H 50, alpha 0.001, 100 steps, batch 100,
    /// 100 episodes of at most 100 steps, seed 0, a buffer that never evicts.
    pub fn paper(grid: HostGrid) -> Self {
        RunOptions {
            grid,
            hyper: Hyper::PAPER,
            episodes: 100,
            max_steps: MAX_STEPS,
            seed: 0,
            request_feedback: false,
            prepopulate: false,
            buffer: BUFFER_CAPACITY,
            first_episode: 0,
            follow_instructions: false,
            trace: Trace::OFF,
        }
    }

    /// The same options with the learner's discount `gamma` (checked).
    pub fn with_gamma(mut self, gamma: f32) -> Result<Self, tutelage_core::ConfigError> {
        let plan = self.hyper.plan();
        self.hyper = self
            .hyper
            .with_plan(Config::new(gamma, plan.beta(), plan.horizon())?);
        Ok(self)
    }

    /// Checks what the learner does not check itself: the buffer limit, and options that would
    /// do nothing (a trace decay on a trace of one step).
    pub fn check(&self) -> Result<(), RunError> {
        if self.episodes == 0 {
            return Err(RunError::NoEpisodes);
        }
        if self.max_steps == 0 {
            return Err(RunError::NoSteps);
        }
        if self.trace.lambda() > 0.0 && self.trace.steps() == 1 {
            return Err(RunError::TraceTooShort {
                lambda: self.trace.lambda(),
            });
        }
        if !(1..=BUFFER_CAPACITY).contains(&self.buffer) {
            return Err(RunError::BufferLimit {
                limit: self.buffer,
                max: BUFFER_CAPACITY,
            });
        }
        Ok(())
    }

    /// What a human log's header records about the run (a replay must match it). The keys are
    /// those of the first logs (`steps` is the gradient steps per instruction update), so that
    /// every log ever written still replays.
    pub fn header(&self) -> serde_json::Value {
        let (h, plan) = (&self.hyper, self.hyper.plan());
        let mut header = serde_json::json!({
            "world": self.grid.to_string(),
            "seed": self.seed,
            "gamma": real(plan.gamma()),
            "beta": real(plan.beta()),
            "horizon": plan.horizon(),
            "alpha": real(h.alpha()),
            "steps": h.gradient_steps(),
            "batch": h.batch(),
            "episodes": self.episodes,
            "max_steps": self.max_steps,
            "request_feedback": self.request_feedback,
            "prepopulate": self.prepopulate,
            "buffer": self.buffer,
        });
        // Only when they differ from what every earlier log's run did, so that those logs
        // still match.
        if let Some(map) = header.as_object_mut() {
            if self.first_episode > 0 {
                map.insert("first_episode".into(), self.first_episode.into());
            }
            if self.follow_instructions {
                map.insert("follow_instructions".into(), true.into());
            }
            if self.trace != Trace::OFF {
                map.insert("trace_lambda".into(), real(self.trace.lambda()));
                map.insert("trace_len".into(), self.trace.steps().into());
            }
        }
        header
    }
}

/// An `f32` of a log's header as JSON: the shortest decimal that reads back as that `f32`
/// (0.9, not the 0.8999999761581421 of its widening to `f64`).
pub fn real(x: f32) -> serde_json::Value {
    x.to_string()
        .parse::<f64>()
        .ok()
        .and_then(serde_json::Number::from_f64)
        .map_or(serde_json::Value::Null, serde_json::Value::Number)
}

/// What one episode did and where it left the learner.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct EpisodeRecord {
    /// Episode number, from 1.
    pub episode: usize,
    /// Steps taken.
    pub steps: usize,
    /// Whether the agent entered a goal cell.
    pub reached_goal: bool,
    /// Deterministic goal success of the learner's policy after the episode.
    pub goal_success: f32,
    /// Deterministic violations after the episode.
    pub violations: f32,
    /// Action instructions received in the episode.
    pub instructions: usize,
    /// Non-zero scores received in the episode.
    pub scores: usize,
    /// Steps on which the teacher was asked (all of them unless `request_feedback`).
    pub asked: usize,
    /// The learner's weights after the episode, one a feature of the world.
    pub weights: Vec<f32>,
    /// EPIC distance between the learned and the true reward.
    pub epic: f64,
    /// Mean negative log-likelihood of the buffered instructions (0 while there are none).
    pub nll: f32,
    /// With several teachers ([`crate::teacher::disagree`]): each one's fit, the weights of a
    /// learner fed only that teacher's feedback. Empty (and absent from the JSON) otherwise.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub fits: Vec<Vec<f32>>,
    /// The largest EPIC distance between two teachers' fits (`None` with one teacher).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fits_apart: Option<f64>,
}

/// A finished (or ended) run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Outcome {
    /// One record per completed episode.
    pub episodes: Vec<EpisodeRecord>,
    /// Instructions given by `prepopulate` before the first episode.
    pub prepopulated: usize,
    /// Whether the teacher ended the session early (the human's `q`).
    pub quit: bool,
    /// What was given in the episode the teacher quit, if it had begun (not a completed
    /// episode: no metrics). Absent from the JSON when there is none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unfinished: Option<Effort>,
}

/// The teaching effort of (part of) an episode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Effort {
    /// Steps taken.
    pub steps: usize,
    /// Action instructions received.
    pub instructions: usize,
    /// Non-zero scores received.
    pub scores: usize,
    /// Steps on which the teacher was asked.
    pub asked: usize,
}

impl Outcome {
    /// The effort of the whole run: every completed episode and the one the teacher quit.
    pub fn effort(&self) -> Effort {
        let mut sum = self.unfinished.unwrap_or_default();
        for e in &self.episodes {
            sum.steps += e.steps;
            sum.instructions += e.instructions;
            sum.scores += e.scores;
            sum.asked += e.asked;
        }
        sum
    }
}

/// The learner's side of a run: a [`Learner`] in this process ([`LocalAgent`]), or a robot
/// across a link ([`crate::pendant::RemoteAgent`]). The run loop is the same for both, so a
/// robot taught over a link learns exactly what a local run learns.
pub trait Agent {
    /// What goes wrong with this agent ([`run_with`] adds the episode and step).
    type Error: std::error::Error + Send + Sync + 'static;
    /// An episode starts at `start`.
    fn begin_episode(&mut self, start: usize) -> Result<(), Self::Error>;
    /// The action the agent announces at its state `s`.
    fn announce(&mut self, s: usize) -> Result<Action, Self::Error>;
    /// Teacher `by`'s feedback on the announced action at `s` (`None`: not asked); then the
    /// agent takes the announced action. `last` says whether this step ends the episode.
    fn learn(
        &mut self,
        s: usize,
        announced: Action,
        feedback: Option<Feedback>,
        by: Teacher,
        last: bool,
    ) -> Result<(), Self::Error>;
    /// Tells `teachers` teachers apart from now on: a fit per teacher beside the joint
    /// weights (1: none; see `tutelage_core::Fits`). A new number starts the fits over.
    fn set_teachers(&mut self, teachers: usize) -> Result<(), Self::Error>;
    /// The teachers' fits in teacher order (empty with one teacher).
    fn fits(&mut self) -> Result<Vec<Weights>, Self::Error>;
    /// Instructs `a` at `s` outside any episode (`prepopulate`).
    fn prepopulate(&mut self, s: usize, a: Action) -> Result<(), Self::Error>;
    /// The policy of the current weights.
    fn policy(&self) -> &Planner<f32, CELLS>;
    /// The current weights.
    fn weights(&self) -> Weights;
    /// Mean negative log-likelihood of the buffered instructions.
    fn instruction_nll(&self) -> f32;
    /// A short line on how the learner is reached, for progress reports (a robot across a
    /// link: retransmissions, reconnections); `None` for a learner in this process.
    fn status(&self) -> Option<String> {
        None
    }
}

/// A learner in this process.
pub struct LocalAgent {
    learner: Box<HostLearner>,
}

impl LocalAgent {
    /// The learner of `opts`: its hyper-parameters, buffer limit and learner stream.
    pub fn new(opts: &RunOptions) -> Result<Self, RunError> {
        opts.check()?;
        Self::unchecked(opts).map_err(|_| RunError::BufferLimit {
            limit: opts.buffer,
            max: BUFFER_CAPACITY,
        })
    }

    /// [`LocalAgent::new`] for options already checked (only the buffer limit can fail).
    fn unchecked(opts: &RunOptions) -> Result<Self, LearnError> {
        let mut learner = Box::new(HostLearner::new(
            opts.grid,
            opts.hyper,
            stream_rng(opts.seed, Stream::Learner),
        ));
        learner.set_buffer_limit(opts.buffer)?;
        learner.set_trace(opts.trace);
        Ok(LocalAgent { learner })
    }

    /// The learner.
    pub fn learner(&self) -> &HostLearner {
        &self.learner
    }
}

impl Agent for LocalAgent {
    type Error = LearnError;

    fn begin_episode(&mut self, _start: usize) -> Result<(), LearnError> {
        self.learner.begin_episode();
        Ok(())
    }

    fn announce(&mut self, s: usize) -> Result<Action, LearnError> {
        self.learner.act(s)
    }

    fn learn(
        &mut self,
        s: usize,
        announced: Action,
        feedback: Option<Feedback>,
        by: Teacher,
        _last: bool,
    ) -> Result<(), LearnError> {
        match feedback {
            Some(Feedback::Instruction { action }) => self.learner.instruct_by(by, s, action.0)?,
            Some(Feedback::Score { value }) => self.learner.score_by(by, s, announced, value)?,
            Some(Feedback::None) | None => {}
        }
        self.learner.took(s, announced)
    }

    fn set_teachers(&mut self, teachers: usize) -> Result<(), LearnError> {
        self.learner.set_teachers(teachers)
    }

    fn fits(&mut self) -> Result<Vec<Weights>, LearnError> {
        Ok(self.learner.fits().iter().map(|f| f.weights).collect())
    }

    fn prepopulate(&mut self, s: usize, a: Action) -> Result<(), LearnError> {
        self.learner.instruct(s, a)
    }

    fn policy(&self) -> &Planner<f32, CELLS> {
        self.learner.policy()
    }

    fn weights(&self) -> Weights {
        *self.learner.weights()
    }

    fn instruction_nll(&self) -> f32 {
        self.learner.instruction_nll()
    }
}

/// Runs `opts` with `teacher` and a local learner, calling `on_episode` after each episode.
pub fn run(
    opts: &RunOptions,
    teacher: &mut dyn Teach,
    mut on_episode: impl FnMut(&EpisodeRecord),
) -> Result<Outcome, RunError> {
    let mut agent = LocalAgent::new(opts)?;
    run_with(opts, &mut agent, teacher, |record, _| on_episode(record))
}

/// Runs `opts` with `teacher` and any agent, calling `on_episode` with the record and the agent
/// after each episode ([`run_observed`] with only that).
pub fn run_with<A: Agent + ?Sized>(
    opts: &RunOptions,
    agent: &mut A,
    teacher: &mut dyn Teach,
    on_episode: impl FnMut(&EpisodeRecord, &A),
) -> Result<Outcome, RunError<A::Error>> {
    run_observed(opts, agent, teacher, &mut OnEpisode(on_episode))
}

/// What a run shows to whoever watches it: the web pendant's screen ([`crate::web`]), or
/// the per-episode table of `train`. Unlike a [`Teach`]er, an observer sees the learner's
/// weights (a simulated teacher must never read them; a person's screen may). It cannot
/// change the run: it gets shared views only, after the run has decided what they show, and
/// the loop draws no random number for it. Every method has an empty default.
///
/// The calls of one step, in order: [`Observe::step`] (before the teacher is asked, if it is),
/// [`Observe::learnt`] (after the agent learnt the step's feedback, before it moves); after
/// the last step of an episode, [`Observe::episode`], which is what [`run_with`]'s callback is.
/// `A` is the agent the run is given.
pub trait Observe<A: ?Sized> {
    /// A step starts: the agent at `seen.state` announced `seen.announced`; its policy and
    /// weights are those it announced with.
    fn step(&mut self, _seen: &Seen<'_>) {}
    /// The agent learnt `feedback` (`None`: the teacher was not asked); `seen` shows its
    /// weights and policy after the update, and where it was when it got the feedback.
    fn learnt(&mut self, _seen: &Seen<'_>, _feedback: Option<Feedback>) {}
    /// An episode ended with `record`; `agent` is where it left the learner.
    fn episode(&mut self, _record: &EpisodeRecord, _agent: &A) {}
}

/// What an [`Observe`]r is shown on a step.
pub struct Seen<'a> {
    /// The world.
    pub grid: &'a HostGrid,
    /// Episode, from 0.
    pub episode: usize,
    /// Step within the episode, from 0.
    pub step: usize,
    /// The agent's state at this step.
    pub state: usize,
    /// The action it announced there.
    pub announced: Action,
    /// Whether the teacher is asked on this step (always, unless `request_feedback`).
    pub asked: bool,
    /// The agent's policy.
    pub policy: &'a Planner<f32, CELLS>,
    /// The agent's weights.
    pub weights: Weights,
}

/// An [`Observe`]r that only calls a closure after each episode (what [`run_with`] takes).
pub struct OnEpisode<F>(pub F);

impl<A: ?Sized, F: FnMut(&EpisodeRecord, &A)> Observe<A> for OnEpisode<F> {
    fn episode(&mut self, record: &EpisodeRecord, agent: &A) {
        (self.0)(record, agent);
    }
}

/// Both observers, the first one first.
impl<A: ?Sized, O: Observe<A>, P: Observe<A>> Observe<A> for (O, P) {
    fn step(&mut self, seen: &Seen<'_>) {
        self.0.step(seen);
        self.1.step(seen);
    }
    fn learnt(&mut self, seen: &Seen<'_>, feedback: Option<Feedback>) {
        self.0.learnt(seen, feedback);
        self.1.learnt(seen, feedback);
    }
    fn episode(&mut self, record: &EpisodeRecord, agent: &A) {
        self.0.episode(record, agent);
        self.1.episode(record, agent);
    }
}

/// An observer that may be absent.
impl<A: ?Sized, O: Observe<A>> Observe<A> for Option<O> {
    fn step(&mut self, seen: &Seen<'_>) {
        if let Some(o) = self {
            o.step(seen);
        }
    }
    fn learnt(&mut self, seen: &Seen<'_>, feedback: Option<Feedback>) {
        if let Some(o) = self {
            o.learnt(seen, feedback);
        }
    }
    fn episode(&mut self, record: &EpisodeRecord, agent: &A) {
        if let Some(o) = self {
            o.episode(record, agent);
        }
    }
}

/// Runs `opts` with `teacher` and any agent, showing every step and episode to `observer`.
pub fn run_observed<A: Agent + ?Sized>(
    opts: &RunOptions,
    agent: &mut A,
    teacher: &mut dyn Teach,
    observer: &mut dyn Observe<A>,
) -> Result<Outcome, RunError<A::Error>> {
    let grid = &opts.grid;
    // Episodes start on a free cell: no norm, not the goal (a colour world's white).
    let whites: Vec<usize> = (0..grid.len())
        .filter(|&s| !grid.is_norm(s) && !grid.is_goal(s))
        .collect();
    if whites.is_empty() {
        return Err(RunError::NoWhiteCell);
    }
    let mut world = stream_rng(opts.seed, Stream::World);
    let w_star = true_weights(grid.features());

    // One fit per teacher when several teach (it never acts; it learns about the agent's
    // steps from its teacher's feedback alone). Before prepopulating: those instructions are
    // the first teacher's.
    let teachers = teacher.teachers();
    agent
        .set_teachers(teachers)
        .map_err(|source| RunError::Fit { episode: 0, source })?;
    let mut prepopulated = 0;
    if opts.prepopulate {
        let path = PathCosts::new(grid);
        for s in 0..grid.len() {
            agent
                .prepopulate(s, path.best_action(s))
                .map_err(|source| RunError::Prepopulate { cell: s, source })?;
            prepopulated += 1;
        }
    }

    let mut episodes = Vec::with_capacity(opts.episodes);
    let mut quit = false;
    let mut unfinished = None;
    'episodes: for episode in opts.first_episode..opts.first_episode + opts.episodes {
        let mut s = whites[below(&mut world, whites.len() as u32) as usize];
        agent.begin_episode(s).map_err(|source| RunError::Begin {
            episode: episode + 1,
            start: s,
            source,
        })?;
        let mut rec = EpisodeRecord {
            episode: episode + 1,
            ..EpisodeRecord::default()
        };
        for step in 0..opts.max_steps {
            let agent_error = |source| RunError::Agent {
                episode: episode + 1,
                step: step + 1,
                source,
            };
            let announced = agent.announce(s).map_err(agent_error)?;
            let ask = !opts.request_feedback || {
                let m = measure(grid, agent.policy()).map_err(|source| RunError::Metrics {
                    episode: episode + 1,
                    source,
                })?;
                m.goal_success < 1.0 || m.violations > REQUEST_VIOLATIONS
            };
            observer.step(&Seen {
                grid,
                episode,
                step,
                state: s,
                announced,
                asked: ask,
                policy: agent.policy(),
                weights: agent.weights(),
            });
            let mut feedback = None;
            if ask {
                rec.asked += 1;
                let view = View {
                    grid,
                    state: s,
                    announced,
                    policy: agent.policy(),
                    episode,
                    step,
                };
                let reply =
                    teacher
                        .reply(&view, &mut world)
                        .map_err(|source| RunError::Teacher {
                            episode: episode + 1,
                            step: step + 1,
                            source,
                        })?;
                match reply {
                    Reply::Quit => {
                        quit = true;
                        unfinished = Some(Effort {
                            steps: rec.steps,
                            instructions: rec.instructions,
                            scores: rec.scores,
                            asked: rec.asked,
                        });
                        break 'episodes;
                    }
                    Reply::Give(f) => {
                        match f {
                            Feedback::Instruction { .. } => rec.instructions += 1,
                            Feedback::Score { value } => rec.scores += usize::from(value != 0.0),
                            Feedback::None => {}
                        }
                        feedback = Some(f);
                    }
                }
            }
            let taken = match feedback {
                Some(Feedback::Instruction { action }) if opts.follow_instructions => action.0,
                _ => announced,
            };
            let next = grid.next(s, taken);
            let reached_goal = grid.is_goal(next);
            let last = reached_goal || step + 1 == opts.max_steps;
            // The teacher's id is checked by the agent; with no feedback it is not used.
            let by = feedback
                .and_then(|_| u8::try_from(teacher.last_teacher()).ok())
                .and_then(Teacher::new)
                .unwrap_or(Teacher::FIRST);
            agent
                .learn(s, announced, feedback, by, last)
                .map_err(agent_error)?;
            observer.learnt(
                &Seen {
                    grid,
                    episode,
                    step,
                    state: s,
                    announced,
                    asked: ask,
                    policy: agent.policy(),
                    weights: agent.weights(),
                },
                feedback,
            );
            s = next;
            rec.steps += 1;
            if reached_goal {
                rec.reached_goal = true;
                break;
            }
        }
        let m = measure(grid, agent.policy()).map_err(|source| RunError::Metrics {
            episode: episode + 1,
            source,
        })?;
        rec.goal_success = m.goal_success;
        rec.violations = m.violations;
        rec.weights = crate::world_weights(grid, &agent.weights()).to_vec();
        rec.epic = epic::distance(grid, &rec.weights, &w_star);
        rec.nll = agent.instruction_nll();
        if teachers > 1 {
            rec.fits = agent
                .fits()
                .map_err(|source| RunError::Fit {
                    episode: episode + 1,
                    source,
                })?
                .iter()
                .map(|w| crate::world_weights(grid, w).to_vec())
                .collect();
            let mut apart = 0.0f64;
            for (i, a) in rec.fits.iter().enumerate() {
                for b in &rec.fits[i + 1..] {
                    apart = apart.max(epic::distance(grid, a, b));
                }
            }
            rec.fits_apart = Some(apart);
        }
        observer.episode(&rec, agent);
        episodes.push(rec);
    }
    Ok(Outcome {
        episodes,
        prepopulated,
        quit,
        unfinished,
    })
}
