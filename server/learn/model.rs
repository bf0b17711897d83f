//! The paper's two models (docs/ARCHITECTURE.md, "Models"), in candle, with Keras's conventions so the
//! parameter counts are a fidelity check:
//! - LSTM(64, tanh, return sequences) → LSTM(64, tanh) → Dense(n, softmax), one bias
//!   vector per LSTM layer (Keras's), gates in Keras's order i, f, c, o;
//! - learned positional embedding (30 × 28) added to the input → one pre-norm encoder block
//!   [LayerNorm → MultiHeadAttention(2 heads, key_dim 28) → add; LayerNorm → Dense(1024,
//!   swish) → Dense(28) → add] → global max pooling over time → Dense(n, softmax).
//!
//! Weights are drawn from the crate's seeded generator (Glorot uniform, zero biases, the
//! LSTM's forget bias 1 as Keras's `unit_forget_bias`), so a seed gives the same model.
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
        self.kernel(&format!("{name}.recurrent"), HIDDEN, 4 * HIDDEN)?;
        let mut bias = vec![0.0; 4 * HIDDEN];
        bias[HIDDEN..2 * HIDDEN].fill(1.0);
        self.constant(&format!("{name}.bias"), bias)
    }

    fn layer_norm(&mut self, name: &str, dim: usize) -> Result<()> {
        self.constant(&format!("{name}.gamma"), vec![1.0; dim])?;
        self.constant(&format!("{name}.beta"), vec![0.0; dim])
    }
}

/// A model: its architecture, label count and weights.
pub struct Model {
    pub architecture: Architecture,
    pub labels: usize,
    pub params: Params,
}

/// `x · kernel + bias` over the last dimension. A 3-D input is flattened to one GEMM:
/// `broadcast_matmul` would copy the kernel per window and sum its gradient back over them.
fn dense(p: &Params, name: &str, x: &Tensor) -> Result<Tensor> {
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

impl Model {
    pub fn new(
        architecture: Architecture,
        labels: usize,
        seed: u64,
        dev: &Device,
    ) -> Result<Model> {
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
        Ok(Model {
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
        dense(p, "out", &second.narrow(1, last, 1)?.squeeze(1)?)
    }

    fn transformer(&self, x: &Tensor) -> Result<Tensor> {
        let p = &self.params;
        let (batch, steps, _) = x.dims3()?;
        let x = x.broadcast_add(p.get("position"))?;
        let ln = |name: &str, t: &Tensor| {
            candle_nn::ops::layer_norm_slow(
                t,
                p.get(&format!("{name}.gamma")),
                p.get(&format!("{name}.beta")),
                1e-6,
            )
        };
        let normed = ln("ln1", &x)?;
        // Multi-head attention with key_dim 28 per head (not d_model / heads).
        let heads = |w: &str| -> Result<Tensor> {
            dense(p, &format!("attention.{w}"), &normed)?
                .reshape((batch, steps, HEADS, KEY_DIM))?
                .transpose(1, 2)?
                .contiguous()
        };
        let (q, k, v) = (heads("query")?, heads("key")?, heads("value")?);
        let scores = (q.matmul(&k.transpose(2, 3)?.contiguous()?)? / (KEY_DIM as f64).sqrt())?;
        let weights = candle_nn::ops::softmax(&scores, D::Minus1)?;
        let attended = weights
            .matmul(&v)?
            .transpose(1, 2)?
            .contiguous()?
            .reshape((batch, steps, HEADS * KEY_DIM))?;
        let x = x.add(&dense(p, "attention.output", &attended)?)?;
        let ff = super::feedforward::fused(
            &ln("ln2", &x)?.reshape((batch * steps, FEATURES))?,
            p.get("ff1.kernel"),
            p.get("ff1.bias"),
            p.get("ff2.kernel"),
            p.get("ff2.bias"),
        )?;
        let x = x.add(&ff.reshape((batch, steps, FEATURES))?)?;
        dense(p, "out", &x.max(1)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameter_counts_match_the_paper_and_keras() {
        let dev = Device::Cpu;
        let count = |a, n| Model::new(a, n, 1, &dev).unwrap().params.count();
        assert_eq!(count(Architecture::Lstm, 13), 57_677);
        assert_eq!(count(Architecture::Lstm, 5), 57_157);
        assert_eq!(count(Architecture::Transformer, 13), 66_193);
        assert_eq!(count(Architecture::Transformer, 5), 65_961);
    }

    #[test]
    fn both_models_give_a_distribution_per_window() {
        let dev = Device::Cpu;
        let x = Tensor::randn(0f32, 1.0, (3, WINDOW, FEATURES), &dev).unwrap();
        for a in [Architecture::Lstm, Architecture::Transformer] {
            let m = Model::new(a, 5, 7, &dev).unwrap();
            let p = m.probabilities(&x).unwrap();
            assert_eq!(p.dims(), &[3, 5]);
            let sums: Vec<f32> = p.sum(1).unwrap().to_vec1().unwrap();
            assert!(sums.iter().all(|s| (s - 1.0).abs() < 1e-5), "{sums:?}");
            // The same seed, the same model.
            let again = Model::new(a, 5, 7, &dev)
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
