//! The Transformer block's feed-forward sublayer, `Dense(1024, swish) → Dense(28)`, as one
//! fused candle op. A profile of the op-by-op block showed its time in the elementwise work
//! on the 1,024-wide hidden layer, not in the GEMMs: the bias broadcast, the swish and the
//! half-dozen ops of its gradient each allocate and stream a fresh [windows·30, 1024] tensor.
//! Here both passes walk the rows in tiles small enough for the core's cache: the forward
//! pass is two GEMMs per tile with the bias and swish applied in place, and keeps nothing;
//! the backward pass recomputes a tile's hidden layer (one more GEMM of the narrow input)
//! rather than reading back a saved one, which at batch 256 is 31 MB per tensor and was
//! slower to fetch from memory than to recompute. [`stepwise`] is the same sublayer op by
//! op, the reference the fused op is checked against.

use candle_core::{CpuStorage, CustomOp3, Layout, Result, Shape, Tensor, bail};

use super::cpu::{
    add_column_sums, add_rows, contiguous, each, gemm, join_gradients, map, map_into, parts,
    sigmoid, zip_map,
};

/// The fewest rows (window steps) worth a thread of their own.
const MIN_ROWS: usize = 64;

/// Rows per tile: 128 × 1,024 hidden units are 512 KB, a tile's two hidden-layer buffers
/// fit in the L2 cache of a current core.
const TILE: usize = 128;

/// `swish(x · w1 + b1) · w2 + b2` for `x` [rows, d], `w1` [d, hidden], `b1` [hidden],
/// `w2` [hidden, d], `b2` [d].
pub fn fused(x: &Tensor, w1: &Tensor, b1: &Tensor, w2: &Tensor, b2: &Tensor) -> Result<Tensor> {
    // Each bias as its weight's last row, so the op has three arguments; the
    // concatenation's backward hands each part its slice of the gradient.
    let first = Tensor::cat(&[w1, &b1.unsqueeze(0)?], 0)?;
    let second = Tensor::cat(&[w2, &b2.unsqueeze(0)?], 0)?;
    x.contiguous()?
        .apply_op3(&first.contiguous()?, &second.contiguous()?, Fused)
}

/// The same sublayer op by op.
pub fn stepwise(x: &Tensor, w1: &Tensor, b1: &Tensor, w2: &Tensor, b2: &Tensor) -> Result<Tensor> {
    let hidden = x.matmul(w1)?.broadcast_add(b1)?.silu()?;
    hidden.matmul(w2)?.broadcast_add(b2)
}

/// Rows are independent, so both passes run each part of them on its own thread
/// ([`parts`]); the weight gradients are the parts' sums.
struct Fused;

