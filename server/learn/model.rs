//! The paper's two models (docs/ARCHITECTURE.md, "Models"), in candle, with Keras's conventions so the
//! parameter counts are a fidelity check:
//! - LSTM(64, tanh, return sequences) → LSTM(64, tanh) → Dense(n, softmax), one bias
//!   vector per LSTM layer (Keras's), gates in Keras's order i, f, c, o;
//! - learned positional embedding (30 × 28) added to the input → one pre-norm encoder block
//!   [LayerNorm → MultiHeadAttention(2 heads, key_dim 28) → add; LayerNorm → Dense(1024,
//!   swish) → Dense(28) → add] → global max pooling over time → Dense(n, softmax).
//!
//! Weights are drawn from the crate's seeded generator with Keras 3's initialisers (Glorot
//! uniform kernels, an orthogonal recurrent kernel, zero biases, the LSTM's forget bias 1
//! as `unit_forget_bias`), so a seed gives the same model. The attention kernels take the
//! fans of Keras 3's `EinsumDense` (input 28, output 2 × 28), which are those of the 2-D
//! matrices here; `scripts/keras-initialisers.py` measured all of it (the tests below).
//! The models output logits; the softmax is applied by the loss and by `probabilities`.

use candle_core::{D, Device, Result, Tensor, Var};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::WINDOW;
use crate::scene::FEATURES;

pub const HIDDEN: usize = 64;
pub const HEADS: usize = 2;
pub const KEY_DIM: usize = 28;
pub const FF: usize = 1024;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Architecture {
    Lstm,
    Transformer,
}

/// A stored column's text, for the store's row mapping.
impl TryFrom<String> for Architecture {
    type Error = String;
    fn try_from(raw: String) -> std::result::Result<Architecture, String> {
        Architecture::parse(&raw)
    }
}

impl Architecture {
    pub fn parse(text: &str) -> std::result::Result<Architecture, String> {
        match text {
            "lstm" => Ok(Architecture::Lstm),
            "transformer" => Ok(Architecture::Transformer),
            other => Err(format!("must be lstm or transformer, not '{other}'")),
        }
    }

    /// The name the API and the database use.
    pub fn slug(self) -> &'static str {
        match self {
            Architecture::Lstm => "lstm",
            Architecture::Transformer => "transformer",
        }
    }

    /// The name people read.
    pub fn title(self) -> &'static str {
        match self {
            Architecture::Lstm => "LSTM",
            Architecture::Transformer => "Transformer",
        }
    }

    /// Trainable parameters for `labels` outputs, counted as Keras counts them, without
    /// building the network (a test holds it to the built network's count).
    pub fn parameters(self, labels: usize) -> usize {
        let out = |width: usize| (width + 1) * labels;
        match self {
            // Kernel, recurrent kernel and one bias per gate, two layers.
            Architecture::Lstm => {
                4 * HIDDEN * (FEATURES + HIDDEN + 1) + 4 * HIDDEN * (2 * HIDDEN + 1) + out(HIDDEN)
            }
            Architecture::Transformer => {
                let heads = HEADS * KEY_DIM;
                let layer_norm = 2 * FEATURES;
                WINDOW * FEATURES
                    + 2 * layer_norm
                    + 3 * (FEATURES * heads + heads)
                    + (heads * FEATURES + FEATURES)
                    + (FEATURES * FF + FF)
                    + (FF * FEATURES + FEATURES)
                    + out(FEATURES)
            }
        }
    }
}

/// A model's trainable tensors by name, in a fixed order.
pub struct Params {
    pub vars: Vec<(String, Var)>,
}

impl Params {
    pub fn count(&self) -> usize {
        self.vars.iter().map(|(_, v)| v.elem_count()).sum()
    }

    pub fn all(&self) -> Vec<Var> {
        self.vars.iter().map(|(_, v)| v.clone()).collect()
    }

