//! A fixed workload for instruction-count profiling (`valgrind --tool=callgrind`), see
//! docs/performance.md: world 1, gamma 0.9, beta 10, H 50, near-true weights.
//!
//! `cargo run -p tutelage-core --release --example profile -- [solve|grad|batch|instruct|evaluate] [REPEATS] [KERNEL]`
//!
//! `batch`: `REPEATS` batched solves with gradients of 16 weight vectors (`BatchPlanner`),
//! each lane then copied into a planner of its own: compare its count with `grad`'s times 16.
//!
//! `KERNEL` (solve and grad only): `portable` (the default) or `lanesL` for the block kernel
//! with `L` lanes (1, 4, 8, 16 or 32), compiled for this crate's target (set `RUSTFLAGS="-C
//! target-cpu=..."` to see what a wider vector unit does with it; `host-sim` chooses at run
//! time instead).

use rand_core::SeedableRng;
use rand_xorshift::XorShiftRng;
use tutelage_core::kernel::{BatchPlanner, Kernel, Lanes, Portable, Solve};
use tutelage_core::{Action, Config, Grid, Hyper, Learner, Planner};

fn main() {
    let mut args = std::env::args().skip(1);
    let what = args.next().unwrap_or_else(|| "grad".into());
    let repeats: usize = args.next().map_or(100, |r| r.parse().expect("REPEATS"));
    let kernel = args.next().unwrap_or_else(|| "portable".into());
    match kernel.as_str() {
        "portable" => planner(&what, repeats, Portable),
        "lanes1" => planner(&what, repeats, Lanes::<1>),
        "lanes4" => planner(&what, repeats, Lanes::<4>),
        "lanes8" => planner(&what, repeats, Lanes::<8>),
        "lanes16" => planner(&what, repeats, Lanes::<16>),
        "lanes32" => planner(&what, repeats, Lanes::<32>),
        other => panic!("unknown kernel {other}"),
    }
}

fn planner<K: Kernel>(what: &str, repeats: usize, kernel: K) {
    let grid = Grid::<50>::builtin(1).expect("world 1");
    let config = Config::default();
    let w = [-0.0049f32, -0.5110, -0.5086, -0.6423, 0.2599];
    let mut planner = Planner::<f32, 50>::new();
    let mut check = 0.0f32;
    match what {
        "solve" => {
            for _ in 0..repeats {
                planner.solve_by(kernel, &grid, &w, &config).expect("solve");
                check += planner.v(0).expect("v");
            }
        }
        "batch" => {
            let lanes: Vec<[f32; 5]> = (0..16)
                .map(|l| w.map(|x| x * (1.0 + l as f32 / 64.0)))
                .collect();
            let mut batch = Box::new(BatchPlanner::<f32, { 50 * 16 }, 16>::new());
            for _ in 0..repeats {
                batch
                    .solve_by(kernel, &grid, &lanes, &config, true)
                    .expect("batch");
                for (lane, w) in lanes.iter().enumerate() {
                    let from = FromLane {
                        batch: &batch,
                        lane,
                    };
                    planner
                        .solve_with_gradients_by(from, &grid, w, &config)
                        .expect("lane");
                    check += planner.grad_log_pi(0, Action::Up).expect("grad")[0];
                }
            }
        }
        "grad" => {
            for _ in 0..repeats {
                planner
                    .solve_with_gradients_by(kernel, &grid, &w, &config)
                    .expect("solve");
                check += planner.grad_log_pi(0, Action::Up).expect("grad")[0];
            }
        }
        "instruct" => {
            let mut l: Learner<50, 1024> =
                Learner::new(grid, Hyper::default(), XorShiftRng::seed_from_u64(1));
            for i in 0..repeats {
                l.instruct((i * 37) % 50, Action::ALL[i % 5])
                    .expect("instruct");
            }
            check = l.weights()[0];
        }
        "evaluate" => {
            let mut l: Learner<50, 1024> =
                Learner::new(grid, Hyper::default(), XorShiftRng::seed_from_u64(1));
            for i in 0..repeats {
                let f = if i % 2 == 0 { 1.0 } else { -1.0 };
                l.score((i * 37) % 50, Action::ALL[i % 5], f)
                    .expect("evaluate");
            }
            check = l.weights()[0];
        }
        other => panic!("unknown workload {other}"),
    }
    println!("{what} x {repeats}: {check}");
}

/// Completes a solve from lane `lane` of `batch` (the portable kernel if it does not hold it).
#[derive(Clone, Copy, Debug)]
struct FromLane<'a> {
    batch: &'a BatchPlanner<f32, { 50 * 16 }, 16>,
    lane: usize,
}

static EMPTY: BatchPlanner<f32, { 50 * 16 }, 16> = BatchPlanner::new();

impl Kernel for FromLane<'_> {
    const DEFAULT: Self = FromLane {
        batch: &EMPTY,
        lane: 0,
    };
    fn run<T: tutelage_core::Real, const N: usize, const F: usize>(
        self,
        solve: Solve<'_, T, N, F>,
    ) -> Result<(), tutelage_core::PlanError> {
        let batch = (self.batch as &dyn core::any::Any)
            .downcast_ref::<BatchPlanner<T, { 50 * 16 }, 16, F>>()
            .ok_or(tutelage_core::PlanError::NotSolved)?;
        solve.from_batch_or(batch, self.lane, Portable).map(|_| ())
    }
}
