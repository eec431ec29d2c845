//! The command line: parse, call the library, print. Errors are one line on stderr.
//!
//! The library's errors are typed and say what is wrong in the library's terms; this is the
//! only place that knows the flags, so it turns the errors a flag can cause into the user's
//! words (the `Explain` trait): the flag and the value given.

use crate::experiment::shard::Shard;
use crate::experiment::sweep::{self, Sweep, SweepError};
use crate::experiment::{self as exp, Exec, ExperimentError};
use crate::link::LinkSpec;
use crate::pendant::PendantError;
use crate::run::{self, BUFFER_CAPACITY, RunError, RunOptions};
use crate::teacher::human::{HeaderDifference, Human, HumanError, Replay, check_drawable};
use crate::teacher::{self, SimTeacher, Teach, TeachError, TeacherSpec};
use crate::world_spec::{load_world, parse_weights};
use crate::{CELLS, HostGrid};
use anyhow::{Context, anyhow, bail};
use clap::{Args, Parser, Subcommand};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;
use tutelage_core::learn::{Hyper, LearnError, Weights};
use tutelage_core::metrics;
use tutelage_core::plan::{Config, Planner};
use tutelage_core::world::{Action, NUM_ACTIONS, NUM_FEATURES};

/// tutelage: a robot learns what its teacher wants from action instructions and evaluative
/// scores (HRI 2022, "Learning Reward Functions from a Combination of Demonstration and
/// Evaluative Feedback").
///
/// Without a command, runs the full Figure 1 reproduction (all panels, 50 seeds, 100
/// episodes) into results/ and prints the final-episode table next to the paper's claims.
#[derive(Parser, Debug)]
#[command(name = "host-sim", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// One training run of a teacher (simulated or human) and a learner, episode by episode.
    Train(TrainArgs),
    /// The sweeps of the paper's Figure 1 (or a custom sweep), in parallel, with CSV rows,
    /// summary.json and SVG plots.
    Experiment(ExperimentArgs),
    /// Merge the outputs of `experiment --shard K/N` runs into one summary and plots.
    Merge(MergeArgs),
    /// World 1, the true reward and its policy, and commands to try.
    Overview,
    /// Solve a world for given reward weights: policy, Q, V and d log pi / dw.
    Solve(SolveArgs),
    /// The deterministic goal success and violations of the policy of given weights.
    Metrics(SolveArgs),
    /// Run the robot's learning session on this machine, taught over a link by a pendant.
    Robot(RobotArgs),
    /// Teach a robot across a link (serial, TCP, stdio) with a simulated or human teacher:
    /// the same run as `train`, with the learner on the robot.
    Pendant(PendantArgs),
    /// Time a short fixed set (world 1, H 50): solve with gradients, one instruction and one
    /// evaluative update, one full mixed-teacher run; prints medians.
    Bench(BenchArgs),
}

/// The pendant: a link to a robot, and the run to teach it.
#[derive(Args, Debug)]
struct PendantArgs {
    /// The link to the robot: tcp:HOST:PORT (e.g. QEMU's serial port), listen:HOST:PORT,
    /// stdio, or a serial device path.
    #[arg(long)]
    link: LinkSpec,
    /// Baud rate for a serial device.
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// Inject faults into the link: drop=P,corrupt=P,dup=P,delay=P,delay-ms=MS,seed=S.
    #[arg(long, value_name = "FAULTS")]
    link_faults: Option<crate::faults::Faults>,
    /// The longest wait for the robot's answer before a request is sent again, in
    /// milliseconds. The wait itself adapts to the measured round trip (as TCP's does), from
    /// milliseconds on a fast link up to this after repeated losses.
    #[arg(long, default_value_t = 5_000)]
    timeout_ms: u64,
    /// How many times a request is sent again after a timeout before giving up.
    #[arg(long, default_value_t = 20)]
    retries: u32,
    /// Start the robot over: erase the episodes, instructions and weights it holds (Reset),
    /// then set up this run's world and settings. Without it, a robot that holds teaching is
    /// continued from where it is (its settings must be this run's). Use it to compare with
    /// `train` bit for bit.
    #[arg(long)]
    reset: bool,
    /// If the robot goes away in the middle of the run (it restarted, the link broke), wait
    /// this many seconds for it to come back, then teach on from where it had saved (0: give
    /// up at once). Not with --link stdio.
    #[arg(long, default_value_t = 30, value_name = "SECONDS")]
    reconnect: u64,
    /// Write the results (the table, or the JSON with --json) to this file instead of
    /// standard output (with --link stdio they go to standard error by default).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Tell the robot to end its session when the run is over (a firmware then exits).
    #[arg(long)]
    shutdown: bool,
    /// Authenticate every frame with the pairing key in this file (64 hex digits, e.g. from
    /// `openssl rand -hex 32`); the robot must have the same key.
    #[arg(long, value_name = "FILE")]
    key_file: Option<PathBuf>,
    #[command(flatten)]
    train: TrainArgs,
}

