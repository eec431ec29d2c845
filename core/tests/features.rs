//! Worlds of more features than the five colours: the feature declaration's checks, the
//! reward `w . phi` of multi-hot cells, exact gradients group by group, every kernel and the
//! batch on them, and a colour world in a grid type of more features keeping its bits
//! (docs/model.md, "More features than the colours"). Declared worlds need the crate
//! feature `declared-worlds` (the workspace's tests have it: host-sim turns it on).
#![cfg(feature = "declared-worlds")]

use proptest::prelude::*;
use rand_core::SeedableRng;
use tutelage_core::kernel::{BatchPlanner, Lanes, Portable};
use tutelage_core::{
    Action, Config, Features, FeaturesError, Grid, GridError, Group, Hyper, Learner, MAX_FEATURES,
    Planner, Trace,
};

const N: usize = 64;

/// A world of `count` features on `rows x cols` cells: kind `k` has the features in
/// `masks[k]`, the goal is feature `count - 1` and the last kind is the goal's alone.
fn world<const F: usize>(
    rows: usize,
    cols: usize,
    count: usize,
    masks: &[u16],
    kinds: &[u8],
) -> Grid<N, F> {
    let features = Features::new(count, count - 1, 0b10, masks).unwrap();
    Grid::with_features(rows, cols, features, kinds).unwrap()
}

/// A random world of 6 to 16 features: up to 8 x 8 cells of up to 16 kinds, each kind a
/// random set of the features other than the goal, the last kind the goal.
fn declared() -> impl Strategy<Value = Grid<N, MAX_FEATURES>> {
    (6usize..=MAX_FEATURES, 2usize..=16, 1usize..=8, 2usize..=8)
        .prop_flat_map(|(count, kinds, r, c)| {
            let no_goal = (1u16 << (count - 1)) - 1;
            (
                Just((count, r, c)),
                proptest::collection::vec((0..=u16::MAX).prop_map(move |m| m & no_goal), kinds - 1),
                proptest::collection::vec(0..kinds as u8, r * c),
                0..r * c,
            )
        })
        .prop_map(|((count, r, c), mut masks, mut cells, goal)| {
            masks.push(1 << (count - 1));
            cells[goal] = (masks.len() - 1) as u8;
            world(r, c, count, &masks, &cells)
        })
}

fn weights<const F: usize>(count: usize, range: f64) -> impl Strategy<Value = [f64; F]> {
    proptest::collection::vec(-range..range, count).prop_map(|v| {
        let mut w = [0.0; F];
        w[..v.len()].copy_from_slice(&v);
        w
    })
}

#[test]
fn declarations_out_of_range_are_refused() {
    assert_eq!(
        Features::new(0, 0, 0, &[1]),
        Err(FeaturesError::Count { count: 0 })
    );
    assert_eq!(
        Features::new(17, 0, 0, &[1]),
        Err(FeaturesError::Count { count: 17 })
    );
    assert_eq!(
        Features::new(3, 3, 0, &[1]),
        Err(FeaturesError::Goal { goal: 3, count: 3 })
    );
    assert_eq!(
        Features::new(3, 2, 0b100, &[4]),
        Err(FeaturesError::GoalIsNorm)
    );
    assert_eq!(
        Features::new(3, 2, 0b1000, &[4]),
        Err(FeaturesError::Feature {
            feature: 3,
            count: 3
        })
    );
    assert_eq!(
        Features::new(3, 2, 0, &[4, 0b10000]),
        Err(FeaturesError::Feature {
            feature: 4,
            count: 3
        })
    );
    assert_eq!(
        Features::new(3, 2, 0, &[]),
        Err(FeaturesError::Kinds { kinds: 0 })
    );
    assert_eq!(
        Features::new(3, 2, 0, &[4; 17]),
        Err(FeaturesError::Kinds { kinds: 17 })
    );
    let all = Features::new(16, 15, 0x7ffe, &[u16::MAX >> 1, 1 << 15]).unwrap();
    assert_eq!((all.count(), all.goal(), all.kinds()), (16, 15, 2));
    assert!(all.is_norm(1) && !all.is_norm(0) && !all.is_norm(15));
    assert!(Features::COLOURS.is_colours() && !all.is_colours());
}

