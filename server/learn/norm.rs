//! Layer normalisation of rows, both passes on slices, for the Transformer's fused
//! sublayers: each normalises its input rows first, and its backward pass ends in this
//! one's. Keras's `LayerNormalization` over the last axis: the biased variance, ε inside the
//! square root.

/// The Transformer block's ε (`layer_norm_epsilon` 1e-6 of the paper's encoder).
pub const EPSILON: f32 = 1e-6;

/// A row's mean and 1 / √(variance + ε).
fn moments(row: &[f32]) -> (f32, f32) {
    let n = row.len() as f32;
    let mean = row.iter().sum::<f32>() / n;
    let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / n;
    (mean, 1.0 / (var + EPSILON).sqrt())
}

/// `out` = γ · (x − mean) / √(var + ε) + β, row by row (rows `gamma.len()` wide).
pub fn forward(x: &[f32], gamma: &[f32], beta: &[f32], out: &mut [f32]) {
    let d = gamma.len();
    for (row, out) in x.chunks_exact(d).zip(out.chunks_exact_mut(d)) {
        let (mean, rstd) = moments(row);
        for (((o, &v), &g), &b) in out.iter_mut().zip(row).zip(gamma).zip(beta) {
            *o = (v - mean) * rstd * g + b;
        }
    }
}

/// From the normalised rows' gradient `du`: adds the inputs' gradient into `dx` and γ's and
/// β's into `dgamma` and `dbeta`. The moments are computed again from `x` (cheaper than
/// keeping them).
pub fn backward(
    x: &[f32],
    gamma: &[f32],
    du: &[f32],
    dx: &mut [f32],
    (dgamma, dbeta): (&mut [f32], &mut [f32]),
) {
    let d = gamma.len();
    let n = d as f32;
    for ((row, du), dx) in x
        .chunks_exact(d)
        .zip(du.chunks_exact(d))
        .zip(dx.chunks_exact_mut(d))
    {
        let (mean, rstd) = moments(row);
        // With x̂ the normalised row and g = du · γ:
        // dx = rstd · (g − mean(g) − x̂ · mean(g · x̂)).
        let (mut sum_g, mut sum_gx) = (0f32, 0f32);
        for j in 0..d {
            let xhat = (row[j] - mean) * rstd;
            let g = du[j] * gamma[j];
            sum_g += g;
            sum_gx += g * xhat;
            dgamma[j] += du[j] * xhat;
            dbeta[j] += du[j];
        }
        let (mean_g, mean_gx) = (sum_g / n, sum_gx / n);
        for j in 0..d {
            let xhat = (row[j] - mean) * rstd;
            dx[j] += rstd * (du[j] * gamma[j] - mean_g - xhat * mean_gx);
        }
    }
}
