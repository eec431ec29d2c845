//! Property tests of the planner: exact gradients, normalised policies, finite values.

use proptest::prelude::*;
use tutelage_core::{Action, Colour, Config, Grid, Planner};

const N: usize = 64;

/// A random grid of up to 8 x 8 cells with at least one goal cell.
fn grid() -> impl Strategy<Value = Grid<N>> {
    (1usize..=8, 1usize..=8)
        .prop_flat_map(|(r, c)| {
            (
                Just((r, c)),
                proptest::collection::vec(0usize..5, r * c),
                0..r * c,
            )
        })
        .prop_map(|((r, c), colours, goal)| {
            let mut cells: Vec<Colour> = colours
                .into_iter()
                .map(|i| Colour::from_index(i).unwrap())
                .collect();
            cells[goal] = Colour::Green;
            Grid::new(r, c, &cells).unwrap()
        })
}

fn weights(range: f64) -> impl Strategy<Value = [f64; 5]> {
    proptest::array::uniform5(-range..range)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// d log pi(a|s)/dw_k from the tangents equals the central difference of log pi computed by
    /// the forward pass itself (in f64, where the difference is accurate to ~1e-8).
    #[test]
    fn analytic_gradient_matches_finite_differences(
        grid in grid(),
        w in weights(3.0),
        gamma in 0.0f32..0.99,
        beta in 0.5f32..20.0,
        horizon in 1u16..=60,
        pick in any::<proptest::sample::Index>(),
    ) {
        let config = Config::new(gamma, beta, horizon).unwrap();
        let mut p = Planner::<f64, N>::new();
        p.solve_with_gradients(&grid, &w, &config).unwrap();
        let s = pick.index(grid.len());
        let h = 1e-6;
        let mut fd = [[0.0f64; 5]; 5];
        let mut probe = Planner::<f64, N>::new();
        for k in 0..5 {
            let mut up = w;
            up[k] += h;
            probe.solve(&grid, &up, &config).unwrap();
            let lp_up = probe.log_pi(s).unwrap();
            let mut down = w;
            down[k] -= h;
            probe.solve(&grid, &down, &config).unwrap();
            let lp_down = probe.log_pi(s).unwrap();
            for a in 0..5 {
                fd[a][k] = (lp_up[a] - lp_down[a]) / (2.0 * h);
            }
        }
        for a in Action::ALL {
            let g = p.grad_log_pi(s, a).unwrap();
            for k in 0..5 {
                let want = fd[a.index()][k];
                let tol = 1e-5 * (1.0 + want.abs());
                prop_assert!(
                    (g[k] - want).abs() <= tol,
                    "s {} a {:?} k {}: analytic {} vs finite difference {}", s, a, k, g[k], want
                );
            }
        }
    }

    /// For weights up to +-1e3 and beta up to 100, the f32 policy is a distribution and every
    /// value, log-probability and gradient is finite.
    #[test]
    fn policy_is_normalised_and_finite(
        grid in grid(),
        w in weights(1e3),
        gamma in 0.0f32..0.99,
        beta in 0.5f32..100.0,
        horizon in 1u16..=60,
    ) {
        let w = w.map(|x| x as f32);
        let config = Config::new(gamma, beta, horizon).unwrap();
        let mut p = Planner::<f32, N>::new();
        p.solve_with_gradients(&grid, &w, &config).unwrap();
        for s in 0..grid.len() {
            let pi = p.pi(s).unwrap();
            let sum: f32 = pi.iter().sum();
            prop_assert!((sum - 1.0).abs() < 1e-5, "pi({}) sums to {}", s, sum);
            prop_assert!(pi.iter().all(|x| (0.0..=1.0).contains(x)));
            prop_assert!(p.v(s).unwrap().is_finite());
            prop_assert!(p.q(s).unwrap().iter().all(|x| x.is_finite()));
            prop_assert!(p.log_pi(s).unwrap().iter().all(|x| x.is_finite() && *x <= 0.0));
            for a in Action::ALL {
                prop_assert!(p.grad_log_pi(s, a).unwrap().iter().all(|x| x.is_finite()));
            }
        }
    }
}
