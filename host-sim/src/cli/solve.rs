//! `host-sim solve`: a world solved for given weights (policy, Q, V, d log pi / dw), the
//! loading and solving of its arguments that `metrics` shares, and the arrows `overview` draws.

use super::args::SolveArgs;
use crate::kernel::HostKernel;
use crate::world_spec::{load, parse_weights};
use crate::{CELLS, HostGrid, Weights};
use serde::Serialize;
use tutelage_core::{Action, Bumps, Config, Group, NUM_ACTIONS, Planner};

/// A world and its planner, solved for the weights of the command line.
pub(super) struct Solved {
    pub(super) grid: HostGrid,
    pub(super) names: Vec<String>,
    pub(super) weights: Weights,
    pub(super) config: Config,
    pub(super) planner: Box<Planner<f32, CELLS>>,
}

/// Solves `args`' world for its weights (`gradients`: with d log pi / dw of the first five
/// features).
pub(super) fn solve_args(args: &SolveArgs, gradients: bool) -> anyhow::Result<Solved> {
    let world = load(&args.world)?;
    let weights = parse_weights(&args.weights, &world.names)?;
    let config = args.plan.config()?;
    Ok(Solved {
        planner: crate::kernel::solved(&world.grid, &weights, &config, gradients)?,
        grid: world.grid,
        names: world.names,
        weights,
        config,
    })
}

#[derive(Serialize)]
struct SolveJson {
    rows: usize,
    cols: usize,
    /// The features' names (what `grad_log_pi`'s innermost entries are by).
    #[serde(skip)]
    names: Vec<String>,
    pi: Vec<[f32; NUM_ACTIONS]>,
    q: Vec<[f32; NUM_ACTIONS]>,
    v: Vec<f32>,
    /// Per cell, per action, one derivative a feature.
    grad_log_pi: Vec<Vec<Vec<f32>>>,
}

pub(super) fn run(args: &SolveArgs) -> anyhow::Result<()> {
    let Solved {
        grid,
        names,
        weights,
        config,
        mut planner,
    } = solve_args(args, true)?;
    let n = grid.len();
    let count = grid.features().count();
    let mut out = SolveJson {
        rows: grid.rows(),
        cols: grid.cols(),
        pi: Vec::with_capacity(n),
        q: Vec::with_capacity(n),
        v: Vec::with_capacity(n),
        grad_log_pi: vec![vec![Vec::new(); NUM_ACTIONS]; n],
        names,
    };
    for s in 0..n {
        out.pi.push(planner.pi(s)?);
        out.q.push(planner.q(s)?);
        out.v.push(planner.v(s)?);
    }
    // Five features' derivatives a solve (a colour world's all in the first).
    for group in Group::all(count) {
        if group != Group::FIRST {
            planner.solve_with_gradients_of_by(
                HostKernel::PROCESS,
                &grid,
                &weights,
                &config,
                group,
            )?;
        }
        let take = (count - group.first_feature()).min(tutelage_core::GROUP);
        for (s, cell) in out.grad_log_pi.iter_mut().enumerate() {
            for a in Action::ALL {
                let g = planner.grad_log_pi(s, a)?;
                cell[a.index()].extend_from_slice(&g[..take]);
            }
        }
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
    // One width for every number (the widest's) and one for every label, right-aligned: the
    // columns line up whatever the values.
    let all = out
        .pi
        .iter()
        .chain(&out.q)
        .flatten()
        .chain(out.grad_log_pi.iter().flatten().flatten());
    let nw = all.map(|x| format!("{x:.4}").len()).max().unwrap_or(0);
    let labels: Vec<String> = Action::ALL
        .iter()
        .map(|a| format!("dlogpi({a:?})"))
        .collect();
    let lw = (0..grid.len())
        .map(|s| {
            let (r, c) = grid.position(s);
            format!("({r},{c}) pi").len()
        })
        .chain(labels.iter().map(String::len))
        .max()
        .unwrap_or(0);
    let line = |t: &mut String, label: &str, xs: &[f32]| {
        let xs: Vec<String> = xs.iter().map(|x| format!("{x:>nw$.4}")).collect();
        let _ = writeln!(t, "{label:>lw$}  {}", xs.join(" "));
    };
    let _ = writeln!(
        t,
        "\nper cell: pi and Q over up right down left stay; d log pi(a|s) / dw over {}",
        out.names.join(" ")
    );
    for s in 0..grid.len() {
        let (r, c) = grid.position(s);
        line(&mut t, &format!("({r},{c}) pi"), &out.pi[s]);
        line(&mut t, "Q", &out.q[s]);
        for (a, label) in Action::ALL.iter().zip(&labels) {
            line(&mut t, label, &out.grad_log_pi[s][a.index()]);
        }
    }
    t
}

/// The greedy policy as rows of arrows (no border filtering, as the metrics see it).
pub(super) fn arrows(grid: &HostGrid, planner: &Planner<f32, CELLS>) -> anyhow::Result<String> {
    let mut text = String::new();
    for r in 0..grid.rows() {
        for c in 0..grid.cols() {
            text.push(
                planner
                    .greedy(grid, r * grid.cols() + c, Bumps::Allow)?
                    .arrow(),
            );
        }
        text.push('\n');
    }
    Ok(text)
}
