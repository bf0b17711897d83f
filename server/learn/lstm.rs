//! The LSTM layer as one fused candle op (docs/ARCHITECTURE.md, "Engines"): op by op, each of the 30
//! steps launches a dozen tiny tensor ops and their backward nodes, and that overhead, not
//! arithmetic, is what made candle slower than Keras. Here the forward pass is one GEMM for
//! the input projection of every step, one recurrent GEMM per step and the gates in one
//! pass over memory; the backward pass is back-propagation through time written by hand,
//! with the weight gradients as two GEMMs over all steps at once.
//!
//! Keras's conventions: gates in the order i, f, c, o, sigmoid for i, f, o and tanh for the
//! cell, one bias vector. [`stepwise`] is the same layer op by op, the reference the fused
//! op is checked against.

use std::sync::Mutex;

use candle_core::{CpuStorage, CustomOp3, DType, Layout, Result, Shape, Tensor, bail};

use super::cpu::{
    contiguous, each, gemm, join_gradients, map, parts, sigmoid, tanh, transpose, zip_map,
};

/// The fewest batch rows worth a thread of their own: below, starting it costs more than it
/// saves.
const MIN_ROWS: usize = 8;

/// Every step's hidden state [batch, steps, hidden] of an LSTM over `x` [batch, steps,
/// input], with `kernel` [input, 4·hidden], `recurrent` [hidden, 4·hidden], `bias`
/// [4·hidden]; zero initial state.
pub fn fused(x: &Tensor, kernel: &Tensor, recurrent: &Tensor, bias: &Tensor) -> Result<Tensor> {
    // One weight tensor [input + hidden, 4·hidden] so the op has three arguments; the
    // concatenation's backward hands each part its slice of the gradient.
    let weights = Tensor::cat(&[kernel, recurrent], 0)?;
    let op = Fused {
        input: kernel.dim(0)?,
        hidden: recurrent.dim(0)?,
        saved: Mutex::new(None),
    };
    x.contiguous()?
        .apply_op3(&weights.contiguous()?, &bias.contiguous()?, op)
}

/// The same layer op by op: two GEMMs and the gate arithmetic per step.
pub fn stepwise(x: &Tensor, kernel: &Tensor, recurrent: &Tensor, bias: &Tensor) -> Result<Tensor> {
    let (batch, steps, _) = x.dims3()?;
    let hidden = recurrent.dim(0)?;
    let mut h = Tensor::zeros((batch, hidden), DType::F32, x.device())?;
    let mut c = h.clone();
    let mut out = Vec::with_capacity(steps);
    for t in 0..steps {
        let gates = x
            .narrow(1, t, 1)?
            .squeeze(1)?
            .matmul(kernel)?
            .add(&h.matmul(recurrent)?)?
            .broadcast_add(bias)?;
        let chunks = gates.chunk(4, 1)?;
        let i = candle_nn::ops::sigmoid(&chunks[0])?;
        let f = candle_nn::ops::sigmoid(&chunks[1])?;
        let g = chunks[2].tanh()?;
        let o = candle_nn::ops::sigmoid(&chunks[3])?;
        c = f.mul(&c)?.add(&i.mul(&g)?)?;
        h = o.mul(&c.tanh()?)?;
        out.push(h.clone());
    }
    Tensor::stack(&out, 1)
}

/// What the backward pass needs from the forward one, for a part of the batch (its rows):
/// the gate activations [rows, steps, 4·hidden] (i, f, g, o) and the cell states [rows,
/// steps, hidden].
struct Saved {
    rows: std::ops::Range<usize>,
    gates: Vec<f32>,
    cells: Vec<f32>,
    /// tanh of the cell states, which the backward pass needs again.
    tanh_cells: Vec<f32>,
}

/// The batch's rows are independent through time, so the forward and backward passes run
/// each part of the batch on its own thread ([`parts`]); the weight gradients are the parts'
/// sums.
struct Fused {
    input: usize,
    hidden: usize,
    /// Filled by the forward pass, one per part; each call of [`fused`] has its own op, so
    /// this belongs to exactly one forward pass.
    saved: Mutex<Option<Vec<Saved>>>,
}

