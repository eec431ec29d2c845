//! The learner: reward weights, hyper-parameters, the instruction buffer and the two updates.
//!
//! * **Instruction** `(s, a_f)`: the pair joins the buffer, a batch of `min(batch, |B|)` pairs is
//!   drawn without replacement, and `steps` gradient-descent steps with rate `alpha` are taken
//!   on the batch's mean negative log-likelihood `-(1/|b|) sum log pi(a_f|s; w)`, re-solving the
//!   MDP before each step.
//! * **Evaluation** `f` of the announced action `a` at `s`: one step
//!   `w <- w + alpha * clip(f / pi(a|s), -1, 1) * grad log pi(a|s; w)`; with an eligibility
//!   [`Trace`] (off by default) the same step also credits the episode's earlier steps
//!   ([`crate::trace`]), which the caller reports with [`Learner::took`].
//!
//! With several [`Teacher`]s told apart ([`Learner::set_teachers`]), each feedback also updates
//! its teacher's fit in the same way, from that teacher's feedback alone ([`crate::teachers`]).
//!
//! After every change of the weights the learner re-solves, so [`Learner::policy`] is always the
//! policy of [`Learner::weights`]. A failed call changes nothing (weights, buffer and random
//! stream are as before).

use crate::buffer::{Instruction, InstructionBuffer, LimitError, MAX_BATCH};
use crate::plan::{Bumps, Config, ConfigError, Kernel, PlanError, Planner, Portable};
use crate::plan::{GROUP, Group};
use crate::teachers::{Fits, MAX_TEACHERS, Teacher};
use crate::trace::{Recent, Trace};
use crate::world::{Action, Grid, NUM_FEATURES};
use core::fmt;
use rand_core::Rng;
use rand_xorshift::XorShiftRng;

/// Reward weights, one per feature: of a colour world, one per colour (see
/// [`crate::world::Colour`]); of a grid type of `F` features, `F` (those beyond the world's
/// feature count stay 0).
pub type Weights<const F: usize = NUM_FEATURES> = [f32; F];

/// The learner's hyper-parameters.
///
/// Invariants (checked by [`Hyper::new`]): a valid [`Config`], `alpha` finite and `>= 0`,
/// `1 <= batch <= MAX_BATCH`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hyper {
    plan: Config,
    alpha: f32,
    gradient_steps: u16,
    batch: u16,
}

impl Default for Hyper {
    /// [`Hyper::PAPER`].
    fn default() -> Self {
        Hyper::PAPER
    }
}

impl Hyper {
    /// The paper's values: `gamma 0.9`, `beta 10`, `H 50`, `alpha 0.001`, 100 steps per
    /// instruction, batches of 100.
    pub const PAPER: Hyper = Hyper {
        plan: Config::PAPER,
        alpha: 0.001,
        gradient_steps: 100,
        batch: 100,
    };

    /// Checks and builds hyper-parameters: the solver `plan`, learning rate `alpha`,
    /// gradient steps per instruction and instruction batch size.
    pub fn new(
        plan: Config,
        alpha: f32,
        gradient_steps: u16,
        batch: u16,
    ) -> Result<Self, HyperError> {
        if !(alpha.is_finite() && alpha >= 0.0) {
            return Err(HyperError::Alpha);
        }
        if batch == 0 || usize::from(batch) > MAX_BATCH {
            return Err(HyperError::Batch);
        }
        Ok(Hyper {
            plan,
            alpha,
            gradient_steps,
            batch,
        })
    }

    /// All zeros: not valid hyper-parameters (see [`Learner::zeroed`]).
    pub(crate) const ZEROED: Hyper = Hyper {
        plan: Config::ZEROED,
        alpha: 0.0,
        gradient_steps: 0,
        batch: 0,
    };

    /// The same hyper-parameters with another solver configuration.
    pub const fn with_plan(self, plan: Config) -> Self {
        Hyper { plan, ..self }
    }

    /// The solver configuration (gamma, beta, horizon).
    pub const fn plan(&self) -> &Config {
        &self.plan
    }

    /// The learning rate.
    pub const fn alpha(&self) -> f32 {
        self.alpha
    }

    /// Gradient steps per instruction update.
    pub const fn gradient_steps(&self) -> u16 {
        self.gradient_steps
    }

    /// Batch size per instruction.
    pub const fn batch(&self) -> u16 {
        self.batch
    }
}

/// A hyper-parameter out of range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HyperError {
    /// The solver configuration is invalid.
    Plan(ConfigError),
    /// `alpha` is not finite and non-negative.
    Alpha,
    /// The batch size is not in `1..=MAX_BATCH`.
    Batch,
}

impl From<ConfigError> for HyperError {
    fn from(e: ConfigError) -> Self {
        HyperError::Plan(e)
    }
}

impl fmt::Display for HyperError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HyperError::Plan(e) => e.fmt(f),
            HyperError::Alpha => f.write_str("alpha must be finite and non-negative"),
            HyperError::Batch => write!(f, "the batch size must be in 1..={MAX_BATCH}"),
        }
    }
}

