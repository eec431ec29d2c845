//! The optimised f32 planner against a straightforward f64 solver (the truth) and the same
//! straightforward solver in f32 (the bar): on world 1 and on random worlds and weights, the
//! planner's policy and gradients must be no less accurate than the plain f32 solve's.

mod common;

use rand_core::{Rng, SeedableRng};
use rand_xorshift::XorShiftRng;
use tutelage_core::{Action, Colour, Config, Grid, NUM_ACTIONS, NUM_FEATURES, Planner};

const N: usize = 64;

struct Errors {
    fast_pi: f64,
    plain_pi: f64,
    fast_grad: f64,
    plain_grad: f64,
}

fn errors(grid: &Grid<N>, w: &[f32; 5], gamma: f32, beta: f32, horizon: u16) -> Errors {
    let truth = common::solve::<f64, N>(grid, w, gamma, beta, horizon);
    let plain = common::solve::<f32, N>(grid, w, gamma, beta, horizon);
    let mut p = Planner::<f32, N>::new();
    p.solve_with_gradients(grid, w, &Config::new(gamma, beta, horizon).unwrap())
        .unwrap();
    let pi: Vec<[f32; NUM_ACTIONS]> = (0..grid.len()).map(|s| p.pi(s).unwrap()).collect();
    let grad: Vec<[[f32; NUM_FEATURES]; NUM_ACTIONS]> = (0..grid.len())
        .map(|s| Action::ALL.map(|a| p.grad_log_pi(s, a).unwrap()))
        .collect();
    Errors {
        fast_pi: common::pi_error(&pi, &truth),
        plain_pi: common::pi_error(&plain.pi, &truth),
        fast_grad: common::grad_error(&grad, &truth),
        plain_grad: common::grad_error(&plain.grad, &truth),
    }
}

fn true_weights() -> [f32; 5] {
    let g = [0.5631f64, -0.4677, -0.4628, -0.7351, 1.1025];
    let shifted = g.map(|x| x - g[0] - 0.01);
    let norm = shifted.iter().map(|x| x * x).sum::<f64>().sqrt();
    shifted.map(|x| (x / norm) as f32)
}

/// The two anchor settings on world 1 (the true reward and the weights a pure
/// action-instruction run ends with).
#[test]
fn world_1_is_as_accurate_as_a_plain_f32_solve() {
    let grid = Grid::<N>::builtin(1).unwrap();
    for w in [true_weights(), [0.83, -0.94, -1.33, -0.58, 2.02]] {
        for (gamma, beta, horizon) in [(0.9, 10.0, 50), (0.99, 20.0, 60)] {
            let e = errors(&grid, &w, gamma, beta, horizon);
            println!(
                "world 1 w {w:?} gamma {gamma} beta {beta} H {horizon}: pi {:.2e} (plain {:.2e}), \
                 grad {:.2e} (plain {:.2e})",
                e.fast_pi, e.plain_pi, e.fast_grad, e.plain_grad
            );
            assert!(e.fast_pi <= e.plain_pi.max(1e-6), "pi");
            assert!(e.fast_grad <= e.plain_grad.max(1e-5), "gradient");
        }
    }
}

fn random_grid(rng: &mut XorShiftRng) -> Grid<N> {
    let rows = 1 + (rng.next_u32() % 8) as usize;
    let cols = 1 + (rng.next_u32() % 8) as usize;
    let mut cells: Vec<Colour> = (0..rows * cols)
        .map(|_| Colour::from_index((rng.next_u32() % 5) as usize).unwrap())
        .collect();
    let goal = (rng.next_u32() as usize) % cells.len();
    cells[goal] = Colour::Green;
    Grid::new(rows, cols, &cells).unwrap()
}

fn uniform(rng: &mut XorShiftRng, lo: f32, hi: f32) -> f32 {
    lo + (hi - lo) * (rng.next_u32() >> 8) as f32 / (1u32 << 24) as f32
}

/// Random worlds (up to 8 x 8), weights in +-3 (one case in four +-50, which sends the planner
/// down its plain path for wide differences), gamma up to 0.99, beta up to 20, H up to 60. Over
/// all cases the planner's worst error is no worse than the plain f32 solve's worst. (With
/// weights of +-50 the relative gradient error of any f32 solver is meaningless, pi of
/// e^-1000 and less underflowing, so those cases only compare the policy.) (Rounding
/// differs case by case, so neither solver is the better one on every single case; the largest
/// per-case ratio is printed.)
#[test]
fn random_worlds_are_as_accurate_as_a_plain_f32_solve() {
    let mut rng = XorShiftRng::seed_from_u64(2022);
    let (mut worst_fast_pi, mut worst_plain_pi) = (0.0f64, 0.0f64);
    let (mut worst_fast_grad, mut worst_plain_grad) = (0.0f64, 0.0f64);
    let (mut pi_ratio, mut grad_ratio) = (0.0f64, 0.0f64);
    for _ in 0..300 {
        let grid = random_grid(&mut rng);
        let range = if rng.next_u32() % 4 == 0 { 50.0 } else { 3.0 };
        let w: [f32; 5] = core::array::from_fn(|_| uniform(&mut rng, -range, range));
        let gamma = uniform(&mut rng, 0.0, 0.99);
        let beta = uniform(&mut rng, 0.5, 20.0);
        let horizon = 1 + (rng.next_u32() % 60) as u16;
        let e = errors(&grid, &w, gamma, beta, horizon);
        worst_fast_pi = worst_fast_pi.max(e.fast_pi);
        worst_plain_pi = worst_plain_pi.max(e.plain_pi);
        pi_ratio = pi_ratio.max(e.fast_pi / e.plain_pi.max(1e-6));
        if range < 10.0 {
            worst_fast_grad = worst_fast_grad.max(e.fast_grad);
            worst_plain_grad = worst_plain_grad.max(e.plain_grad);
            grad_ratio = grad_ratio.max(e.fast_grad / e.plain_grad.max(1e-5));
        }
    }
    println!(
        "random worlds: worst pi error {worst_fast_pi:.2e} (plain {worst_plain_pi:.2e}), worst \
         gradient error {worst_fast_grad:.2e} (plain {worst_plain_grad:.2e}); largest per-case \
         ratio (errors floored at 1e-6 and 1e-5) pi {pi_ratio:.2}, gradient {grad_ratio:.2}"
    );
    assert!(worst_fast_pi <= worst_plain_pi);
    assert!(worst_fast_grad <= worst_plain_grad);
}
