//! The command line: parse, call the library, print. Errors are one line on stderr.

use crate::experiment::shard::Shard;
use crate::experiment::sweep::{self, Sweep};
use crate::experiment::{self as exp, Exec, report};
use crate::run::{self, BUFFER_CAPACITY, RunOptions};
use crate::teacher::human::{Human, Replay, check_drawable};
use crate::teacher::{self, SimTeacher, Teach, TeacherSpec};
use crate::world_spec::{load_world, parse_weights};
use crate::{CELLS, HostGrid};
use anyhow::{Context, bail};
use clap::{Args, Parser, Subcommand};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;
use tutelage_core::learn::Weights;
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
    link: String,
    /// Baud rate for a serial device.
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// Inject faults into the link: drop=P,corrupt=P,dup=P,delay=P,delay-ms=MS,seed=S.
    #[arg(long, value_name = "FAULTS")]
    link_faults: Option<String>,
    /// How long to wait for the robot's answer before sending again, in milliseconds (the
    /// robot's instruction update must fit in it).
    #[arg(long, default_value_t = 5_000)]
    timeout_ms: u64,
    /// How many times a request is sent again before giving up.
    #[arg(long, default_value_t = 20)]
    retries: u32,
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
    /// "evaluative_update_large_w_ns": .., "run_ms": .., "cells": .., "horizon": ..,
    /// "kernel": ..} instead of a table.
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
    /// device path.
    #[arg(long)]
    link: String,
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
    #[arg(long)]
    flash: Option<std::path::PathBuf>,
    /// Accept only frames authenticated with the pairing key in this file (64 hex digits);
    /// needs --flash, where the robot keeps its session numbers so that they never repeat.
    #[arg(long, value_name = "FILE", requires = "flash")]
    key_file: Option<PathBuf>,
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
    /// Discount factor, in [0, 1].
    #[arg(long, default_value_t = 0.9)]
    gamma: f32,
    /// Inverse temperature of the softmax, > 0.
    #[arg(long, default_value_t = 10.0)]
    beta: f32,
    /// Number of value iterations, >= 1.
    #[arg(long, default_value_t = 50)]
    horizon: u16,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs the command line and returns the process exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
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
    let config = Config::new(args.gamma, args.beta, args.horizon)?;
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
        println!("greedy policy (^ > v < x = up right down left stay):");
        print!("{}", arrows(&grid, &planner)?);
        println!("\nV:");
        for r in 0..grid.rows() {
            let row: Vec<String> = (0..grid.cols())
                .map(|c| format!("{:8.3}", out.v[r * grid.cols() + c]))
                .collect();
            println!("{}", row.join(""));
        }
    }
    Ok(())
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
    let key = args.key_file.as_deref().map(read_key).transpose()?;
    let host = load_world(&args.world)?;
    let grid = tutelage_core::world::Grid::new(host.rows(), host.cols(), host.cells())
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.world))?;
    let mut session = Box::new(crate::remote::HostSession::new(
        grid,
        tutelage_core::learn::Hyper::default(),
        args.seed,
    ));
    let mut store = match &args.flash {
        Some(path) => {
            let (store, said) = crate::remote::Store::open(path, &mut session)?;
            eprintln!("{said}");
            Some(store)
        }
        None => None,
    };
    if let Some(key) = key {
        session.require_key(key);
    }
    let mut link = crate::link::open(&args.link, args.baud)?;
    let frames = crate::remote::serve(link.as_mut(), &mut session, store.as_mut())?;
    eprintln!(
        "link closed after {frames} frames; {} episodes, weights {:?}",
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
    teacher: Option<String>,
    /// `builtin:1`, `builtin:2`, `builtin:3`, or a world file (rows of colour digits 0-4).
    #[arg(long, default_value = "builtin:1")]
    world: String,
    /// The learner's discount factor, in [0, 1].
    #[arg(long, default_value_t = 0.9)]
    gamma: f32,
    /// The learner's softmax inverse temperature, > 0.
    #[arg(long, default_value_t = 10.0)]
    beta: f32,
    /// The learner's number of value iterations, >= 1.
    #[arg(long, default_value_t = 50)]
    horizon: u16,
    /// Learning rate of both updates.
    #[arg(long, default_value_t = 0.001)]
    alpha: f32,
    /// Gradient steps per instruction.
    #[arg(long, default_value_t = 100)]
    updates: u16,
    /// Instruction batch size (1..=256).
    #[arg(long, default_value_t = 100)]
    batch: u16,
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
    #[arg(long, default_value_t = 0.0)]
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
    /// Which panels of Figure 1: a, b, c or all (ignored with --config).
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
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Run only shard K of N (runs i with i mod N = K-1); merge the outputs with `merge`.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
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
    let mut agent = run::LocalAgent::new(&opts)?;
    teach(args, &opts, &mut agent)
}