impl CustomOp3 for Fused {
    fn name(&self) -> &'static str {
        "fused-feedforward"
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
        let (rows, d) = l1.shape().dims2()?;
        let (d1, hidden) = l2.shape().dims2()?;
        let (h1, d2) = l3.shape().dims2()?;
        if d1 != d + 1 || h1 != hidden + 1 || d2 != d {
            bail!(
                "fused feed-forward: input width {d}, weights {d1}×{hidden} and {h1}×{d2} do not fit"
            )
        }
        let (x, w1, w2) = (
            contiguous(s1, l1)?,
            contiguous(s2, l2)?,
            contiguous(s3, l3)?,
        );
        let runs = each(parts(rows, MIN_ROWS), |r| {
            forward(&x[r.start * d..r.end * d], w1, w2, (d, hidden))
        });
        Ok((CpuStorage::F32(runs.concat()), Shape::from((rows, d))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        first: &Tensor,
        second: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (rows, d) = x.dims2()?;
        let hidden = first.dim(1)?;
        let flat = |t: &Tensor| t.contiguous()?.flatten_all()?.to_vec1::<f32>();
        let (xs, w1, w2, dy) = (flat(x)?, flat(first)?, flat(second)?, flat(grad_res)?);
        let grads = each(parts(rows, MIN_ROWS), |r| {
            backward(
                &xs[r.start * d..r.end * d],
                &w1,
                &w2,
                &dy[r.start * d..r.end * d],
                (d, hidden),
            )
        });
        let (dx, dw1, dw2) = join_gradients(grads);
        let dev = x.device();
        Ok((
            Some(Tensor::from_vec(dx, (rows, d), dev)?),
            Some(Tensor::from_vec(dw1, (d + 1, hidden), dev)?),
            Some(Tensor::from_vec(dw2, (hidden + 1, d), dev)?),
        ))
    }
}

/// A tile's hidden pre-activations `x · w1 + b1` into `pre` [rows, hidden].
fn hidden_layer(pre: &mut [f32], x: &[f32], w1: &[f32], (rows, d, hidden): (usize, usize, usize)) {
    gemm(pre, hidden, x, false, w1, false, (rows, d, hidden), false);
    add_rows(pre, &w1[d * hidden..]);
}

/// The forward pass over some rows `x` [rows, d], tile by tile: their outputs.
fn forward(x: &[f32], w1: &[f32], w2: &[f32], (d, hidden): (usize, usize)) -> Vec<f32> {
    let rows = x.len() / d;
    let mut out = vec![0f32; rows * d];
    let mut act = vec![0f32; TILE.min(rows) * hidden];
    for (x, out) in x.chunks(TILE * d).zip(out.chunks_mut(TILE * d)) {
        let n = x.len() / d;
        let act = &mut act[..n * hidden];
        hidden_layer(act, x, w1, (n, d, hidden));
        map(act, |z| z * sigmoid(z));
        gemm(out, d, act, false, w2, false, (n, hidden, d), false);
        add_rows(out, &w2[hidden * d..]);
    }
    out
}

/// The backward pass over some rows, tile by tile: their dx and their share of dW1 and dW2
/// (biases as the last rows).
fn backward(
    xs: &[f32],
    w1: &[f32],
    w2: &[f32],
    dy: &[f32],
    (d, hidden): (usize, usize),
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let rows = xs.len() / d;
    let mut dx = vec![0f32; rows * d];
    let mut dw1 = vec![0f32; (d + 1) * hidden];
    let mut dw2 = vec![0f32; (hidden + 1) * d];
    let tile = TILE.min(rows);
    let (mut pre, mut act, mut dz) = (
        vec![0f32; tile * hidden],
        vec![0f32; tile * hidden],
        vec![0f32; tile * hidden],
    );
    for ((x, dy), dx) in xs
        .chunks(TILE * d)
        .zip(dy.chunks(TILE * d))
        .zip(dx.chunks_mut(TILE * d))
    {
        let n = x.len() / d;
        let (pre, act, dz) = (
            &mut pre[..n * hidden],
            &mut act[..n * hidden],
            &mut dz[..n * hidden],
        );
        hidden_layer(pre, x, w1, (n, d, hidden));
        // One sigmoid per unit for both the activation z·σ(z) and, in `pre`, its
        // derivative σ(z)·(1 + z·(1 − σ(z))).
        map_into(pre, act, |z| {
            let s = sigmoid(z);
            (s * (1.0 + z * (1.0 - s)), z * s)
        });
        // The second layer: its weights' and bias's gradients, and the hidden layer's.
        let (dw2_kernel, db2) = dw2.split_at_mut(hidden * d);
        gemm(dw2_kernel, d, act, true, dy, false, (hidden, n, d), true);
        add_column_sums(db2, dy);
        gemm(
            dz,
            hidden,
            dy,
            false,
            &w2[..hidden * d],
            true,
            (n, d, hidden),
            false,
        );
        // Through the swish.
        zip_map(dz, pre, |g, slope| g * slope);
        // The first layer.
        let (dw1_kernel, db1) = dw1.split_at_mut(d * hidden);
        gemm(dw1_kernel, hidden, x, true, dz, false, (d, n, hidden), true);
        add_column_sums(db1, dz);
        gemm(
            dx,
            d,
            dz,
            false,
            &w1[..d * hidden],
            true,
            (n, hidden, d),
            false,
        );
    }
    (dx, dw1, dw2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    type Layer = fn(&Tensor, &Tensor, &Tensor, &Tensor, &Tensor) -> Result<Tensor>;

    struct Case {
        vars: [Var; 5],
        /// A fixed random weighting of the outputs, so the loss sees every one.
        r: Tensor,
    }

    fn case(rows: usize, d: usize, hidden: usize) -> Case {
        let dev = Device::Cpu;
        let var = |shape: &[usize], scale: f64| {
            Var::from_tensor(&(Tensor::randn(0f32, 1.0, shape, &dev).unwrap() * scale).unwrap())
                .unwrap()
        };
        Case {
            vars: [
                var(&[rows, d], 1.0),
                var(&[d, hidden], 0.5),
                var(&[hidden], 0.3),
                var(&[hidden, d], 0.5),
                var(&[d], 0.3),
            ],
            r: Tensor::randn(0f32, 1.0, (rows, d), &dev).unwrap(),
        }
    }

    impl Case {
        fn out(&self, layer: Layer) -> Tensor {
            let v = &self.vars;
            layer(&v[0], &v[1], &v[2], &v[3], &v[4]).unwrap()
        }

        fn loss(&self, layer: Layer) -> f32 {
            self.out(layer)
                .mul(&self.r)
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar()
                .unwrap()
        }

        fn grads(&self, layer: Layer) -> Vec<Vec<f32>> {
            let loss = self.out(layer).mul(&self.r).unwrap().sum_all().unwrap();
            let grads = loss.backward().unwrap();
            self.vars
                .iter()
                .map(|v| {
                    values(
                        grads
                            .get(v.as_tensor())
                            .expect("a gradient for every input"),
                    )
                })
                .collect()
        }
    }

    fn values(t: &Tensor) -> Vec<f32> {
        t.flatten_all().unwrap().to_vec1().unwrap()
    }

    #[test]
    fn the_fused_sublayer_computes_what_the_stepwise_one_does() {
        let c = case(7, 5, 16);
        let (a, b) = (values(&c.out(fused)), values(&c.out(stepwise)));
        assert_eq!(a.len(), 7 * 5);
        for (p, q) in a.iter().zip(&b) {
            assert!((p - q).abs() < 1e-5, "{p} vs {q}");
        }
    }

    #[test]
    fn its_gradients_match_the_stepwise_sublayer() {
        let c = case(9, 6, 12);
        crate::learn::cpu::check::same_gradients(
            &["x", "w1", "b1", "w2", "b2"],
            &c.grads(fused),
            &c.grads(stepwise),
        );
    }

    #[test]
    fn rows_split_over_two_threads_give_the_same_outputs_and_gradients() {
        crate::learn::cpu::set_cores(2);
        assert_eq!(parts(150, MIN_ROWS).len(), 2, "the rows are split");
        let c = case(150, 6, 12);
        let (a, b) = (values(&c.out(fused)), values(&c.out(stepwise)));
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-4, "{x} vs {y}");
        }
        crate::learn::cpu::check::same_gradients(
            &["x", "w1", "b1", "w2", "b2"],
            &c.grads(fused),
            &c.grads(stepwise),
        );
    }

