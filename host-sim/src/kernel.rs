//! Which planner kernel the host runs: the CPU's widest, found at run time, or the one named
//! by the environment variable `TUTELAGE_KERNEL` (`portable`, `sse2`, `avx2`, `avx512`).
//!
//! Every kernel gives the same bits (see `tutelage_core::kernel::Kernel`; `tests/kernels.rs`
//! checks it on this machine), so the choice changes only the time: all run the core's one
//! iteration skeleton, with the portable width (`Solve::portable`) or the block width
//! (`Solve::lanes`). The binary runs on any
//! x86-64: the wide kernels are compiled for their instruction sets in functions of their own
//! (`#[target_feature]`), and a kernel is only ever called after the CPU was seen to have it.
//!
//! | kernel | what runs |
//! | --- | --- |
//! | `portable` | the firmware's loops, as the compiler vectorises them for baseline x86-64 (SSE2) |
//! | `sse2` | the core's block kernel, 8 lanes (two SSE registers) |
//! | `avx2` | the block kernel, 8 lanes, compiled for AVX2 |
//! | `avx512` | the block kernel, 16 lanes, compiled for AVX-512F |
//!
//! This module holds the crate's only `unsafe`: calling the `#[target_feature]` functions.
#![allow(unsafe_code)]

use crate::Weights;
use crate::{CELLS, HostGrid};
use std::fmt;
use std::sync::OnceLock;
use tutelage_core::kernel::{BatchError, BatchSolve, Kernel, Solve};
use tutelage_core::{Config, PlanError, Planner, Real};

/// The environment variable that forces a kernel.
pub const ENV: &str = "TUTELAGE_KERNEL";

/// The host's kernels (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Choice {
    /// The firmware's loops.
    Portable,
    /// The block kernel on baseline x86-64.
    Sse2,
    /// The block kernel for AVX2.
    Avx2,
    /// The block kernel for AVX-512F.
    Avx512,
}

impl Choice {
    /// Every kernel, narrowest first.
    pub const ALL: [Choice; 4] = [Choice::Portable, Choice::Sse2, Choice::Avx2, Choice::Avx512];

    /// The name `TUTELAGE_KERNEL` and `bench --json` use.
    pub const fn name(self) -> &'static str {
        match self {
            Choice::Portable => "portable",
            Choice::Sse2 => "sse2",
            Choice::Avx2 => "avx2",
            Choice::Avx512 => "avx512",
        }
    }

    /// Whether this CPU can run it.
    pub fn available(self) -> bool {
        match self {
            Choice::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Choice::Sse2 => true,
            #[cfg(target_arch = "x86_64")]
            Choice::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Choice::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The fastest kernel this CPU can run.
    pub fn best() -> Choice {
        Choice::ALL
            .into_iter()
            .rev()
            .find(|c| c.available())
            .unwrap_or(Choice::Portable)
    }

    /// The kernel named `value` (a value of `TUTELAGE_KERNEL`), if this CPU can run it.
    pub fn parse(value: &str) -> Result<Choice, KernelError> {
        let choice = Choice::ALL
            .into_iter()
            .find(|c| c.name() == value)
            .ok_or_else(|| KernelError::Unknown(value.to_string()))?;
        if choice.available() {
            Ok(choice)
        } else {
            Err(KernelError::Unsupported(choice))
        }
    }

    /// `TUTELAGE_KERNEL` if it is set, else the fastest kernel.
    pub fn from_env() -> Result<Choice, KernelError> {
        match std::env::var(ENV) {
            Ok(value) => Choice::parse(&value),
            Err(std::env::VarError::NotPresent) => Ok(Choice::best()),
            Err(std::env::VarError::NotUnicode(_)) => {
                Err(KernelError::Unknown("(not UTF-8)".into()))
            }
        }
    }
}

impl fmt::Display for Choice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a kernel cannot be used.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum KernelError {
    /// Not the name of a kernel.
    Unknown(String),
    /// This CPU lacks the instructions the kernel needs.
    Unsupported(Choice),
}

impl fmt::Display for KernelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            KernelError::Unknown(v) => write!(
                f,
                "{ENV}={v:?} is not a kernel (portable, sse2, avx2 or avx512)"
            ),
            KernelError::Unsupported(c) => {
                write!(f, "{ENV}={c}: this CPU lacks the instructions it needs")
            }
        }
    }
}