/// What `bench` prints.
#[derive(Args, Debug)]
struct BenchArgs {
    /// Print {"solve_grad_ns": .., "instruction_update_ns": .., "evaluative_update_ns": ..,
    /// "evaluative_update_large_w_ns": .., "run_ms": .., "run_episodes": .., "cells": ..,
    /// "horizon": .., "kernel": ..} instead of a table.
    #[arg(long)]
    json: bool,
    /// Smoke-test sizes (a few repeats, a 2-episode run): finishes in moments, numbers not
    /// comparable.
    #[arg(long)]
    quick: bool,
    /// Instead, how the cost grows: a solve with gradients and an instruction update on 5x10,
    /// 16x16 and 32x32 grids at H 50 and 100.
    #[arg(long)]
    growth: bool,
}

/// Where the robot listens and what it starts with.
#[derive(Args, Debug)]
struct RobotArgs {
    /// The link: stdio, tcp:HOST:PORT, listen:HOST:PORT (port 0: any free port) or a serial
    /// device path. On listen: it serves one pendant after another until one sends Shutdown.
    #[arg(long)]
    link: LinkSpec,
    /// With listen: serve one connection only, then exit.
    #[arg(long)]
    once: bool,
    /// Baud rate for a serial device.
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// The world the robot starts with (the pendant may load another).
    #[arg(long, default_value = "builtin:1")]
    world: String,
    /// Seed of the learner's random stream until the pendant resets it.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Keep the robot's snapshots in this file (created if missing): it is restored at start
    /// and saved after every episode and every change between episodes, as the firmware does.
    /// A file that is neither a robot's flash nor erased is refused and left as it is.
    #[arg(long)]
    flash: Option<std::path::PathBuf>,
    /// Erase the --flash file first: everything the robot learnt is lost, and it starts new.
    #[arg(long, requires = "flash")]
    flash_reset: bool,
    /// For tests of what survives a power cut: the process dies, without saving or answering,
    /// after answering this many frames.
    #[arg(long, hide = true, value_name = "FRAMES")]
    crash_after_frames: Option<u64>,
    /// Accept only frames authenticated with the pairing key in this file (64 hex digits);
    /// needs --flash, where the robot keeps its session numbers so that they never repeat.
    #[arg(long, value_name = "FILE", requires = "flash")]
    key_file: Option<PathBuf>,
}

/// The planner's parameters (soft value iteration), shared by every command that solves.
#[derive(Args, Debug, Clone, Copy)]
struct PlanArgs {
    /// Discount factor, in [0, 1].
    #[arg(long, default_value_t = 0.9, allow_negative_numbers = true)]
    gamma: f32,
    /// Inverse temperature of the softmax, > 0.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    beta: f32,
    /// Number of value iterations, 1..=65535.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u16).range(1..))]
    horizon: u16,
}

