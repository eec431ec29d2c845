//! The portable width: one cell at a time, the records one per cell (`Planner::cell`), the
//! firmware's loops. The compiler vectorises them as the target allows; the skeleton that calls
//! them is `skeleton.rs`, which also says how the iteration is computed.

use super::skeleton::{
    CELL_RECORD, EdgePass, Pass, RECORD_BUMPS, RECORD_ONEHOT, RECORD_REWARD, Start, Width,
    fill_record, put, win, win_mut,
};
use super::{PlanError, Portable, max};
use crate::real::Real;
use crate::world::NUM_ACTIONS;

impl Width for Portable {
    #[inline(always)]
    fn start<T: Real, const N: usize>(
        cell: &mut [[T; CELL_RECORD]; N],
        v0: &mut [T; N],
        start: Start<'_, T>,
    ) {
        let Start {
            kinds,
            rewards,
            gamma,
            cols,
            n,
        } = start;
        // One lane: `STEP` is 1.
        for ((s, &kind), record) in kinds.iter().enumerate().zip(cell.iter_mut()).take(n) {
            let (r, sources) = rewards.of(kind, 0);
            fill_record(record, s, sources, r, gamma, cols, n);
            put(v0, s, r);
        }
    }

    /// The feature planes whole from the records (beyond the `n` cells, from the records of
    /// earlier solves: 0 or 1, finite), so nothing needs clearing.
    #[inline(always)]
    fn start_tangents<T: Real, const N: usize>(
        half: &mut [[T; N]; 7],
        cell: &[[T; CELL_RECORD]; N],
        _n: usize,
        _reach: usize,
        _tail: usize,
    ) {
        let [_, t0, t1, t2, t3, t4, _] = half;
        for (k, t) in [t0, t1, t2, t3, t4].into_iter().enumerate() {
            for (t, record) in t.iter_mut().zip(cell.iter()) {
                *t = record.get(RECORD_ONEHOT + k).copied().unwrap_or(T::ZERO);
            }
        }
    }

    /// Every edge's exponentials, then the exact domain test only if a flag is not sure. The
    /// previous iteration's decision is not used: on the firmware the exponentials of a wide
    /// iteration are rare enough not to matter.
    #[inline(always)]
    fn edges<T: Real, const N: usize>(
        edges: EdgePass<'_, T, N>,
        _expect_wide: bool,
    ) -> Result<bool, PlanError> {
        let EdgePass {
            n,
            rows,
            cols,
            beta,
            v_prev,
            dh,
            dvert,
            eh,
            ev,
        } = edges;
        let (dh, dvert) = (dh.as_flattened_mut(), dvert.as_flattened_mut());
        let [eh_p, eh_m] = eh;
        let [ev_p, ev_m] = ev;
        let (eh_p, eh_m) = (eh_p.as_flattened_mut(), eh_m.as_flattened_mut());
        let (ev_p, ev_m) = (ev_p.as_flattened_mut(), ev_m.as_flattened_mut());
        // Every cell's five exponentials are built from the shared edge exponentials, two
        // pairs per cell instead of five calls. That needs every |beta * difference| within
        // the pair's domain; if one is not, this iteration takes the plain per-cell path.
        let x = win(v_prev, 0, n);
        let tail = n.saturating_sub(1);
        {
            let (d, a, b) = (win_mut(dh, 1, tail), win(x, 0, tail), win(x, 1, tail));
            if let (Some(a), Some(b)) = (a.get(..d.len()), b.get(..d.len())) {
                for ((d, a), b) in d.iter_mut().zip(a).zip(b) {
                    *d = *b - *a;
                }
            }
        }
        // The flat difference at a row's end pairs it with the next row's start: not an
        // edge. It is zeroed before the exponentials (their flags would make the exact
        // check run every time).
        for r in 1..rows {
            put(dh, r * cols, T::ZERO);
        }
        let flags_h = edge_exps(
            win(dh, 1, tail),
            win_mut(eh_p, 1, tail),
            win_mut(eh_m, 1, tail),
            beta,
        );
        let wide_h = flags_h >= T::EXP_PAIR_SURE && outside(win(dh, 1, tail), beta);
        // Vertical edges have no such gaps, so their differences are computed in the
        // same loop as their exponentials (a load instead of a store and a reload).
        let tail = n.saturating_sub(cols);
        let flags_v = edge_terms(
            win(x, 0, tail),
            win(x, cols, tail),
            win_mut(dvert, cols, tail),
            win_mut(ev_p, cols, tail),
            win_mut(ev_m, cols, tail),
            beta,
        );
        let wide_v = flags_v >= T::EXP_PAIR_SURE && outside(win(dvert, cols, tail), beta);
        Ok(wide_h || wide_v)
    }

