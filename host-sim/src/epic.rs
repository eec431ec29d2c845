//! The EPIC distance (Gleave et al., "Quantifying Differences in Reward Functions", ICLR 2021)
//! between two colour-weight rewards on a world.
//!
//! EPIC canonicalises a reward `R(s, a, s')` as
//! `C(R)(s,a,s') = R(s,a,s') + E[gamma R(s',A,S') - R(s,A,S') - gamma R(S,A,S')]` with `S, S'`
//! drawn from a state distribution `D_S` and `A` from `D_A`, then takes the Pearson distance
//! `sqrt((1 - rho) / 2)` between the canonical rewards under a coverage distribution of
//! transitions. Here the reward of a transition is that of the cell entered,
//! `R(s, a, s') = w[colour(s')]`, so with `D_S` uniform over cells the canonical reward is
//! `w[colour(s')] - mean`, whatever `gamma` is, and the distance is the Pearson distance of the
//! two rewards of the entered cell. The coverage distribution is uniform over (cell, action)
//! pairs, the entered cell following the world's moves (border moves clipped).
//!
//! The distance is in `[0, 1]`: 0 for rewards that are positive affine images of each other
//! (they induce the same policies), 1 for opposite ones. A reward that is constant over the
//! covered cells has no direction; its distance to anything is defined as `sqrt(1/2)` (the
//! value for uncorrelated rewards).

use crate::HostGrid;
use crate::teacher::cell_reward;
use tutelage_core::Action;

/// The EPIC distance between the rewards of weights `a` and `b` on `grid`.
pub fn distance(grid: &HostGrid, a: &[f32], b: &[f32]) -> f64 {
    let mut xs = Vec::with_capacity(grid.len() * Action::ALL.len());
    for s in 0..grid.len() {
        for act in Action::ALL {
            let t = grid.next(s, act);
            xs.push((cell_reward(grid, a, t), cell_reward(grid, b, t)));
        }
    }
    let n = xs.len() as f64;
    let (ma, mb) = xs
        .iter()
        .fold((0.0, 0.0), |(x, y), (p, q)| (x + p / n, y + q / n));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (p, q) in &xs {
        let (da, db) = (p - ma, q - mb);
        sab += da * db;
        saa += da * da;
        sbb += db * db;
    }
    // Relative threshold: a spread this small is rounding, not a direction.
    let scale = |m: f64| 1e-24 * n * (1.0 + m * m);
    if saa <= scale(ma) || sbb <= scale(mb) {
        return std::f64::consts::FRAC_1_SQRT_2;
    }
    let rho = (sab / (saa.sqrt() * sbb.sqrt())).clamp(-1.0, 1.0);
    ((1.0 - rho) / 2.0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn epic_by_hand() {
        let g = HostGrid::builtin(1).unwrap();
        let w = [0.0, -1.0, -1.0, -2.0, 3.0];
        assert!(distance(&g, &w, &w) < 1e-7);
        // Positive affine images are equivalent.
        let affine = w.map(|x| 2.0 * x + 5.0);
        assert!(distance(&g, &w, &affine) < 1e-7);
        // The opposite reward is at distance 1.
        let neg = w.map(|x| -x);
        assert!((distance(&g, &w, &neg) - 1.0).abs() < 1e-7);
        // Constant rewards carry no direction.
        assert_eq!(distance(&g, &[0.0; 5], &w), std::f64::consts::FRAC_1_SQRT_2);
        // Only colours the world has matter: world 1 has them all, "04" only white and green.
        let tiny = HostGrid::parse("04").unwrap();
        assert!(
            distance(
                &tiny,
                &[0.0, 7.0, -3.0, 1.0, 1.0],
                &[0.0, -5.0, 2.0, 0.0, 1.0]
            ) < 1e-7
        );
    }

    #[test]
    fn two_cell_corridor_by_hand() {
        // "04": entered cells over (cell, action): from 0: Up 0, Right 1, Down 0, Left 0,
        // Stay 0; from 1: Up 1, Right 1, Down 1, Left 0, Stay 1. Rewards of a: white 0,
        // green 1; of b: white 1, green 0 (the opposite): rho = -1, distance 1.
        let g = HostGrid::parse("04").unwrap();
        let d = distance(&g, &[0.0, 0.0, 0.0, 0.0, 1.0], &[1.0, 0.0, 0.0, 0.0, 0.0]);
        assert!((d - 1.0).abs() < 1e-12);
    }
}
