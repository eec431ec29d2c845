//! The block width: the passes of `kernel.rs` for a vector unit of `L` lanes, the same
//! operations on the same values, `L` consecutive cells (or edges) at a time. The skeleton that
//! calls them (records, ghost edges, the iterations, the overflow check) is `skeleton.rs`,
//! shared with the portable width.
//!
//! # Why the bits are the portable kernel's
//!
//! Every pass is element-wise: cell `s` (or edge `s`) gets exactly the sequence of IEEE
//! operations the portable kernel applies to it, in the same order, with the same constants and
//! the same [`Real::exp_pair_flagged`]; a lane never sees another lane's value. Rust never
//! fuses `a * b + c` into a fused multiply-add and never reassociates, whatever the target
//! features, so a block of `L` lanes compiled for SSE2, AVX2 or AVX-512 rounds each lane as the
//! scalar code does. The only operations across lanes are the or of the exponentials' domain
//! flags and the exact domain test (integer and boolean, so the order does not matter), which
//! decide which iterations take the plain softmax, exactly as in the portable kernel.
//!
//! # Layout
//!
//! The planes (`v`, the tangents, `pi`, the edge terms) are the portable kernel's, so every
//! query reads the same places. The per-cell records are stored as eleven planes of `N`
//! (field `f` of cell `s` at `f N + s`) instead of one record per cell, so that a block of
//! cells reads each field with one vector load; a solve writes them before it reads them.
//!
//! A pass over `len` elements takes blocks at `0, L, 2L, ...`; if `len` is not a multiple of
//! `L`, its last block starts at `len - L` and overlaps the one before (every pass writes
//! other arrays than it reads, so the overlap stores the same bits twice). A pass over fewer
//! than `L` elements runs one lane at a time, with the same code.

use super::GROUP;
use super::PlanError;
use super::skeleton::{
    CELL_RECORD, EdgePass, Pass, RECORD_BUMPS, RECORD_ONEHOT, RECORD_REWARD, Start, Width, clear,
    fill_record, put, win,
};
use crate::real::Real;
use crate::world::NUM_ACTIONS;
use core::ops::{Add, Div, Mul, Sub};

/// `L` consecutive values, one per lane. Arithmetic is lane by lane.
#[derive(Clone, Copy)]
struct V<T, const L: usize>([T; L]);

impl<T: Real, const L: usize> V<T, L> {
    #[inline(always)]
    fn splat(x: T) -> Self {
        V([x; L])
    }

    /// `s[i..i + L]`. The passes only ask for blocks inside their slices (the compiler then
    /// drops the check); a block outside would read as zeros rather than panic.
    #[inline(always)]
    fn load(s: &[T], i: usize) -> Self {
        debug_assert!(
            i.checked_add(L).is_some_and(|end| end <= s.len()),
            "block {i} of {}",
            s.len()
        );
        match s.get(i..).and_then(|s| s.first_chunk::<L>()) {
            Some(x) => V(*x),
            None => V([T::ZERO; L]),
        }
    }

    /// `-self`, lane by lane.
    #[inline(always)]
    fn neg(self) -> Self {
        let mut out = self.0;
        for x in out.iter_mut() {
            *x = -*x;
        }
        V(out)
    }