    #[inline(always)]
    fn plain_policy<T: Real, const N: usize>(pass: &mut Pass<'_, T, N>) {
        let (n, cols) = (pass.n, pass.cols);
        let (dh, dvert) = (pass.dh.as_flattened(), pass.dvert.as_flattened());
        let edges = Edges {
            up: win(dvert, 0, n),
            right: win(dh, 1, n),
            down: win(dvert, cols, n),
            left: win(dh, 0, n),
        };
        policy_plain(pass.pi, &edges, pass.beta, n);
    }

    /// [`cell_pass`]; the plain policy is in `pi` already, so `STORE` only matters with `EXPS`.
    #[inline(always)]
    fn cells<T: Real, const N: usize, const EXPS: bool, const TANGENTS: bool, const STORE: bool>(
        pass: Pass<'_, T, N>,
    ) {
        if EXPS {
            per_cell::<T, N, true, TANGENTS, STORE>(pass);
        } else {
            per_cell::<T, N, false, TANGENTS, false>(pass);
        }
    }
}

// The kernels below first cut every slice to exactly the length of the first (with `get`, so
// failing gives `None`, not a panic); then the compiler can prove every index of their loops in
// range, drops the bounds checks (no panic path is left, also on thumbv7em) and vectorises
// them. The planner always passes slices of equal length; a mismatch would make a kernel do
// nothing rather than panic (a debug build asserts, so that tests catch it).

/// [`edge_terms`] for given differences `d`.
#[inline(always)]
fn edge_exps<T: Real>(d: &[T], plus: &mut [T], minus: &mut [T], beta: T) -> u32 {
    let n = d.len();
    debug_assert!(
        plus.len() >= n && minus.len() >= n,
        "edge slices of unequal length"
    );
    let (Some(plus), Some(minus)) = (plus.get_mut(..n), minus.get_mut(..n)) else {
        return u32::MAX;
    };
    let mut flags = 0u32;
    for i in 0..n {
        let (p, m, flag) = (beta * d[i]).exp_pair_flagged();
        flags |= flag;
        plus[i] = p;
        minus[i] = m;
    }
    flags
}

/// `d[i] = b[i] - a[i]` and `(plus[i], minus[i]) = (e^{beta d[i]}, e^{-beta d[i]})`. Returns the
/// or of the [`Real::exp_pair_flagged`] flags: below `EXP_PAIR_SURE` only if every argument was
/// in `[-EXP_PAIR_MAX, EXP_PAIR_MAX]`. Otherwise some exponentials may be unspecified (finite
/// or not, never a panic: [`Real::exp_pair`] only does arithmetic and bit operations), and the
/// caller must check the differences with [`outside`] before it uses them. Inside the domain
/// nothing is clamped, so not clamping changes no result the caller uses, and it saves two
/// compare-and-selects per edge on a scalar FPU.
#[inline(always)]
fn edge_terms<T: Real>(
    a: &[T],
    b: &[T],
    d: &mut [T],
    plus: &mut [T],
    minus: &mut [T],
    beta: T,
) -> u32 {
    let n = d.len();
    debug_assert!(
        a.len() >= n && b.len() >= n && plus.len() >= n && minus.len() >= n,
        "edge slices of unequal length"
    );
    let (Some(a), Some(b), Some(plus), Some(minus)) = (
        a.get(..n),
        b.get(..n),
        plus.get_mut(..n),
        minus.get_mut(..n),
    ) else {
        return u32::MAX;
    };
    let mut flags = 0u32;
    for i in 0..n {
        let di = b[i] - a[i];
        d[i] = di;
        let (p, m, flag) = (beta * di).exp_pair_flagged();
        // Or-ing the flags is a plain vectorisable reduction, and on the M4 two integer
        // operations per edge instead of a float comparison, a flag transfer and a conditional
        // add. They are sure for |beta d| <= 44 or so; only if one is not (wide differences,
        // rare with the paper's weights) is the exact test needed, and it decides as before.
        flags |= flag;
        plus[i] = p;
        minus[i] = m;
    }
    flags
}

/// Whether any `beta * d[i]` is outside `[-EXP_PAIR_MAX, EXP_PAIR_MAX]` or NaN.
#[inline(never)]
pub(super) fn outside<T: Real>(d: &[T], beta: T) -> bool {
    let limit = T::EXP_PAIR_MAX;
    d.iter().any(|&d| {
        let x = beta * d;
        !(x <= limit && x >= -limit)
    })
}

