//! Parameter initialisation for a layout, seeded: CleanRL's orthogonal initialisation
//! (gain sqrt(2) on hidden layers, `output_gain` on the last layer, zero biases), zero
//! log-std, and an identity observation normaliser (mean 0, std 1).

use patrol_runtime::Layout;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// CleanRL's gain for an actor's output layer: actions start near uniform / zero-mean.
pub const ACTOR_OUTPUT_GAIN: f64 = 0.01;

/// A `rows x cols` matrix (row-major) with orthonormal rows (rows <= cols) or columns,
/// scaled by `gain`: the QR-of-a-Gaussian construction, by modified Gram-Schmidt.
pub fn orthogonal(rows: usize, cols: usize, gain: f64, rng: &mut ChaCha8Rng) -> Vec<f32> {
    if rows == 0 || cols == 0 {
        return Vec::new();
    }
    // Work on the "wide" orientation: k vectors of length m, k <= m.
    let (k, m, transpose) = if rows <= cols {
        (rows, cols, false)
    } else {
        (cols, rows, true)
    };
    let mut v: Vec<Vec<f64>> = (0..k)
        .map(|_| (0..m).map(|_| StandardNormal.sample(rng)).collect())
        .collect();
    for i in 0..k {
        let (done, rest) = v.split_at_mut(i);
        let vi = &mut rest[0];
        for vj in done.iter() {
            let dot: f64 = vi.iter().zip(vj).map(|(a, b)| a * b).sum();
            for (a, b) in vi.iter_mut().zip(vj) {
                *a -= dot * b;
            }
        }
        let norm = v[i].iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
        for x in &mut v[i] {
            *x /= norm;
        }
    }
    let mut out = vec![0.0f32; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            let x = if transpose { v[c][r] } else { v[r][c] };
            out[r * cols + c] = (x * gain) as f32;
        }
    }
    out
}

/// Fresh parameters for `layout`, in the WIT's order (walked through mlp-core's segments,
/// the one definition of it): the guest's initial vector (zeros, the normaliser's std 1) with
/// each layer's weights orthogonal.
pub fn init_params(layout: &Layout, seed: u64, output_gain: f64) -> Vec<f32> {
    let core = layout.to_core();
    let seg = core.segments();
    let mut p = core.initial_params();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let last = layout.layers.len().saturating_sub(1);
    for (i, (l, s)) in layout.layers.iter().zip(&seg.layers).enumerate() {
        let gain = if i == last {
            output_gain
        } else {
            std::f64::consts::SQRT_2
        };
        p[s.weights.clone()].copy_from_slice(&orthogonal(
            l.outputs as usize,
            l.inputs as usize,
            gain,
            &mut rng,
        ));
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use patrol_runtime::Head;

    #[test]
    fn orthogonal_rows_are_orthonormal() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for (r, c) in [(4, 7), (7, 4), (5, 5)] {
            let w = orthogonal(r, c, 1.0, &mut rng);
            // W W^T = I when rows <= cols, W^T W = I otherwise.
            let (k, m, at) = if r <= c {
                (
                    r,
                    c,
                    Box::new(move |i: usize, t: usize| i * c + t)
                        as Box<dyn Fn(usize, usize) -> usize>,
                )
            } else {
                (
                    c,
                    r,
                    Box::new(move |i: usize, t: usize| t * c + i)
                        as Box<dyn Fn(usize, usize) -> usize>,
                )
            };
            for i in 0..k {
                for j in 0..k {
                    let dot: f64 = (0..m)
                        .map(|t| f64::from(w[at(i, t)]) * f64::from(w[at(j, t)]))
                        .sum();
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!((dot - want).abs() < 1e-5, "{r}x{c} ({i},{j}) = {dot}");
                }
            }
        }
    }

    #[test]
    fn init_has_the_layout_length_and_is_seeded() {
        let layout = Layout::mlp(
            5,
            &[8, 8],
            patrol_runtime::Activation::Tanh,
            Head::Gaussian {
                low: vec![-1.0; 3],
                high: vec![1.0; 3],
            },
        );
        let a = init_params(&layout, 1, ACTOR_OUTPUT_GAIN);
        assert_eq!(a.len(), layout.param_count());
        assert_eq!(a, init_params(&layout, 1, ACTOR_OUTPUT_GAIN));
        assert_ne!(a, init_params(&layout, 2, ACTOR_OUTPUT_GAIN));
    }
}