    pub fn get(&self, name: &str) -> &Tensor {
        self.vars
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_tensor())
            .expect("a known parameter")
    }

    /// A copy of every value, for restoring the best epoch's weights.
    pub fn snapshot(&self) -> Result<Vec<Tensor>> {
        self.vars
            .iter()
            .map(|(_, v)| v.as_tensor().copy())
            .collect()
    }

    pub fn restore(&self, values: &[Tensor]) -> Result<()> {
        for ((_, v), t) in self.vars.iter().zip(values) {
            v.set(t)?;
        }
        Ok(())
    }
}

struct Init<'a> {
    rng: &'a mut ChaCha8Rng,
    dev: &'a Device,
    vars: Vec<(String, Var)>,
}

impl Init<'_> {
    fn uniform(&mut self, name: &str, shape: &[usize], limit: f32) -> Result<()> {
        let n: usize = shape.iter().product();
        let values: Vec<f32> = (0..n)
            .map(|_| self.rng.random_range(-limit..limit))
            .collect();
        let t = Tensor::from_vec(values, shape, self.dev)?;
        self.vars.push((name.to_owned(), Var::from_tensor(&t)?));
        Ok(())
    }

    /// Glorot uniform, Keras's default kernel initialiser.
    fn kernel(&mut self, name: &str, fan_in: usize, fan_out: usize) -> Result<()> {
        let limit = (6.0 / (fan_in + fan_out) as f32).sqrt();
        self.uniform(name, &[fan_in, fan_out], limit)
    }

    /// Keras's `Orthogonal` (gain 1) for a `rows` × `cols` kernel with rows ≤ cols: a
    /// Gaussian `cols` × `rows` matrix, its QR's Q sign-corrected by R's diagonal (what
    /// Gram–Schmidt gives), transposed. The rows come out orthonormal over the whole kernel
    /// (all four gates together), not per gate block: Keras draws one matrix.
    fn orthogonal(&mut self, name: &str, rows: usize, cols: usize) -> Result<()> {
        use rand_distr::{Distribution, StandardNormal};
        let mut q: Vec<Vec<f64>> = (0..rows)
            .map(|_| {
                (0..cols)
                    .map(|_| StandardNormal.sample(&mut *self.rng))
                    .collect()
            })
            .collect();
        for i in 0..rows {
            // Modified Gram–Schmidt, twice: once leaves rounding of 1e-7 in float32's range.
            for _ in 0..2 {
                for j in 0..i {
                    let dot: f64 = q[i].iter().zip(&q[j]).map(|(a, b)| a * b).sum();
                    let (done, rest) = q.split_at_mut(i);
                    for (a, b) in rest[0].iter_mut().zip(&done[j]) {
                        *a -= dot * b;
                    }
                }
            }
            let norm = q[i].iter().map(|a| a * a).sum::<f64>().sqrt();
            q[i].iter_mut().for_each(|a| *a /= norm);
        }
        let values: Vec<f32> = q.iter().flatten().map(|&v| v as f32).collect();
        let t = Tensor::from_vec(values, (rows, cols), self.dev)?;
        self.vars.push((name.to_owned(), Var::from_tensor(&t)?));
        Ok(())
    }

    fn constant(&mut self, name: &str, values: Vec<f32>) -> Result<()> {
        let n = values.len();
        let t = Tensor::from_vec(values, n, self.dev)?;
        self.vars.push((name.to_owned(), Var::from_tensor(&t)?));
        Ok(())
    }

    fn dense(&mut self, name: &str, fan_in: usize, fan_out: usize) -> Result<()> {
        self.kernel(&format!("{name}.kernel"), fan_in, fan_out)?;
        self.constant(&format!("{name}.bias"), vec![0.0; fan_out])
    }

    fn lstm(&mut self, name: &str, input: usize) -> Result<()> {
        self.kernel(&format!("{name}.kernel"), input, 4 * HIDDEN)?;
        self.orthogonal(&format!("{name}.recurrent"), HIDDEN, 4 * HIDDEN)?;
        let mut bias = vec![0.0; 4 * HIDDEN];
        bias[HIDDEN..2 * HIDDEN].fill(1.0);
        self.constant(&format!("{name}.bias"), bias)
    }

    fn layer_norm(&mut self, name: &str, dim: usize) -> Result<()> {
        self.constant(&format!("{name}.gamma"), vec![1.0; dim])?;
        self.constant(&format!("{name}.beta"), vec![0.0; dim])
    }
}

