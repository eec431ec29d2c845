//! The cases on which every kernel must give the portable kernel's bits: the built-in worlds,
//! random grids from 1 x 1 to 16 x 16 (and a few larger and one-wide ones), weights from 0 to
//! +-90, several gamma, beta and horizons. Shared by `core/tests/kernels.rs` (the core's
//! kernels) and `host-sim/tests/kernels.rs` (the kernels the host dispatches to).

use rand_core::{Rng, SeedableRng};
use rand_xorshift::XorShiftRng;
use std::any::Any;
use std::cell::RefCell;
use tutelage_core::kernel::{BatchError, BatchPlanner, Completed, Kernel, Portable, Solve};
use tutelage_core::{Action, Colour, Config, Grid, NUM_FEATURES, PlanError, Planner, Real};

/// Largest grid of the cases.
pub const CELLS: usize = 1024;

pub struct Case {
    pub name: String,
    pub grid: Grid<CELLS>,
    pub w: [f32; NUM_FEATURES],
    pub config: Config,
}

fn random_grid(rng: &mut XorShiftRng, rows: usize, cols: usize) -> Grid<CELLS> {
    let mut colours: Vec<Colour> = (0..rows * cols)
        .map(|_| Colour::from_index((rng.next_u32() % 5) as usize).unwrap())
        .collect();
    // A grid needs a goal.
    let goal = rng.next_u32() as usize % colours.len();
    colours[goal] = Colour::Green;
    Grid::new(rows, cols, &colours).unwrap()
}

fn uniform(rng: &mut XorShiftRng) -> f32 {
    (rng.next_u32() >> 8) as f32 / (1u32 << 24) as f32
}

/// Weight vectors of magnitude about `scale` (random signs), plus exact zeros.
fn weights(rng: &mut XorShiftRng, scale: f32) -> [f32; NUM_FEATURES] {
    core::array::from_fn(|_| (2.0 * uniform(rng) - 1.0) * scale)
}

pub fn cases() -> Vec<Case> {
    let mut rng = XorShiftRng::seed_from_u64(17);
    let mut grids: Vec<(String, Grid<CELLS>)> = (1..=8)
        .map_while(|k| Grid::builtin(k).map(|g| (format!("world {k}"), g)))
        .collect();
    assert!(grids.len() >= 3, "the built-in worlds");
    for (rows, cols) in [
        (1, 1),
        (1, 2),
        (2, 1),
        (1, 7),
        (7, 1),
        (3, 5),
        (4, 4),
        (5, 10),
        (9, 13),
        (16, 16),
        (1, 64),
        (64, 1),
        (32, 32),
    ] {
        grids.push((
            format!("random {rows}x{cols}"),
            random_grid(&mut rng, rows, cols),
        ));
    }
    for _ in 0..12 {
        let (rows, cols) = (
            1 + rng.next_u32() as usize % 16,
            1 + rng.next_u32() as usize % 16,
        );
        grids.push((
            format!("random {rows}x{cols}"),
            random_grid(&mut rng, rows, cols),
        ));
    }
    let configs = [
        Config::PAPER,
        Config::new(0.99, 20.0, 60).unwrap(),
        Config::new(0.1, 1.0, 5).unwrap(),
        Config::new(0.5, 100.0, 1).unwrap(),
        Config::new(1.0, 0.5, 30).unwrap(),
    ];
    let mut cases = Vec::new();
    // Weights so large that the values overflow: every kernel must say so.
    cases.push(Case {
        name: "world 1, overflowing weights".into(),
        grid: grids[0].1,
        w: [3.0e38, -3.0e38, 0.0, 1.0, 3.0e38],
        config: Config::PAPER,
    });
    for (g, (name, grid)) in grids.iter().enumerate() {
        let mut ws = vec![
            [0.0; NUM_FEATURES],
            [-0.0049, -0.5110, -0.5086, -0.6423, 0.2599],
        ];
        for scale in [0.01, 1.0, 3.0, 9.0, 30.0, 90.0] {
            ws.push(weights(&mut rng, scale));
        }
        // One grid in three gets all configurations, the others two of them (the test's time).
        for (c, config) in configs.iter().enumerate() {
            if g % 3 != 0 && (g + c) % 3 != 0 {
                continue;
            }
            for w in &ws {
                cases.push(Case {
                    name: format!(
                        "{name}, w {w:?}, gamma {} beta {} H {}",
                        config.gamma(),
                        config.beta(),
                        config.horizon()
                    ),
                    grid: *grid,
                    w: *w,
                    config: *config,
                });
            }
        }
    }
    cases
}

