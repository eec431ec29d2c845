//! Runs in lock step: threads whose solves are batched together, one weight vector per lane of
//! the core's batched planner (`tutelage_core::kernel::BatchPlanner`).
//!
//! A sweep's runs are sequential loops of learner calls, and each instruction update is a
//! chain of 101 solves of which each needs the one before. What is independent is the runs:
//! so a [`Pool`] has up to [`LANES`] member threads, each running its runs one after the other
//! as it always did, and every solve a member's learner asks for (through
//! [`crate::kernel::HostKernel`]) waits until every member of the pool is waiting for a solve
//! too (or has left). Then the last one to arrive solves them all: the requests on the same
//! grid and configuration as one batch (with the tangents if any of them wants them), a
//! request alone on its grid by itself. Every member then copies its lane into its own planner
//! ([`tutelage_core::kernel::Solve::from_batch_or`]), which checks the lane holds exactly its
//! problem and otherwise (a batch stopped by a wide lane, see the core's `plan/batch.rs`)
//! solves it alone.
//!
//! Each lane's result is the bits of its own single solve, so nothing a run computes depends
//! on which runs share its batches, on their order, or on the number of pools: the pool only
//! changes when a solve is computed. A member that is not solving (a teacher choosing its
//! answer, a run's bookkeeping) only delays the others' next batch; a member that finishes its
//! runs leaves, and the batches go on without it.

use crate::Weights;
use crate::kernel::Direct;
use crate::{CELLS, FEATURES, HostGrid};
use std::any::Any;
use std::cell::RefCell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use tutelage_core::kernel::{BatchPlanner, Completed, Kernel, Solve};
use tutelage_core::{Config, Group, PlanError, Real};

/// Lanes of a batch: the most members a pool has.
pub const LANES: usize = 16;

/// Planes of a batch for grids of up to `SMALL / LANES` cells (65: world 1 and the other
/// built-in worlds): the batch's data stays small enough for the caches. (`CELLS` elements,
/// so that its planes are not 4 KiB apart, see `CELLS`.)
const SMALL: usize = CELLS;
/// Planes of a batch for any grid: `LANES` lanes of `CELLS` cells, plus 16 elements so that
/// the planes are not a multiple of 4 KiB apart either.
const LARGE: usize = CELLS * LANES + 16;

/// The batches of one size a round has used, kept for the next rounds.
struct Batches<const NB: usize> {
    planners: Vec<Box<BatchPlanner<f32, NB, LANES, FEATURES>>>,
    /// How many of them this round has used.
    used: usize,
}

impl<const NB: usize> Batches<NB> {
    const fn new() -> Self {
        Batches {
            planners: Vec::new(),
            used: 0,
        }
    }

    /// Solves the next batch of this round (made the first time it is needed); returns its
    /// index. A batch that fails leaves its lanes unsolved: their members then solve them
    /// alone (`Solve::from_batch_or`), with the same bits.
    fn solve(
        &mut self,
        kernel: Direct,
        key: &Request,
        weights: &[Weights],
        gradients: bool,
    ) -> usize {
        let batch = self.used;
        if self.planners.len() <= batch {
            // A large batch is about 3 MB: a debug build makes it on the stack first, which
            // the sweep's member threads have room for (`STACK`).
            self.planners.push(Box::new(BatchPlanner::new()));
        }
        let _ = self.planners[batch].solve_by(kernel, &key.grid, weights, &key.config, gradients);
        self.used += 1;
        batch
    }

    /// Completes `solve` from lane `lane` of batch `batch` (or by `direct` if that lane does
    /// not hold it).
    fn complete<T: Real, const N: usize, const F: usize>(
        &self,
        batch: usize,
        lane: usize,
        solve: Solve<'_, T, N, F>,
        direct: Direct,
    ) -> Result<Completed, PlanError> {
        // `T` is `f32` whenever a request was made.
        let b = self
            .planners
            .get(batch)
            .and_then(|b| (&**b as &dyn Any).downcast_ref::<BatchPlanner<T, NB, LANES, F>>());
        match b {
            Some(b) => solve.from_batch_or(b, lane, direct),
            None => direct.run(solve).map(|()| Completed::Alone),
        }
    }
}

/// One member's solve, waiting for its batch.
struct Request {
    grid: HostGrid,
    w: Weights,
    config: Config,
    gradients: bool,
}

/// Which batches a grid's requests go to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Size {
    /// Grids of up to `SMALL / LANES` cells.
    Small,
    /// Any grid.
    Large,
}

/// Where a served request finds its result.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Served {
    /// Lane `lane` of batch `batch` of that size.
    Lane {
        size: Size,
        batch: usize,
        lane: usize,
    },
    /// Alone on its grid: the member solves it itself.
    Alone,
}

struct State {
    /// Members that have not left.
    members: usize,
    /// The requests of this round, in order of arrival.
    pending: Vec<Request>,
    /// Rounds served so far; a member waits for the round it asked in to be served.
    round: u64,
    /// Where each request of the last round served is (by its place in `pending`).
    served: Vec<Served>,
    small: Batches<SMALL>,
    large: Batches<LARGE>,
    /// The kernel the batches run with.
    kernel: Direct,
}

/// Threads whose solves are batched together (see the module docs).
pub struct Pool {
    state: Mutex<State>,
    wake: Condvar,
}

impl Pool {
    /// A pool with no members, whose batches run with the process's kernel.
    pub fn new() -> Arc<Pool> {
        Arc::new(Pool {
            state: Mutex::new(State {
                members: 0,
                pending: Vec::with_capacity(LANES),
                round: 0,
                served: Vec::with_capacity(LANES),
                small: Batches::new(),
                large: Batches::new(),
                kernel: Direct::process(),
            }),
            wake: Condvar::new(),
        })
    }

