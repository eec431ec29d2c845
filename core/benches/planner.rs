//! Criterion benchmarks of the planner and the two learner updates.
//!
//! `cargo bench -p tutelage-core --bench planner` (a few minutes; filter with a name such as
//! `-- 'solve_grad/5x10'`). Grids: world 1 (5 x 10) and two larger deterministic grids built
//! from it (10 x 10, 16 x 16); horizons 50 and 100; the paper's gamma 0.9 and beta 10.

use core::hint::black_box;
use core::time::Duration;
use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use rand_core::SeedableRng;
use rand_xorshift::XorShiftRng;
use tutelage_core::{Action, Colour, Config, Grid, Hyper, Learner, Planner, WORLD_1};

/// Weights near the teacher's true reward (a realistic, non-uniform policy).
const W: [f32; 5] = [-0.0049, -0.5110, -0.5086, -0.6423, 0.2599];

/// World 1 tiled to `rows x cols` (colour of `(r, c)` is world 1's `(r % 5, c % 10)`), so the
/// larger grids keep its mix of rooms and goals.
fn tiled<const N: usize>(rows: usize, cols: usize) -> Grid<N> {
    let w1: Vec<Vec<Colour>> = WORLD_1
        .lines()
        .map(|l| {
            l.bytes()
                .map(|b| Colour::from_index(usize::from(b - b'0')).unwrap())
                .collect()
        })
        .collect();
    let mut cells = Vec::with_capacity(rows * cols);
    for r in 0..rows {
        for c in 0..cols {
            cells.push(w1[r % 5][c % 10]);
        }
    }
    Grid::new(rows, cols, &cells).unwrap()
}

fn config(horizon: u16) -> Config {
    Config::new(0.9, 10.0, horizon).unwrap()
}

/// A learner whose buffer holds 100 instructions (filled without gradient steps) and whose next
/// instruction takes the paper's 100 steps on a batch of 100.
fn filled_learner<const N: usize>(grid: Grid<N>, horizon: u16) -> Learner<N, 1024> {
    let quiet = Hyper::new(config(horizon), 0.001, 0, 100).unwrap();
    let mut l = Learner::new(grid, quiet, XorShiftRng::seed_from_u64(7));
    l.set_weights(W).unwrap();
    let n = grid.len();
    for i in 0..100usize {
        let s = (i * 37) % n;
        l.instruct(s, Action::ALL[i % 5]).unwrap();
    }
    l.set_hyper(Hyper::new(config(horizon), 0.001, 100, 100).unwrap())
        .unwrap();
    l
}

fn bench_grid<const N: usize>(c: &mut Criterion, rows: usize, cols: usize) {
    let grid: Grid<N> = if rows == 5 && cols == 10 {
        Grid::builtin(1).unwrap()
    } else {
        tiled(rows, cols)
    };
    for horizon in [50u16, 100] {
        let id = format!("{rows}x{cols}/H{horizon}");
        let cfg = config(horizon);
        let mut planner = Planner::<f32, N>::new();
        c.bench_function(&format!("solve/{id}"), |b| {
            b.iter(|| planner.solve(&grid, black_box(&W), &cfg).unwrap())
        });
        c.bench_function(&format!("solve_grad/{id}"), |b| {
            b.iter(|| {
                planner
                    .solve_with_gradients(&grid, black_box(&W), &cfg)
                    .unwrap()
            })
        });
        let learner = filled_learner(grid, horizon);
        let s = grid.len() / 2;
        c.bench_with_input(BenchmarkId::new("evaluative_update", &id), &s, |b, &s| {
            b.iter_batched_ref(
                || learner.clone(),
                |l| l.score(s, Action::Right, 1.0).unwrap(),
                BatchSize::SmallInput,
            )
        });
        c.bench_with_input(BenchmarkId::new("instruction_update", &id), &s, |b, &s| {
            b.iter_batched_ref(
                || learner.clone(),
                |l| l.instruct(s, Action::Right).unwrap(),
                BatchSize::SmallInput,
            )
        });
    }
}

fn benches(c: &mut Criterion) {
    bench_grid::<50>(c, 5, 10);
    bench_grid::<100>(c, 10, 10);
    bench_grid::<256>(c, 16, 16);
}

criterion_group! {
    name = planner;
    config = Criterion::default()
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1))
        .sample_size(20);
    targets = benches
}
criterion_main!(planner);