#[test]
fn grids_check_their_features_against_the_type() {
    let eight = Features::new(8, 7, 0b110, &[1, 2, 4 | 8, 128]).unwrap();
    assert_eq!(
        Grid::<N>::with_features(1, 2, eight, &[0, 3]),
        Err(GridError::TooManyFeatures {
            features: 8,
            capacity: 5
        })
    );
    assert_eq!(
        Grid::<N, 8>::with_features(1, 2, eight, &[0, 4]),
        Err(GridError::UnknownKind { kind: 4, kinds: 4 })
    );
    assert_eq!(
        Grid::<N, 8>::with_features(1, 2, eight, &[0, 2]),
        Err(GridError::NoGoal)
    );
    let g = Grid::<N, 8>::with_features(1, 3, eight, &[0, 2, 3]).unwrap();
    assert_eq!(g.phi(1), Some(4 | 8));
    assert!(g.is_norm(1) && !g.is_norm(0) && g.is_goal(2) && !g.is_goal(1));
    assert_eq!(g.colour(0), None, "a declared world has no colours");
    assert!(g.with_capacity::<5>().is_none());
    // Grid types of fewer features than five cannot hold a colour world.
    assert!(Grid::<N, 4>::builtin(1).is_none());
}

/// A multi-hot cell's reward is the sum of its features' weights: its world solves to the bits
/// of a one-hot world whose kind has that sum as its weight.
#[test]
fn a_multi_hot_cell_is_rewarded_the_sum_of_its_features() {
    let kinds = [0u8, 1, 1, 0, 2, 0, 0, 3, 1, 0, 0, 2];
    let multi = world::<8>(3, 4, 6, &[1, 2 | 4 | 8, 16, 32], &kinds);
    let w = [0.25f32, -0.5, 0.375, -1.25, 0.125, 2.0, 0.0, 0.0];
    let one_hot = world::<8>(3, 4, 4, &[1, 2, 4, 8], &kinds);
    let w1 = [
        0.25f32,
        (-0.5 + 0.375) + -1.25,
        0.125,
        2.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ];
    let config = Config::PAPER;
    let (mut a, mut b) = (Planner::<f32, N>::new(), Planner::<f32, N>::new());
    a.solve(&multi, &w, &config).unwrap();
    b.solve(&one_hot, &w1, &config).unwrap();
    for s in 0..kinds.len() {
        assert_eq!(
            a.pi(s).unwrap().map(f32::to_bits),
            b.pi(s).unwrap().map(f32::to_bits)
        );
        assert_eq!(a.v(s).unwrap().to_bits(), b.v(s).unwrap().to_bits());
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// `d log pi(a|s) / dw_f` of every feature, one gradient solve per group of five, equals
    /// the central difference of log pi (in f64), and the groups' policies are one policy.
    #[test]
    fn every_groups_gradient_matches_finite_differences(
        grid in declared(),
        seed in any::<u64>(),
        gamma in 0.0f32..0.99,
        beta in 0.5f32..15.0,
        horizon in 1u16..=40,
        pick in any::<proptest::sample::Index>(),
    ) {
        let count = grid.features().count();
        let w: [f64; MAX_FEATURES] = {
            let mut rng = rand_xorshift::XorShiftRng::seed_from_u64(seed);
            let mut w = [0.0; MAX_FEATURES];
            for x in w.iter_mut().take(count) {
                *x = f64::from(tutelage_core::below(&mut rng, 601) as i32 - 300) / 100.0;
            }
            w
        };
        let config = Config::new(gamma, beta, horizon).unwrap();
        let s = pick.index(grid.len());
        let h = 1e-6;
        let mut probe = Planner::<f64, N>::new();
        let mut fd = vec![[0.0f64; 5]; count];
        for (k, fd) in fd.iter_mut().enumerate() {
            let mut up = w;
            up[k] += h;
            probe.solve(&grid, &up, &config).unwrap();
            let lp_up = probe.log_pi(s).unwrap();
            let mut down = w;
            down[k] -= h;
            probe.solve(&grid, &down, &config).unwrap();
            let lp_down = probe.log_pi(s).unwrap();
            for a in 0..5 {
                fd[a] = (lp_up[a] - lp_down[a]) / (2.0 * h);
            }
        }
        let mut p = Planner::<f64, N>::new();
        probe.solve(&grid, &w, &config).unwrap();
        for group in Group::all(count) {
            p.solve_with_gradients_of_by(Portable, &grid, &w, &config, group).unwrap();
            prop_assert_eq!(p.group(), group);
            prop_assert_eq!(
                p.pi(s).unwrap().map(f64::to_bits),
                probe.pi(s).unwrap().map(f64::to_bits)
            );
            for a in Action::ALL {
                let g = p.grad_log_pi(s, a).unwrap();
                for (j, &gj) in g.iter().enumerate() {
                    let k = group.first_feature() + j;
                    let want = fd.get(k).map_or(0.0, |fd| fd[a.index()]);
                    let tol = 1e-5 * (1.0 + want.abs());
                    prop_assert!(
                        (gj - want).abs() <= tol,
                        "s {} a {:?} feature {}: analytic {} vs finite difference {}",
                        s, a, k, gj, want
                    );
                }
            }
        }
    }

    /// The wide kernel and a batch give the portable kernel's bits on declared worlds, for
    /// every gradient group. (Weights small enough that no iteration is wide: a batch stops at
    /// one, `BatchError::Wide`, with sixteen features summed into a reward.)
    #[test]
    fn kernels_and_batches_agree_on_declared_worlds(
        grid in declared(),
        w in weights::<MAX_FEATURES>(MAX_FEATURES, 0.25),
        w2 in weights::<MAX_FEATURES>(MAX_FEATURES, 0.25),
    ) {
        let to32 = |w: [f64; MAX_FEATURES]| w.map(|x| x as f32);
        let (w, w2) = (to32(w), to32(w2));
        let config = Config::PAPER;
        let mut batch = BatchPlanner::<f32, { N * 4 }, 4, MAX_FEATURES>::new();
        for group in Group::all(grid.features().count()) {
            let mut a = Planner::<f32, N>::new();
            let mut b = Planner::<f32, N>::new();
            a.solve_with_gradients_of_by(Portable, &grid, &w, &config, group).unwrap();
            b.solve_with_gradients_of_by(Lanes::<8>, &grid, &w, &config, group).unwrap();
            batch
                .solve_group_by(Portable, &grid, &[w2, w], &config, Some(group))
                .unwrap();
            let mut c = Planner::<f32, N>::new();
            let how = c.solve_with_gradients_of_by(FromBatch(&batch), &grid, &w, &config, group);
            prop_assert!(how.is_ok());
            for s in 0..grid.len() {
                for p in [&b, &c] {
                    prop_assert_eq!(p.pi(s).unwrap().map(f32::to_bits), a.pi(s).unwrap().map(f32::to_bits));
                    for act in Action::ALL {
                        prop_assert_eq!(
                            p.grad_log_pi(s, act).unwrap().map(f32::to_bits),
                            a.grad_log_pi(s, act).unwrap().map(f32::to_bits)
                        );
                    }
                }
            }
        }
    }
}

/// Completes a solve from lane 1 of a batch, and fails if the lane does not hold it.
#[derive(Clone, Copy, Debug)]
struct FromBatch<'a>(&'a BatchPlanner<f32, { N * 4 }, 4, MAX_FEATURES>);

