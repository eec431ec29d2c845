//! The batched planner (`kernel::BatchPlanner`) gives every lane the portable kernel's bits
//! for its own weights: on the kernel cases (`kernel_cases`), batched by grid and
//! configuration, with lanes whose weights overflow or need the plain softmax beside lanes
//! that do not (such a batch stops as a whole, and its lanes are solved alone), for several
//! lane counts and block widths.

#[allow(dead_code)]
mod kernel_cases;

use kernel_cases::{BATCH, CELLS, FromLane, MAX_BATCH_CELLS, check_batches};
use tutelage_core::kernel::{BatchError, BatchPlanner, Lanes, Portable};
use tutelage_core::{PlanError, Planner};

/// Runs `f` on a thread with room for the test's planners.
fn big_stack(f: impl FnOnce() + Send + 'static) {
    std::thread::Builder::new()
        .stack_size(64 << 20)
        .spawn(f)
        .unwrap()
        .join()
        .unwrap();
}

#[test]
fn sixteen_lanes_in_blocks_of_sixteen() {
    big_stack(|| {
        let (whole, stopped) = check_batches::<_, { 16 * MAX_BATCH_CELLS }, 16>(Lanes::<16>);
        eprintln!("{whole} batches whole, {stopped} stopped");
        // Both kinds occur, so both paths were checked.
        assert!(
            whole > 20 && stopped > 5,
            "{whole} whole, {stopped} stopped"
        );
    });
}

#[test]
fn eight_lanes_in_blocks_of_one_and_of_sixteen() {
    big_stack(|| {
        check_batches::<_, { 8 * MAX_BATCH_CELLS }, 8>(Portable);
        check_batches::<_, { 8 * MAX_BATCH_CELLS }, 8>(Lanes::<16>);
    });
}

#[test]
fn three_lanes_in_blocks_of_four() {
    big_stack(|| {
        check_batches::<_, { 3 * MAX_BATCH_CELLS }, 3>(Lanes::<4>);
    });
}

#[test]
fn bad_batches_are_refused() {
    big_stack(|| {
        let grid = tutelage_core::Grid::<CELLS>::builtin(1).unwrap();
        let config = tutelage_core::Config::PAPER;
        let mut b = Box::new(BatchPlanner::<f32, { 4 * 50 }, 4>::new());
        let w = [[0.5f32; 5]; 5];
        assert_eq!(
            b.solve_by(Portable, &grid, &w, &config, false),
            Err(BatchError::Lanes)
        );
        assert_eq!(
            b.solve_by(Portable, &grid, &[], &config, false),
            Err(BatchError::Lanes)
        );
        let big = tutelage_core::Grid::<CELLS>::builtin(2).unwrap();
        if big.len() > 50 {
            assert_eq!(
                b.solve_by(Portable, &big, &w[..2], &config, false),
                Err(BatchError::TooLarge)
            );
        }
        let mut nan = w[0];
        nan[2] = f32::NAN;
        assert_eq!(
            b.solve_by(Portable, &grid, &[w[0], nan], &config, false),
            Err(BatchError::Failed(PlanError::NonFiniteWeights))
        );
        assert_eq!(b.lanes(), 0);
        b.solve_by(Portable, &grid, &w[..3], &config, false)
            .unwrap();
        assert_eq!(b.lanes(), 3);
        // A lane solved without tangents does not complete a solve that asks for them, nor a
        // lane for other weights, another configuration or another grid: those are solved
        // alone, with the same bits.
        BATCH.set(Some(b));
        let mut p: Box<Planner<f32, CELLS>> = Box::default();
        let mut q: Box<Planner<f32, CELLS>> = Box::default();
        let other = tutelage_core::Config::new(0.5, 10.0, 50).unwrap();
        for (lane, w, config) in [
            (0, [0.5f32; 5], config),
            (1, [0.25; 5], config),
            (2, [0.5; 5], other),
            (3, [0.5; 5], config),
        ] {
            p.solve_with_gradients_by(FromLane::<200, 4> { lane }, &grid, &w, &config)
                .unwrap();
            q.solve_with_gradients(&grid, &w, &config).unwrap();
            for s in 0..grid.len() {
                assert_eq!(
                    p.grad_log_pi(s, tutelage_core::Action::Up),
                    q.grad_log_pi(s, tutelage_core::Action::Up)
                );
                assert_eq!(p.pi(s), q.pi(s));
            }
        }
    });
}