/// `e^x` for `x <= 0` from [`Real::exp_pair`], and exactly 0 below `-EXP_PAIR_MAX`: the plain
/// softmax's terms relative to its largest. Flushing them keeps every probability of the plain
/// path either 0 or at least `e^-EXP_PAIR_MAX / 5` (about `2^-95` in `f32`), so no probability,
/// tangent weight or product of one with a difference is subnormal (subnormal operands cost
/// about a hundred cycles each on x86, docs/performance.md); a term below `e^-64` changes no
/// sum it is added to in `f32`. The argument is clamped into the domain first, so that even
/// the discarded exponential is computed from normal numbers. NaN stays NaN.
#[inline(always)]
pub(super) fn flushed_exp<T: Real>(x: T) -> T {
    let low = -T::EXP_PAIR_MAX;
    let below = x < low;
    let (e, _) = (if below { low } else { x }).exp_pair();
    if below { T::ZERO } else { e }
}

/// Per-cell quantities of the four moves (Up, Right, Down, Left), each a slice of `n`.
pub(super) struct Edges<'a, T> {
    pub(super) up: &'a [T],
    pub(super) right: &'a [T],
    pub(super) down: &'a [T],
    pub(super) left: &'a [T],
}

impl<'a, T> Edges<'a, T> {
    /// The same four slices cut to exactly `n` (so that indices below `n` are provably in
    /// range), or `None` if one is shorter.
    #[inline(always)]
    fn exact(&self, n: usize) -> Option<Edges<'a, T>> {
        Some(Edges {
            up: self.up.get(..n)?,
            right: self.right.get(..n)?,
            down: self.down.get(..n)?,
            left: self.left.get(..n)?,
        })
    }
}

/// The five policy planes as slices of `n`, or `None` if `n > N`.
#[inline(always)]
fn planes_mut<T, const N: usize>(p: &mut [[T; N]; 5], n: usize) -> Option<[&mut [T]; 5]> {
    let [a, b, c, d, e] = p;
    Some([
        a.get_mut(..n)?,
        b.get_mut(..n)?,
        c.get_mut(..n)?,
        d.get_mut(..n)?,
        e.get_mut(..n)?,
    ])
}

/// `pi(.|s)` the plain way, a softmax of the five Q shifted by their maximum: used when some
/// neighbour differences are too wide for the edge exponentials.
pub(super) fn policy_plain<T: Real, const N: usize>(
    pi: &mut [[T; N]; 5],
    d: &Edges<'_, T>,
    beta: T,
    n: usize,
) {
    debug_assert!(n <= N, "{n} cells in planes of {N}");
    let Some([pu, pr, pd, pl, ps]) = planes_mut(pi, n) else {
        return;
    };
    let Some(d) = d.exact(n) else {
        debug_assert!(false, "edge slices shorter than {n}");
        return;
    };
    for i in 0..n {
        // Q_a - V(s): the up and left entries are stored as the neighbour's edge, negated.
        let q = [-d.up[i], d.right[i], d.down[i], -d.left[i], T::ZERO];
        [pu[i], pr[i], pd[i], pl[i], ps[i]] = softmax(beta, &q);
    }
}

/// The tangent weights of one cell: `gamma w_a` of the four moves (0 where the move bumps) and
/// of staying (Stay and the moves that bump).
struct Weights<T> {
    up: T,
    right: T,
    down: T,
    left: T,
    stay: T,
}

/// `P` consecutive planes of a padded tangent half (see `Planner::tangent`) seen from the
/// cells: `c[k N + i]` is the `k`-th plane's tangent at cell `i`, and `up`, `right`, `down`,
/// `left` the same shifted by `-cols`, `+1`, `+cols`, `-1`. Each view is exactly `P N` long.
struct Views<'a, T> {
    c: &'a [T],
    up: &'a [T],
    right: &'a [T],
    down: &'a [T],
    left: &'a [T],
}

impl<'a, T> Views<'a, T> {
    /// The views of the `P` planes that start at `t[N]` (`t` is flattened slots with one slot
    /// of padding before and after them), or `None` if `cols > N` or `t` is too short.
    #[inline(always)]
    fn new<const N: usize, const P: usize>(t: &'a [T], cols: usize) -> Option<Self> {
        let len = P * N;
        let cut = |start: usize| t.get(start..start.checked_add(len)?);
        Some(Views {
            c: cut(N)?,
            up: cut(N.checked_sub(cols)?)?,
            right: cut(N + 1)?,
            down: cut(N.checked_add(cols)?)?,
            left: cut(N.checked_sub(1)?)?,
        })
    }
}

