//! One training run: a learner, a world and a teacher, episode after episode (SPEC.md
//! "Feedback and updates").
//!
//! Each step: the learner announces its greedy action (`Learner::act`, border bumps filtered,
//! ties to the lowest index); the teacher is asked about it (always, or with
//! `request_feedback` only while the learner's own deterministic goal success is below 1 or
//! its violations above 0.02); an instruction is learnt with `Learner::instruct`, a score with
//! `Learner::score` (of the announced action); then the agent takes the *announced* action.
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

use crate::epic;
use crate::teacher::path_cost::PathCosts;
use crate::teacher::{Feedback, Reply, Teach, View, true_weights};
use crate::{CELLS, HostGrid};
use anyhow::{Context, bail};
use rand_xorshift::XorShiftRng;
use serde::Serialize;
use tutelage_core::learn::{Hyper, Learner, Weights};
use tutelage_core::metrics;
use tutelage_core::plan::Config;
use tutelage_core::plan::Planner;
use tutelage_core::random::{Stream, below, stream_rng};
use tutelage_core::world::{Action, Colour};

/// Capacity of the host's instruction buffer: a 100 x 100-step run (10,000 instructions) plus
/// a prepopulation never evicts anything at the default limit.
pub const BUFFER_CAPACITY: usize = 16_384;

/// Steps per episode before it is cut off.
pub const MAX_STEPS: usize = 100;

/// The learner as the host runs it.
pub type HostLearner = Learner<CELLS, BUFFER_CAPACITY, XorShiftRng, crate::kernel::HostKernel>;

/// The request-feedback heuristic's thresholds (the reference's): ask while goal success is
/// below 1 or violations above this.
pub const REQUEST_VIOLATIONS: f32 = 0.02;

/// Everything that fixes a run except the teacher.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// The world.
    pub grid: HostGrid,
    /// The learner's discount.
    pub gamma: f32,
    /// The learner's inverse temperature.
    pub beta: f32,
    /// The learner's horizon.
    pub horizon: u16,
    /// Learning rate.
    pub alpha: f32,
    /// Gradient steps per instruction.
    pub steps: u16,
    /// Instruction batch size.
    pub batch: u16,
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
}

impl RunOptions {
    /// The paper's run on `grid`: gamma 0.9, beta 10, H 50, alpha 0.001, 100 steps, batch 100,
    /// 100 episodes of at most 100 steps, seed 0, a buffer that never evicts.
    pub fn paper(grid: HostGrid) -> Self {
        RunOptions {
            grid,
            gamma: 0.9,
            beta: 10.0,
            horizon: 50,
            alpha: 0.001,
            steps: 100,
            batch: 100,
            episodes: 100,
            max_steps: MAX_STEPS,
            seed: 0,
            request_feedback: false,
            prepopulate: false,
            buffer: BUFFER_CAPACITY,
        }
    }

    /// Checked learner hyper-parameters.
    pub fn hyper(&self) -> anyhow::Result<Hyper> {
        let plan = Config::new(self.gamma, self.beta, self.horizon)?;
        Ok(Hyper::new(plan, self.alpha, self.steps, self.batch)?)
    }

    /// What a human log's header records about the run (a replay must match it).
    pub fn header(&self) -> serde_json::Value {
        serde_json::json!({
            "world": self.grid.to_string(),
            "seed": self.seed,
            "gamma": self.gamma,
            "beta": self.beta,
            "horizon": self.horizon,
            "alpha": self.alpha,
            "steps": self.steps,
            "batch": self.batch,
            "episodes": self.episodes,
            "max_steps": self.max_steps,
            "request_feedback": self.request_feedback,
            "prepopulate": self.prepopulate,
            "buffer": self.buffer,
        })
    }
}

/// What one episode did and where it left the learner.
#[derive(Clone, Debug, PartialEq, Serialize)]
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
    /// The learner's weights after the episode.
    pub weights: Weights,
    /// EPIC distance between the learned and the true reward.
    pub epic: f64,
    /// Mean negative log-likelihood of the buffered instructions (0 while there are none).
    pub nll: f32,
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
}

/// The learner's side of a run: a [`Learner`] in this process ([`LocalAgent`]), or a robot
/// across a link (`crate::remote::RemoteAgent`). The run loop is the same for both, so a
/// robot taught over a link learns exactly what a local run learns.
pub trait Agent {
    /// An episode starts at `start`.
    fn begin_episode(&mut self, start: usize) -> anyhow::Result<()>;
    /// The action the agent announces at its state `s`.
    fn announce(&mut self, s: usize) -> anyhow::Result<Action>;
    /// The teacher's feedback on the announced action at `s` (`None`: not asked); then the
    /// agent takes the announced action. `last` says whether this step ends the episode.
    fn learn(
        &mut self,
        s: usize,
        announced: Action,
        feedback: Option<Feedback>,
        last: bool,
    ) -> anyhow::Result<()>;
    /// Instructs `a` at `s` outside any episode (`prepopulate`).
    fn prepopulate(&mut self, s: usize, a: Action) -> anyhow::Result<()>;
    /// The policy of the current weights.
    fn policy(&self) -> &Planner<f32, CELLS>;
    /// The current weights.
    fn weights(&self) -> Weights;
    /// Mean negative log-likelihood of the buffered instructions.
    fn instruction_nll(&self) -> f32;
}