/// A network's layers: its architecture, label count and weights (the standardisation
/// that makes it take raw features is [`super::network::Network`]'s).
pub struct Layers {
    pub architecture: Architecture,
    pub labels: usize,
    pub params: Params,
}

/// `x · kernel + bias` over the last dimension. A 3-D input is flattened to one GEMM:
/// `broadcast_matmul` would copy the kernel per window and sum its gradient back over them.
fn dense_layer(p: &Params, name: &str, x: &Tensor) -> Result<Tensor> {
    let (kernel, bias) = (
        p.get(&format!("{name}.kernel")),
        p.get(&format!("{name}.bias")),
    );
    match *x.dims() {
        [batch, steps, width] => x
            .reshape((batch * steps, width))?
            .matmul(kernel)?
            .broadcast_add(bias)?
            .reshape((batch, steps, kernel.dim(1)?)),
        _ => x.matmul(kernel)?.broadcast_add(bias),
    }
}

impl Layers {
    pub fn new(
        architecture: Architecture,
        labels: usize,
        seed: u64,
        dev: &Device,
    ) -> Result<Layers> {
        use rand::SeedableRng;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut init = Init {
            rng: &mut rng,
            dev,
            vars: Vec::new(),
        };
        match architecture {
            Architecture::Lstm => {
                init.lstm("lstm1", FEATURES)?;
                init.lstm("lstm2", HIDDEN)?;
                init.dense("out", HIDDEN, labels)?;
            }
            Architecture::Transformer => {
                // Keras's Embedding draws uniformly from ±0.05.
                init.uniform("position", &[WINDOW, FEATURES], 0.05)?;
                init.layer_norm("ln1", FEATURES)?;
                for w in ["query", "key", "value"] {
                    init.dense(&format!("attention.{w}"), FEATURES, HEADS * KEY_DIM)?;
                }
                init.dense("attention.output", HEADS * KEY_DIM, FEATURES)?;
                init.layer_norm("ln2", FEATURES)?;
                init.dense("ff1", FEATURES, FF)?;
                init.dense("ff2", FF, FEATURES)?;
                init.dense("out", FEATURES, labels)?;
            }
        }
        Ok(Layers {
            architecture,
            labels,
            params: Params { vars: init.vars },
        })
    }