impl Fused {
    /// The forward pass over `x` [batch, steps, input]: the hidden states and what the
    /// backward pass needs.
    fn run(
        &self,
        x: &[f32],
        w: &[f32],
        b: &[f32],
        batch: usize,
        steps: usize,
    ) -> (Vec<f32>, Saved) {
        let (d, h) = (self.input, self.hidden);
        let g4 = 4 * h;
        let (kernel, recurrent) = w.split_at(d * g4);
        // Pre-activations of every step at once: x·W + b, then + h(t−1)·U per step.
        let mut gates = vec![0f32; batch * steps * g4];
        for row in gates.chunks_exact_mut(g4) {
            row.copy_from_slice(b);
        }
        gemm(
            &mut gates,
            g4,
            x,
            false,
            kernel,
            false,
            (batch * steps, d, g4),
            true,
        );
        let mut hs = vec![0f32; batch * steps * h];
        let mut cells = vec![0f32; batch * steps * h];
        let mut tanh_cells = vec![0f32; batch * steps * h];
        let mut prev_h = vec![0f32; batch * h];
        for t in 0..steps {
            if t > 0 {
                gemm(
                    &mut gates[t * g4..],
                    steps * g4,
                    &prev_h,
                    false,
                    recurrent,
                    false,
                    (batch, h, g4),
                    true,
                );
            }
            for n in 0..batch {
                let at = n * steps + t;
                let g = &mut gates[at * g4..(at + 1) * g4];
                // Whole gates at a time, so the activations vectorise.
                map(&mut g[..2 * h], sigmoid);
                map(&mut g[2 * h..3 * h], tanh);
                map(&mut g[3 * h..], sigmoid);
                let (i, rest) = g.split_at(h);
                let (f, rest) = rest.split_at(h);
                let (c_in, o) = rest.split_at(h);
                // c = i·g + f·c(t−1), then h = o·tanh(c).
                let (earlier, now) = cells.split_at_mut(at * h);
                let c = &mut now[..h];
                for ((c, &i), &g) in c.iter_mut().zip(i).zip(c_in) {
                    *c = i * g;
                }
                if t > 0 {
                    for ((c, &f), &before) in c.iter_mut().zip(f).zip(&earlier[(at - 1) * h..]) {
                        *c += f * before;
                    }
                }
                let out = &mut hs[at * h..(at + 1) * h];
                out.copy_from_slice(c);
                map(out, tanh);
                tanh_cells[at * h..(at + 1) * h].copy_from_slice(out);
                zip_map(out, o, |tc, o| o * tc);
                prev_h[n * h..(n + 1) * h].copy_from_slice(out);
            }
        }
        (
            hs,
            Saved {
                rows: 0..batch,
                gates,
                cells,
                tanh_cells,
            },
        )
    }
}

impl CustomOp3 for Fused {
    fn name(&self) -> &'static str {
        "fused-lstm"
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
        let (rows, g4) = l2.shape().dims2()?;
        if d != self.input || rows != self.input + self.hidden || g4 != 4 * self.hidden {
            bail!("fused LSTM: input {d}, weights {rows}×{g4} do not fit")
        }
        let (x, w, b) = (
            contiguous(s1, l1)?,
            contiguous(s2, l2)?,
            contiguous(s3, l3)?,
        );
        let d_h = (d, self.hidden);
        let runs = each(parts(batch, MIN_ROWS), |r| {
            let (hs, mut saved) = self.run(
                &x[r.start * steps * d_h.0..r.end * steps * d_h.0],
                w,
                b,
                r.len(),
                steps,
            );
            saved.rows = r;
            (hs, saved)
        });
        let mut hs = Vec::with_capacity(batch * steps * self.hidden);
        let mut saved = Vec::with_capacity(runs.len());
        for (part, s) in runs {
            hs.extend_from_slice(&part);
            saved.push(s);
        }
        *self.saved.lock().expect("not poisoned") = Some(saved);
        Ok((
            CpuStorage::F32(hs),
            Shape::from((batch, steps, self.hidden)),
        ))
    }

    fn bwd(
        &self,
        x: &Tensor,
        weights: &Tensor,
        _bias: &Tensor,
        res: &Tensor,
        grad_res: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (batch, steps, d) = x.dims3()?;
        let g4 = 4 * self.hidden;
        let Some(saved) = self.saved.lock().expect("not poisoned").take() else {
            bail!("fused LSTM: backward without its forward pass")
        };
        let flat = |t: &Tensor| t.contiguous()?.flatten_all()?.to_vec1::<f32>();
        let (xs, w, hs, dh_out) = (flat(x)?, flat(weights)?, flat(res)?, flat(grad_res)?);
        let h = self.hidden;
        // dh(t−1) = dgates(t) · Uᵀ at every step of every part: with Uᵀ laid out once,
        // row-major, the GEMM reads it as stored. Read through a transposed view, the per-step
        // GEMM at a part's 10–20 rows ran at a third to a quarter of the speed
        // (benches/README.md, run G).
        let recurrent_t = transpose(&w[d * g4..], h, g4);
        let parts = each(saved, |part| {
            let r = part.rows.clone();
            let rows = |per: usize| r.start * steps * per..r.end * steps * per;
            self.backward(
                &xs[rows(d)],
                (&w, &recurrent_t),
                &hs[rows(h)],
                dh_out[rows(h)].to_vec(),
                part,
                steps,
            )
        });
        let (dx, dw, db) = join_gradients(parts);
        let dev = x.device();
        Ok((
            Some(Tensor::from_vec(dx, (batch, steps, d), dev)?),
            Some(Tensor::from_vec(dw, (d + h, g4), dev)?),
            Some(Tensor::from_vec(db, g4, dev)?),
        ))
    }
}