/// A learner in this process.
pub struct LocalAgent {
    learner: Box<HostLearner>,
}

impl LocalAgent {
    /// The learner of `opts`: its hyper-parameters, buffer limit and learner stream.
    pub fn new(opts: &RunOptions) -> anyhow::Result<Self> {
        let mut learner = Box::new(HostLearner::new(
            opts.grid,
            opts.hyper()?,
            stream_rng(opts.seed, Stream::Learner),
        ));
        learner.set_buffer_limit(opts.buffer).map_err(|_| {
            anyhow::anyhow!(
                "--buffer must be in 1..={BUFFER_CAPACITY}, got {}",
                opts.buffer
            )
        })?;
        Ok(LocalAgent { learner })
    }

    /// The learner.
    pub fn learner(&self) -> &HostLearner {
        &self.learner
    }
}

impl Agent for LocalAgent {
    fn begin_episode(&mut self, _start: usize) -> anyhow::Result<()> {
        Ok(())
    }

    fn announce(&mut self, s: usize) -> anyhow::Result<Action> {
        Ok(self.learner.act(s)?)
    }

    fn learn(
        &mut self,
        s: usize,
        announced: Action,
        feedback: Option<Feedback>,
        _last: bool,
    ) -> anyhow::Result<()> {
        match feedback {
            Some(Feedback::Instruction { action }) => self.learner.instruct(s, action.0)?,
            Some(Feedback::Score { value }) => self.learner.score(s, announced, value)?,
            Some(Feedback::None) | None => {}
        }
        Ok(())
    }

    fn prepopulate(&mut self, s: usize, a: Action) -> anyhow::Result<()> {
        Ok(self.learner.instruct(s, a)?)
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
    on_episode: impl FnMut(&EpisodeRecord),
) -> anyhow::Result<Outcome> {
    let mut agent = LocalAgent::new(opts)?;
    run_with(opts, &mut agent, teacher, on_episode)
}

/// Runs `opts` with `teacher` and any agent, calling `on_episode` after each episode.
pub fn run_with(
    opts: &RunOptions,
    agent: &mut dyn Agent,
    teacher: &mut dyn Teach,
    mut on_episode: impl FnMut(&EpisodeRecord),
) -> anyhow::Result<Outcome> {
    let grid = &opts.grid;
    opts.hyper()?;
    let whites: Vec<usize> = grid.states_of(Colour::White).collect();
    if whites.is_empty() {
        bail!("the world has no white cell to start an episode on");
    }
    let mut world = stream_rng(opts.seed, Stream::World);
    let w_star = true_weights();

    let mut prepopulated = 0;
    if opts.prepopulate {
        let path = PathCosts::new(grid);
        for s in 0..grid.len() {
            agent
                .prepopulate(s, path.best_action(s))
                .with_context(|| format!("prepopulating cell {s}"))?;
            prepopulated += 1;
        }
    }

    let mut episodes = Vec::with_capacity(opts.episodes);
    let mut quit = false;
    'episodes: for episode in 0..opts.episodes {
        let mut s = whites[below(&mut world, whites.len() as u32) as usize];
        agent.begin_episode(s)?;
        let mut rec = EpisodeRecord {
            episode: episode + 1,
            steps: 0,
            reached_goal: false,
            goal_success: 0.0,
            violations: 0.0,
            instructions: 0,
            scores: 0,
            asked: 0,
            weights: [0.0; 5],
            epic: 0.0,
            nll: 0.0,
        };
        for step in 0..opts.max_steps {
            let announced = agent.announce(s)?;
            let ask = !opts.request_feedback || {
                let m = metrics::measure(grid, agent.policy())?;
                m.goal_success < 1.0 || m.violations > REQUEST_VIOLATIONS
            };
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
                match teacher.reply(&view, &mut world)? {
                    Reply::Quit => {
                        quit = true;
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
            let next = grid.next(s, announced);
            let reached_goal = grid.colour(next).is_some_and(|c| c.is_goal());
            let last = reached_goal || step + 1 == opts.max_steps;
            agent
                .learn(s, announced, feedback, last)
                .with_context(|| format!("episode {}, step {}", episode + 1, step + 1))?;
            s = next;
            rec.steps += 1;
            if reached_goal {
                rec.reached_goal = true;
                break;
            }
        }
        let m = metrics::measure(grid, agent.policy())?;
        rec.goal_success = m.goal_success;
        rec.violations = m.violations;
        rec.weights = agent.weights();
        rec.epic = epic::distance(grid, &rec.weights, &w_star);
        rec.nll = agent.instruction_nll();
        on_episode(&rec);
        episodes.push(rec);
    }
    Ok(Outcome {
        episodes,
        prepopulated,
        quit,
    })
}