/// `e + gamma sum_a w_a x(next(s, a))` for cell `j` (the flat index `k N + i`) of one tangent
/// plane `x`, the direct form: five products, no differences. A bumped move has weight 0 (its
/// weight is in `stay`), so the neighbour read across the border does not count.
#[inline(always)]
fn tangent_cell<T: Real>(x: &Views<'_, T>, j: usize, e: T, w: &Weights<T>) -> T {
    let own = w.stay * x.c[j];
    let moves = (w.up * x.up[j] + w.right * x.right[j]) + (w.down * x.down[j] + w.left * x.left[j]);
    e + (own + moves)
}

/// One cell-outer pass over all cells: the policy (from the edge exponentials with `EXPS`,
/// else read from `pi`, which [`Portable::plain_policy`] filled), stored with `STORE`;
/// `V_h(s) = R(s) + gamma (V(s) + sum_a pi_a d_a)` with `d_a = V(next(s,a)) - V(s)`
/// (Stay's `d` is 0: the same as `R + gamma sum_a pi_a Q_a` since `pi` sums to 1, with the
/// rounding of the small differences rather than of the values); and with `TANGENTS` the
/// weights `gamma w_a`, `w_a = pi_a (1 + beta (d_a - dbar))`, and all five tangent planes
/// (see [`tangent_cell`]), so each weight is computed once and used for five planes.
#[inline(always)]
fn per_cell<T: Real, const N: usize, const EXPS: bool, const TANGENTS: bool, const STORE: bool>(
    pass: Pass<'_, T, N>,
) {
    // Features 3 and 4 are read and written through references of their own (slots 3..7
    // and 4..7): on the Cortex-M4 a load or store reaches at most 1020 bytes from its base
    // register, and from one base for all five planes (a plane is `4 N` bytes, 256 for
    // `N = 64`) the last two cost an extra address addition per access, about 11 per cell.
    // As separate arguments they get base registers of their own.
    let Pass {
        n,
        cols,
        gamma,
        beta,
        pi,
        eh,
        ev,
        dh,
        dvert,
        v_prev,
        v_next,
        cell,
        t_prev,
        t_next,
    } = pass;
    let Some((out_lo, rest)) = t_next.split_first_chunk_mut::<4>() else {
        debug_assert!(false, "a tangent half has 7 slots");
        return;
    };
    let (Some(out_hi), Some(hi)) = (rest.first_chunk_mut::<3>(), t_prev.last_chunk::<4>()) else {
        debug_assert!(false, "a tangent half has 7 slots");
        return;
    };
    cell_pass::<T, N, EXPS, TANGENTS, STORE>(
        n, cols, gamma, beta, pi, eh, ev, dh, dvert, v_prev, v_next, cell, t_prev, hi, out_lo,
        out_hi,
    );
}