impl Fused {
    /// Back-propagation through time for one part of the batch: its input, the weights with
    /// the recurrent kernel's transpose, its hidden states and their gradients, and what its
    /// forward pass saved; answers its dx and its share of dW and db.
    fn backward(
        &self,
        xs: &[f32],
        (w, recurrent_t): (&[f32], &[f32]),
        hs: &[f32],
        mut dh_out: Vec<f32>,
        saved: Saved,
        steps: usize,
    ) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let (d, h) = (self.input, self.hidden);
        let g4 = 4 * h;
        let batch = saved.rows.len();
        let Saved {
            mut gates,
            cells,
            tanh_cells,
            ..
        } = saved;
        // Walk back through time; `gates` becomes the pre-activation gradients in place.
        let mut dc_next = vec![0f32; batch * h];
        let mut dh_next = vec![0f32; batch * h];
        let mut step_rows = vec![0f32; batch * g4];
        for t in (0..steps).rev() {
            for n in 0..batch {
                let at = n * steps + t;
                let g = &mut gates[at * g4..(at + 1) * g4];
                let tanh_c = &tanh_cells[at * h..(at + 1) * h];
                for j in 0..h {
                    let (i, f, c_in, o) = (g[j], g[h + j], g[2 * h + j], g[3 * h + j]);
                    let before = if t > 0 { cells[(at - 1) * h + j] } else { 0.0 };
                    let dh = dh_out[at * h + j] + dh_next[n * h + j];
                    let tc = tanh_c[j];
                    let dc = dh * o * (1.0 - tc * tc) + dc_next[n * h + j];
                    dc_next[n * h + j] = dc * f;
                    g[j] = dc * c_in * i * (1.0 - i);
                    g[h + j] = dc * before * f * (1.0 - f);
                    g[2 * h + j] = dc * i * (1.0 - c_in * c_in);
                    g[3 * h + j] = dh * tc * o * (1.0 - o);
                }
            }
            if t > 0 {
                // dh(t−1) = dgates(t) · Uᵀ, on the step's rows gathered into one matrix.
                for n in 0..batch {
                    let at = n * steps + t;
                    step_rows[n * g4..(n + 1) * g4].copy_from_slice(&gates[at * g4..(at + 1) * g4]);
                }
                gemm(
                    &mut dh_next,
                    h,
                    &step_rows,
                    false,
                    recurrent_t,
                    false,
                    (batch, g4, h),
                    false,
                );
            }
        }
        dh_out.clear();
        // Weight gradients over all steps at once: [x | h(t−1)]ᵀ · dgates.
        let mut dw = vec![0f32; (d + h) * g4];
        gemm(
            &mut dw,
            g4,
            xs,
            true,
            &gates,
            false,
            (d, batch * steps, g4),
            false,
        );
        let mut prev = vec![0f32; batch * steps * h];
        for n in 0..batch {
            for t in 1..steps {
                let at = n * steps + t;
                prev[at * h..(at + 1) * h].copy_from_slice(&hs[(at - 1) * h..at * h]);
            }
        }
        gemm(
            &mut dw[d * g4..],
            g4,
            &prev,
            true,
            &gates,
            false,
            (h, batch * steps, g4),
            false,
        );
        let mut db = vec![0f32; g4];
        for row in gates.chunks_exact(g4) {
            for (s, v) in db.iter_mut().zip(row) {
                *s += v;
            }
        }
        let mut dx = vec![0f32; batch * steps * d];
        gemm(
            &mut dx,
            d,
            &gates,
            false,
            &w[..d * g4],
            true,
            (batch * steps, g4, d),
            false,
        );
        (dx, dw, db)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    struct Case {
        x: Var,
        kernel: Var,
        recurrent: Var,
        bias: Var,
        /// A fixed random weighting of the outputs, so the loss sees every step.
        r: Tensor,
    }