impl PlanArgs {
    fn config(&self) -> anyhow::Result<Config> {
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
struct LearnerArgs {
    #[command(flatten)]
    plan: PlanArgs,
    /// Learning rate of both updates.
    #[arg(long, default_value_t = 0.001, allow_negative_numbers = true)]
    alpha: f32,
    /// Gradient steps per instruction update.
    #[arg(long, default_value_t = 100, visible_alias = "updates")]
    gradient_steps: u16,
    /// Instruction batch size (1..=256).
    #[arg(long, default_value_t = 100)]
    batch: u16,
}

impl LearnerArgs {
    fn hyper(&self) -> anyhow::Result<Hyper> {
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
struct SolveArgs {
    /// `builtin:1`, `builtin:2`, `builtin:3`, or a file with one row of colour digits 0-4 per
    /// line (0 white, 1 blue, 2 orange, 3 yellow, 4 green).
    #[arg(long, default_value = "builtin:1")]
    world: String,
    /// Five reward weights: white,blue,orange,yellow,green.
    #[arg(long, allow_hyphen_values = true)]
    weights: String,
    #[command(flatten)]
    plan: PlanArgs,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// A library error in the user's words: where a flag's value is wrong, the flag and the value;
/// otherwise the library's own sentence and its causes.
trait Explain: std::error::Error + Send + Sync + Sized + 'static {
    fn explain(self) -> anyhow::Error {
        anyhow::Error::new(self)
    }
}

impl Explain for LearnError {}

impl<E: Explain> Explain for RunError<E> {
    fn explain(self) -> anyhow::Error {
        match self {
            RunError::BufferLimit { limit, max } => {
                anyhow!("--buffer must be in 1..={max}, got {limit}")
            }
            RunError::NoEpisodes => anyhow!("--episodes must be at least 1"),
            RunError::NoSteps => anyhow!("--max-steps must be at least 1"),
            RunError::Prepopulate { cell, source } => source
                .explain()
                .context(format!("prepopulating cell {cell}")),
            RunError::Begin {
                episode,
                start,
                source,
            } => source
                .explain()
                .context(format!("episode {episode}: cannot start at cell {start}")),
            RunError::Agent {
                episode,
                step,
                source,
            } => source
                .explain()
                .context(format!("episode {episode}, step {step}")),
            RunError::Teacher {
                episode,
                step,
                source,
            } => source
                .explain()
                .context(format!("episode {episode}, step {step}")),
            other => anyhow::Error::new(other),
        }
    }
}

impl Explain for TeachError {
    fn explain(self) -> anyhow::Error {
        match self {
            TeachError::Noise { noise } => {
                anyhow!("--teacher-noise must be a probability in [0, 1], got {noise}")
            }
            TeachError::Human(e) => e.explain(),
            other => anyhow::Error::new(other),
        }
    }
}

/// The flag that sets a key of a human log's header (`RunOptions::header`).
fn header_flag(key: &str) -> Option<&'static str> {
    Some(match key {
        "world" => "--world",
        "seed" => "--seed",
        "gamma" => "--gamma",
        "beta" => "--beta",
        "horizon" => "--horizon",
        "alpha" => "--alpha",
        "steps" => "--gradient-steps",
        "batch" => "--batch",
        "episodes" => "--episodes",
        "max_steps" => "--max-steps",
        "request_feedback" => "--request-feedback",
        "prepopulate" => "--prepopulate",
        "buffer" => "--buffer",
        "follow_instructions" => "--follow-instructions",
        _ => return None,
    })
}

impl Explain for HumanError {
    fn explain(self) -> anyhow::Error {
        match self {
            HumanError::OtherRun { path, differences } => {
                let said: Vec<String> = differences
                    .into_iter()
                    .map(|d| {
                        let flag = header_flag(&d.key).map(str::to_string);
                        HeaderDifference {
                            key: flag.unwrap_or(d.key),
                            ..d
                        }
                        .to_string()
                    })
                    .collect();
                anyhow!(
                    "{}: the log was recorded for another run: {} (replay with the log's options)",
                    path.display(),
                    said.join("; ")
                )
            }
            other => anyhow::Error::new(other),
        }
    }
}

impl Explain for PendantError {
    fn explain(self) -> anyhow::Error {
        match self {
            PendantError::RobotBufferTooSmall { capacity, .. } => anyhow!(
                "the robot's buffer holds at most {capacity} instructions: use --buffer {capacity} or less"
            ),
            PendantError::MaxSteps { max_steps } => anyhow!(
                "--max-steps {max_steps} is too long for the wire (at most {})",
                u16::MAX
            ),
            PendantError::PrepopulateUnavailable => anyhow!(
                "--prepopulate is not available over a link (the protocol instructs only in episodes)"
            ),
            PendantError::Options(e) => e.explain(),
            PendantError::Unreachable(e) => anyhow::Error::new(e),
            PendantError::RobotNeedsKey => anyhow!(
                "the robot authenticates its frames: give this pendant its pairing key \
                 (--key-file)"
            ),
            PendantError::RobotHasNoKey => anyhow!(
                "the robot does not authenticate its frames: leave out --key-file, or start \
                 the robot with the key"
            ),
            PendantError::WrongKey => anyhow!(
                "the robot refused this pendant's frames as unauthenticated: does it have the \
                 pairing key of --key-file?"
            ),
            PendantError::SettingsDiffer { robot, run } => anyhow!(
                "the robot was taught with other settings ({}) than this run's ({}): give the \
                 same options, or --reset to start it over (erasing what it learnt)",
                describe(&robot),
                describe(&run)
            ),
            other => anyhow::Error::new(other),
        }
    }
}

impl Explain for SweepError {
    fn explain(self) -> anyhow::Error {
        match self {
            SweepError::NoSeeds => anyhow!("--seeds must be at least 1"),
            SweepError::NoEpisodes => anyhow!("--episodes must be at least 1"),
            other => anyhow::Error::new(other),
        }
    }
}

impl Explain for ExperimentError {
    fn explain(self) -> anyhow::Error {
        match self {
            ExperimentError::Sweep(e) => e.explain(),
            other => anyhow::Error::new(other),
        }
    }
}

/// A robot's settings in the words of the flags that set them.
fn describe(h: &tutelage_core::wire::WireHyper) -> String {
    format!(
        "--gamma {} --beta {} --horizon {} --alpha {} --gradient-steps {} --batch {} --buffer {} \
         --max-steps {}",
        h.gamma, h.beta, h.horizon, h.alpha, h.gradient_steps, h.batch, h.buffer_limit, h.max_steps
    )
}

/// Runs the command line and returns the process exit code.
pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => e.exit(), // --help, --version
        Err(e) => {
            eprintln!("{}", one_line(&e));
            return ExitCode::from(2);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// A command-line parse error as one line, like every other error of the program: clap's
/// message without its usage block, and where to look.
fn one_line(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let mut words: Vec<&str> = Vec::new();
    for line in text.lines() {
        let line = line.trim();
        if line.starts_with("Usage:") || line.starts_with("For more information") {
            break;
        }
        if !line.is_empty() {
            words.push(line);
        }
    }
    let mut line = words.join(" ");
    if !line.starts_with("error:") {
        line.insert_str(0, "error: ");
    }
    line.push_str(" (see --help)");
    line
}

fn run(cli: Cli) -> anyhow::Result<()> {
    // A bad TUTELAGE_KERNEL is an error before anything runs.
    crate::kernel::selected()?;
    match cli.command {
        None => figure(),
        Some(Command::Overview) => overview(),
        Some(Command::Train(args)) => train(&args),
        Some(Command::Experiment(args)) => experiment(&args),
        Some(Command::Merge(args)) => merge(&args),
        Some(Command::Solve(args)) => solve(&args),
        Some(Command::Metrics(args)) => metrics_cmd(&args),
        Some(Command::Robot(args)) => robot(&args),
        Some(Command::Pendant(args)) => pendant(&args),
        Some(Command::Bench(args)) => bench(&args),
    }
}

fn bench(args: &BenchArgs) -> anyhow::Result<()> {
    if args.growth {
        let rows = crate::bench::growth(args.quick)?;
        if args.json {
            println!("{}", serde_json::to_string(&rows)?);
        } else {
            print!("{}", crate::bench::growth_table(&rows));
        }
        return Ok(());
    }
    let r = crate::bench::bench(args.quick)?;
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        print!("{}", crate::bench::table(&r, args.quick));
    }
    Ok(())
}

struct Solved {
    grid: HostGrid,
    planner: Box<Planner<f32, CELLS>>,
}

fn solve_args(args: &SolveArgs, gradients: bool) -> anyhow::Result<Solved> {
    let grid = load_world(&args.world)?;
    let weights = parse_weights(&args.weights)?;
    let config = args.plan.config()?;
    Ok(Solved {
        planner: solve_weights(&grid, &weights, &config, gradients)?,
        grid,
    })
}

fn solve_weights(
    grid: &HostGrid,
    weights: &Weights,
    config: &Config,
    gradients: bool,
) -> anyhow::Result<Box<Planner<f32, CELLS>>> {
    let mut planner = Box::new(Planner::new());
    let kernel = crate::kernel::HostKernel::PROCESS;
    if gradients {
        planner.solve_with_gradients_by(kernel, grid, weights, config)?;
    } else {
        planner.solve_by(kernel, grid, weights, config)?;
    }
    Ok(planner)
}

#[derive(Serialize)]
struct SolveJson {
    rows: usize,
    cols: usize,
    pi: Vec<[f32; NUM_ACTIONS]>,
    q: Vec<[f32; NUM_ACTIONS]>,
    v: Vec<f32>,
    grad_log_pi: Vec<[[f32; NUM_FEATURES]; NUM_ACTIONS]>,
}

fn solve(args: &SolveArgs) -> anyhow::Result<()> {
    let Solved { grid, planner } = solve_args(args, true)?;
    let n = grid.len();
    let mut out = SolveJson {
        rows: grid.rows(),
        cols: grid.cols(),
        pi: Vec::with_capacity(n),
        q: Vec::with_capacity(n),
        v: Vec::with_capacity(n),
        grad_log_pi: Vec::with_capacity(n),
    };
    for s in 0..n {
        out.pi.push(planner.pi(s)?);
        out.q.push(planner.q(s)?);
        out.v.push(planner.v(s)?);
        let mut g = [[0.0; NUM_FEATURES]; NUM_ACTIONS];
        for a in Action::ALL {
            g[a.index()] = planner.grad_log_pi(s, a)?;
        }
        out.grad_log_pi.push(g);
    }
    if args.json {
        println!("{}", serde_json::to_string(&out)?);
    } else {
        print!("{}", solve_text(&grid, &out, &arrows(&grid, &planner)?));
    }
    Ok(())
}

/// `solve`'s text output: the greedy policy, V as the grid (columns apart at any width),
/// then per cell pi, Q and d log pi(a|s) / dw.
fn solve_text(grid: &HostGrid, out: &SolveJson, arrows: &str) -> String {
    use std::fmt::Write as _;
    let mut t = String::new();
    let _ = writeln!(t, "greedy policy (^ > v < x = up right down left stay):");
    t.push_str(arrows);
    let cells: Vec<String> = out.v.iter().map(|v| format!("{v:.3}")).collect();
    let width = cells.iter().map(String::len).max().unwrap_or(0);
    let _ = writeln!(t, "\nV:");
    for row in cells.chunks(grid.cols().max(1)) {
        let row: Vec<String> = row.iter().map(|v| format!("{v:>width$}")).collect();
        let _ = writeln!(t, "{}", row.join(" "));
    }
    let list = |xs: &[f32]| {
        xs.iter()
            .map(|x| format!("{x:9.4}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let _ = writeln!(
        t,
        "\nper cell: pi and Q over up right down left stay; d log pi(a|s) / dw over white blue \
         orange yellow green"
    );
    for s in 0..grid.len() {
        let (r, c) = grid.position(s);
        let _ = writeln!(t, "({r},{c})  pi {}", list(&out.pi[s]));
        let _ = writeln!(t, "       Q  {}", list(&out.q[s]));
        for a in Action::ALL {
            let _ = writeln!(
                t,
                "   dlogpi({a:?}) {}",
                list(&out.grad_log_pi[s][a.index()])
            );
        }
    }
    t
}

#[derive(Serialize)]
struct MetricsJson {
    goal_success: f32,
    violations: f32,
}

fn metrics_cmd(args: &SolveArgs) -> anyhow::Result<()> {
    let Solved { grid, planner } = solve_args(args, false)?;
    let m = metrics::measure(&grid, &planner)?;
    if args.json {
        let out = MetricsJson {
            goal_success: m.goal_success,
            violations: m.violations,
        };
        println!("{}", serde_json::to_string(&out)?);
    } else {
        println!("goal success {:.3}", m.goal_success);
        println!("violations   {:.3}", m.violations);
    }
    Ok(())
}

/// The greedy policy as rows of arrows (no border filtering, as the metrics see it).
pub fn arrows(grid: &HostGrid, planner: &Planner<f32, CELLS>) -> anyhow::Result<String> {
    let mut text = String::new();
    for r in 0..grid.rows() {
        for c in 0..grid.cols() {
            text.push(planner.greedy(grid, r * grid.cols() + c, false)?.arrow());
        }
        text.push('\n');
    }
    Ok(text)
}

fn robot(args: &RobotArgs) -> anyhow::Result<()> {
    use crate::robot::{self, Served};
    use tutelage_core::serve::Stopped;
    let key = args.key_file.as_deref().map(read_key).transpose()?;
    let host = load_world(&args.world)?;
    let grid = tutelage_core::world::Grid::new(host.rows(), host.cols(), host.cells())
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.world))?;
    let mut session = Box::new(robot::HostSession::new(grid, Hyper::PAPER, args.seed));
    let mut store = match &args.flash {
        Some(path) => {
            if args.flash_reset {
                robot::erase_flash(path)?;
                eprintln!(
                    "erased {}: this robot starts new (what it learnt is gone)",
                    path.display()
                );
            }
            let (store, said) = robot::open_flash(path, &mut session).map_err(|e| {
                let e = anyhow::Error::new(e);
                anyhow!("{e:#}; to start a new robot, delete the file or use --flash-reset")
            })?;
            eprintln!("{said}");
            Some(store)
        }
        None => None,
    };
    if let Some(key) = key {
        session.require_key(key);
    }
    let mut frames = 0;
    let mut volatile = tutelage_core::serve::Volatile;
    let mut cut;
    let persist: &mut dyn tutelage_core::serve::Persist<_, _> =
        match (args.crash_after_frames, store.as_mut()) {
            (Some(frames), store) => {
                cut = robot::PowerCut { frames, store };
                &mut cut
            }
            (None, Some(store)) => store,
            (None, None) => &mut volatile,
        };
    match &args.link {
        LinkSpec::Listen(addr) if !args.once => {
            let listener = crate::link::Listener::bind(addr)?;
            loop {
                let mut link = listener.accept()?;
                let Served { stopped, frames: n } =
                    robot::serve_with(link.as_mut(), &mut session, persist)?;
                frames += n;
                if stopped == Stopped::Shutdown {
                    break;
                }
                eprintln!("the pendant left after {n} frames; waiting for the next one");
            }
        }
        spec => {
            let mut link = crate::link::open(spec, args.baud)?;
            frames = robot::serve_with(link.as_mut(), &mut session, persist)?.frames;
        }
    }
    eprintln!(
        "stopped after {frames} frames; {} episodes, weights {:?}",
        session.episodes(),
        session.learner().weights()
    );
    Ok(())
}

fn overview() -> anyhow::Result<()> {
    let grid = load_world("builtin:1")?;
    let w = teacher::true_weights();
    let config = Config::default();
    let planner = solve_weights(&grid, &w, &config, false)?;
    let m = metrics::measure(&grid, &planner)?;
    println!("tutelage: world 1 of the paper (0 white, 1-3 prohibited rooms, 4 goal):");
    println!("{grid}\n");
    println!(
        "the teacher's true reward w* = [{}]",
        w.map(|x| format!("{x:.4}")).join(", ")
    );
    println!("its greedy policy (gamma 0.9, beta 10, H 50; ^ > v < x):");
    print!("{}", arrows(&grid, &planner)?);
    println!(
        "goal success {:.2}, violations {:.2}\n",
        m.goal_success, m.violations
    );
    println!("try next:");
    println!("  host-sim train --teacher mix:action=0.7,path-cost=0.3 --episodes 20");
    println!("  host-sim train --teacher human --log session.jsonl");
    println!("  host-sim experiment --panel b --seeds 5 --episodes 30 --out results/b");
    println!("  host-sim solve --weights 0,-1,-1,-1,1 --json");
    println!("  host-sim metrics --world builtin:2 --weights 0,-1,-1,-1,1");
    println!("  host-sim --help");
    Ok(())
}

/// Options of `train`.
#[derive(Args, Debug)]
struct TrainArgs {
    /// The teacher: action, path-cost, advantage, ranked-advantage, policy-advantage,
    /// policy-ranked-advantage, a mixture such as mix:action=0.7,path-cost=0.3, or human
    /// (you, at the terminal).
    #[arg(long)]
    teacher: Option<TeacherSpec>,
    /// `builtin:1`, `builtin:2`, `builtin:3`, or a world file (rows of colour digits 0-4).
    #[arg(long, default_value = "builtin:1")]
    world: String,
    #[command(flatten)]
    learner: LearnerArgs,
    /// Number of episodes.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Steps per episode at most.
    #[arg(long, default_value_t = run::MAX_STEPS)]
    max_steps: usize,
    /// The run's seed (fixes start cells, mixing, noise and batches).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Probability that the simulated teacher answers a uniformly random feedback of the same
    /// kind instead.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    teacher_noise: f64,
    /// Reproduce the reference's r*rows+c state-indexing bug in the advantage-based teachers
    /// (off by default; only for comparing with published curves).
    #[arg(long)]
    compat_state_index: bool,
    /// Ask for feedback only while the learner's own goal success is below 1 or its
    /// violations above 0.02 (the reference's heuristic).
    #[arg(long)]
    request_feedback: bool,
    /// Before the first episode, the action teacher instructs once in every cell.
    #[arg(long)]
    prepopulate: bool,
    /// After an action instruction, take the instructed action instead of the announced one
    /// (by default an instruction only teaches: the robot still moves as it announced). Not
    /// with `pendant`: a robot always takes its announced action.
    #[arg(long)]
    follow_instructions: bool,
    /// Instruction-buffer limit (oldest evicted beyond it), 1..=16384.
    #[arg(long, default_value_t = BUFFER_CAPACITY)]
    buffer: usize,
    /// Print {"episodes":[...]} as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// With --teacher human: append every feedback given to this JSON-lines file.
    #[arg(long, value_name = "FILE")]
    log: Option<PathBuf>,
    /// Replay a session logged with --log (same options and seed): the log is the teacher.
    #[arg(long, value_name = "FILE", conflicts_with = "log")]
    replay: Option<PathBuf>,
}

/// Options of `experiment`.
#[derive(Args, Debug)]
struct ExperimentArgs {
    /// Which panels: a, b, c or all (Figure 1), or follow (panel C with and without
    /// --follow-instructions, beyond the paper). Ignored with --config.
    #[arg(long, default_value = "all")]
    panel: String,
    /// A TOML file listing the curves of a custom sweep (see the experiment::sweep docs).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Seeds per curve, 0..N [default: 50, or the config's].
    #[arg(long)]
    seeds: Option<u64>,
    /// Episodes per run [default: 100, or the config's].
    #[arg(long)]
    episodes: Option<usize>,
    /// Output folder.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// No progress (a bar on a terminal; otherwise a line at least every 30 s and at the end).
    #[arg(long)]
    quiet: bool,
    /// Run only shard K of N (runs i with i mod N = K-1); merge the outputs with `merge`.
    #[arg(long, value_name = "K/N")]
    shard: Option<Shard>,
    /// Worker threads (0: all cores). Results never depend on it.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Reproduce the reference's state-indexing bug in every curve's teacher.
    #[arg(long)]
    compat_state_index: bool,
}

/// Options of `merge`.
#[derive(Args, Debug)]
struct MergeArgs {
    /// The shard output folders.
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Where the merged runs.csv, summary.json and plots go.
    #[arg(long, default_value = "results")]
    out: PathBuf,
}

fn train(args: &TrainArgs) -> anyhow::Result<()> {
    let opts = run_options(args)?;
    let mut teacher = make_teacher(args, &opts)?;
    let mut agent = run::LocalAgent::new(&opts).map_err(Explain::explain)?;
    teach(
        args,
        &opts,
        &mut agent,
        teacher.as_mut(),
        &mut std::io::stdout(),
    )
}

fn pendant(args: &PendantArgs) -> anyhow::Result<()> {
    use crate::pendant::{Connected, Reconnect, RemoteAgent, RemoteRobot, Start};
    use std::time::Duration;
    // Everything that can be checked is checked before the link is opened: a robot that
    // serves one connection must not be used up by a pendant that then fails on its options.
    let mut opts = run_options(&args.train)?;
    if opts.follow_instructions {
        bail!(
            "--follow-instructions is for train and experiment: a robot takes its own announced \
             action (its protocol has no setting to follow instructions)"
        );
    }
    let key = args.key_file.as_deref().map(read_key).transpose()?;
    let stdio = args.link == LinkSpec::Stdio;
    if stdio && (args.train.teacher == Some(TeacherSpec::Human) && args.train.replay.is_none()) {
        bail!("--teacher human reads standard input, which --link stdio uses for the robot");
    }
    let mut teacher = make_teacher(&args.train, &opts)?;
    let mut out: Box<dyn std::io::Write> = match (&args.out, stdio) {
        (Some(path), _) => Box::new(
            std::fs::File::create(path)
                .with_context(|| format!("cannot create --out {}", path.display()))?,
        ),
        (None, true) => Box::new(std::io::stderr()),
        (None, false) => Box::new(std::io::stdout()),
    };
    let timeout = Duration::from_millis(args.timeout_ms);
    let (spec, baud, faults, retries) =
        (args.link.clone(), args.baud, args.link_faults, args.retries);
    let open = move |key: Option<tutelage_core::wire::auth::Key>| {
        let mut link =
            crate::link::open(&spec, baud).map_err(crate::pendant::PendantError::Unreachable)?;
        if let Some(faults) = faults {
            link = Box::new(crate::faults::FaultyLink::new(link, faults));
        }
        let robot = RemoteRobot::new(link, timeout, retries);
        Ok(match key {
            Some(key) => robot.with_key(key),
            None => robot,
        })
    };
    let robot = open(key.clone()).map_err(Explain::explain)?;
    let start = if args.reset {
        Start::Reset
    } else {
        Start::Continue
    };
    let (mut agent, found) = RemoteAgent::connect(robot, &opts, start).map_err(Explain::explain)?;
    if let Some(session) = agent.robot().session() {
        eprintln!("authenticated session {session}");
    }
    let Connected {
        episodes, buffered, ..
    } = found;
    match (found.held_teaching(), found.continued) {
        (false, _) => eprintln!("a new robot: teaching it from scratch"),
        (true, true) => eprintln!(
            "the robot holds {episodes} episodes and {buffered} instructions: continuing from \
             them (--reset starts over)"
        ),
        (true, false) => eprintln!(
            "--reset: erased the robot's {episodes} episodes, {buffered} instructions and \
             weights"
        ),
    }
    opts.first_episode = usize::try_from(agent.episodes()).unwrap_or(usize::MAX);
    if args.reconnect > 0 && !stdio {
        agent = agent.with_reconnect(Reconnect {
            open: Box::new(move || open(key.clone())),
            within: Duration::from_secs(args.reconnect),
        });
    }
    let result = teach(
        &args.train,
        &opts,
        &mut agent,
        teacher.as_mut(),
        out.as_mut(),
    );
    let reconnections = agent.reconnections;
    let robot = agent.robot();
    if args.shutdown {
        robot.shutdown().map_err(Explain::explain)?;
    }
    if robot.retransmissions > 0 || robot.errors > 0 || robot.rejected > 0 || reconnections > 0 {
        eprintln!(
            "link: {} retransmissions, {} error answers, {} frames failed authentication, {} \
             reconnections",
            robot.retransmissions, robot.errors, robot.rejected, reconnections
        );
    }
    result
}

/// The pairing key in the file at `path`: 64 hex digits, surrounding white space ignored.
fn read_key(path: &Path) -> anyhow::Result<tutelage_core::wire::auth::Key> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the key file {}", path.display()))?;
    tutelage_core::wire::auth::Key::from_hex(text.trim())
        .map_err(|e| anyhow::anyhow!("{}: not a pairing key: {e}", path.display()))
}

fn run_options(args: &TrainArgs) -> anyhow::Result<RunOptions> {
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
    };
    opts.check().map_err(Explain::explain)?;
    Ok(opts)
}

/// The teacher `args` name for the run `opts`: checked (and, for a human, its log created)
/// before anything else happens.
fn make_teacher(args: &TrainArgs, opts: &RunOptions) -> anyhow::Result<Box<dyn Teach>> {
    teacher::check_noise(args.teacher_noise).map_err(Explain::explain)?;
    let spec: TeacherSpec = match (&args.teacher, &args.replay) {
        (Some(t), _) => t.clone(),
        (None, Some(_)) => TeacherSpec::Human,
        (None, None) => bail!("--teacher is required (e.g. --teacher path-cost; see --help)"),
    };
    let human = spec == TeacherSpec::Human;
    if !human && (args.log.is_some() || args.replay.is_some()) {
        bail!("--log and --replay are for the human teacher (--teacher human)");
    }
    if human && args.teacher_noise > 0.0 {
        bail!("--teacher-noise applies to simulated teachers, not to a human");
    }
    Ok(if let Some(path) = &args.replay {
        Box::new(Replay::open(path, &opts.header()).map_err(Explain::explain)?)
    } else if human {
        check_drawable(&opts.grid)?;
        Box::new(Human::new(
            std::io::stdin().lock(),
            std::io::stderr(),
            args.log.as_deref(),
            &opts.header(),
        )?)
    } else {
        Box::new(
            SimTeacher::new(
                &opts.grid,
                spec.clone(),
                args.teacher_noise,
                args.compat_state_index,
            )
            .map_err(Explain::explain)?,
        )
    })
}

/// Runs `opts` with `agent` and `teacher`, writing per-episode rows (or the JSON at the end)
/// to `out`; a remote agent's link status goes with each row, or to standard error with
/// `--json`.
fn teach<A>(
    args: &TrainArgs,
    opts: &RunOptions,
    agent: &mut A,
    teacher: &mut dyn Teach,
    out: &mut dyn std::io::Write,
) -> anyhow::Result<()>
where
    A: run::Agent,
    A::Error: Explain,
{
    let spec = args.teacher.clone().unwrap_or(TeacherSpec::Human);
    if !args.json {
        writeln!(
            out,
            "teacher {spec}, world {}, gamma {}, seed {}",
            args.world, args.learner.plan.gamma, args.seed
        )?;
        writeln!(
            out,
            "{:>4} {:>5} {:>4} {:>6} {:>6} {:>5} {:>6} {:>6} {:>7}  weights (white blue orange yellow green)",
            "ep", "steps", "goal", "succ", "viol", "instr", "scores", "epic", "nll"
        )?;
    }
    let json = args.json;
    let mut written = Ok(());
    let outcome = run::run_with(opts, agent, teacher, |e, agent| {
        let status = agent.status();
        if json {
            if let Some(status) = status {
                eprintln!(
                    "episode {}: {} steps, {} instructions, {} scores; {status}",
                    e.episode, e.steps, e.instructions, e.scores
                );
            }
        } else if written.is_ok() {
            written = writeln!(
                out,
                "{:>4} {:>5} {:>4} {:>6.2} {:>6.2} {:>5} {:>6} {:>6.3} {:>7.3}  [{}]{}",
                e.episode,
                e.steps,
                if e.reached_goal { "yes" } else { "no" },
                e.goal_success,
                e.violations,
                e.instructions,
                e.scores,
                e.epic,
                e.nll,
                e.weights.map(|w| format!("{w:.3}")).join(", "),
                status.map(|s| format!("  {s}")).unwrap_or_default()
            );
        }
    })
    .map_err(Explain::explain)?;
    written?;
    if json {
        writeln!(out, "{}", serde_json::to_string(&outcome)?)?;
    } else {
        let effort = outcome.effort();
        writeln!(
            out,
            "effort: {} instructions, {} non-zero scores, asked on {} steps{}",
            effort.instructions,
            effort.scores,
            effort.asked,
            if outcome.prepopulated > 0 {
                format!(", plus {} prepopulated instructions", outcome.prepopulated)
            } else {
                String::new()
            }
        )?;
        if outcome.quit {
            writeln!(
                out,
                "session ended by the teacher after {} episodes{}",
                outcome.episodes.len(),
                if outcome.unfinished.is_some() {
                    " and part of another"
                } else {
                    ""
                }
            )?;
        }
    }
    out.flush()?;
    Ok(())
}

fn build_sweep(args: &ExperimentArgs) -> anyhow::Result<Sweep> {
    let mut sweep = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read config {}", path.display()))?;
            Sweep::from_toml(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
        }
        None => Sweep {
            seeds: sweep::DEFAULT_SEEDS,
            episodes: sweep::DEFAULT_EPISODES,
            curves: sweep::panels(&args.panel).map_err(Explain::explain)?,
        },
    };
    if let Some(s) = args.seeds {
        sweep.seeds = s;
    }
    if let Some(e) = args.episodes {
        sweep.episodes = e;
    }
    if args.compat_state_index {
        for c in &mut sweep.curves {
            c.compat_state_index = true;
        }
    }
    sweep.check().map_err(Explain::explain)?;
    Ok(sweep)
}