    /// Logits for a batch of windows `x` [batch, 30, 28] (standardised features).
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        match self.architecture {
            Architecture::Lstm => self.lstm(x),
            Architecture::Transformer => self.transformer(x),
        }
    }

    pub fn probabilities(&self, x: &Tensor) -> Result<Tensor> {
        candle_nn::ops::softmax(&self.forward(x)?, D::Minus1)
    }

    fn lstm(&self, x: &Tensor) -> Result<Tensor> {
        let p = &self.params;
        let layer = |name: &str, input: &Tensor| {
            super::lstm::fused(
                input,
                p.get(&format!("{name}.kernel")),
                p.get(&format!("{name}.recurrent")),
                p.get(&format!("{name}.bias")),
            )
        };
        let second = layer("lstm2", &layer("lstm1", x)?)?;
        let last = second.dim(1)? - 1;
        dense_layer(p, "out", &second.narrow(1, last, 1)?.squeeze(1)?)
    }

    fn transformer(&self, x: &Tensor) -> Result<Tensor> {
        let p = &self.params;
        let (batch, steps, _) = x.dims3()?;
        let x = x.broadcast_add(p.get("position"))?;
        let dense = |name: &str| {
            [
                p.get(&format!("{name}.kernel")),
                p.get(&format!("{name}.bias")),
            ]
        };
        // Multi-head attention with key_dim 28 per head (not d_model / heads).
        let attention = super::attention::Weights {
            gamma: p.get("ln1.gamma"),
            beta: p.get("ln1.beta"),
            query: dense("attention.query"),
            key: dense("attention.key"),
            value: dense("attention.value"),
            output: dense("attention.output"),
        };
        let x = super::attention::fused(&x, &attention, HEADS, KEY_DIM)?;
        let normed = super::norm::fused(&x, p.get("ln2.gamma"), p.get("ln2.beta"))?;
        let ff = super::feedforward::fused(
            &normed.reshape((batch * steps, FEATURES))?,
            p.get("ff1.kernel"),
            p.get("ff1.bias"),
            p.get("ff2.kernel"),
            p.get("ff2.bias"),
        )?;
        let x = x.add(&ff.reshape((batch, steps, FEATURES))?)?;
        dense_layer(p, "out", &x.max(1)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameter_counts_match_the_paper_and_keras() {
        let dev = Device::Cpu;
        let count = |a, n| Layers::new(a, n, 1, &dev).unwrap().params.count();
        assert_eq!(count(Architecture::Lstm, 13), 57_677);
        assert_eq!(count(Architecture::Lstm, 5), 57_157);
        assert_eq!(count(Architecture::Transformer, 13), 66_193);
        assert_eq!(count(Architecture::Transformer, 5), 65_961);
        for a in [Architecture::Lstm, Architecture::Transformer] {
            for n in [2, 5, 13] {
                assert_eq!(a.parameters(n), count(a, n), "{a:?} with {n} labels");
            }
        }
    }

    use Architecture::{Lstm, Transformer};

    /// Keras 3.16's figures for the paper's models (L5), from `scripts/keras-initialisers.py`
    /// over 20 seeds: per weight, the largest |w| over the seeds and the mean SD.
    const KERAS: [(Architecture, &str, f64, f64); 16] = [
        (Lstm, "lstm1.kernel", 0.1454, 0.0838),
        (Lstm, "lstm1.recurrent", 0.3001, 0.0625),
        (Lstm, "lstm2.kernel", 0.1369, 0.0790),
        (Lstm, "lstm2.recurrent", 0.2821, 0.0625),
        (Lstm, "out.kernel", 0.2948, 0.1699),
        (Lstm, "lstm1.bias", 1.0, 0.4330),
        (Transformer, "position", 0.0500, 0.0288),
        (Transformer, "attention.query.kernel", 0.2673, 0.1546),
        (Transformer, "attention.key.kernel", 0.2672, 0.1540),
        (Transformer, "attention.value.kernel", 0.2673, 0.1543),
        (Transformer, "attention.output.kernel", 0.2673, 0.1539),
        (Transformer, "ff1.kernel", 0.0755, 0.0436),
        (Transformer, "ff2.kernel", 0.0755, 0.0436),
        (Transformer, "out.kernel", 0.4263, 0.2454),
        (Transformer, "ln1.gamma", 1.0, 0.0),
        (Transformer, "attention.query.bias", 0.0, 0.0),
    ];
    /// The same script's mean largest |W·Wᵀ − I| of the recurrent kernels: over the whole
    /// kernel (orthonormal rows) and over its worst gate block (the blocks alone are not
    /// orthogonal).
    const KERAS_GRAM_OFF: f64 = 6.3e-7;
    const KERAS_BLOCK_GRAM_OFF: f64 = 0.85;

    fn largest_gram_off(w: &[Vec<f32>]) -> f64 {
        let mut worst = 0f64;
        for (i, a) in w.iter().enumerate() {
            for (j, b) in w.iter().enumerate() {
                let dot: f64 = a.iter().zip(b).map(|(x, y)| f64::from(*x * *y)).sum();
                worst = worst.max((dot - if i == j { 1.0 } else { 0.0 }).abs());
            }
        }
        worst
    }

    /// Largest |w| and SD of one tensor.
    fn spread(t: &Tensor) -> (f64, f64) {
        let v: Vec<f64> = t
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
            .into_iter()
            .map(f64::from)
            .collect();
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        (v.iter().map(|x| x.abs()).fold(0.0, f64::max), sd)
    }

    #[test]
    fn fresh_weights_are_distributed_as_keras_draws_them() {
        let seeds = 20;
        let mut figures = [(0f64, 0f64); KERAS.len()];
        let (mut gram, mut block_gram) = (0.0, 0.0);
        for seed in 0..seeds {
            for a in [Lstm, Transformer] {
                let m = Layers::new(a, 5, seed, &Device::Cpu).unwrap();
                for (k, (arch, name, ..)) in KERAS.iter().enumerate() {
                    if *arch == a {
                        let (largest, sd) = spread(m.params.get(name));
                        figures[k].0 = figures[k].0.max(largest);
                        figures[k].1 += sd / seeds as f64;
                    }
                }
                if a == Lstm {
                    let w: Vec<Vec<f32>> = m.params.get("lstm1.recurrent").to_vec2().unwrap();
                    gram += largest_gram_off(&w) / seeds as f64;
                    let worst_block = (0..4)
                        .map(|g| {
                            let block: Vec<Vec<f32>> = w
                                .iter()
                                .map(|r| r[g * HIDDEN..(g + 1) * HIDDEN].to_vec())
                                .collect();
                            largest_gram_off(&block)
                        })
                        .fold(0.0, f64::max);
                    block_gram += worst_block / seeds as f64;
                }
            }
        }
        for ((arch, name, want_max, want_sd), (largest, sd)) in KERAS.iter().zip(figures) {
            // A uniform's largest of 20 draws lies within 1 % of its limit; an orthogonal
            // matrix's largest entry varies more (Keras's two kernels: 0.28 and 0.30).
            let slack = if name.contains("recurrent") {
                0.1
            } else {
                0.01
            };
            assert!(
                (largest - want_max).abs() <= slack * want_max + 1e-4,
                "{arch:?} {name}: largest |w| {largest:.4}, Keras {want_max}"
            );
            assert!(
                (sd - want_sd).abs() <= 0.03 * want_sd + 1e-9,
                "{arch:?} {name}: SD {sd:.4}, Keras {want_sd}"
            );
        }
        assert!(gram < 10.0 * KERAS_GRAM_OFF, "W·Wᵀ − I up to {gram}");
        assert!(
            (block_gram - KERAS_BLOCK_GRAM_OFF).abs() < 0.1,
            "gate blocks {block_gram}: Keras orthogonalises the whole kernel, not each gate"
        );
    }

    #[test]
    fn both_models_give_a_distribution_per_window() {
        let dev = Device::Cpu;
        let x = Tensor::randn(0f32, 1.0, (3, WINDOW, FEATURES), &dev).unwrap();
        for a in [Architecture::Lstm, Architecture::Transformer] {
            let m = Layers::new(a, 5, 7, &dev).unwrap();
            let p = m.probabilities(&x).unwrap();
            assert_eq!(p.dims(), &[3, 5]);
            let sums: Vec<f32> = p.sum(1).unwrap().to_vec1().unwrap();
            assert!(sums.iter().all(|s| (s - 1.0).abs() < 1e-5), "{sums:?}");
            // The same seed, the same model.
            let again = Layers::new(a, 5, 7, &dev)
                .unwrap()
                .probabilities(&x)
                .unwrap();
            let diff: f32 = (p - again)
                .unwrap()
                .abs()
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar()
                .unwrap();
            assert_eq!(diff, 0.0);
        }
    }
}