    fn case(batch: usize, steps: usize, d: usize, h: usize) -> Case {
        let dev = Device::Cpu;
        let var = |shape: &[usize], scale: f64| {
            Var::from_tensor(&(Tensor::randn(0f32, 1.0, shape, &dev).unwrap() * scale).unwrap())
                .unwrap()
        };
        Case {
            x: var(&[batch, steps, d], 1.0),
            kernel: var(&[d, 4 * h], 0.4),
            recurrent: var(&[h, 4 * h], 0.4),
            bias: var(&[4 * h], 0.3),
            r: Tensor::randn(0f32, 1.0, (batch, steps, h), &dev).unwrap(),
        }
    }

    type Layer = fn(&Tensor, &Tensor, &Tensor, &Tensor) -> Result<Tensor>;

    impl Case {
        fn loss(&self, layer: Layer) -> Tensor {
            let out = layer(&self.x, &self.kernel, &self.recurrent, &self.bias).unwrap();
            out.mul(&self.r).unwrap().sum_all().unwrap()
        }

        fn vars(&self) -> [&Var; 4] {
            [&self.x, &self.kernel, &self.recurrent, &self.bias]
        }

        fn grads(&self, layer: Layer) -> Vec<Vec<f32>> {
            let grads = self.loss(layer).backward().unwrap();
            self.vars()
                .iter()
                .map(|v| {
                    grads
                        .get(v.as_tensor())
                        .expect("a gradient for every input")
                        .flatten_all()
                        .unwrap()
                        .to_vec1()
                        .unwrap()
                })
                .collect()
        }
    }

    fn values(t: &Tensor) -> Vec<f32> {
        t.flatten_all().unwrap().to_vec1().unwrap()
    }

    #[test]
    fn the_fused_layer_computes_what_the_stepwise_one_does() {
        let c = case(3, 7, 5, 4);
        let fused_out = values(&fused(&c.x, &c.kernel, &c.recurrent, &c.bias).unwrap());
        let step_out = values(&stepwise(&c.x, &c.kernel, &c.recurrent, &c.bias).unwrap());
        assert_eq!(fused_out.len(), 3 * 7 * 4);
        for (a, b) in fused_out.iter().zip(&step_out) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn its_gradients_match_the_stepwise_layer() {
        let c = case(4, 9, 6, 5);
        crate::learn::cpu::check::same_gradients(
            &["x", "kernel", "recurrent", "bias"],
            &c.grads(fused),
            &c.grads(stepwise),
        );
    }

    #[test]
    fn a_batch_split_over_two_threads_gives_the_same_outputs_and_gradients() {
        crate::learn::cpu::set_cores(2);
        assert_eq!(parts(17, MIN_ROWS).len(), 2, "the batch is split");
        let c = case(17, 5, 6, 5);
        let fused_out = values(&fused(&c.x, &c.kernel, &c.recurrent, &c.bias).unwrap());
        let step_out = values(&stepwise(&c.x, &c.kernel, &c.recurrent, &c.bias).unwrap());
        for (a, b) in fused_out.iter().zip(&step_out) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        crate::learn::cpu::check::same_gradients(
            &["x", "kernel", "recurrent", "bias"],
            &c.grads(fused),
            &c.grads(stepwise),
        );
    }

    #[test]
    fn its_gradients_match_finite_differences() {
        let c = case(2, 6, 3, 4);
        let grads = c.grads(fused);
        crate::learn::cpu::check::finite_differences(&c.vars(), &grads, || {
            c.loss(fused).to_scalar().unwrap()
        });
    }

    #[test]
    fn impossible_shapes_are_refused() {
        let c = case(2, 3, 5, 4);
        let wrong = Tensor::zeros((4, 16), DType::F32, &Device::Cpu).unwrap();
        assert!(fused(&c.x, &wrong, &c.recurrent, &c.bias).is_err());
    }
}