/// Every output bit of a solve with gradients and then one without: per state `pi`, `q`, `v`,
/// `log_pi` and `grad_log_pi` of every action; or the error.
pub fn outputs<K: Kernel>(
    p: &mut Planner<f32, CELLS>,
    kernel: K,
    case: &Case,
) -> Result<Vec<u32>, PlanError> {
    let mut out = Vec::new();
    let bits = |out: &mut Vec<u32>, xs: &[f32]| out.extend(xs.iter().map(|x| x.to_bits()));
    p.solve_with_gradients_by(kernel, &case.grid, &case.w, &case.config)?;
    for s in 0..case.grid.len() {
        bits(&mut out, &p.pi(s)?);
        bits(&mut out, &p.q(s)?);
        bits(&mut out, &[p.v(s)?]);
        bits(&mut out, &p.log_pi(s)?);
        for a in Action::ALL {
            bits(&mut out, &p.grad_log_pi(s, a)?);
        }
    }
    p.solve_by(kernel, &case.grid, &case.w, &case.config)?;
    for s in 0..case.grid.len() {
        bits(&mut out, &p.pi(s)?);
        bits(&mut out, &[p.v(s)?]);
    }
    Ok(out)
}

/// Checks `kernel` against the portable kernel on every case, each kernel with a planner of
/// its own that solves all the cases in turn (so that what earlier, larger grids left in the
/// buffers is there too); returns how many cases were compared.
pub fn check_against_portable<K: Kernel>(kernel: K) -> usize {
    let mut portable: Box<Planner<f32, CELLS>> = Box::default();
    let mut other: Box<Planner<f32, CELLS>> = Box::default();
    let cases = cases();
    for case in &cases {
        let want = outputs(&mut portable, Portable, case);
        let got = outputs(&mut other, kernel, case);
        match (&want, &got) {
            (Ok(w), Ok(g)) => {
                if let Some(i) = w.iter().zip(g).position(|(a, b)| a != b) {
                    panic!(
                        "{kernel:?} differs from the portable kernel at output {i} \
                         ({:e} vs {:e}): {}",
                        f32::from_bits(g[i]),
                        f32::from_bits(w[i]),
                        case.name
                    );
                }
                assert_eq!(w.len(), g.len(), "{}", case.name);
            }
            _ => assert_eq!(want, got, "{kernel:?}: {}", case.name),
        }
    }
    // The same planner alternating between kernels: what one kernel's solve left in the buffers
    // must not change the other's result.
    for case in cases.iter().step_by(7) {
        let want = outputs(&mut portable, Portable, case);
        let mixed = outputs(&mut portable, kernel, case);
        assert_eq!(
            want, mixed,
            "{kernel:?} after the portable kernel: {}",
            case.name
        );
        let again = outputs(&mut portable, Portable, case);
        assert_eq!(
            want, again,
            "the portable kernel after {kernel:?}: {}",
            case.name
        );
    }
    cases.len()
}

/// Grids of up to this many cells are batched here.
pub const MAX_BATCH_CELLS: usize = 256;

