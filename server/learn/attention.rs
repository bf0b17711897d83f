//! The Transformer block's attention sublayer, `x + MultiHeadAttention(LayerNorm(x))`, as
//! one fused candle op. Op by op it was some twenty candle ops per step (the layer norm's
//! eight, three projections, the heads' reshapes and copies, two batched products, the
//! softmax, the output projection, the residual), each a fresh tensor, and their backward
//! nodes twice as many; its arithmetic is a tenth of the feed-forward sublayer's. Here the
//! forward pass is one GEMM for the three projections of every row, two small GEMMs per
//! window and head read straight out of that matrix, the softmax in place, and one GEMM for
//! the output projection onto the residual; it keeps what the backward pass needs (under
//! 10 MB at batch 256). [`stepwise`] is the same sublayer op by op, the reference the fused
//! op is checked against.

use std::sync::Mutex;

use candle_core::{CpuStorage, CustomOp3, D, Layout, Result, Shape, Tensor, bail};

use super::cpu::{
    View, add_column_sums, add_rows, contiguous, each, exp, gemm, gemm_view, join_gradients, map,
    parts,
};
use super::norm;

/// The fewest windows worth a thread of their own.
const MIN_WINDOWS: usize = 4;

/// The sublayer's weights: the layer norm's, and a kernel and bias per projection.
pub struct Weights<'a> {
    pub gamma: &'a Tensor,
    pub beta: &'a Tensor,
    pub query: [&'a Tensor; 2],
    pub key: [&'a Tensor; 2],
    pub value: [&'a Tensor; 2],
    pub output: [&'a Tensor; 2],
}

/// `x + attention(layer_norm(x))` for `x` [batch, steps, d] with `heads` heads of
/// `key_dim` each: the query, key and value kernels [d, heads · key_dim], the output kernel
/// [heads · key_dim, d].
pub fn fused(x: &Tensor, w: &Weights, heads: usize, key_dim: usize) -> Result<Tensor> {
    // The three projections as one kernel with the biases as its last row; the output
    // projection's kernel with its bias, γ and β as its last three rows. The op has three
    // arguments, and the concatenations' backward hands each weight its slice.
    let row = |t: &Tensor| t.unsqueeze(0);
    let projections = Tensor::cat(
        &[
            Tensor::cat(&[w.query[0], w.key[0], w.value[0]], 1)?,
            row(&Tensor::cat(&[w.query[1], w.key[1], w.value[1]], 0)?)?,
        ],
        0,
    )?;
    let output = Tensor::cat(
        &[
            w.output[0],
            &row(w.output[1])?,
            &row(w.gamma)?,
            &row(w.beta)?,
        ],
        0,
    )?;
    let op = Fused {
        heads,
        key_dim,
        saved: Mutex::new(None),
    };
    x.contiguous()?
        .apply_op3(&projections.contiguous()?, &output.contiguous()?, op)
}

/// The same sublayer op by op.
pub fn stepwise(x: &Tensor, w: &Weights, heads: usize, key_dim: usize) -> Result<Tensor> {
    let (batch, steps, d) = x.dims3()?;
    let normed = norm::stepwise(x, w.gamma, w.beta)?;
    let flat = normed.reshape((batch * steps, d))?;
    let project = |[kernel, bias]: [&Tensor; 2]| -> Result<Tensor> {
        flat.matmul(kernel)?
            .broadcast_add(bias)?
            .reshape((batch, steps, heads, key_dim))?
            .transpose(1, 2)?
            .contiguous()
    };
    let (q, k, v) = (project(w.query)?, project(w.key)?, project(w.value)?);
    let scores = (q.matmul(&k.transpose(2, 3)?.contiguous()?)? / (key_dim as f64).sqrt())?;
    let weights = candle_nn::ops::softmax(&scores, D::Minus1)?;
    let attended = weights
        .matmul(&v)?
        .transpose(1, 2)?
        .contiguous()?
        .reshape((batch * steps, heads * key_dim))?;
    let projected = attended
        .matmul(w.output[0])?
        .broadcast_add(w.output[1])?
        .reshape(x.shape())?;
    x.add(&projected)
}

/// The shapes of one call.
#[derive(Clone, Copy)]
struct Dims {
    steps: usize,
    d: usize,
    heads: usize,
    key_dim: usize,
}

impl Dims {
    /// The width of the attention's heads side by side.
    fn width(&self) -> usize {
        self.heads * self.key_dim
    }
}

/// What the backward pass needs from the forward one, for a part of the batch (its windows):
/// the normalised rows [rows, d], the projections [rows, 3 · width] (queries, keys, values,
/// each head a column block), the attention weights [windows, heads, steps, steps] and the
/// heads' outputs [rows, width].
struct Saved {
    windows: std::ops::Range<usize>,
    normed: Vec<f32>,
    projected: Vec<f32>,
    weights: Vec<f32>,
    attended: Vec<f32>,
}

/// Windows are independent, so both passes run each part of the batch on its own thread
/// ([`parts`]); the weight gradients are the parts' sums.
struct Fused {
    heads: usize,
    key_dim: usize,
    /// Filled by the forward pass, one per part; each call of [`fused`] has its own op.
    saved: Mutex<Option<Vec<Saved>>>,
}

/// The forward pass over some windows' rows `x`: their outputs and what backward needs.
fn forward(x: &[f32], projections: &[f32], output: &[f32], dims: Dims) -> (Vec<f32>, Saved) {
    let Dims { steps, d, .. } = dims;
    let (width, rows) = (dims.width(), x.len() / d);
    let wide = 3 * width;
    let (out_kernel, rest) = output.split_at(width * d);
    let (out_bias, rest) = rest.split_at(d);
    let (gamma, beta) = rest.split_at(d);
    let mut normed = vec![0f32; rows * d];
    norm::forward(x, gamma, beta, &mut normed);
    let mut projected = vec![0f32; rows * wide];
    gemm(
        &mut projected,
        wide,
        &normed,
        false,
        projections,
        false,
        (rows, d, wide),
        false,
    );
    add_rows(&mut projected, &projections[d * wide..]);
    let windows = rows / steps;
    let mut weights = vec![0f32; windows * dims.heads * steps * steps];
    let mut attended = vec![0f32; rows * width];
    let scale = 1.0 / (dims.key_dim as f32).sqrt();
    for w in 0..windows {
        let window = &projected[w * steps * wide..(w + 1) * steps * wide];
        for h in 0..dims.heads {
            let block = |which: usize| &window[which * width + h * dims.key_dim..];
            let p = &mut weights[(w * dims.heads + h) * steps * steps..][..steps * steps];
            // Scores q · kᵀ / √key_dim, then the softmax of each query's row.
            gemm_view(
                p,
                steps,
                View::rows(block(0), wide),
                View::rows(block(1), wide).t(),
                (steps, dims.key_dim, steps),
                false,
                scale,
            );
            p.chunks_exact_mut(steps).for_each(softmax);
            gemm_view(
                &mut attended[w * steps * width + h * dims.key_dim..],
                width,
                View::rows(p, steps),
                View::rows(block(2), wide),
                (steps, steps, dims.key_dim),
                false,
                1.0,
            );
        }
    }
    let mut out = x.to_vec();
    gemm(
        &mut out,
        d,
        &attended,
        false,
        out_kernel,
        false,
        (rows, width, d),
        true,
    );
    add_rows(&mut out, out_bias);
    let saved = Saved {
        windows: 0..windows,
        normed,
        projected,
        weights,
        attended,
    };
    (out, saved)
}

/// A row of scores into its softmax, in place.
fn softmax(row: &mut [f32]) {
    let max = row.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
    map(row, |v| exp(v - max));
    let inv = 1.0 / row.iter().sum::<f32>();
    row.iter_mut().for_each(|v| *v *= inv);
}

/// The backward pass over some windows: their dx and their share of the gradients of the
/// projections' and the output's packed weights.
fn backward(
    x: &[f32],
    projections: &[f32],
    output: &[f32],
    dy: &[f32],
    saved: Saved,
    dims: Dims,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let Dims {
        steps,
        d,
        heads,
        key_dim,
    } = dims;
    let (width, rows) = (dims.width(), x.len() / d);
    let wide = 3 * width;
    let Saved {
        normed,
        projected,
        weights,
        attended,
        ..
    } = saved;
    let out_kernel = &output[..width * d];
    let gamma = &output[(width + 1) * d..(width + 2) * d];
    let mut d_output = vec![0f32; (width + 3) * d];
    let mut d_projections = vec![0f32; (d + 1) * wide];
    // The output projection: its kernel's and bias's gradients, and the heads'.
    {
        let (kernel, rest) = d_output.split_at_mut(width * d);
        gemm(
            kernel,
            d,
            &attended,
            true,
            dy,
            false,
            (width, rows, d),
            false,
        );
        add_column_sums(&mut rest[..d], dy);
    }
    let mut d_attended = vec![0f32; rows * width];
    gemm(
        &mut d_attended,
        width,
        dy,
        false,
        out_kernel,
        true,
        (rows, d, width),
        false,
    );
    // Each window's heads: through P · V, the softmax and q · kᵀ, into the projections'
    // gradient (the same column blocks as the projections).
    let mut d_projected = vec![0f32; rows * wide];
    let mut dp = vec![0f32; steps * steps];
    let scale = 1.0 / (key_dim as f32).sqrt();
    for w in 0..rows / steps {
        let at = w * steps * wide;
        let window = &projected[at..at + steps * wide];
        let d_window = &mut d_projected[at..at + steps * wide];
        let d_heads = &d_attended[w * steps * width..(w + 1) * steps * width];
        for h in 0..heads {
            let col = h * key_dim;
            let block = |which: usize| &window[which * width + col..];
            let p = &weights[(w * heads + h) * steps * steps..][..steps * steps];
            let d_head = View::rows(&d_heads[col..], width);
            // dV = Pᵀ · dO and dP = dO · Vᵀ.
            gemm_view(
                &mut d_window[2 * width + col..],
                wide,
                View::rows(p, steps).t(),
                d_head,
                (steps, steps, key_dim),
                false,
                1.0,
            );
            gemm_view(
                &mut dp,
                steps,
                d_head,
                View::rows(block(2), wide).t(),
                (steps, key_dim, steps),
                false,
                1.0,
            );
            // Through the softmax: dS = P ⊙ (dP − Σ dP ⊙ P) per row, and the scale.
            for (dp, p) in dp.chunks_exact_mut(steps).zip(p.chunks_exact(steps)) {
                let dot: f32 = dp.iter().zip(p).map(|(g, p)| g * p).sum();
                for (g, &p) in dp.iter_mut().zip(p) {
                    *g = p * (*g - dot) * scale;
                }
            }
            // dQ = dS · K and dK = dSᵀ · Q.
            gemm_view(
                &mut d_window[col..],
                wide,
                View::rows(&dp, steps),
                View::rows(block(1), wide),
                (steps, steps, key_dim),
                false,
                1.0,
            );
            gemm_view(
                &mut d_window[width + col..],
                wide,
                View::rows(&dp, steps).t(),
                View::rows(block(0), wide),
                (steps, steps, key_dim),
                false,
                1.0,
            );
        }
    }
    // The projections' kernel and bias, and the normalised rows' gradient.
    {
        let (kernel, bias) = d_projections.split_at_mut(d * wide);
        gemm(
            kernel,
            wide,
            &normed,
            true,
            &d_projected,
            false,
            (d, rows, wide),
            false,
        );
        add_column_sums(bias, &d_projected);
    }
    let mut d_normed = vec![0f32; rows * d];
    gemm(
        &mut d_normed,
        d,
        &d_projected,
        false,
        &projections[..d * wide],
        true,
        (rows, wide, d),
        false,
    );
    // The layer norm, onto the residual's gradient.
    let mut dx = dy.to_vec();
    let (dgamma, dbeta) = d_output[(width + 1) * d..].split_at_mut(d);
    norm::backward(x, gamma, &d_normed, &mut dx, (dgamma, dbeta));
    (dx, d_projections, d_output)
}

impl CustomOp3 for Fused {
    fn name(&self) -> &'static str {
        "fused-attention"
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
        let (batch, steps, d) = l1.shape().dims3()?;
        let dims = Dims {
            steps,
            d,
            heads: self.heads,
            key_dim: self.key_dim,
        };
        let width = dims.width();
        if l2.shape().dims2()? != (d + 1, 3 * width) || l3.shape().dims2()? != (width + 3, d) {
            bail!(
                "fused attention: input width {d}, weights {:?} and {:?} do not fit",
                l2.shape(),
                l3.shape()
            )
        }
        let (x, projections, output) = (
            contiguous(s1, l1)?,
            contiguous(s2, l2)?,
            contiguous(s3, l3)?,
        );
        let per = steps * d;
        let runs = each(parts(batch, MIN_WINDOWS), |r| {
            let (out, mut saved) =
                forward(&x[r.start * per..r.end * per], projections, output, dims);
            saved.windows = r;
            (out, saved)
        });
        let mut out = Vec::with_capacity(batch * per);
        let mut saved = Vec::with_capacity(runs.len());
        for (part, s) in runs {
            out.extend_from_slice(&part);
            saved.push(s);
        }
        *self.saved.lock().expect("not poisoned") = Some(saved);
        Ok((CpuStorage::F32(out), Shape::from((batch, steps, d))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        projections: &Tensor,
        output: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (batch, steps, d) = x.dims3()?;
        let dims = Dims {
            steps,
            d,
            heads: self.heads,
            key_dim: self.key_dim,
        };
        let Some(saved) = self.saved.lock().expect("not poisoned").take() else {
            bail!("fused attention: backward without its forward pass")
        };
        let flat = |t: &Tensor| t.contiguous()?.flatten_all()?.to_vec1::<f32>();
        let (xs, pw, ow, dy) = (flat(x)?, flat(projections)?, flat(output)?, flat(grad_res)?);
        let per = steps * d;
        let grads = each(saved, |part| {
            let r = part.windows.clone();
            let rows = r.start * per..r.end * per;
            backward(&xs[rows.clone()], &pw, &ow, &dy[rows], part, dims)
        });
        let (dx, dp, dout) = join_gradients(grads);
        let dev = x.device();
        Ok((
            Some(Tensor::from_vec(dx, (batch, steps, d), dev)?),
            Some(Tensor::from_vec(dp, projections.dims(), dev)?),
            Some(Tensor::from_vec(dout, output.dims(), dev)?),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::cpu::check::{values, weighted_grads, weighted_sum};
    use candle_core::{Device, Var};

    type Sublayer = fn(&Tensor, &Weights, usize, usize) -> Result<Tensor>;

    const NAMES: [&str; 11] = [
        "x", "gamma", "beta", "wq", "bq", "wk", "bk", "wv", "bv", "wo", "bo",
    ];

    struct Case {
        /// x, γ, β, then kernel and bias of the query, key, value and output projections.
        vars: Vec<Var>,
        heads: usize,
        key_dim: usize,
        /// A fixed random weighting of the outputs, so the loss sees every one.
        r: Tensor,
    }

    fn case(batch: usize, steps: usize, d: usize, heads: usize, key_dim: usize) -> Case {
        let dev = Device::Cpu;
        let var = |shape: &[usize], mean: f32, scale: f32| {
            let t = Tensor::randn(mean, scale, shape, &dev).unwrap();
            Var::from_tensor(&t).unwrap()
        };
        let width = heads * key_dim;
        let mut vars = vec![
            var(&[batch, steps, d], 0.0, 1.0),
            var(&[d], 1.0, 0.2),
            var(&[d], 0.0, 0.2),
        ];
        for (from, to) in [(d, width), (d, width), (d, width), (width, d)] {
            vars.push(var(&[from, to], 0.0, 0.5));
            vars.push(var(&[to], 0.0, 0.3));
        }
        Case {
            vars,
            heads,
            key_dim,
            r: Tensor::randn(0f32, 1.0, (batch, steps, d), &dev).unwrap(),
        }
    }

    impl Case {
        fn out(&self, sublayer: Sublayer) -> Tensor {
            let v: Vec<&Tensor> = self.vars.iter().map(|v| v.as_tensor()).collect();
            let w = Weights {
                gamma: v[1],
                beta: v[2],
                query: [v[3], v[4]],
                key: [v[5], v[6]],
                value: [v[7], v[8]],
                output: [v[9], v[10]],
            };
            sublayer(v[0], &w, self.heads, self.key_dim).unwrap()
        }

        fn loss(&self, sublayer: Sublayer) -> f32 {
            weighted_sum(&self.out(sublayer), &self.r)
        }

        fn grads(&self, sublayer: Sublayer) -> Vec<Vec<f32>> {
            weighted_grads(&self.out(sublayer), &self.r, &self.vars)
        }
    }

    fn same_outputs(c: &Case) {
        let (a, b) = (values(&c.out(fused)), values(&c.out(stepwise)));
        assert_eq!(a.len(), b.len());
        for (p, q) in a.iter().zip(&b) {
            assert!((p - q).abs() < 1e-4, "{p} vs {q}");
        }
    }

    #[test]
    fn the_fused_sublayer_computes_what_the_stepwise_one_does() {
        same_outputs(&case(3, 5, 4, 2, 3));
    }

    #[test]
    fn the_models_own_shapes_give_the_stepwise_outputs_and_gradients() {
        // 30 steps of 28 features, two heads of 28: the GEMMs' larger strided blocks.
        let c = case(2, 30, 28, 2, 28);
        same_outputs(&c);
        crate::learn::cpu::check::same_gradients(&NAMES, &c.grads(fused), &c.grads(stepwise));
    }

    #[test]
    fn its_gradients_match_the_stepwise_sublayer() {
        let c = case(3, 6, 5, 2, 4);
        crate::learn::cpu::check::same_gradients(&NAMES, &c.grads(fused), &c.grads(stepwise));
    }

    #[test]
    fn windows_split_over_two_threads_give_the_same_outputs_and_gradients() {
        crate::learn::cpu::set_cores(2);
        assert_eq!(parts(9, MIN_WINDOWS).len(), 2, "the windows are split");
        let c = case(9, 4, 3, 2, 2);
        same_outputs(&c);
        crate::learn::cpu::check::same_gradients(&NAMES, &c.grads(fused), &c.grads(stepwise));
    }

    #[test]
    fn its_gradients_match_finite_differences() {
        let c = case(2, 3, 3, 2, 2);
        let grads = c.grads(fused);
        let vars: Vec<&Var> = c.vars.iter().collect();
        crate::learn::cpu::check::finite_differences(&vars, &grads, || c.loss(fused));
    }

    #[test]
    fn impossible_shapes_are_refused() {
        let c = case(2, 3, 4, 2, 2);
        let v: Vec<&Tensor> = c.vars.iter().map(|v| v.as_tensor()).collect();
        let wrong = Tensor::zeros((4, 3), candle_core::DType::F32, &Device::Cpu).unwrap();
        let w = Weights {
            gamma: v[1],
            beta: v[2],
            query: [v[3], v[4]],
            key: [&wrong, v[6]],
            value: [v[7], v[8]],
            output: [v[9], v[10]],
        };
        assert!(fused(v[0], &w, 2, 2).is_err());
    }
}