impl core::error::Error for HyperError {}

/// Why a learner call failed. The learner is unchanged after every error.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LearnError {
    /// The state is not a cell of the learner's grid.
    StateOutOfRange,
    /// The evaluative score is infinite or NaN.
    NonFiniteScore,
    /// Weights given are infinite or NaN.
    NonFiniteWeights,
    /// The update would have made the weights non-finite or the values overflow.
    Diverged,
    /// The buffer limit is not in `1..=capacity`.
    BufferLimit,
    /// The feedback's teacher is not one the learner tells apart, or the number of teachers is
    /// not in `1..=MAX_TEACHERS`.
    NoSuchTeacher,
}

impl fmt::Display for LearnError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            LearnError::StateOutOfRange => "state out of range",
            LearnError::NonFiniteScore => "the score is not a finite number",
            LearnError::NonFiniteWeights => "a weight is not a finite number",
            LearnError::Diverged => "the update diverged (non-finite weights or values)",
            LearnError::BufferLimit => "the buffer limit must be between 1 and the capacity",
            LearnError::NoSuchTeacher => "no such teacher (see the number of teachers)",
        })
    }
}

impl core::error::Error for LearnError {}

impl From<LimitError> for LearnError {
    fn from(_: LimitError) -> Self {
        LearnError::BufferLimit
    }
}

impl From<PlanError> for LearnError {
    fn from(e: PlanError) -> Self {
        match e {
            PlanError::NonFiniteWeights => LearnError::NonFiniteWeights,
            PlanError::StateOutOfRange => LearnError::StateOutOfRange,
            PlanError::Overflow | PlanError::NotSolved | PlanError::NoGradients => {
                LearnError::Diverged
            }
        }
    }
}

/// Mean negative log-likelihood `-(1/n) sum log pi(a|s)` of `instructions` under the policy
/// last solved by `planner`, summed in the order given (0 if there are none). Pairs whose state
/// the planner does not know are skipped.
pub fn mean_nll<const N: usize>(
    planner: &Planner<f32, N>,
    instructions: impl Iterator<Item = crate::buffer::Instruction>,
) -> f32 {
    let mut sum = 0.0f32;
    let mut n = 0u32;
    for x in instructions {
        // `get`, not an index: a robot's session reports this, and the firmware must keep no
        // panic path (an action's index is always below 5).
        let lp = planner.log_pi(usize::from(x.state));
        if let Some(&lp) = lp.as_ref().ok().and_then(|lp| lp.get(x.action.index())) {
            sum -= lp;
            n += 1;
        }
    }
    if n == 0 { 0.0 } else { sum / n as f32 }
}

/// The robot's learner on a grid of up to `N` cells with an instruction buffer of capacity `B`,
/// drawing its batches from its own random stream `R`, solving with the planner kernel `K`
/// (every kernel gives the same bits; a host may pick one for its CPU), on worlds of up to `F`
/// features.
///
/// A gradient solve carries five features' tangents ([`crate::Group`]), so an update
/// on a world of `f` features solves `ceil(f / 5)` times per gradient step: a colour world's
/// once.
#[derive(Clone, Debug)]
pub struct Learner<
    const N: usize,
    const B: usize,
    R: Rng + Clone = XorShiftRng,
    K: Kernel = Portable,
    const F: usize = NUM_FEATURES,
> {
    kernel: K,
    grid: Grid<N, F>,
    hyper: Hyper,
    weights: Weights<F>,
    planner: Planner<f32, N>,
    buffer: InstructionBuffer<B>,
    rng: R,
    batch: [u16; MAX_BATCH],
    trace: Trace,
    recent: Recent,
    fits: Fits<R, F>,
}

