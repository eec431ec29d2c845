//! The argument groups that several commands share: the planner's and the learner's
//! parameters, a world with weights, a training run and its web teacher; and what they become
//! in the library's terms.

use super::explain::Explain;
use crate::run::{self, BUFFER_CAPACITY, RunOptions};
use crate::teacher::TeacherSpec;
use crate::world_spec::load_world;
use anyhow::Context;
use clap::Args;
use std::path::{Path, PathBuf};
use tutelage_core::Config;
use tutelage_core::Hyper;
use tutelage_core::Trace;

/// The planner's parameters (soft value iteration), shared by every command that solves.
#[derive(Args, Debug, Clone, Copy)]
pub(super) struct PlanArgs {
    /// Discount factor, in [0, 1].
    #[arg(long, default_value_t = 0.9, allow_negative_numbers = true)]
    pub(super) gamma: f32,
    /// Inverse temperature of the softmax, > 0.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub(super) beta: f32,
    /// Number of value iterations, 1..=65535.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u16).range(1..))]
    pub(super) horizon: u16,
}

impl PlanArgs {
    /// The planner's configuration; a value out of range names its flag.
    pub(super) fn config(&self) -> anyhow::Result<Config> {
        Config::new(self.gamma, self.beta, self.horizon).map_err(|e| {
            let flag = match e {
                tutelage_core::ConfigError::Gamma => "--gamma",
                tutelage_core::ConfigError::Beta => "--beta",
                tutelage_core::ConfigError::Horizon => "--horizon",
            };
            anyhow::anyhow!("{flag}: {e}")
        })
    }
}

/// The learner's parameters: the planner's, and those of its updates.
#[derive(Args, Debug, Clone, Copy)]
pub(super) struct LearnerArgs {
    #[command(flatten)]
    pub(super) plan: PlanArgs,
    /// Learning rate of both updates.
    #[arg(long, default_value_t = 0.001, allow_negative_numbers = true)]
    pub(super) alpha: f32,
    /// Gradient steps per instruction update.
    #[arg(long, default_value_t = 100, visible_alias = "updates")]
    pub(super) gradient_steps: u16,
    /// Instruction batch size (1..=256).
    #[arg(long, default_value_t = 100)]
    pub(super) batch: u16,
}

impl LearnerArgs {
    /// The learner's parameters; a value out of range names its flag.
    pub(super) fn hyper(&self) -> anyhow::Result<Hyper> {
        let plan = self.plan.config()?;
        Hyper::new(plan, self.alpha, self.gradient_steps, self.batch).map_err(|e| {
            let flag = match e {
                tutelage_core::HyperError::Plan(_) => "--gamma/--beta/--horizon",
                tutelage_core::HyperError::Alpha => "--alpha",
                tutelage_core::HyperError::Batch => "--batch",
            };
            anyhow::anyhow!("{flag}: {e}")
        })
    }
}

/// A world, reward weights and the solver's parameters.
#[derive(Args, Debug)]
pub(super) struct SolveArgs {
    /// `builtin:1`, `builtin:2`, `builtin:3`, random:RxC:SEED (a generated world), or a file
    /// with one row of colour digits 0-4 per line (0 white, 1 blue, 2 orange, 3 yellow, 4
    /// green).
    #[arg(long, default_value = "builtin:1")]
    pub(super) world: String,
    /// Five reward weights: white,blue,orange,yellow,green.
    #[arg(long, allow_hyphen_values = true)]
    pub(super) weights: String,
    #[command(flatten)]
    pub(super) plan: PlanArgs,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub(super) json: bool,
}

