//! The straightforward soft value iteration (the planner's algorithm before it was optimised):
//! five neighbour lookups, a max-shifted softmax with five `exp` per cell, and per-cell
//! `[T; 5]` tangents. The tests use it in `f64` as the truth and in `f32` as the accuracy bar.

use tutelage_core::{Action, Grid, NUM_ACTIONS, NUM_FEATURES, Real};

/// `pi_H(.|s)` and `d log pi_H(a|s) / dw` for every state.
pub struct Solution<T> {
    pub pi: Vec<[T; NUM_ACTIONS]>,
    pub grad: Vec<[[T; NUM_FEATURES]; NUM_ACTIONS]>,
}

/// Solves the soft value iteration of docs/model.md ("Soft value iteration"), in `T`, with the
/// forward-mode tangents of its "The exact gradient".
pub fn solve<T: Real, const N: usize>(
    grid: &Grid<N>,
    w: &[f32; NUM_FEATURES],
    gamma: f32,
    beta: f32,
    horizon: u16,
) -> Solution<T> {
    let n = grid.len();
    let (gamma, beta) = (T::from_f32(gamma), T::from_f32(beta));
    let w = w.map(T::from_f32);
    let next = |s: usize| Action::ALL.map(|a| grid.next(s, a));
    let colour = |s: usize| grid.colour(s).unwrap().index();
    let mut v: Vec<T> = (0..n).map(|s| w[colour(s)]).collect();
    let mut dv: Vec<[T; NUM_FEATURES]> = (0..n)
        .map(|s| {
            let mut e = [T::ZERO; NUM_FEATURES];
            e[colour(s)] = T::ONE;
            e
        })
        .collect();
    let mut pi = vec![[T::ZERO; NUM_ACTIONS]; n];
    let (mut v_prev, mut dv_prev) = (v.clone(), dv.clone());
    for _ in 0..horizon {
        core::mem::swap(&mut v, &mut v_prev);
        core::mem::swap(&mut dv, &mut dv_prev);
        for s in 0..n {
            let t = next(s);
            let q = t.map(|t| v_prev[t]);
            let p = softmax(beta, &q);
            let mut q_bar = T::ZERO;
            for a in 0..NUM_ACTIONS {
                q_bar += p[a] * q[a];
            }
            v[s] = w[colour(s)] + gamma * q_bar;
            let mut d = [T::ZERO; NUM_FEATURES];
            for a in 0..NUM_ACTIONS {
                let weight = p[a] * (T::ONE + beta * (q[a] - q_bar));
                for k in 0..NUM_FEATURES {
                    d[k] += weight * dv_prev[t[a]][k];
                }
            }
            for x in d.iter_mut() {
                *x *= gamma;
            }
            d[colour(s)] += T::ONE;
            dv[s] = d;
            pi[s] = p;
        }
    }
    // After the loop dv_prev holds dV_{H-1}, the tangents of Q_H.
    let grad = (0..n)
        .map(|s| {
            let t = next(s);
            let mut mean = [T::ZERO; NUM_FEATURES];
            for a in 0..NUM_ACTIONS {
                for k in 0..NUM_FEATURES {
                    mean[k] += pi[s][a] * dv_prev[t[a]][k];
                }
            }
            let mut g = [[T::ZERO; NUM_FEATURES]; NUM_ACTIONS];
            for a in 0..NUM_ACTIONS {
                for k in 0..NUM_FEATURES {
                    g[a][k] = beta * (dv_prev[t[a]][k] - mean[k]);
                }
            }
            g
        })
        .collect();
    Solution { pi, grad }
}

fn softmax<T: Real>(beta: T, q: &[T; NUM_ACTIONS]) -> [T; NUM_ACTIONS] {
    let mut m = q[0];
    for &x in &q[1..] {
        if x > m {
            m = x;
        }
    }
    let mut e = [T::ZERO; NUM_ACTIONS];
    let mut z = T::ZERO;
    for a in 0..NUM_ACTIONS {
        e[a] = (beta * (q[a] - m)).exp();
        z += e[a];
    }
    for x in e.iter_mut() {
        *x = *x / z;
    }
    e
}

/// Largest `|pi - truth|` over all states and actions.
pub fn pi_error<T: Real>(got: &[[T; NUM_ACTIONS]], truth: &Solution<f64>) -> f64 {
    got.iter()
        .zip(&truth.pi)
        .flat_map(|(g, t)| g.iter().zip(t).map(|(g, t)| (g.to_f64() - t).abs()))
        .fold(0.0, f64::max)
}

/// Largest `|grad - truth|` over all states, actions and features, relative to the largest
/// `|truth|`.
pub fn grad_error<T: Real>(got: &[[[T; NUM_FEATURES]; NUM_ACTIONS]], truth: &Solution<f64>) -> f64 {
    let scale = truth
        .grad
        .iter()
        .flatten()
        .flatten()
        .fold(0.0f64, |m, x| m.max(x.abs()));
    let err = got
        .iter()
        .zip(&truth.grad)
        .flat_map(|(g, t)| {
            g.iter()
                .flatten()
                .zip(t.iter().flatten())
                .map(|(g, t)| (g.to_f64() - t).abs())
        })
        .fold(0.0, f64::max);
    err / scale.max(1.0)
}
