//! The simulated teacher: it knows the true world and reward, never the learner's weights.

use tutelage_core::learn::Weights;

/// The ground-truth reward `w* = normalise(g - g[0] - 0.01)` with
/// `g = [0.5631, -0.4677, -0.4628, -0.7351, 1.1025]` (unit L2 norm), computed in f64.
pub fn true_weights() -> Weights {
    let g = [0.5631f64, -0.4677, -0.4628, -0.7351, 1.1025];
    let shifted = g.map(|x| x - g[0] - 0.01);
    let norm = shifted.iter().map(|x| x * x).sum::<f64>().sqrt();
    shifted.map(|x| (x / norm) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn true_weights_match_spec() {
        let spec = [-0.0049f32, -0.5110, -0.5086, -0.6423, 0.2599];
        for (a, b) in true_weights().iter().zip(spec) {
            assert!((a - b).abs() < 5e-5);
        }
        let norm: f32 = true_weights().iter().map(|x| x * x).sum();
        assert!((norm - 1.0).abs() < 1e-6);
    }
}