impl std::error::Error for KernelError {}

static SELECTED: OnceLock<Result<Choice, KernelError>> = OnceLock::new();

/// The process's kernel: `TUTELAGE_KERNEL`, else the fastest (read once). Every command calls
/// this first, so that a bad value is reported before anything runs.
pub fn selected() -> Result<Choice, KernelError> {
    SELECTED.get_or_init(Choice::from_env).clone()
}

/// A planner for `grid` solved for `weights` by this process's kernel (`gradients`: with
/// d log pi / dw): what `host-sim solve`, `metrics` and `overview`, and the Python package's
/// `solve` and `metrics`, compute.
pub fn solved(
    grid: &HostGrid,
    weights: &Weights,
    config: &Config,
    gradients: bool,
) -> Result<Box<Planner<f32, CELLS>>, PlanError> {
    let mut planner = Box::new(Planner::new());
    let kernel = HostKernel::PROCESS;
    if gradients {
        planner.solve_with_gradients_by(kernel, grid, weights, config)?;
    } else {
        planner.solve_by(kernel, grid, weights, config)?;
    }
    Ok(planner)
}

/// A kernel for the core's planner (a [`Kernel`]): the process's ([`HostKernel::PROCESS`], what
/// learners start with) or one given, checked against the CPU when it is made.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HostKernel(Pick);

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Pick {
    Process,
    /// Only made by [`HostKernel::new`], after `Choice::available`.
    Checked(Choice),
}

impl HostKernel {
    /// The process's kernel ([`selected`]).
    pub const PROCESS: HostKernel = HostKernel(Pick::Process);

    /// `choice`, if this CPU can run it.
    pub fn new(choice: Choice) -> Result<HostKernel, KernelError> {
        if choice.available() {
            Ok(HostKernel(Pick::Checked(choice)))
        } else {
            Err(KernelError::Unsupported(choice))
        }
    }

    /// Which kernel runs (the process's is resolved here).
    pub fn choice(self) -> Choice {
        match self.0 {
            Pick::Checked(c) => c,
            // A bad TUTELAGE_KERNEL is reported by every command before it solves anything; a
            // library caller that ignored it gets the portable kernel, which every CPU has.
            Pick::Process => selected().unwrap_or(Choice::Portable),
        }
    }
}

impl Kernel for HostKernel {
    const DEFAULT: Self = HostKernel::PROCESS;

    /// In a thread that runs in lock step with others (`crate::lockstep`), the solve goes to
    /// their shared batch; otherwise, or if it cannot be batched, it runs here.
    #[inline]
    fn run<T: Real, const N: usize, const F: usize>(
        self,
        solve: Solve<'_, T, N, F>,
    ) -> Result<(), PlanError> {
        crate::lockstep::solve(solve, Direct(self.choice()))
    }

    #[inline]
    fn run_batch<T: Real, const NB: usize, const L: usize, const F: usize>(
        self,
        batch: BatchSolve<'_, T, NB, L, F>,
    ) -> Result<(), BatchError> {
        Direct(self.choice()).run_batch(batch)
    }
}

/// A kernel that runs every solve itself, with `Choice` (which the CPU was seen to have).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Direct(Choice);

impl Direct {
    /// The process's kernel ([`selected`], the portable one if that is an error).
    pub(crate) fn process() -> Direct {
        Direct(HostKernel::PROCESS.choice())
    }
}