    /// `other` where it is greater, else `self` (the portable kernel's `max`, lane by lane).
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        let mut out = self.0;
        for (x, y) in out.iter_mut().zip(other.0) {
            *x = if y > *x { y } else { *x };
        }
        V(out)
    }

    /// The portable kernel's `flushed_exp`, lane by lane: clamp, exponential, flush as three
    /// loops of their own (as one, the compiler left it scalar for AVX2), each a select (as
    /// a conditional store, it became a branch per lane).
    #[inline(always)]
    fn flushed_exp(self) -> Self {
        let low = -T::EXP_PAIR_MAX;
        let mut clamped = self.0;
        for x in clamped.iter_mut() {
            *x = if *x < low { low } else { *x };
        }
        let mut out = [T::ZERO; L];
        for (o, x) in out.iter_mut().zip(clamped) {
            *o = x.exp_pair().0;
        }
        for (o, x) in out.iter_mut().zip(self.0) {
            *o = if x < low { T::ZERO } else { *o };
        }
        V(out)
    }

    /// Writes `s[i..i + L]` (nothing if that is out of range, which the passes never ask for).
    #[inline(always)]
    fn store(self, s: &mut [T], i: usize) {
        debug_assert!(
            i.checked_add(L).is_some_and(|end| end <= s.len()),
            "block {i} of {}",
            s.len()
        );
        if let Some(x) = s.get_mut(i..).and_then(|s| s.first_chunk_mut::<L>()) {
            *x = self.0;
        }
    }

    /// [`Real::exp_pair_flagged`] of every lane, with the lanes' flags or-ed into `flags`.
    #[inline(always)]
    fn exp_pair_flagged(self, flags: &mut [u32; L]) -> (Self, Self) {
        let mut plus = [T::ZERO; L];
        let mut minus = [T::ZERO; L];
        for l in 0..L {
            let (p, m, f) = self.0[l].exp_pair_flagged();
            plus[l] = p;
            minus[l] = m;
            flags[l] |= f;
        }
        (V(plus), V(minus))
    }
}

macro_rules! lanewise {
    ($trait:ident, $method:ident, $op_assign:tt) => {
        impl<T: Real, const L: usize> $trait for V<T, L> {
            type Output = Self;
            #[inline(always)]
            fn $method(self, other: Self) -> Self {
                let mut out = self.0;
                for (o, b) in out.iter_mut().zip(other.0) {
                    *o $op_assign b;
                }
                V(out)
            }
        }
    };
}

lanewise!(Add, add, +=);
lanewise!(Sub, sub, -=);
lanewise!(Mul, mul, *=);

impl<T: Real, const L: usize> Div for V<T, L> {
    type Output = Self;
    #[inline(always)]
    // `Real` has no `DivAssign`.
    #[allow(clippy::assign_op_pattern)]
    fn div(self, other: Self) -> Self {
        let mut out = self.0;
        for (o, b) in out.iter_mut().zip(other.0) {
            *o = *o / b;
        }
        V(out)
    }
}

/// Runs `$body` with `$i` the start of each block of `$l` that covers `0..$len`: `0, L, 2L,
/// ...`, the last one at `len - L` (overlapping the one before unless `L` divides `len`).
/// Nothing if `len < L`. `$room` is the length of the shortest slice the body reads or writes
/// at `i..i + L`: a block beyond it is skipped (none is, the passes have `len <= room`), and
/// that test, in sight of every load and store of the block, lets the compiler drop their own.
///
/// A macro rather than a function taking a closure: the closure would be a function of its
/// own, which the compiler may leave out of line, and then it would be compiled without the
/// target features of the function the kernel is inlined into.
macro_rules! for_blocks {
    ($l:expr, $len:expr, $room:expr, |$i:ident| $body:block) => {{
        let (len, room): (usize, usize) = ($len, $room);
        if $l != 0 && len >= $l {
            let last = len - $l;
            let mut next = 0;
            while next < len {
                let $i = next.min(last);
                if $i + $l <= room $body
                next += $l;
            }
        }
    }};
}

/// The or of the lanes' flags.
#[inline(always)]
fn or<const L: usize>(flags: [u32; L]) -> u32 {
    let mut all = 0;
    for f in flags {
        all |= f;
    }
    all
}

/// The length of the shortest of `slices`.
#[inline(always)]
fn room<const K: usize>(slices: [usize; K]) -> usize {
    slices.into_iter().min().unwrap_or(0)
}

/// `N` consecutive values of `flat` from `start` (a plane, or a plane shifted by a few cells).
/// Every view a pass reads has the same compile-time length, so one comparison per block
/// covers all of its loads, and the compiler can drop even that.
#[inline(always)]
fn view<T, const N: usize>(flat: &[T], start: usize) -> Option<&[T; N]> {
    flat.get(start..)?.first_chunk::<N>()
}