static EMPTY: BatchPlanner<f32, { N * 4 }, 4, MAX_FEATURES> = BatchPlanner::new();

impl tutelage_core::kernel::Kernel for FromBatch<'_> {
    const DEFAULT: Self = FromBatch(&EMPTY);
    fn run<T: tutelage_core::Real, const M: usize, const F: usize>(
        self,
        solve: tutelage_core::kernel::Solve<'_, T, M, F>,
    ) -> Result<(), tutelage_core::PlanError> {
        let batch = (self.0 as &dyn core::any::Any)
            .downcast_ref::<BatchPlanner<T, { N * 4 }, 4, F>>()
            .ok_or(tutelage_core::PlanError::NotSolved)?;
        match solve.from_batch_or(batch, 1, Portable)? {
            tutelage_core::kernel::Completed::FromBatch => Ok(()),
            tutelage_core::kernel::Completed::Alone => Err(tutelage_core::PlanError::NotSolved),
        }
    }
}

/// A colour world in a learner of 16 features learns the bits of the five-feature learner:
/// instructions, scores with an eligibility trace, and fits of two teachers.
#[test]
fn a_colour_world_keeps_its_bits_in_a_wider_type() {
    let grid = Grid::<N>::builtin(1).unwrap();
    let wide = grid.with_capacity::<MAX_FEATURES>().unwrap();
    type Rng = rand_xorshift::XorShiftRng;
    let mut five: Learner<N, 64> = Learner::new(grid, Hyper::PAPER, Rng::seed_from_u64(3));
    let mut sixteen: Learner<N, 64, Rng, Portable, MAX_FEATURES> =
        Learner::new(wide, Hyper::PAPER, Rng::seed_from_u64(3));
    let trace = Trace::new(0.8, 4).unwrap();
    five.set_trace(trace);
    sixteen.set_trace(trace);
    let steps = [
        (18, Action::Right),
        (19, Action::Down),
        (29, Action::Right),
        (30, Action::Up),
        (20, Action::Stay),
    ];
    for (i, &(s, a)) in steps.iter().enumerate() {
        five.took(s, a).unwrap();
        sixteen.took(s, a).unwrap();
        five.instruct(s, a).unwrap();
        sixteen.instruct(s, a).unwrap();
        let score = if i % 2 == 0 { 1.0 } else { -2.0 };
        five.score(s, a, score).unwrap();
        sixteen.score(s, a, score).unwrap();
    }
    assert_ne!(five.weights(), &[0.0; 5]);
    assert_eq!(
        five.weights().map(f32::to_bits)[..],
        sixteen.weights().map(f32::to_bits)[..5]
    );
    assert!(sixteen.weights()[5..].iter().all(|w| w.to_bits() == 0));
    for s in 0..grid.len() {
        assert_eq!(
            five.policy().pi(s).unwrap().map(f32::to_bits),
            sixteen.policy().pi(s).unwrap().map(f32::to_bits)
        );
    }
}