/// Options of `train`.
#[derive(Args, Debug)]
pub(super) struct TrainArgs {
    /// The teacher: action, path-cost, advantage, ranked-advantage, policy-advantage,
    /// policy-ranked-advantage, a mixture such as mix:action=0.7,path-cost=0.3, a rule that
    /// chooses between instructing and scoring (correct-mistakes, instruct-first:K,
    /// evaluate-then-instruct), teachers with different norms taking turns
    /// (disagree:orange/blue+yellow:path-cost: each forbids the rooms it lists), human (you,
    /// at the terminal) or web (you, at a browser: see --listen).
    #[arg(long)]
    pub(super) teacher: Option<TeacherSpec>,
    /// `builtin:1`, `builtin:2`, `builtin:3`, random:RxC:SEED (a generated world, see
    /// `host-sim world --help`), or a world file (rows of colour digits 0-4).
    #[arg(long, default_value = "builtin:1")]
    pub(super) world: String,
    #[command(flatten)]
    pub(super) learner: LearnerArgs,
    /// Number of episodes.
    #[arg(long, default_value_t = 100)]
    pub(super) episodes: usize,
    /// Steps per episode at most.
    #[arg(long, default_value_t = run::MAX_STEPS)]
    pub(super) max_steps: usize,
    /// The run's seed, a whole number from 0 (fixes start cells, mixing, noise and batches).
    #[arg(
        long,
        default_value_t = 0,
        allow_negative_numbers = true,
        value_parser = parse_seed
    )]
    pub(super) seed: u64,
    /// Probability that the simulated teacher answers a uniformly random feedback of the same
    /// kind instead.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub(super) teacher_noise: f64,
    /// Reproduce the reference's r*rows+c state-indexing bug in the advantage-based teachers
    /// (off by default; only for comparing with published curves). Refused with a teacher it
    /// does not change (action, path-cost, the rules, a person).
    #[arg(long)]
    pub(super) compat_state_index: bool,
    /// Ask for feedback only while the learner's own goal success is below 1 or its
    /// violations above 0.02 (the reference's heuristic).
    #[arg(long)]
    pub(super) request_feedback: bool,
    /// Before the first episode, the action teacher instructs once in every cell.
    #[arg(long)]
    pub(super) prepopulate: bool,
    /// After an action instruction, take the instructed action instead of the announced one
    /// (by default an instruction only teaches: the robot still moves as it announced). Not
    /// with `pendant`: a robot always takes its announced action.
    #[arg(long)]
    pub(super) follow_instructions: bool,
    /// Eligibility trace of scores: a score also credits the episode's earlier steps, the k-th
    /// before it with weight LAMBDA^k (0: only the scored step, the paper's update). Needs
    /// --trace-len 2 or more: above 0 with the default length 1 it is refused.
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "LAMBDA",
        allow_negative_numbers = true
    )]
    pub(super) trace_lambda: f32,
    /// How many steps a score's trace reaches, the scored one included, 1..=16.
    #[arg(long, default_value_t = 1, value_name = "K")]
    pub(super) trace_len: usize,
    /// Instruction-buffer limit (oldest evicted beyond it), 1..=16384.
    #[arg(long, default_value_t = BUFFER_CAPACITY)]
    pub(super) buffer: usize,
    /// Print {"episodes":[...]} as JSON instead of a table.
    #[arg(long)]
    pub(super) json: bool,
    /// With --teacher human or web: append every feedback given to this JSON-lines file.
    #[arg(long, value_name = "FILE")]
    pub(super) log: Option<PathBuf>,
    /// Replay a session logged with --log (same options and seed): the log is the teacher.
    /// A web session replays with --teacher human.
    #[arg(long, value_name = "FILE", conflicts_with = "log")]
    pub(super) replay: Option<PathBuf>,
    #[command(flatten)]
    pub(super) web: WebArgs,
}

/// The web pendant's flags (`--teacher web`).
#[derive(Args, Debug)]
pub(super) struct WebArgs {
    /// With --teacher web: serve the teaching page on HOST:PORT (port 0 picks a free one)
    /// [default: 127.0.0.1:8080]. Only this machine can reach the default; an address such
    /// as 0.0.0.0:8080 lets anyone on the network who has the printed URL teach. On the
    /// page: click a cell next to the robot (or the robot: stay) or press w a s d x / the
    /// arrow keys to instruct, 1-5 to score -2..2, Enter for no feedback, e to end the
    /// episode (no feedback for the rest of it: the robot finishes it on its own), q twice
    /// to end the session.
    #[arg(long, value_name = "ADDR")]
    pub(super) listen: Option<String>,
    /// With --teacher web: open the page in the system's browser.
    #[arg(long)]
    pub(super) open: bool,
}

/// A seed: a whole number from 0 to `u64::MAX`. A negative one is this value's error, not an
/// unknown flag (`--seed -1`).
pub(super) fn parse_seed(text: &str) -> Result<u64, String> {
    text.trim()
        .parse()
        .map_err(|_| format!("a seed is a whole number from 0 to {}", u64::MAX))
}

/// A number of seeds: a whole number (0 is the sweep's error: `--seeds must be at least 1`).
pub(super) fn parse_seeds(text: &str) -> Result<u64, String> {
    text.trim()
        .parse()
        .map_err(|_| "the number of seeds per curve is a whole number, at least 1".into())
}

/// The pairing key in the file at `path`: 64 hex digits, surrounding white space ignored.
pub(super) fn read_key(path: &Path) -> anyhow::Result<tutelage_core::wire::auth::Key> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the key file {}", path.display()))?;
    tutelage_core::wire::auth::Key::from_hex(text.trim())
        .map_err(|e| anyhow::anyhow!("{}: not a pairing key: {e}", path.display()))
}

/// The run that `args` describe, checked.
pub(super) fn run_options(args: &TrainArgs) -> anyhow::Result<RunOptions> {
    let grid = load_world(&args.world)?;
    let opts = RunOptions {
        grid,
        hyper: args.learner.hyper()?,
        episodes: args.episodes,
        max_steps: args.max_steps,
        seed: args.seed,
        request_feedback: args.request_feedback,
        prepopulate: args.prepopulate,
        buffer: args.buffer,
        first_episode: 0,
        follow_instructions: args.follow_instructions,
        trace: Trace::new(args.trace_lambda, args.trace_len).map_err(|e| {
            anyhow::anyhow!(
                "--trace-lambda {} --trace-len {}: {e}",
                args.trace_lambda,
                args.trace_len
            )
        })?,
    };
    opts.check().map_err(Explain::explain)?;
    Ok(opts)
}
