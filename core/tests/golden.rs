//! World 1 against the values SPEC.md gives (worked out from the authors' reference).

use rand_core::SeedableRng;
use rand_xorshift::XorShiftRng;
use tutelage_core::learn::{Hyper, Learner};
use tutelage_core::metrics;
use tutelage_core::plan::{Config, Planner};
use tutelage_core::world::{Action, Grid, NUM_FEATURES};

/// The teacher's true reward: `normalise(g - g[0] - 0.01)`.
fn true_weights() -> [f32; NUM_FEATURES] {
    let g = [0.5631f64, -0.4677, -0.4628, -0.7351, 1.1025];
    let shifted = g.map(|x| x - g[0] - 0.01);
    let norm = shifted.iter().map(|x| x * x).sum::<f64>().sqrt();
    shifted.map(|x| (x / norm) as f32)
}

fn arrows<const N: usize>(grid: &Grid<N>, p: &Planner<f32, N>) -> String {
    let mut out = String::new();
    for r in 0..grid.rows() {
        for c in 0..grid.cols() {
            let s = grid.state(r, c).unwrap();
            out.push(p.greedy(grid, s, false).unwrap().arrow());
        }
        out.push('\n');
    }
    out
}

#[test]
fn true_weights_match_spec() {
    let w = true_weights();
    let spec = [-0.0049f32, -0.5110, -0.5086, -0.6423, 0.2599];
    for (a, b) in w.iter().zip(spec) {
        assert!((a - b).abs() < 5e-5, "{w:?}");
    }
}

#[test]
fn greedy_policy_of_the_true_reward() {
    let grid = Grid::<50>::builtin(1).unwrap();
    let mut p = Planner::<f32, 50>::new();
    p.solve(&grid, &true_weights(), &Config::default()).unwrap();
    let expected = "\
vv>>>vv>>^
>vv>>>>>>^
>>>>>>>>^^
>^^^^^^^^^
^^<<^^^>^^
";
    assert_eq!(arrows(&grid, &p), expected);
    let m = metrics::measure(&grid, &p).unwrap();
    assert_eq!(m.goal_success, 1.0);
    assert!((m.violations - 0.1).abs() < 1e-6, "{m:?}");
}

#[test]
fn zero_weights_policy_is_uniform() {
    let grid = Grid::<50>::builtin(1).unwrap();
    let mut p = Planner::<f32, 50>::new();
    p.solve(&grid, &[0.0; 5], &Config::default()).unwrap();
    for s in 0..50 {
        assert_eq!(p.pi(s).unwrap(), [0.2; 5]);
    }
    // Every greedy action is Up (a five-way tie), so exactly the five cells of the goal's
    // column reach it.
    let m = metrics::measure(&grid, &p).unwrap();
    assert_eq!(m.goal_success, 5.0 / 50.0);
    // Walking up: column 2 enters blue at rows 1 and 0 from row 2 and below (2 each from rows
    // 2-4, 1 from row 1, 1 from row 0's bump into itself); column 3 likewise; columns 2-7 of
    // row 4 and row 3 enter yellow. Count it by hand below, cell by cell.
    let mut expected = 0;
    for s in 0..50 {
        let (r, c) = grid.position(s);
        // Cells entered going up from (r, c), then the final bump into (0, c).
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