fn pendant(args: &PendantArgs) -> anyhow::Result<()> {
    let opts = run_options(&args.train)?;
    let key = args.key_file.as_deref().map(read_key).transpose()?;
    let mut link = crate::link::open(&args.link, args.baud)?;
    if let Some(spec) = &args.link_faults {
        let faults: crate::faults::Faults = spec.parse().context("--link-faults")?;
        link = Box::new(crate::faults::FaultyLink::new(link, faults));
    }
    let mut robot = crate::remote::RemoteRobot::new(
        link,
        std::time::Duration::from_millis(args.timeout_ms),
        args.retries,
    );
    if let Some(key) = key {
        robot = robot.with_key(key);
    }
    let mut agent = crate::remote::RemoteAgent::connect(robot, &opts)?;
    if let Some(session) = agent.robot().session() {
        eprintln!("authenticated session {session}");
    }
    let result = teach(&args.train, &opts, &mut agent);
    let robot = agent.robot();
    if args.shutdown {
        robot.shutdown()?;
    }
    if robot.retransmissions > 0 || robot.errors > 0 || robot.rejected > 0 {
        eprintln!(
            "link: {} retransmissions, {} error answers, {} frames failed authentication",
            robot.retransmissions, robot.errors, robot.rejected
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
        gamma: args.gamma,
        beta: args.beta,
        horizon: args.horizon,
        alpha: args.alpha,
        steps: args.updates,
        batch: args.batch,
        episodes: args.episodes,
        max_steps: args.max_steps,
        seed: args.seed,
        request_feedback: args.request_feedback,
        prepopulate: args.prepopulate,
        buffer: args.buffer,
    };
    opts.hyper()?;
    if !(1..=BUFFER_CAPACITY).contains(&args.buffer) {
        bail!(
            "--buffer must be in 1..={BUFFER_CAPACITY}, got {}",
            args.buffer
        );
    }
    Ok(opts)
}

/// Runs `opts` with `agent` and the teacher `args` name, printing per-episode rows or JSON.
fn teach(args: &TrainArgs, opts: &RunOptions, agent: &mut dyn run::Agent) -> anyhow::Result<()> {
    teacher::check_noise(args.teacher_noise)?;
    let spec: TeacherSpec = match (&args.teacher, &args.replay) {
        (Some(t), _) => t
            .parse()
            .map_err(|e: String| anyhow::anyhow!("--teacher: {e}"))?,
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
    let mut teacher: Box<dyn Teach> = if let Some(path) = &args.replay {
        Box::new(Replay::open(path, &opts.header())?)
    } else if human {
        check_drawable(&opts.grid)?;
        Box::new(Human::new(
            std::io::stdin().lock(),
            std::io::stderr(),
            args.log.as_deref(),
            &opts.header(),
        )?)
    } else {
        Box::new(SimTeacher::new(
            &opts.grid,
            spec.clone(),
            args.teacher_noise,
            args.compat_state_index,
        )?)
    };
    if !args.json {
        println!(
            "teacher {spec}, world {}, gamma {}, seed {}",
            args.world, args.gamma, args.seed
        );
        println!(
            "{:>4} {:>5} {:>4} {:>6} {:>6} {:>5} {:>6} {:>6} {:>7}  weights (white blue orange yellow green)",
            "ep", "steps", "goal", "succ", "viol", "instr", "scores", "epic", "nll"
        );
    }
    let json = args.json;
    let out = run::run_with(opts, agent, teacher.as_mut(), |e| {
        if !json {
            println!(
                "{:>4} {:>5} {:>4} {:>6.2} {:>6.2} {:>5} {:>6} {:>6.3} {:>7.3}  [{}]",
                e.episode,
                e.steps,
                if e.reached_goal { "yes" } else { "no" },
                e.goal_success,
                e.violations,
                e.instructions,
                e.scores,
                e.epic,
                e.nll,
                e.weights.map(|w| format!("{w:.3}")).join(", ")
            );
        }
    })?;
    if json {
        println!("{}", serde_json::to_string(&out)?);
    } else {
        let instr: usize = out.episodes.iter().map(|e| e.instructions).sum();
        let scores: usize = out.episodes.iter().map(|e| e.scores).sum();
        let asked: usize = out.episodes.iter().map(|e| e.asked).sum();
        println!(
            "effort: {instr} instructions, {scores} non-zero scores, asked on {asked} steps{}",
            if out.prepopulated > 0 {
                format!(", plus {} prepopulated instructions", out.prepopulated)
            } else {
                String::new()
            }
        );
        if out.quit {
            println!(
                "session ended by the teacher after {} episodes",
                out.episodes.len()
            );
        }
    }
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
            curves: sweep::panels(&args.panel)?,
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
    sweep.check()?;
    Ok(sweep)
}

fn experiment(args: &ExperimentArgs) -> anyhow::Result<()> {
    let sweep = build_sweep(args)?;
    let shard = match &args.shard {
        Some(s) => s.parse::<Shard>().map_err(|e| anyhow::anyhow!(e))?,
        None => Shard::WHOLE,
    };
    let exec = Exec {
        threads: args.threads,
        quiet: args.quiet,
    };
    let start = Instant::now();
    let summary = exp::experiment(&sweep, shard, exec, &args.out)?;
    let secs = start.elapsed().as_secs_f64();
    match summary {
        Some(curves) => {
            print!("{}", report::table(&curves));
            println!(
                "\n{} runs in {secs:.1} s; wrote {}",
                sweep.runs(),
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
    let (sweep, curves) = crate::experiment::shard::merge(&dirs, &args.out)?;
    print!("{}", report::table(&curves));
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
