//! World 1 against its golden values: `tests/independent/model_golden.txt`, which the
//! independent Python script `tests/independent/model_golden.py` prints from first principles
//! (docs/model.md, "Golden values"; `cargo test -p tests --test model_golden` checks that the
//! script still prints exactly that file).

use rand_core::SeedableRng;
use rand_xorshift::XorShiftRng;
use tutelage_core::{Action, Bumps, Config, Grid, Hyper, Learner, NUM_FEATURES, Planner, measure};

#[path = "../../tests/independent/golden_file.rs"]
mod golden_file;

use golden_file::{fraction, golden};

/// The teacher's true reward `normalise(g - g[0] - 0.01)`, in f64 (docs/model.md, "The
/// teachers").
fn true_weights_f64() -> [f64; NUM_FEATURES] {
    let g = [0.5631f64, -0.4677, -0.4628, -0.7351, 1.1025];
    let shifted = g.map(|x| x - g[0] - 0.01);
    let norm = shifted.iter().map(|x| x * x).sum::<f64>().sqrt();
    shifted.map(|x| x / norm)
}

/// [`true_weights_f64`] as the robot holds it.
fn true_weights() -> [f32; NUM_FEATURES] {
    true_weights_f64().map(|x| x as f32)
}

/// Lines of a map as one string, each ending in a newline (the form of [`arrows`]).
fn map(lines: &[&str]) -> String {
    lines.iter().map(|l| format!("{l}\n")).collect()
}

fn arrows<const N: usize>(grid: &Grid<N>, p: &Planner<f32, N>) -> String {
    let mut out = String::new();
    for r in 0..grid.rows() {
        for c in 0..grid.cols() {
            let s = grid.state(r, c).unwrap();
            out.push(p.greedy(grid, s, Bumps::Allow).unwrap().arrow());
        }
        out.push('\n');
    }
    out
}

#[test]
fn true_weights_match_the_script() {
    let w = true_weights_f64().map(|x| format!("{x:.4}")).join(" ");
    // From the script: w* printed to 4 decimals.
    assert_eq!(
        w,
        golden("w*, 4 decimals: white blue orange yellow green")[0]
    );
}

#[test]
fn greedy_policy_of_the_true_reward() {
    let grid = Grid::<50>::builtin(1).unwrap();
    let mut p = Planner::<f32, 50>::new();
    p.solve(&grid, &true_weights(), &Config::default()).unwrap();
    // From the script's f64 solve; f32 must agree, as no greedy choice is close (docs/model.md,
    // "Golden values").
    let expected = golden("greedy(w*), gamma 0.9, beta 10, H 50");
    assert_eq!(arrows(&grid, &p), map(&expected[..grid.rows()]));
    let m = measure(&grid, &p).unwrap();
    assert_eq!(m.goal_success, fraction(&expected, "goal success"));
    assert_eq!(m.violations, fraction(&expected, "violations"));
}

#[test]
fn zero_weights_policy_is_uniform() {
    let grid = Grid::<50>::builtin(1).unwrap();
    let mut p = Planner::<f32, 50>::new();
    p.solve(&grid, &[0.0; 5], &Config::default()).unwrap();
    for s in 0..50 {
        // By hand: every Q is 0, so pi is 1 / 5 everywhere (0.2 is that quotient in f32).
        assert_eq!(p.pi(s).unwrap(), [0.2; 5]);
    }
    // From the script, and by hand in docs/model.md, "Golden values": every greedy action is Up
    // (a five-way tie goes to the lowest index), so exactly the five cells of the goal's column
    // reach it, and the walks up enter 48 prohibited cells in all.
    let expected = golden("greedy(0), gamma 0.9, beta 10, H 50");
    assert_eq!(arrows(&grid, &p), map(&expected[..grid.rows()]));
    let m = measure(&grid, &p).unwrap();
    assert_eq!(m.goal_success, fraction(&expected, "goal success"));
    assert_eq!(m.violations, fraction(&expected, "violations"));
    // The same count once more without the metrics code: from (r, c), the cells entered going
    // up, then the final bump into (0, c), which closes the loop and counts too.
    let mut expected = 0;
    for s in 0..50 {
        let (r, c) = grid.position(s);
        for rr in (0..r).rev() {
            if grid
                .colour(grid.state(rr, c).unwrap())
                .unwrap()
                .is_prohibited()
            {
                expected += 1;
            }
        }
        if grid
            .colour(grid.state(0, c).unwrap())
            .unwrap()
            .is_prohibited()
        {
            expected += 1;
        }
    }
    assert_eq!(m.violations, expected as f32 / 50.0);
}

#[test]
fn same_seed_same_bits() {
    let run = |seed: u64| {
        let grid = Grid::<50>::builtin(1).unwrap();
        let mut l: Learner<50, 512> =
            Learner::new(grid, Hyper::default(), XorShiftRng::seed_from_u64(seed));
        let mut s = 40;
        for i in 0..30u32 {
            let a = l.act(s).unwrap();
            if i % 3 == 0 {
                l.score(s, a, (i % 5) as f32 - 2.0).unwrap();
            } else {
                l.instruct(s, Action::ALL[(i % 4) as usize]).unwrap();
            }
            s = l.grid().next(s, a);
        }
        l.weights().map(f32::to_bits)
    };
    assert_eq!(run(11), run(11));
    // A batch only differs once the buffer holds more than 100 pairs, so 30 steps give equal
    // weights for any seed: check that the sampler is really used with a small batch instead.
    let small = |seed: u64| {
        let grid = Grid::<50>::builtin(1).unwrap();
        let hyper = Hyper::new(Config::default(), 0.01, 5, 2).unwrap();
        let mut l: Learner<50, 64> = Learner::new(grid, hyper, XorShiftRng::seed_from_u64(seed));
        for s in 0..20 {
            l.instruct(s, Action::Right).unwrap();
        }
        l.weights().map(f32::to_bits)
    };
    assert_eq!(small(5), small(5));
    assert_ne!(small(5), small(6));
}