    /// The state, even if a member panicked while holding it (what it protects is rebuilt by
    /// every round).
    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Makes the calling thread a member until the returned guard is dropped: from then on the
    /// solves of its learners (with [`crate::kernel::HostKernel`]) wait for the pool's
    /// batches. A thread is a member of one pool at a time; joining another leaves the first.
    pub fn join(self: &Arc<Pool>) -> Membership {
        let mut state = self.lock();
        if state.members >= LANES {
            // More threads than lanes: the batches would split anyway, so this one runs alone.
            return Membership { pool: None };
        }
        state.members += 1;
        drop(state);
        MEMBER.with_borrow_mut(|m| *m = Some(Arc::clone(self)));
        Membership {
            pool: Some(Arc::clone(self)),
        }
    }

    /// Serves the round if every member is waiting in it.
    fn serve_if_complete(&self, state: &mut State) {
        if state.pending.is_empty() || state.pending.len() < state.members {
            return;
        }
        state.serve();
        self.wake.notify_all();
    }
}

impl State {
    /// Solves every pending request: those on the same grid and configuration together, in
    /// batches of up to `LANES`.
    fn serve(&mut self) {
        let pending = std::mem::take(&mut self.pending);
        self.served.clear();
        self.served.resize(pending.len(), Served::Alone);
        let mut grouped = vec![false; pending.len()];
        (self.small.used, self.large.used) = (0, 0);
        for first in 0..pending.len() {
            if grouped[first] {
                continue;
            }
            let key = &pending[first];
            let group: Vec<usize> = (first..pending.len())
                .filter(|&j| {
                    !grouped[j] && pending[j].grid == key.grid && pending[j].config == key.config
                })
                .collect();
            for &j in &group {
                grouped[j] = true;
            }
            if group.len() < 2 {
                continue;
            }
            let weights: Vec<Weights> = group.iter().map(|&j| pending[j].w).collect();
            let gradients = group.iter().any(|&j| pending[j].gradients);
            let (size, batch) = if key.grid.len() * LANES <= SMALL {
                let batch = self.small.solve(self.kernel, key, &weights, gradients);
                (Size::Small, batch)
            } else {
                let batch = self.large.solve(self.kernel, key, &weights, gradients);
                (Size::Large, batch)
            };
            for (lane, &j) in group.iter().enumerate() {
                self.served[j] = Served::Lane { size, batch, lane };
            }
        }
        self.pending = pending;
        self.pending.clear();
        self.round += 1;
    }
}

/// The stack of a member thread: a debug build makes a large batch on the stack before it
/// moves it to the heap.
pub const STACK: usize = 32 << 20;

thread_local! {
    /// The pool this thread is a member of.
    static MEMBER: RefCell<Option<Arc<Pool>>> = const { RefCell::new(None) };
}

/// A thread's membership of a [`Pool`]; dropping it leaves the pool.
pub struct Membership {
    pool: Option<Arc<Pool>>,
}

impl Drop for Membership {
    fn drop(&mut self) {
        let Some(pool) = self.pool.take() else {
            return;
        };
        MEMBER.with_borrow_mut(|m| *m = None);
        let mut state = pool.lock();
        state.members -= 1;
        // The others may all be waiting for this one.
        pool.serve_if_complete(&mut state);
    }
}

/// Runs `solve`: in the calling thread's pool's next batch if it is a member and the solve is
/// one the pool batches (`f32` on a host grid), else by `direct`.
pub(crate) fn solve<T: Real, const N: usize, const F: usize>(
    solve: Solve<'_, T, N, F>,
    direct: Direct,
) -> Result<(), PlanError> {
    let Some(pool) = MEMBER.with_borrow(|m| m.clone()) else {
        return direct.run(solve);
    };
    // A batch carries the first feature group's tangents; a world with more features solves
    // its other groups alone.
    if solve.gradients() && solve.group() != Group::FIRST {
        return direct.run(solve);
    }
    let (Some(grid), Some(w)) = (
        (solve.grid() as &dyn Any).downcast_ref::<HostGrid>(),
        (solve.weights() as &dyn Any).downcast_ref::<Weights>(),
    ) else {
        return direct.run(solve);
    };
    let mut state = pool.lock();
    let round = state.round;
    let place = state.pending.len();
    state.pending.push(Request {
        grid: *grid,
        w: *w,
        config: *solve.config(),
        gradients: solve.gradients(),
    });
    pool.serve_if_complete(&mut state);
    while state.round == round {
        state = pool.wake.wait(state).unwrap_or_else(|e| e.into_inner());
    }
    let how = match state.served.get(place).copied().unwrap_or(Served::Alone) {
        Served::Lane { size, batch, lane } => match size {
            Size::Small => state.small.complete(batch, lane, solve, direct)?,
            Size::Large => state.large.complete(batch, lane, solve, direct)?,
        },
        Served::Alone => {
            drop(state);
            direct.run(solve)?;
            Completed::Alone
        }
    };
    let count = match how {
        Completed::FromBatch => &BATCHED,
        Completed::Alone => &ALONE,
    };
    count.fetch_add(1, Ordering::Relaxed);
    Ok(())
}

/// Solves of pool members copied from a batch, and solved alone, in this process.
static BATCHED: AtomicU64 = AtomicU64::new(0);
static ALONE: AtomicU64 = AtomicU64::new(0);

/// How many solves of pool members this process has copied from a batch and how many it
/// solved alone (a request alone on its grid, or in a batch a wide lane stopped), so far.
pub fn counts() -> (u64, u64) {
    (
        BATCHED.load(Ordering::Relaxed),
        ALONE.load(Ordering::Relaxed),
    )
}