/// A learner on a world of 12 features learns every feature's weight: a norm feature that
/// only the third group holds is pushed down by instructions that avoid it.
#[test]
fn a_learner_learns_features_beyond_the_first_group() {
    // Feature 11 is the goal, feature 10 a norm room; the others are floor features.
    let masks = [1, 2, 1 << 10, 1 << 11];
    let kinds = [0u8, 1, 2, 0, 3, 1, 0, 0, 1, 0];
    let features = Features::new(12, 11, 1 << 10, &masks).unwrap();
    let grid = Grid::<N, 12>::with_features(2, 5, features, &kinds).unwrap();
    let mut l: Learner<N, 64, rand_xorshift::XorShiftRng, Portable, 12> = Learner::new(
        grid,
        Hyper::PAPER,
        rand_xorshift::XorShiftRng::seed_from_u64(1),
    );
    // From 1 go down, not right into the room; from 7 go up to the goal's row, avoid 2.
    for _ in 0..5 {
        l.instruct(1, Action::Down).unwrap();
        l.instruct(6, Action::Right).unwrap();
        l.score(7, Action::Up, -1.0).unwrap();
        l.instruct(3, Action::Right).unwrap();
    }
    let w = l.weights();
    assert!(w[10] < 0.0, "the norm's weight went down: {w:?}");
    assert!(w[11] > 0.0, "the goal's weight went up: {w:?}");
    assert!(
        w[2..10].iter().all(|&x| x == 0.0),
        "no cell has features 2-9: {w:?}"
    );
}