fn experiment(args: &ExperimentArgs) -> anyhow::Result<()> {
    let sweep = build_sweep(args)?;
    let shard = args.shard.unwrap_or(Shard::WHOLE);
    let exec = Exec {
        threads: args.threads,
        quiet: args.quiet,
    };
    let start = Instant::now();
    let summary = exp::experiment(&sweep, shard, exec, &args.out).map_err(Explain::explain)?;
    let secs = start.elapsed().as_secs_f64();
    match summary {
        Some(report) => {
            print!("{}", report.text());
            println!(
                "\n{} runs in {secs:.1} s by {}; wrote {}",
                sweep.runs(),
                crate::experiment::shard::Build::this(),
                args.out.display()
            );
        }
        None => println!(
            "shard {}/{}: {} of {} runs in {secs:.1} s; wrote {} (combine the shards with `host-sim merge`)",
            shard.k,
            shard.n,
            (0..sweep.runs()).filter(|&i| shard.owns(i)).count(),
            sweep.runs(),
            args.out.display()
        ),
    }
    Ok(())
}

fn merge(args: &MergeArgs) -> anyhow::Result<()> {
    let dirs: Vec<&Path> = args.dirs.iter().map(PathBuf::as_path).collect();
    let (sweep, report) =
        crate::experiment::shard::merge(&dirs, &args.out).map_err(Explain::explain)?;
    print!("{}", report.text());
    println!(
        "\nmerged {} runs from {} folders into {}",
        sweep.runs(),
        dirs.len(),
        args.out.display()
    );
    Ok(())
}

