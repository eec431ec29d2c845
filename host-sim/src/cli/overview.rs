//! `host-sim overview`: world 1, the true reward and its policy, and commands to try.

use super::solve::arrows;
use crate::teacher;
use crate::world_spec::load_world;
use tutelage_core::Config;
use tutelage_core::measure;

pub(super) fn run() -> anyhow::Result<()> {
    let grid = load_world("builtin:1")?;
    let w = teacher::true_weights(grid.features());
    let config = Config::default();
    let planner = crate::kernel::solved(&grid, &w, &config, false)?;
    let m = measure(&grid, &planner)?;
    println!("tutelage: world 1 of the paper (0 white, 1-3 prohibited rooms, 4 goal):");
    println!("{grid}\n");
    println!(
        "the teacher's true reward w* = [{}]",
        crate::world_weights(&grid, &w)
            .iter()
            .map(|x| format!("{x:.4}"))
            .collect::<Vec<_>>()
            .join(", ")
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