thread_local! {
    /// The batch that [`FromLane`] reads.
    pub static BATCH: RefCell<Option<Box<dyn Any>>> = const { RefCell::new(None) };
    /// How many solves [`FromLane`] copied from the batch.
    pub static COPIED: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// Completes every solve from lane `lane` of the thread's batch of `L` lanes and `NB`
/// elements (or by the portable kernel if the lane does not hold it).
#[derive(Clone, Copy, Debug)]
pub struct FromLane<const NB: usize, const L: usize> {
    pub lane: usize,
}

impl<const NB: usize, const L: usize> Kernel for FromLane<NB, L> {
    const DEFAULT: Self = FromLane { lane: 0 };
    fn run<T: Real, const N: usize, const F: usize>(
        self,
        solve: Solve<'_, T, N, F>,
    ) -> Result<(), PlanError> {
        BATCH.with_borrow(|batch| {
            let batch = batch
                .as_ref()
                .and_then(|b| b.downcast_ref::<BatchPlanner<T, NB, L, F>>())
                .expect("the test's batch");
            let how = solve.from_batch_or(batch, self.lane, Portable)?;
            if how == Completed::FromBatch {
                COPIED.set(COPIED.get() + 1);
            }
            Ok(())
        })
    }
}

/// Checks batches of up to `L` lanes, solved by `kernel`'s batch width, against the portable
/// kernel; returns (batches solved whole, batches that stopped because a lane is wide).
pub fn check_batches<K: Kernel, const NB: usize, const L: usize>(kernel: K) -> (usize, usize) {
    assert!(NB >= MAX_BATCH_CELLS * L);
    BATCH.set(Some(Box::new(BatchPlanner::<f32, NB, L>::new())));
    let mut single: Box<Planner<f32, CELLS>> = Box::default();
    let mut portable: Box<Planner<f32, CELLS>> = Box::default();
    let all = cases();
    // Cases of one grid and configuration, at most `L` to a batch, in order (the overflowing
    // case joins world 1's first batch); then the same with the weights of magnitude 1 or
    // less only, which are rarely wide, so that whole batches are checked too.
    let mut groups: Vec<Vec<&Case>> = Vec::new();
    for small in [false, true] {
        let first = groups.len();
        for case in all.iter().filter(|c| c.grid.len() <= MAX_BATCH_CELLS) {
            if small && case.w.iter().any(|w| w.abs() > 1.0) {
                continue;
            }
            match groups[first..]
                .iter_mut()
                .find(|g| g[0].grid == case.grid && g[0].config == case.config && g.len() < L)
            {
                Some(g) => g.push(case),
                None => groups.push(vec![case]),
            }
        }
    }
    let (mut whole, mut stopped) = (0, 0);
    for group in &groups {
        let weights: Vec<[f32; 5]> = group.iter().map(|c| c.w).collect();
        let (grid, config) = (&group[0].grid, &group[0].config);
        let result = BATCH.with_borrow_mut(|b| {
            let b = b
                .as_mut()
                .unwrap()
                .downcast_mut::<BatchPlanner<f32, NB, L>>();
            b.unwrap().solve_by(kernel, grid, &weights, config, true)
        });
        let copied = COPIED.get();
        for (lane, case) in group.iter().enumerate() {
            let want = outputs(&mut portable, Portable, case);
            let got = outputs(&mut single, FromLane::<NB, L> { lane }, case);
            assert_eq!(
                got, want,
                "{kernel:?}, {L} lanes, lane {lane}: {}",
                case.name
            );
        }
        // A whole batch completes both solves of every lane (`outputs` makes one with
        // gradients and one without); a stopped one none.
        let expect = if result.is_ok() { 2 * group.len() } else { 0 };
        assert_eq!(COPIED.get() - copied, expect, "{}", group[0].name);
        match result {
            Ok(()) => whole += 1,
            Err(BatchError::Wide) => stopped += 1,
            Err(e) => panic!("{kernel:?}, {L} lanes: {e} ({})", group[0].name),
        }
    }
    (whole, stopped)
}