impl<const N: usize, const B: usize, R: Rng + Clone, K: Kernel, const F: usize>
    Learner<N, B, R, K, F>
{
    /// A learner with all weights 0 on `grid`, its policy solved.
    pub fn new(grid: Grid<N, F>, hyper: Hyper, rng: R) -> Self {
        let fits = Fits::none(&rng);
        let mut learner = Learner {
            kernel: K::DEFAULT,
            grid,
            hyper,
            weights: [0.0; F],
            planner: Planner::new(),
            buffer: InstructionBuffer::new(),
            rng,
            batch: [0; MAX_BATCH],
            trace: Trace::OFF,
            recent: Recent::new(),
            fits,
        };
        // Zero weights cannot overflow; a failure would leave the planner unsolved, which the
        // accessors report as an error rather than a panic.
        let solved = learner.resolve();
        debug_assert!(solved.is_ok(), "zero weights overflowed: {solved:?}");
        learner
    }

    /// A learner with no world and zeroed hyper-parameters, all of whose bytes are zero when
    /// `rng` is: it breaks the invariants and exists only inside
    /// [`crate::session::StaticSession`] until that is booted ([`Learner::restore`]). `spare`
    /// fills the unused fit slots (all zero bytes too).
    pub(crate) const fn zeroed(rng: R, spare: [R; MAX_TEACHERS]) -> Self {
        Learner {
            kernel: K::DEFAULT,
            grid: Grid::zeroed(),
            hyper: Hyper::ZEROED,
            weights: [0.0; F],
            planner: Planner::new(),
            buffer: InstructionBuffer::new(),
            rng,
            batch: [0; MAX_BATCH],
            trace: Trace::OFF,
            recent: Recent::new(),
            fits: Fits::off(spare),
        }
    }

    fn resolve(&mut self) -> Result<(), PlanError> {
        self.planner
            .solve_by(self.kernel, &self.grid, &self.weights, self.hyper.plan())
    }

    /// The planner kernel the learner solves with.
    pub fn kernel(&self) -> K {
        self.kernel
    }

    /// Solves with `kernel` from now on (the results do not change: every kernel gives the
    /// same bits).
    pub fn set_kernel(&mut self, kernel: K) {
        self.kernel = kernel;
    }

    /// Forgets everything learned: weights 0, an empty buffer (its limit kept), and `rng` as
    /// the new random stream; the teachers' fits (their number kept) start over likewise.
    pub fn reset(&mut self, rng: R) {
        self.weights = [0.0; F];
        self.buffer.clear();
        // Cannot fail: the number of teachers is the one already checked.
        self.fits = Fits::new(self.fits.teachers(), &rng).unwrap_or_else(|_| {
            debug_assert!(false, "the number of teachers was checked when it was set");
            Fits::none(&rng)
        });
        self.rng = rng;
        let solved = self.resolve();
        debug_assert!(solved.is_ok(), "zero weights overflowed: {solved:?}");
    }

    /// How many teachers the learner tells apart (1 unless set).
    pub fn teachers(&self) -> usize {
        self.fits.teachers()
    }

    /// Tells `teachers` teachers apart from now on (`1..=MAX_TEACHERS`; 1 keeps no fits). A
    /// new number starts every fit at weights 0 with a copy of the learner's random stream as
    /// it is now; the same number changes nothing.
    pub fn set_teachers(&mut self, teachers: usize) -> Result<(), LearnError> {
        if teachers != self.fits.teachers() {
            self.fits = Fits::new(teachers, &self.rng).map_err(|_| LearnError::NoSuchTeacher)?;
        }
        Ok(())
    }

    /// The teachers' fits (none with one teacher).
    pub fn fits(&self) -> &Fits<R, F> {
        &self.fits
    }

    /// Replaces the teachers' fits (to restore a snapshot, after [`Learner::restore`]).
    pub fn set_fits(&mut self, fits: Fits<R, F>) -> Result<(), LearnError> {
        if !fits.all_finite() {
            return Err(LearnError::NonFiniteWeights);
        }
        self.fits = fits;
        Ok(())
    }

    fn check_teacher(&self, t: Teacher) -> Result<(), LearnError> {
        if t.index() < self.fits.teachers() {
            Ok(())
        } else {
            Err(LearnError::NoSuchTeacher)
        }
    }

    /// Runs `update` on teacher `t`'s fit in place of the joint weights and stream (nothing
    /// if fits are off). The planner is left solved for the fit: the joint update after it
    /// solves again before it reads the policy.
    fn on_fit(
        &mut self,
        t: Teacher,
        update: impl FnOnce(&mut Self) -> Result<(), LearnError>,
    ) -> Result<(), LearnError> {
        let Some((weights, rng)) = self.fits.get_mut(t) else {
            return Ok(());
        };
        core::mem::swap(&mut self.weights, weights);
        core::mem::swap(&mut self.rng, rng);
        let result = update(self);
        if let Some((weights, rng)) = self.fits.get_mut(t) {
            core::mem::swap(&mut self.weights, weights);
            core::mem::swap(&mut self.rng, rng);
        }
        result
    }

    /// Replaces the whole learning state at once (used to restore a snapshot): grid,
    /// hyper-parameters, weights, random stream, buffer limit and buffered instructions (oldest
    /// first; beyond the limit the oldest are dropped).
    ///
    /// Everything is checked before anything changes, so an error leaves the learner as it
    /// was. (The state is written in place: no second copy of the buffer is made.)
    pub fn restore<I>(
        &mut self,
        grid: Grid<N, F>,
        hyper: Hyper,
        weights: Weights<F>,
        rng: R,
        limit: usize,
        instructions: I,
    ) -> Result<(), LearnError>
    where
        I: Iterator<Item = crate::buffer::Instruction> + Clone,
    {
        if !weights.iter().all(|w| w.is_finite()) {
            return Err(LearnError::NonFiniteWeights);
        }
        if limit == 0 || limit > B {
            return Err(LearnError::BufferLimit);
        }
        if instructions
            .clone()
            .any(|x| usize::from(x.state) >= grid.len())
        {
            return Err(LearnError::StateOutOfRange);
        }
        self.replace_solved(grid, hyper, weights)?;
        self.rng = rng;
        self.buffer.clear();
        let set = self.buffer.set_limit(limit);
        debug_assert!(set.is_ok(), "the limit was checked above: {set:?}");
        for x in instructions {
            self.buffer.push(x);
        }
        Ok(())
    }

    /// The grid the learner plans on.
    pub fn grid(&self) -> &Grid<N, F> {
        &self.grid
    }

    /// Replaces the grid. Buffered instructions refer to the old cells, so the buffer is cleared.
    pub fn set_grid(&mut self, grid: Grid<N, F>) -> Result<(), LearnError> {
        self.replace_solved(grid, self.hyper, self.weights)?;
        self.buffer.clear();
        Ok(())
    }

    /// Replaces what the policy is solved from and re-solves; if that fails, the old values
    /// (and their policy) are put back.
    fn replace_solved(
        &mut self,
        grid: Grid<N, F>,
        hyper: Hyper,
        weights: Weights<F>,
    ) -> Result<(), LearnError> {
        let old = core::mem::replace(&mut self.grid, grid);
        let replaced = self.replace_params(hyper, weights);
        if replaced.is_err() {
            self.grid = old;
            let solved = self.resolve();
            debug_assert!(solved.is_ok(), "the old state solved before: {solved:?}");
        }
        replaced
    }

    /// [`Learner::replace_solved`] on the same grid: no copy of the grid is made (it would
    /// cost a microcontroller's stack a grid's bytes in every caller).
    fn replace_params(&mut self, hyper: Hyper, weights: Weights<F>) -> Result<(), LearnError> {
        let old = (self.hyper, self.weights);
        (self.hyper, self.weights) = (hyper, weights);
        if let Err(e) = self.resolve() {
            (self.hyper, self.weights) = old;
            let solved = self.resolve();
            debug_assert!(solved.is_ok(), "the old state solved before: {solved:?}");
            return Err(e.into());
        }
        Ok(())
    }

    /// The hyper-parameters.
    pub fn hyper(&self) -> &Hyper {
        &self.hyper
    }

    /// Replaces the hyper-parameters and re-solves.
    pub fn set_hyper(&mut self, hyper: Hyper) -> Result<(), LearnError> {
        self.replace_params(hyper, self.weights)
    }

    /// The reward weights.
    pub fn weights(&self) -> &Weights<F> {
        &self.weights
    }

    /// Replaces the weights and re-solves.
    pub fn set_weights(&mut self, weights: Weights<F>) -> Result<(), LearnError> {
        self.replace_params(self.hyper, weights)
    }

    /// The solved policy of the current weights.
    pub fn policy(&self) -> &Planner<f32, N> {
        &self.planner
    }

    /// The instruction buffer.
    pub fn buffer(&self) -> &InstructionBuffer<B> {
        &self.buffer
    }

    /// Sets how many instructions are kept (`1..=B`); the oldest beyond it are dropped.
    pub fn set_buffer_limit(&mut self, limit: usize) -> Result<(), LearnError> {
        Ok(self.buffer.set_limit(limit)?)
    }

    /// The learner's random stream (used only to sample instruction batches).
    pub fn rng(&self) -> &R {
        &self.rng
    }

    fn check_state(&self, s: usize) -> Result<u16, LearnError> {
        if s < self.grid.len() {
            u16::try_from(s).map_err(|_| LearnError::StateOutOfRange)
        } else {
            Err(LearnError::StateOutOfRange)
        }
    }

    /// The action the learner announces at `s`: the most probable under its policy among those
    /// that do not bump into the border, ties to the lowest index.
    pub fn act(&self, s: usize) -> Result<Action, LearnError> {
        self.check_state(s)?;
        Ok(self.planner.greedy(&self.grid, s, Bumps::Avoid)?)
    }

    /// Learns from the instruction "at `s`, do `a`" (see the module docs), given by the first
    /// teacher.
    pub fn instruct(&mut self, s: usize, a: Action) -> Result<(), LearnError> {
        self.instruct_by(Teacher::FIRST, s, a)
    }

    /// Learns from teacher `t`'s instruction "at `s`, do `a`": the joint weights, and `t`'s
    /// fit if fits are kept.
    pub fn instruct_by(&mut self, t: Teacher, s: usize, a: Action) -> Result<(), LearnError> {
        let state = self.check_state(s)?;
        self.check_teacher(t)?;
        let saved_rng = self.rng.clone();
        let saved_weights = self.weights;
        let evicted = self.buffer.push(Instruction {
            state,
            action: a,
            teacher: t,
        });
        let result = self.fit_then_joint(t, |l, only| l.descend(only));
        if result.is_err() {
            self.buffer.undo(evicted);
            self.rng = saved_rng;
            self.weights = saved_weights;
            let solved = self.resolve();
            debug_assert!(
                solved.is_ok(),
                "the saved weights solved before: {solved:?}"
            );
        }
        result
    }

    /// `update` on teacher `t`'s fit (given `Some(t)`; nothing if fits are off), then on the
    /// joint weights (given `None`); if either fails, the fit is put back as it was (the
    /// caller puts back the rest).
    fn fit_then_joint(
        &mut self,
        t: Teacher,
        update: impl Fn(&mut Self, Option<Teacher>) -> Result<(), LearnError>,
    ) -> Result<(), LearnError> {
        let saved = self.fits.get(t).map(|f| f.cloned());
        let result = self
            .on_fit(t, |l| update(l, Some(t)))
            .and_then(|()| update(self, None));
        if result.is_err()
            && let (Some((weights, rng)), Some(saved)) = (self.fits.get_mut(t), saved)
        {
            (*weights, *rng) = (saved.weights, saved.rng);
        }
        result
    }

    /// Gradient steps on the batch's log-likelihood: a batch from every teacher's instructions
    /// (`None`), or from one teacher's only (a fit's update).
    // Not inlined: the joint and the fit's update share one copy (flash and stack).
    #[inline(never)]
    fn descend(&mut self, only: Option<Teacher>) -> Result<(), LearnError> {
        let batch = usize::from(self.hyper.batch());
        let k = match only {
            None => self.buffer.sample(batch, &mut self.rng, &mut self.batch),
            Some(t) => self
                .buffer
                .sample_of(t, batch, &mut self.rng, &mut self.batch),
        };
        let scale = self.hyper.alpha() / k as f32;
        for _ in 0..self.hyper.gradient_steps() {
            let mut sum = [0.0f32; F];
            for group in Group::all(self.grid.features().count()) {
                self.planner.solve_with_gradients_of_by(
                    self.kernel,
                    &self.grid,
                    &self.weights,
                    self.hyper.plan(),
                    group,
                )?;
                let sum = sum.get_mut(group.first_feature()..).unwrap_or(&mut []);
                for &i in self.batch.iter().take(k) {
                    let Some(x) = self.buffer.get(usize::from(i)) else {
                        continue;
                    };
                    let g = self.planner.grad_log_pi(usize::from(x.state), x.action)?;
                    for (sk, gk) in sum.iter_mut().zip(g) {
                        *sk += gk;
                    }
                }
            }
            // Descent on -mean log pi is ascent on the mean log-likelihood.
            for (wk, sk) in self.weights.iter_mut().zip(sum) {
                *wk += scale * sk;
            }
            if !self.weights.iter().all(|w| w.is_finite()) {
                return Err(LearnError::Diverged);
            }
        }
        self.resolve()?;
        Ok(())
    }

    /// Learns from the score `f` the first teacher gave the announced action `a` at `s` (see
    /// the module docs). A score of 0 changes nothing.
    pub fn score(&mut self, s: usize, a: Action, f: f32) -> Result<(), LearnError> {
        self.score_by(Teacher::FIRST, s, a, f)
    }

    /// Learns from teacher `t`'s score `f` of the announced action `a` at `s`: the joint
    /// weights, and `t`'s fit if fits are kept.
    pub fn score_by(&mut self, t: Teacher, s: usize, a: Action, f: f32) -> Result<(), LearnError> {
        self.check_state(s)?;
        self.check_teacher(t)?;
        if !f.is_finite() {
            return Err(LearnError::NonFiniteScore);
        }
        if f == 0.0 {
            return Ok(());
        }
        let saved = self.weights;
        let result = self.fit_then_joint(t, |l, _| l.ascend(s, a, f));
        if result.is_err() {
            self.weights = saved;
            let solved = self.resolve();
            debug_assert!(
                solved.is_ok(),
                "the saved weights solved before: {solved:?}"
            );
        }
        result
    }

    // Not inlined: the joint and the fit's update share one copy (flash and stack).
    #[inline(never)]
    fn ascend(&mut self, s: usize, a: Action, f: f32) -> Result<(), LearnError> {
        // A colour world has one group, which updates the weights in place as it goes (and a
        // build without declared worlds has nothing else: the other branch is not compiled in).
        if self.grid.features().count() <= GROUP {
            self.ascend_group(None, Group::FIRST, s, a, f)?;
        } else {
            self.ascend_groups(s, a, f)?;
        }
        if !self.weights.iter().all(|w| w.is_finite()) {
            return Err(LearnError::Diverged);
        }
        self.resolve()?;
        Ok(())
    }

    /// Every group of a world of more than five features, each solved for the weights before
    /// the update.
    #[inline(never)]
    fn ascend_groups(&mut self, s: usize, a: Action, f: f32) -> Result<(), LearnError> {
        let before = self.weights;
        for group in Group::all(self.grid.features().count()) {
            self.ascend_group(Some(&before), group, s, a, f)?;
        }
        Ok(())
    }

    /// The evaluative update of `group`'s weights, solved for `before` (the current weights
    /// if `None`).
    #[inline(always)]
    fn ascend_group(
        &mut self,
        before: Option<&Weights<F>>,
        group: Group,
        s: usize,
        a: Action,
        f: f32,
    ) -> Result<(), LearnError> {
        let w = before.unwrap_or(&self.weights);
        self.planner.solve_with_gradients_of_by(
            self.kernel,
            &self.grid,
            w,
            self.hyper.plan(),
            group,
        )?;
        let p = self.planner.pi(s)?[a.index()];
        // p can underflow to 0; f / 0 is +-inf and clips to +-1 like any large ratio.
        let ratio = (f / p).clamp(-1.0, 1.0);
        let g = self.planner.grad_log_pi(s, a)?;
        let step = self.hyper.alpha() * ratio;
        let weights = self
            .weights
            .get_mut(group.first_feature()..)
            .unwrap_or(&mut []);
        for (wk, gk) in weights.iter_mut().zip(g) {
            *wk += step * gk;
        }
        if !self.trace.is_off() {
            self.credit_earlier(f, group)?;
        }
        Ok(())
    }

    /// The eligibility trace of evaluative updates ([`Trace::OFF`] unless set).
    pub fn trace(&self) -> Trace {
        self.trace
    }

    /// Sets the eligibility trace of evaluative updates; forgets the steps recorded so far.
    pub fn set_trace(&mut self, trace: Trace) {
        self.trace = trace;
        self.recent.clear();
    }

    /// Records that the agent took `a` at `s` (after any feedback on that step): the step a
    /// later score's trace reaches back to. Does nothing while the trace is off.
    pub fn took(&mut self, s: usize, a: Action) -> Result<(), LearnError> {
        let s = self.check_state(s)?;
        if !self.trace.is_off() {
            self.recent.push(s, a);
        }
        Ok(())
    }

    /// Forgets the recorded steps: a new episode's first score reaches back to nothing.
    pub fn begin_episode(&mut self) {
        self.recent.clear();
    }

    /// The trace's terms for the steps before the scored one, on the solve `ascend` made.
    // Not inlined: a robot without a trace would otherwise pay its frame on the stack of every
    // score.
    #[inline(never)]
    fn credit_earlier(&mut self, f: f32, group: Group) -> Result<(), LearnError> {
        let mut decay = 1.0f32;
        for (sk, ak) in self.recent.iter().take(self.trace.earlier()) {
            decay *= self.trace.lambda();
            if decay == 0.0 {
                break;
            }
            let p = self.planner.pi(sk)?[ak.index()];
            let ratio = (f / p).clamp(-1.0, 1.0);
            let g = self.planner.grad_log_pi(sk, ak)?;
            let step = self.hyper.alpha() * (decay * ratio);
            let weights = self
                .weights
                .get_mut(group.first_feature()..)
                .unwrap_or(&mut []);
            for (wk, gk) in weights.iter_mut().zip(g) {
                *wk += step * gk;
            }
        }
        Ok(())
    }

    /// Mean negative log-likelihood `-(1/|B|) sum log pi(a_f|s)` of all buffered instructions
    /// under the current policy (0 for an empty buffer); see [`mean_nll`].
    pub fn instruction_nll(&self) -> f32 {
        mean_nll(&self.planner, self.buffer.iter())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;

    type L = Learner<64, 128>;

    fn learner() -> L {
        L::new(
            Grid::builtin(1).unwrap(),
            Hyper::default(),
            XorShiftRng::seed_from_u64(3),
        )
    }

    /// A learner with a few instructions learnt, so that its weights are not all zero.
    fn taught() -> L {
        let mut l = learner();
        for (s, a) in [(18, Action::Right), (19, Action::Right), (9, Action::Down)] {
            l.instruct(s, a).unwrap();
        }
        l
    }

    /// What two teachers say on world 1: (teacher, state, feedback) with `Ok` an instruction
    /// and `Err` a score of the announced action.
    const TWO_TEACHERS: [(u8, usize, Result<Action, f32>); 8] = [
        (0, 18, Ok(Action::Right)),
        (1, 18, Err(-1.0)),
        (1, 19, Ok(Action::Down)),
        (0, 9, Err(2.0)),
        (0, 19, Ok(Action::Right)),
        (1, 28, Ok(Action::Right)),
        (1, 29, Err(1.0)),
        (0, 8, Ok(Action::Down)),
    ];

    #[test]
    #[cfg_attr(feature = "one-teacher", ignore = "several teachers")]
    fn a_fit_is_the_learner_its_teacher_alone_would_have_taught() {
        let mut joint = learner();
        joint.set_trace(Trace::new(0.5, 4).unwrap());
        joint.set_teachers(2).unwrap();
        let mut alone = [learner(), learner()];
        for a in &mut alone {
            a.set_trace(joint.trace());
        }
        let mut plain = learner();
        plain.set_trace(joint.trace());
        for (t, s, fb) in TWO_TEACHERS {
            let teacher = Teacher::new(t).unwrap();
            let announced = joint.act(s).unwrap();
            match fb {
                Ok(a) => {
                    joint.instruct_by(teacher, s, a).unwrap();
                    alone[usize::from(t)].instruct(s, a).unwrap();
                    plain.instruct(s, a).unwrap();
                }
                Err(f) => {
                    joint.score_by(teacher, s, announced, f).unwrap();
                    alone[usize::from(t)].score(s, announced, f).unwrap();
                    plain.score(s, announced, f).unwrap();
                }
            }
            for l in alone.iter_mut().chain([&mut joint, &mut plain]) {
                l.took(s, announced).unwrap();
            }
        }
        for (t, a) in alone.iter().enumerate() {
            let fit = joint.fits().get(Teacher::new(t as u8).unwrap()).unwrap();
            assert_eq!(
                fit.weights.map(f32::to_bits),
                a.weights().map(f32::to_bits),
                "teacher {t}"
            );
            assert_ne!(a.weights(), &[0.0; 5]);
        }
        // The joint weights are those of one learner told everything.
        assert_eq!(
            joint.weights().map(f32::to_bits),
            plain.weights().map(f32::to_bits)
        );
        assert_ne!(alone[0].weights(), alone[1].weights());
    }

    #[test]
    #[cfg_attr(feature = "one-teacher", ignore = "several teachers")]
    fn teachers_are_checked_and_a_failed_update_leaves_the_fits_alone() {
        let mut l = taught();
        let second = Teacher::new(1).unwrap();
        assert_eq!(
            l.instruct_by(second, 18, Action::Up),
            Err(LearnError::NoSuchTeacher)
        );
        assert_eq!(l.set_teachers(0), Err(LearnError::NoSuchTeacher));
        assert_eq!(l.set_teachers(5), Err(LearnError::NoSuchTeacher));
        l.set_teachers(3).unwrap();
        assert_eq!(l.teachers(), 3);
        l.instruct_by(second, 18, Action::Up).unwrap();
        let before = l.fits().clone();
        assert_eq!(l.set_teachers(3), Ok(()));
        assert_eq!(l.fits(), &before, "the same number keeps the fits");
        assert_eq!(
            l.score_by(second, 999, Action::Up, 1.0),
            Err(LearnError::StateOutOfRange)
        );
        assert_eq!(l.fits(), &before);
        l.reset(XorShiftRng::seed_from_u64(9));
        assert_eq!(l.teachers(), 3);
        assert!(l.fits().iter().all(|f| f.weights == [0.0; 5]));
        l.set_teachers(1).unwrap();
        assert!(!l.fits().is_on());
    }

    /// The earlier steps of an episode on world 1, most recent last.
    const STEPS: [(usize, Action); 4] = [
        (10, Action::Right),
        (11, Action::Right),
        (12, Action::Down),
        (22, Action::Right),
    ];

    fn scored_after_steps(trace: Trace, steps: &[(usize, Action)]) -> Weights {
        let mut l = taught();
        l.set_trace(trace);
        for &(s, a) in steps {
            l.took(s, a).unwrap();
        }
        l.score(23, Action::Down, -2.0).unwrap();
        *l.weights()
    }

    #[test]
    fn a_trace_that_reaches_nothing_is_the_plain_update_bit_for_bit() {
        let plain = scored_after_steps(Trace::OFF, &STEPS);
        let bits = |w: Weights| w.map(f32::to_bits);
        for trace in [Trace::new(0.0, 16).unwrap(), Trace::new(0.9, 1).unwrap()] {
            assert_eq!(bits(scored_after_steps(trace, &STEPS)), bits(plain));
        }
        // Nor does a trace at the start of an episode: nothing came before.
        let mut l = taught();
        l.set_trace(Trace::new(0.9, 8).unwrap());
        for &(s, a) in &STEPS {
            l.took(s, a).unwrap();
        }
        l.begin_episode();
        l.score(23, Action::Down, -2.0).unwrap();
        assert_eq!(bits(*l.weights()), bits(plain));
        // The plain update does not depend on the steps reported.
        assert_eq!(bits(scored_after_steps(Trace::OFF, &[])), bits(plain));
    }

    #[test]
    fn a_trace_credits_the_steps_before_with_decaying_weight() {
        // Three steps: the scored one and the last two before it, on one solve of the weights
        // before the update.
        let lambda = 0.5f32;
        let got = scored_after_steps(Trace::new(lambda, 3).unwrap(), &STEPS);
        let l = taught();
        let mut p: Planner<f32, 64> = Planner::new();
        p.solve_with_gradients(l.grid(), l.weights(), l.hyper().plan())
            .unwrap();
        let mut want = *l.weights();
        let f = -2.0f32;
        for (k, (s, a)) in [(23, Action::Down), STEPS[3], STEPS[2]]
            .into_iter()
            .enumerate()
        {
            let ratio = (f / p.pi(s).unwrap()[a.index()]).clamp(-1.0, 1.0);
            let g = p.grad_log_pi(s, a).unwrap();
            let decay = [1.0, lambda, lambda * lambda][k];
            let step = if k == 0 {
                l.hyper().alpha() * ratio
            } else {
                l.hyper().alpha() * (decay * ratio)
            };
            for (w, gk) in want.iter_mut().zip(g) {
                *w += step * gk;
            }
        }
        assert_eq!(got.map(f32::to_bits), want.map(f32::to_bits));
        assert_ne!(got, scored_after_steps(Trace::OFF, &STEPS));
        // A bad state is refused and recorded nowhere.
        let mut l = taught();
        assert_eq!(l.took(50, Action::Up), Err(LearnError::StateOutOfRange));
    }

    #[test]
    fn hyper_is_checked() {
        let c = Config::default();
        assert_eq!(Hyper::new(c, -1.0, 1, 1), Err(HyperError::Alpha));
        assert_eq!(Hyper::new(c, f32::NAN, 1, 1), Err(HyperError::Alpha));
        assert_eq!(Hyper::new(c, 0.1, 1, 0), Err(HyperError::Batch));
        assert_eq!(Hyper::new(c, 0.1, 1, 257), Err(HyperError::Batch));
        assert!(Hyper::new(c, 0.0, 0, 256).is_ok());
    }

    #[test]
    fn instruction_raises_its_likelihood() {
        let mut l = learner();
        let s = 15;
        let before = l.policy().pi(s).unwrap()[Action::Down.index()];
        l.instruct(s, Action::Down).unwrap();
        let after = l.policy().pi(s).unwrap()[Action::Down.index()];
        assert!(after > before, "{before} -> {after}");
        assert_eq!(l.buffer().len(), 1);
        assert!(l.instruction_nll() < -before.ln());
    }

    #[test]
    fn evaluation_moves_the_policy_with_the_sign_of_the_score() {
        let mut good = learner();
        let mut bad = learner();
        let s = 18;
        let p0 = good.policy().pi(s).unwrap()[Action::Right.index()];
        good.score(s, Action::Right, 2.0).unwrap();
        bad.score(s, Action::Right, -2.0).unwrap();
        assert!(good.policy().pi(s).unwrap()[1] > p0);
        assert!(bad.policy().pi(s).unwrap()[1] < p0);
        let w = *good.weights();
        good.score(s, Action::Right, 0.0).unwrap();
        assert_eq!(*good.weights(), w);
    }

    #[test]
    fn bad_input_changes_nothing() {
        let mut l = learner();
        l.instruct(3, Action::Left).unwrap();
        let w = *l.weights();
        let rng = l.rng().clone();
        assert_eq!(l.instruct(50, Action::Up), Err(LearnError::StateOutOfRange));
        assert_eq!(
            l.score(0, Action::Up, f32::NAN),
            Err(LearnError::NonFiniteScore)
        );
        assert_eq!(
            l.score(0, Action::Up, f32::INFINITY),
            Err(LearnError::NonFiniteScore)
        );
        assert_eq!(l.act(50), Err(LearnError::StateOutOfRange));
        assert_eq!(
            l.set_weights([0.0, f32::NAN, 0.0, 0.0, 0.0]),
            Err(LearnError::NonFiniteWeights)
        );
        assert_eq!(l.set_buffer_limit(0), Err(LearnError::BufferLimit));
        assert_eq!(*l.weights(), w);
        assert_eq!(l.rng(), &rng);
        assert_eq!(l.buffer().len(), 1);
        assert!(l.act(0).is_ok());
    }

    #[test]
    fn divergence_is_rolled_back() {
        let mut l = learner();
        assert_eq!(
            l.set_weights([3.0e38, 0.0, 0.0, 0.0, 0.0]),
            Err(LearnError::Diverged)
        );
        assert_eq!(*l.weights(), [0.0; 5]);
        l.instruct(3, Action::Left).unwrap();
        // A learning rate so large that the first step sends w_orange near f32::MAX, where the
        // values overflow.
        let hyper = Hyper::new(Config::default(), 1.0e38, 10, 100).unwrap();
        l.set_hyper(hyper).unwrap();
        let w = *l.weights();
        let rng = l.rng().clone();
        assert_eq!(l.instruct(8, Action::Left), Err(LearnError::Diverged));
        assert_eq!(*l.weights(), w);
        assert_eq!(l.rng(), &rng);
        assert_eq!(l.buffer().len(), 1);
        assert_eq!(l.score(8, Action::Left, 1.0), Err(LearnError::Diverged));
        assert_eq!(*l.weights(), w);
        assert!(l.act(5).is_ok());
    }

    #[test]
    fn greedy_avoids_the_border() {
        let l = learner();
        // Zero weights: all actions tie; at the top-left corner Up and Left bump.
        assert_eq!(l.act(0).unwrap(), Action::Right);
        assert_eq!(l.act(15).unwrap(), Action::Up);
    }
}