    #[test]
    fn rows_over_several_tiles_give_the_same_outputs_and_gradients() {
        // One part's passes called directly, so the tiles are tested whatever the thread
        // count: two whole tiles and a partial one.
        let (rows, d, hidden) = (2 * TILE + 37, 5, 16);
        let c = case(rows, d, hidden);
        let v: Vec<Vec<f32>> = c.vars.iter().map(|v| values(v.as_tensor())).collect();
        let (w1, w2) = ([&v[1][..], &v[2]].concat(), [&v[3][..], &v[4]].concat());
        let out = forward(&v[0], &w1, &w2, (d, hidden));
        for (x, y) in out.iter().zip(&values(&c.out(stepwise))) {
            assert!((x - y).abs() < 1e-4, "{x} vs {y}");
        }
        // The loss is sum(out · r), so the outputs' gradient is r.
        let (dx, dw1, dw2) = backward(&v[0], &w1, &w2, &values(&c.r), (d, hidden));
        let split = |g: Vec<f32>, at: usize| vec![g[..at].to_vec(), g[at..].to_vec()];
        let mut tiled = vec![dx];
        tiled.extend(split(dw1, d * hidden));
        tiled.extend(split(dw2, hidden * d));
        crate::learn::cpu::check::same_gradients(
            &["x", "w1", "b1", "w2", "b2"],
            &tiled,
            &c.grads(stepwise),
        );
    }

    #[test]
    fn its_gradients_match_finite_differences() {
        let c = case(4, 3, 8);
        let grads = c.grads(fused);
        let vars: Vec<&Var> = c.vars.iter().collect();
        crate::learn::cpu::check::finite_differences(&vars, &grads, || c.loss(fused));
    }

    #[test]
    fn impossible_shapes_are_refused() {
        let c = case(2, 3, 4);
        let v = &c.vars;
        let wrong = Tensor::zeros((5, 3), candle_core::DType::F32, &Device::Cpu).unwrap();
        assert!(fused(&v[0], &v[1], &v[2], &wrong, &v[4]).is_err());
    }
}