/// The body of [`per_cell`], a function of its own so that every array is a separate
/// reference argument: the compiler then knows that the outputs overlap no input (the `&mut`
/// arguments), which it needs to vectorise the loop without run-time overlap checks.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn cell_pass<T: Real, const N: usize, const EXPS: bool, const TANGENTS: bool, const STORE: bool>(
    n: usize,
    cols: usize,
    gamma: T,
    beta: T,
    pi: &mut [[T; N]; NUM_ACTIONS],
    eh: &[[[T; N]; 2]; 2],
    ev: &[[[T; N]; 2]; 2],
    dh: &[[T; N]; 2],
    dvert: &[[T; N]; 2],
    v_prev: &[T; N],
    v_next: &mut [T; N],
    cell: &[[T; CELL_RECORD]; N],
    t_prev: &[[T; N]; 7],
    t_prev_hi: &[[T; N]; 4],
    t_next_lo: &mut [[T; N]; 4],
    t_next_hi: &mut [[T; N]; 3],
) {
    debug_assert!(
        n <= N && cols <= N,
        "{n} cells, rows of {cols}, planes of {N}"
    );
    if n > N || cols > N {
        return;
    }
    let [eh_p, eh_m] = eh;
    let [ev_p, ev_m] = ev;
    let (eh_p, eh_m) = (eh_p.as_flattened(), eh_m.as_flattened());
    let (ev_p, ev_m) = (ev_p.as_flattened(), ev_m.as_flattened());
    let (dh, dvert) = (dh.as_flattened(), dvert.as_flattened());
    let d = Edges {
        up: win(dvert, 0, n),
        right: win(dh, 1, n),
        down: win(dvert, cols, n),
        left: win(dh, 0, n),
    };
    debug_assert!(
        d.up.len() == n && d.right.len() == n && d.down.len() == n && d.left.len() == n,
        "edge slices shorter than {n}"
    );
    // Restating the lengths right before the loop lets the compiler prove the indices in
    // range on every target (no panic path).
    if !(d.up.len() == n && d.right.len() == n && d.down.len() == n && d.left.len() == n) {
        return;
    }
    // Features 0-2 (slots 1-3) and 3-4 (slots 4-5, from slot 3 on).
    let (Some(x), Some(y)) = (
        Views::new::<N, 3>(t_prev.as_flattened(), cols),
        Views::new::<N, 2>(t_prev_hi.as_flattened(), cols),
    ) else {
        debug_assert!(false, "tangent views out of range");
        return;
    };
    let (Some(out), Some(out_hi)) = (
        t_next_lo.as_flattened_mut().get_mut(N..4 * N),
        t_next_hi.as_flattened_mut().get_mut(..2 * N),
    ) else {
        debug_assert!(false, "tangent planes out of range");
        return;
    };
    for i in 0..n {
        let (p_u, p_r, p_d, p_l, p_s) = if EXPS {
            let (ru, rr, rd, rl) = (ev_m[i], eh_p[i + 1], ev_p[i + cols], eh_m[i]);
            // The sum is >= 1 (the Stay term) and finite (each term <= e^EXP_PAIR_MAX).
            let inv = T::ONE / (((ru + rr) + (rd + rl)) + T::ONE);
            (ru * inv, rr * inv, rd * inv, rl * inv, inv)
        } else {
            (pi[0][i], pi[1][i], pi[2][i], pi[3][i], pi[4][i])
        };
        if EXPS && STORE {
            pi[0][i] = p_u;
            pi[1][i] = p_r;
            pi[2][i] = p_d;
            pi[3][i] = p_l;
            pi[4][i] = p_s;
        }
        // Q_a - V(s) is -d.up, d.right, d.down, -d.left (the up and left entries are stored as
        // the neighbour's edge). The negations are folded into the formulas below (`x - p (-y)`
        // as `x + p y`, `1 + b (-y - m)` as `1 - b (y + m)`): IEEE rounding is symmetric, so
        // the bits are those of the negated form, without two negations per cell.
        let (eu, dr, dd, el) = (d.up[i], d.right[i], d.down[i], d.left[i]);
        let dbar = (p_r * dr - p_u * eu) + (p_d * dd - p_l * el);
        let c = &cell[i];
        v_next[i] = c[RECORD_REWARD] + gamma * (v_prev[i] + dbar);
        if TANGENTS {
            let u = p_u * (T::ONE - beta * (eu + dbar));
            let rt = p_r * (T::ONE + beta * (dr - dbar));
            let dn = p_d * (T::ONE + beta * (dd - dbar));
            let l = p_l * (T::ONE - beta * (el + dbar));
            let st = p_s * (T::ONE - beta * dbar);
            // u * gamma, or u * 0 where the move bumps (which leaves the agent where it is).
            let (wu, wr, wd, wl) = (u * c[0], rt * c[1], dn * c[2], l * c[3]);
            // Stay's weight plus those of the moves that bump. A bumping move's edge is a
            // border edge (difference 0, exponential 1), so its weight is exactly Stay's, `st`,
            // and the sum is `st gamma (1 + bumps)`: one product instead of eleven operations.
            // (`gamma (1 + bumps)` is rounded once per cell in the record, so where two moves
            // bump, in the corners, the low bits differ from adding `gamma st` three times.)
            let w = Weights {
                up: wu,
                right: wr,
                down: wd,
                left: wl,
                stay: st * c[RECORD_BUMPS],
            };
            for k in 0..3 {
                let j = k * N + i;
                out[j] = tangent_cell(&x, j, c[RECORD_ONEHOT + k], &w);
            }
            for k in 0..2 {
                let j = k * N + i;
                out_hi[j] = tangent_cell(&y, j, c[RECORD_ONEHOT + 3 + k], &w);
            }
        }
    }
}

/// `softmax(beta * q)`, shifted by the maximum so no term overflows, with the terms below
/// `e^-EXP_PAIR_MAX` exactly 0 (see [`flushed_exp`]).
#[inline(always)]
pub(super) fn softmax<T: Real>(beta: T, q: &[T; NUM_ACTIONS]) -> [T; NUM_ACTIONS] {
    let m = max(q);
    let mut e = [T::ZERO; NUM_ACTIONS];
    let mut z = T::ZERO;
    for (ea, &qa) in e.iter_mut().zip(q) {
        *ea = flushed_exp(beta * (qa - m));
        z += *ea;
    }
    // z >= 1: the maximum contributes exp(0).
    let inv = T::ONE / z;
    for ea in e.iter_mut() {
        *ea *= inv;
    }
    e
}
