//! `host-sim metrics`: the deterministic goal success and violations of given weights.

use super::args::SolveArgs;
use super::solve::{Solved, solve_args};
use serde::Serialize;
use tutelage_core::measure;

#[derive(Serialize)]
struct MetricsJson {
    goal_success: f32,
    violations: f32,
}

pub(super) fn run(args: &SolveArgs) -> anyhow::Result<()> {
    let Solved { grid, planner, .. } = solve_args(args, false)?;
    let m = measure(&grid, &planner)?;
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
