//! Layer normalisation of rows, both passes on slices (the attention sublayer's fused op
//! begins with them) and as a fused candle op of its own (before the feed-forward
//! sublayer), where candle's op-by-op layer norm is eight tensor ops forward and more than
//! twice that backward. Keras's `LayerNormalization` over the last axis: the biased
//! variance, ε inside the square root.

use candle_core::{CpuStorage, CustomOp3, Layout, Result, Shape, Tensor, bail};

use super::cpu::{contiguous, each, join_gradients, parts};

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

/// The fewest rows worth a thread of their own.
const MIN_ROWS: usize = 256;

/// The layer norm of `x`'s rows (its last dimension), with `gamma` and `beta` as wide.
pub fn fused(x: &Tensor, gamma: &Tensor, beta: &Tensor) -> Result<Tensor> {
    x.contiguous()?
        .apply_op3(&gamma.contiguous()?, &beta.contiguous()?, Fused)
}

/// The same op by op (candle's).
pub fn stepwise(x: &Tensor, gamma: &Tensor, beta: &Tensor) -> Result<Tensor> {
    candle_nn::ops::layer_norm_slow(x, gamma, beta, EPSILON)
}

/// Rows are independent, so both passes run each part of them on its own thread.
struct Fused;

impl CustomOp3 for Fused {
    fn name(&self) -> &'static str {
        "fused-layer-norm"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let d = l1.shape().dims().last().copied().unwrap_or(0);
        if d == 0 || l2.shape().dims() != [d] || l3.shape().dims() != [d] {
            bail!(
                "fused layer norm: rows of {d}, γ {:?} and β {:?} do not fit",
                l2.shape(),
                l3.shape()
            )
        }
        let (x, gamma, beta) = (
            contiguous(s1, l1)?,
            contiguous(s2, l2)?,
            contiguous(s3, l3)?,
        );
        let runs = each(parts(x.len() / d, MIN_ROWS), |r| {
            let x = &x[r.start * d..r.end * d];
            let mut out = vec![0f32; x.len()];
            forward(x, gamma, beta, &mut out);
            out
        });
        Ok((CpuStorage::F32(runs.concat()), l1.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        _beta: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let flat = |t: &Tensor| t.contiguous()?.flatten_all()?.to_vec1::<f32>();
        let (xs, g, du) = (flat(x)?, flat(gamma)?, flat(grad_res)?);
        let d = g.len();
        let grads = each(parts(xs.len() / d, MIN_ROWS), |r| {
            let rows = r.start * d..r.end * d;
            let mut dx = vec![0f32; rows.len()];
            let (mut dgamma, mut dbeta) = (vec![0f32; d], vec![0f32; d]);
            backward(
                &xs[rows.clone()],
                &g,
                &du[rows],
                &mut dx,
                (&mut dgamma, &mut dbeta),
            );
            (dx, dgamma, dbeta)
        });
        let (dx, dgamma, dbeta) = join_gradients(grads);
        let dev = x.device();
        Ok((
            Some(Tensor::from_vec(dx, x.dims(), dev)?),
            Some(Tensor::from_vec(dgamma, d, dev)?),
            Some(Tensor::from_vec(dbeta, d, dev)?),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::cpu::check::{values, weighted_grads, weighted_sum};
    use candle_core::{Device, Var};

    type Norm = fn(&Tensor, &Tensor, &Tensor) -> Result<Tensor>;

    struct Case {
        vars: [Var; 3],
        r: Tensor,
    }

    fn case(shape: &[usize]) -> Case {
        let dev = Device::Cpu;
        let d = *shape.last().unwrap();
        let var = |shape: &[usize], mean: f32, sd: f32| {
            Var::from_tensor(&Tensor::randn(mean, sd, shape, &dev).unwrap()).unwrap()
        };
        Case {
            vars: [
                var(shape, 0.5, 2.0),
                var(&[d], 1.0, 0.3),
                var(&[d], 0.0, 0.3),
            ],
            r: Tensor::randn(0f32, 1.0, shape, &dev).unwrap(),
        }
    }

    impl Case {
        fn out(&self, norm: Norm) -> Tensor {
            let v = &self.vars;
            norm(&v[0], &v[1], &v[2]).unwrap()
        }

        fn loss(&self, norm: Norm) -> f32 {
            weighted_sum(&self.out(norm), &self.r)
        }

        fn grads(&self, norm: Norm) -> Vec<Vec<f32>> {
            weighted_grads(&self.out(norm), &self.r, &self.vars)
        }
    }

    #[test]
    fn the_fused_norm_computes_and_differentiates_as_candles_does() {
        for shape in [&[4, 3, 5][..], &[700, 6]] {
            crate::learn::cpu::set_cores(2);
            let c = case(shape);
            let (a, b) = (values(&c.out(fused)), values(&c.out(stepwise)));
            for (p, q) in a.iter().zip(&b) {
                assert!((p - q).abs() < 1e-5, "{p} vs {q}");
            }
            crate::learn::cpu::check::same_gradients(
                &["x", "gamma", "beta"],
                &c.grads(fused),
                &c.grads(stepwise),
            );
        }
        assert_eq!(parts(700, MIN_ROWS).len(), 2, "the larger case is split");
    }

    #[test]
    fn its_gradients_match_finite_differences() {
        let c = case(&[3, 4]);
        let grads = c.grads(fused);
        let vars: Vec<&Var> = c.vars.iter().collect();
        crate::learn::cpu::check::finite_differences(&vars, &grads, || c.loss(fused));
    }

    #[test]
    fn impossible_shapes_are_refused() {
        let c = case(&[2, 3]);
        let wrong = Tensor::zeros(4, candle_core::DType::F32, &Device::Cpu).unwrap();
        assert!(fused(&c.vars[0], &wrong, &c.vars[2]).is_err());
    }
}
