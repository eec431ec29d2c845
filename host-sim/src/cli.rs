//! The command line: parse, call the library, print. Errors are one line on stderr.

use crate::world_spec::{load_world, parse_weights};
use crate::{CELLS, HostGrid, teacher};
use clap::{Args, Parser, Subcommand};
use serde::Serialize;
use std::process::ExitCode;
use tutelage_core::learn::Weights;
use tutelage_core::metrics;
use tutelage_core::plan::{Config, Planner};
use tutelage_core::world::{Action, NUM_ACTIONS, NUM_FEATURES};

/// tutelage: a robot learns what its teacher wants from action instructions and evaluative
/// scores (HRI 2022, "Learning Reward Functions from a Combination of Demonstration and
/// Evaluative Feedback").
#[derive(Parser, Debug)]
#[command(name = "host-sim", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Solve a world for given reward weights: policy, Q, V and d log pi / dw.
    Solve(SolveArgs),
    /// The deterministic goal success and violations of the policy of given weights.
    Metrics(SolveArgs),
    /// Run the robot's learning session on this machine, taught over a link by a pendant.
    Robot(RobotArgs),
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
    match cli.command {
        None => overview(),
        Some(Command::Solve(args)) => solve(&args),
        Some(Command::Metrics(args)) => metrics_cmd(&args),
        Some(Command::Robot(args)) => robot(&args),
    }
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
    if gradients {
        planner.solve_with_gradients(grid, weights, config)?;
    } else {
        planner.solve(grid, weights, config)?;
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
    let m = metrics::evaluate(&grid, &planner)?;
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
    let host = load_world(&args.world)?;
    let grid = tutelage_core::world::Grid::new(host.rows(), host.cols(), host.cells())
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.world))?;
    let mut session = Box::new(crate::remote::HostSession::new(
        grid,
        tutelage_core::learn::Hyper::default(),
        args.seed,
    ));
    let mut link = crate::link::open(&args.link, args.baud)?;
    let frames = crate::remote::serve(link.as_mut(), &mut session)?;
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
    let m = metrics::evaluate(&grid, &planner)?;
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
    println!("  host-sim solve --weights 0,-1,-1,-1,1 --json");
    println!("  host-sim metrics --world builtin:2 --weights 0,-1,-1,-1,1");
    println!("  host-sim --help");
    Ok(())
}