/// `d[i] = b[i] - a[i]` for `i < len`.
#[inline(always)]
fn differences<T: Real, const L: usize>(a: &[T], b: &[T], d: &mut [T], len: usize) {
    let room = room([a.len(), b.len(), d.len()]);
    for_blocks!(L, len, room, |i| {
        (V::<T, L>::load(b, i) - V::load(a, i)).store(d, i)
    });
}

/// The portable kernel's `edge_exps`: `(plus[i], minus[i]) = (e^{beta d[i]}, e^{-beta d[i]})`
/// for `i < len`, returning the or of the domain flags.
#[inline(always)]
fn edge_exps<T: Real, const L: usize>(
    d: &[T],
    plus: &mut [T],
    minus: &mut [T],
    len: usize,
    beta: T,
) -> u32 {
    let mut flags = [0u32; L];
    let beta = V::<T, L>::splat(beta);
    let room = room([d.len(), plus.len(), minus.len()]);
    for_blocks!(L, len, room, |i| {
        let (p, m) = (beta * V::load(d, i)).exp_pair_flagged(&mut flags);
        p.store(plus, i);
        m.store(minus, i);
    });
    or(flags)
}

/// The portable kernel's `edge_terms`: `d[i] = b[i] - a[i]` and its exponentials, `i < len`.
#[inline(always)]
fn edge_terms<T: Real, const L: usize>(
    a: &[T],
    b: &[T],
    d: &mut [T],
    plus: &mut [T],
    minus: &mut [T],
    len: usize,
    beta: T,
) -> u32 {
    let mut flags = [0u32; L];
    let beta = V::<T, L>::splat(beta);
    let room = room([a.len(), b.len(), d.len(), plus.len(), minus.len()]);
    for_blocks!(L, len, room, |i| {
        let di = V::<T, L>::load(b, i) - V::load(a, i);
        di.store(d, i);
        let (p, m) = (beta * di).exp_pair_flagged(&mut flags);
        p.store(plus, i);
        m.store(minus, i);
    });
    or(flags)
}

/// The portable kernel's `softmax(beta, q)`, lane by lane.
#[inline(always)]
fn softmax<T: Real, const L: usize>(
    beta: V<T, L>,
    q: [V<T, L>; NUM_ACTIONS],
) -> [V<T, L>; NUM_ACTIONS] {
    let [q0, q1, q2, q3, q4] = q;
    let m = q0.max(q1).max(q2).max(q3).max(q4);
    let mut e = q;
    let mut z = V::splat(T::ZERO);
    for ea in e.iter_mut() {
        *ea = (beta * (*ea - m)).flushed_exp();
        z = z + *ea;
    }
    let inv = V::splat(T::ONE) / z;
    for ea in e.iter_mut() {
        *ea = *ea * inv;
    }
    e
}

/// Whether some `beta * d[i]`, `i < len`, is outside `[-EXP_PAIR_MAX, EXP_PAIR_MAX]` or NaN
/// (the portable kernel's `outside`).
#[inline(always)]
fn outside<T: Real, const L: usize>(d: &[T], len: usize, beta: T) -> bool {
    let limit = T::EXP_PAIR_MAX;
    let mut any = [false; L];
    for_blocks!(L, len, d.len(), |i| {
        let x = V::<T, L>::splat(beta) * V::load(d, i);
        for (a, x) in any.iter_mut().zip(x.0) {
            *a |= !(x <= limit && x >= -limit);
        }
    });
    any.contains(&true)
}

/// Runs `$f::<L>` if there are at least `L` elements, else `$f::<1>` (the same operations,
/// one lane at a time).
macro_rules! wide_or_one {
    ($len:expr, $f:ident :: <$t:ty, L> ($($arg:expr),* $(,)?)) => {
        if $len >= L {
            $f::<$t, L>($($arg),*)
        } else {
            $f::<$t, 1>($($arg),*)
        }
    };
}