impl Kernel for Direct {
    const DEFAULT: Self = Direct(Choice::Portable);

    #[inline]
    fn run<T: Real, const N: usize, const F: usize>(
        self,
        solve: Solve<'_, T, N, F>,
    ) -> Result<(), PlanError> {
        match self.0 {
            Choice::Portable => solve.portable(),
            #[cfg(target_arch = "x86_64")]
            Choice::Sse2 => solve.lanes::<SSE2_LANES>(),
            // SAFETY: a `Choice` reaches here only from `HostKernel::new` or `selected`, both
            // of which return it only if `Choice::available` saw the CPU has the instructions
            // (`is_x86_feature_detected!`, which also checks that the OS saves the registers).
            // That is all `#[target_feature]` asks of the caller.
            #[cfg(target_arch = "x86_64")]
            Choice::Avx2 => unsafe { x86::avx2(solve) },
            // SAFETY: as above, for AVX-512F.
            #[cfg(target_arch = "x86_64")]
            Choice::Avx512 => unsafe { x86::avx512(solve) },
            #[cfg(not(target_arch = "x86_64"))]
            _ => solve.portable(),
        }
    }

    /// The same widths for a batch: one element at a time, or blocks of the vector unit's
    /// lanes.
    #[inline]
    fn run_batch<T: Real, const NB: usize, const L: usize, const F: usize>(
        self,
        batch: BatchSolve<'_, T, NB, L, F>,
    ) -> Result<(), BatchError> {
        match self.0 {
            Choice::Portable => batch.blocks::<1>(),
            #[cfg(target_arch = "x86_64")]
            Choice::Sse2 => batch.blocks::<SSE2_LANES>(),
            // SAFETY: as in `run`: the choice was checked against the CPU.
            #[cfg(target_arch = "x86_64")]
            Choice::Avx2 => unsafe { x86::avx2_batch(batch) },
            // SAFETY: as in `run`, for AVX-512F.
            #[cfg(target_arch = "x86_64")]
            Choice::Avx512 => unsafe { x86::avx512_batch(batch) },
            #[cfg(not(target_arch = "x86_64"))]
            _ => batch.blocks::<1>(),
        }
    }
}

/// Lanes of the SSE2 block kernel: two 4-lane registers per operation measured faster than one
/// (docs/performance.md).
#[cfg(target_arch = "x86_64")]
const SSE2_LANES: usize = 8;

#[cfg(target_arch = "x86_64")]
mod x86 {
    use tutelage_core::kernel::{BatchError, BatchSolve, Solve};
    use tutelage_core::{PlanError, Real};

    /// The block kernel, 8 lanes, compiled for AVX2 (`Solve::lanes`, the skeleton and the
    /// block width's passes are all `#[inline(always)]` into this function, so they get its
    /// target features).
    #[target_feature(enable = "avx2")]
    pub(super) fn avx2<T: Real, const N: usize, const F: usize>(
        solve: Solve<'_, T, N, F>,
    ) -> Result<(), PlanError> {
        solve.lanes::<8>()
    }

    /// The block kernel, 16 lanes, compiled for AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) fn avx512<T: Real, const N: usize, const F: usize>(
        solve: Solve<'_, T, N, F>,
    ) -> Result<(), PlanError> {
        solve.lanes::<16>()
    }

    /// A batch in blocks of 8 elements, compiled for AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) fn avx2_batch<T: Real, const NB: usize, const L: usize, const F: usize>(
        batch: BatchSolve<'_, T, NB, L, F>,
    ) -> Result<(), BatchError> {
        batch.blocks::<8>()
    }

    /// A batch in blocks of 16 elements, compiled for AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) fn avx512_batch<T: Real, const NB: usize, const L: usize, const F: usize>(
        batch: BatchSolve<'_, T, NB, L, F>,
    ) -> Result<(), BatchError> {
        batch.blocks::<16>()
    }
}