/// The default job: Figure 1, all panels, 50 seeds, 100 episodes, into results/.
fn figure() -> anyhow::Result<()> {
    let args = ExperimentArgs {
        panel: "all".into(),
        config: None,
        seeds: None,
        episodes: None,
        out: PathBuf::from("results"),
        quiet: false,
        shard: None,
        threads: 0,
        compat_state_index: false,
    };
    eprintln!(
        "reproducing the paper's Figure 1 (all panels, {} seeds, {} episodes) into results/; \
         `host-sim --help` lists the other commands",
        sweep::DEFAULT_SEEDS,
        sweep::DEFAULT_EPISODES
    );
    experiment(&args)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The mappings that no host robot can trigger (a host robot holds as many instructions
    /// as the host): a firmware's smaller buffer.
    #[test]
    fn a_robot_buffer_too_small_names_the_flag_and_the_limit() {
        let e = PendantError::RobotBufferTooSmall {
            capacity: 1024,
            buffer: 5000,
        };
        assert_eq!(
            e.explain().to_string(),
            "the robot's buffer holds at most 1024 instructions: use --buffer 1024 or less"
        );
        // Wrapped in a run, an agent's error keeps its words and gains where it happened.
        let e: RunError<PendantError> = RunError::Agent {
            episode: 3,
            step: 7,
            source: PendantError::MaxSteps { max_steps: 70_000 },
        };
        assert_eq!(
            format!("{:#}", e.explain()),
            "episode 3, step 7: --max-steps 70000 is too long for the wire (at most 65535)"
        );
        let e = PendantError::Options(RunError::BufferLimit {
            limit: 0,
            max: BUFFER_CAPACITY,
        });
        assert_eq!(
            e.explain().to_string(),
            "--buffer must be in 1..=16384, got 0"
        );
    }
}