/// The block width: blocks of `L` elements, `S` lanes per cell (`S = 1`: one solve, what
/// [`super::Lanes`] runs; `S > 1`: a batch of `S` weight vectors, `batch.rs`). Lane `l` of cell
/// `s` is element `s S + l`, so a cell's right neighbour is `S` elements on and the one below
/// `S cols`; every pass is element-wise, so a lane's operations are those of its single solve.
#[derive(Clone, Copy, Debug)]
pub(super) struct Blocks<const L: usize, const S: usize>;

impl<const L: usize, const S: usize> Width for Blocks<L, S> {
    const STEP: usize = S;

    /// The records as planes: field `f` of element `e` at `f N + e`.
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
        let planes = cell.as_flattened_mut();
        for (s, &kind) in kinds.iter().enumerate().take(n) {
            for lane in 0..S {
                // Lanes beyond the batch's weights solve rewards 0 (finite, never wide).
                let (r, sources) = rewards.of(kind, lane);
                let mut record = [T::ZERO; CELL_RECORD];
                fill_record(&mut record, s, sources, r, gamma, cols, n);
                let e = s * S + lane;
                for (f, x) in record.into_iter().enumerate() {
                    put(planes, f * N + e, x);
                }
                put(v0, e, r);
            }
        }
    }

    /// The cells from the record planes, the rest cleared (what is read there only ever meets
    /// a zero weight; the values are finite either way, and a tangent `e + (own + moves)` with
    /// `e` 0 or 1 comes out the same for any finite value there, down to the sign of a zero).
    #[inline(always)]
    fn start_tangents<T: Real, const N: usize>(
        half: &mut [[T; N]; 7],
        cell: &[[T; CELL_RECORD]; N],
        n: usize,
        reach: usize,
        tail: usize,
    ) {
        let planes = cell.as_flattened();
        let [_, t0, t1, t2, t3, t4, _] = half;
        for (k, t) in [t0, t1, t2, t3, t4].into_iter().enumerate() {
            clear(t, n, reach);
            clear(t, tail, N);
            let e = win(planes, (RECORD_ONEHOT + k) * N, n);
            for (t, e) in t.iter_mut().zip(e) {
                *t = *e;
            }
        }
    }

    /// If the last iteration was wide, this one probably is too: then its edge exponentials
    /// are not computed unless the exact test says they are needed. That only skips work
    /// whose results would not be used (an edge outside the domain always has a flag that is
    /// not sure, so where the flags are skipped the exact test alone decides the same).
    #[inline(always)]
    fn edges<T: Real, const N: usize>(
        edges: EdgePass<'_, T, N>,
        expect_wide: bool,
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
        // Edges of the cells: the loads stay below `n` (horizontal: `n - S` from index `S`,
        // vertical: `n - cols` from index `cols`), so every view is in range.
        let x: &[T] = v_prev;
        let (tail_h, tail_v) = (n.saturating_sub(S), n.saturating_sub(cols));
        debug_assert!(cols <= N, "rows of {cols} in planes of {N}");
        let (Some(x1), Some(xc), Some(d1), Some(dc)) = (
            x.get(S..),
            x.get(cols..),
            dh.get_mut(S..),
            dvert.get_mut(cols..),
        ) else {
            return Err(PlanError::NotSolved);
        };
        wide_or_one!(tail_h, differences::<T, L>(x, x1, d1, tail_h));
        // The flat difference at a row's end pairs it with the next row's start: not an edge.
        for r in 1..rows {
            for lane in 0..S {
                put(dh, r * cols + lane, T::ZERO);
            }
        }
        let (Some(d1), Some(p1), Some(m1), Some(pc), Some(mc)) = (
            dh.get(S..),
            eh_p.get_mut(S..),
            eh_m.get_mut(S..),
            ev_p.get_mut(cols..),
            ev_m.get_mut(cols..),
        ) else {
            debug_assert!(false, "edge planes shorter than a row");
            return Err(PlanError::NotSolved);
        };
        if expect_wide {
            wide_or_one!(tail_v, differences::<T, L>(x, xc, dc, tail_v));
            let dc: &[T] = dc;
            let wide = wide_or_one!(tail_h, outside::<T, L>(d1, tail_h, beta))
                || wide_or_one!(tail_v, outside::<T, L>(dc, tail_v, beta));
            if !wide {
                wide_or_one!(tail_h, edge_exps::<T, L>(d1, p1, m1, tail_h, beta));
                wide_or_one!(tail_v, edge_exps::<T, L>(dc, pc, mc, tail_v, beta));
            }
            Ok(wide)
        } else {
            let flags_h = wide_or_one!(tail_h, edge_exps::<T, L>(d1, p1, m1, tail_h, beta));
            let flags_v = wide_or_one!(tail_v, edge_terms::<T, L>(x, xc, dc, pc, mc, tail_v, beta));
            let dc: &[T] = dc;
            Ok((flags_h >= T::EXP_PAIR_SURE
                && wide_or_one!(tail_h, outside::<T, L>(d1, tail_h, beta)))
                || (flags_v >= T::EXP_PAIR_SURE
                    && wide_or_one!(tail_v, outside::<T, L>(dc, tail_v, beta))))
        }
    }

    /// Nothing: the plain softmax is computed in the cell pass itself.
    #[inline(always)]
    fn plain_policy<T: Real, const N: usize>(_pass: &mut Pass<'_, T, N>) {}

    #[inline(always)]
    fn cells<T: Real, const N: usize, const EXPS: bool, const TANGENTS: bool, const STORE: bool>(
        pass: Pass<'_, T, N>,
    ) {
        if pass.n >= L {
            blocks::<T, N, L, S, EXPS, TANGENTS, STORE>(pass);
        } else {
            blocks::<T, N, 1, S, EXPS, TANGENTS, STORE>(pass);
        }
    }
}

