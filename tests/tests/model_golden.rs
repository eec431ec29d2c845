//! World 1's golden values (`tests/independent/model_golden.txt`) are derived outside the Rust
//! code: `tests/independent/model_golden.py` recomputes them from first principles in plain
//! Python (docs/model.md, "Golden values"). This test runs the script and checks that it
//! prints exactly that file, then checks host-sim's teacher tables and planners against the
//! file; `core/tests/golden.rs` checks the core's f32 planner and metrics against it.
//!
//! The script needs `python3` (any 3.x, standard library only) on `PATH`; without it this test
//! fails and says so.

use host_sim::teacher::path_cost::PathCosts;
use host_sim::teacher::true_weights_f64;
use host_sim::{CELLS, HostGrid};
use std::path::Path;
use std::process::Command;
use tutelage_core::{Bumps, Config, Planner, Real, measure};

#[path = "../independent/golden_file.rs"]
mod golden_file;

use golden_file::{GOLDEN, fraction, golden};

fn world1() -> HostGrid {
    HostGrid::builtin(1).unwrap()
}

/// One line per grid row, each made by `cell(state)`.
fn rows(grid: &HostGrid, cell: impl Fn(usize) -> String, sep: &str) -> Vec<String> {
    (0..grid.rows())
        .map(|r| {
            (0..grid.cols())
                .map(|c| cell(r * grid.cols() + c))
                .collect::<Vec<_>>()
                .join(sep)
        })
        .collect()
}

#[test]
fn the_independent_script_prints_the_golden_file() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("independent/model_golden.py");
    let out = Command::new("python3")
        .arg(&script)
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "cannot run python3 ({e}): this test recomputes the golden values with {} and \
                 needs python3 (any 3.x, standard library only) on PATH",
                script.display()
            )
        });
    assert!(
        out.status.success(),
        "{} failed ({}): {}",
        script.display(),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).expect("the script prints UTF-8");
    if text != GOLDEN {
        let first = text
            .lines()
            .zip(GOLDEN.lines())
            .position(|(a, b)| a != b)
            .unwrap_or(text.lines().count().min(GOLDEN.lines().count()));
        panic!(
            "the script's output differs from tests/independent/model_golden.txt from line {}: \
             script {:?}, file {:?} (a deliberate change: rerun the script into the file and \
             say why in the commit)",
            first + 1,
            text.lines().nth(first),
            GOLDEN.lines().nth(first)
        );
    }
}

#[test]
fn host_sim_teacher_tables_match_the_golden_file() {
    let grid = world1();
    let p = PathCosts::new(&grid);
    // From the script: Dijkstra path costs, then the action teacher's argmin and the path-cost
    // teacher's ranks (docs/model.md, "Golden values").
    assert_eq!(
        rows(&grid, |s| p.cost(s).to_string(), " "),
        golden("path costs")
    );
    assert_eq!(
        rows(&grid, |s| p.best_action(s).arrow().to_string(), ""),
        golden("action teacher")
    );
    let feedback: Vec<String> = (0..grid.cols())
        .map(|c| p.ranked(c).map(|x| x.to_string()).join(" "))
        .collect();
    assert_eq!(
        feedback,
        golden("path-cost feedback of row 0, one line per column: Up Right Down Left Stay")
    );
    let w = true_weights_f64(grid.features())[..5]
        .iter()
        .map(|x| format!("{x:.4}"))
        .collect::<Vec<_>>()
        .join(" ");
    // From the script: w* to 4 decimals.
    assert_eq!(
        w,
        golden("w*, 4 decimals: white blue orange yellow green")[0]
    );
}

/// Checks the greedy map and both metrics of `planner` against the section `title`.
fn check_greedy<T: Real>(grid: &HostGrid, planner: &Planner<T, CELLS>, title: &str) {
    let expected = golden(title);
    let map = rows(
        grid,
        |s| {
            planner
                .greedy(grid, s, Bumps::Allow)
                .unwrap()
                .arrow()
                .to_string()
        },
        "",
    );
    assert_eq!(map, expected[..grid.rows()], "{title}");
    let m = measure(grid, planner).unwrap();
    assert_eq!(
        m.goal_success,
        fraction(&expected, "goal success"),
        "{title}"
    );
    assert_eq!(m.violations, fraction(&expected, "violations"), "{title}");
}

#[test]
fn greedy_policies_match_the_golden_file() {
    let grid = world1();
    let mut p64: Box<Planner<f64, CELLS>> = Box::default();
    p64.solve(
        &grid,
        &true_weights_f64(grid.features()),
        &Config::default(),
    )
    .unwrap();
    // From the script: the greedy policy of w* and its metrics, here from host-sim's f64 solve
    // (the teachers' precision).
    check_greedy(&grid, &p64, "greedy(w*), gamma 0.9, beta 10, H 50");
    // From the script: w* as printed to 4 decimals, the weights `host-sim metrics --weights`
    // gets in host-sim/tests/cli_basics.rs, solved in f32 as the robot does.
    let rounded: Vec<f32> = golden("w*, 4 decimals: white blue orange yellow green")[0]
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    let rounded = host_sim::widen(&rounded);
    let mut p32: Box<Planner<f32, CELLS>> = Box::default();
    p32.solve(&grid, &rounded, &Config::default()).unwrap();
    check_greedy(
        &grid,
        &p32,
        "greedy(w* rounded to 4 decimals), gamma 0.9, beta 10, H 50",
    );
}