/// The five tangent planes of a padded half (see `Planner::tangent`) seen from the cells: the
/// cells themselves and their neighbours up, right, down and left (shifted views of the flat
/// slots).
struct Around<'a, T, const N: usize> {
    c: [&'a [T; N]; GROUP],
    up: [&'a [T; N]; GROUP],
    right: [&'a [T; N]; GROUP],
    down: [&'a [T; N]; GROUP],
    left: [&'a [T; N]; GROUP],
}

impl<'a, T, const N: usize> Around<'a, T, N> {
    /// The neighbours of each element in a half whose rows are `cols` elements and whose
    /// cells are `step` elements apart. `None` if `cols > N` (never).
    #[inline(always)]
    fn new(t: &'a [[T; N]; 7], cols: usize, step: usize) -> Option<Self> {
        let flat = t.as_flattened();
        Some(Around {
            c: planes(flat, 0, 0)?,
            up: planes(flat, cols, 0)?,
            right: planes(flat, 0, step)?,
            down: planes(flat, 0, cols)?,
            left: planes(flat, step, 0)?,
        })
    }
}

/// The five feature planes (slots 1 to 5) of a padded tangent half `flat`, each shifted by
/// `ahead - back`.
#[inline(always)]
fn planes<T, const N: usize>(flat: &[T], back: usize, ahead: usize) -> Option<[&[T; N]; GROUP]> {
    let start = N.checked_add(ahead)?.checked_sub(back)?;
    Some([
        view::<T, N>(flat, start)?,
        view::<T, N>(flat, start + N)?,
        view::<T, N>(flat, start + 2 * N)?,
        view::<T, N>(flat, start + 3 * N)?,
        view::<T, N>(flat, start + 4 * N)?,
    ])
}

/// The portable kernel's `cell_pass` in blocks of `W` cells (`n >= W`), with the plain
/// softmax (the portable kernel's `policy_plain`) computed here for `!EXPS`.
#[inline(always)]
fn blocks<
    T: Real,
    const N: usize,
    const W: usize,
    const S: usize,
    const EXPS: bool,
    const TANGENTS: bool,
    const STORE: bool,
>(
    pass: Pass<'_, T, N>,
) {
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
    // The exponentials of the four moves (Up, Right, Down, Left), their differences, the
    // record planes and the tangents, all as views of `N` (`cols <= N`, so they fit).
    let (Some(ru), Some(rr), Some(rd), Some(rl)) = (
        view::<T, N>(ev_m, 0),
        view::<T, N>(eh_p, S),
        view::<T, N>(ev_p, cols),
        view::<T, N>(eh_m, 0),
    ) else {
        return;
    };
    let (Some(eu), Some(dr), Some(dd), Some(el)) = (
        view::<T, N>(dvert, 0),
        view::<T, N>(dh, S),
        view::<T, N>(dvert, cols),
        view::<T, N>(dh, 0),
    ) else {
        return;
    };
    let rec: &[[T; N]] = cell.as_flattened().as_chunks::<N>().0;
    let Some(rec) = rec.first_chunk::<CELL_RECORD>() else {
        return;
    };
    let Some(x) = Around::new(t_prev, cols, S) else {
        return;
    };
    let [_, o0, o1, o2, o3, o4, _] = t_next;
    let out = [o0, o1, o2, o3, o4];
    let [p0, p1, p2, p3, p4] = pi;
    let mut p_out = [p0, p1, p2, p3, p4];
    let (zero, one) = (V::<T, W>::splat(T::ZERO), V::<T, W>::splat(T::ONE));
    let (gamma, beta) = (V::<T, W>::splat(gamma), V::<T, W>::splat(beta));
    for_blocks!(W, n, N, |i| {
        // `ld!(s)`: the block of `s` at `i`.
        macro_rules! ld {
            ($s:expr) => {
                V::<T, W>::load($s, i)
            };
        }
        let (eu, dr, dd, el) = (ld!(eu), ld!(dr), ld!(dd), ld!(el));
        let [p_u, p_r, p_d, p_l, p_s] = if EXPS {
            let (ru, rr, rd, rl) = (ld!(ru), ld!(rr), ld!(rd), ld!(rl));
            let inv = one / (((ru + rr) + (rd + rl)) + one);
            [ru * inv, rr * inv, rd * inv, rl * inv, inv]
        } else {
            // The portable kernel's `policy_plain`: Q_a - V(s) is -eu, dr, dd, -el, 0.
            softmax(beta, [eu.neg(), dr, dd, el.neg(), zero])
        };
        if STORE {
            for (plane, p) in p_out.iter_mut().zip([p_u, p_r, p_d, p_l, p_s]) {
                p.store(&mut plane[..], i);
            }
        }
        let dbar = (p_r * dr - p_u * eu) + (p_d * dd - p_l * el);
        (ld!(&rec[RECORD_REWARD]) + gamma * (ld!(v_prev) + dbar)).store(&mut v_next[..], i);
        if TANGENTS {
            let u = p_u * (one - beta * (eu + dbar));
            let rt = p_r * (one + beta * (dr - dbar));
            let dn = p_d * (one + beta * (dd - dbar));
            let l = p_l * (one - beta * (el + dbar));
            let st = p_s * (one - beta * dbar);
            let (wu, wr, wd, wl) = (
                u * ld!(&rec[0]),
                rt * ld!(&rec[1]),
                dn * ld!(&rec[2]),
                l * ld!(&rec[3]),
            );
            let stay = st * ld!(&rec[RECORD_BUMPS]);
            for k in 0..GROUP {
                let own = stay * ld!(x.c[k]);
                let moves = (wu * ld!(x.up[k]) + wr * ld!(x.right[k]))
                    + (wd * ld!(x.down[k]) + wl * ld!(x.left[k]));
                (ld!(&rec[RECORD_ONEHOT + k]) + (own + moves)).store(&mut out[k][..], i);
            }
        }
    });
}
