//! Adam, each parameter updated in place in one pass over its values. candle-nn's `AdamW`
//! is a dozen tensor ops per parameter and step, each a fresh tensor: at batch 20 it was 5 to
//! 7 % of a training step for 16 parameters. The update is `AdamW`'s without weight decay
//! (ε added to √v̂, the bias corrections applied to m and v), in float32 where `AdamW` takes
//! its constants in float64, so the two agree to rounding (a test holds them within 10⁻⁵
//! over 50 steps): θ ← θ − lr · m̂ / (√v̂ + ε), m̂ = m / (1 − β₁ᵗ), v̂ = v / (1 − β₂ᵗ).

use std::cell::RefCell;

use candle_core::backprop::GradStore;
use candle_core::{CpuStorage, InplaceOp2, Layout, Result, Var, bail};

use super::cpu::contiguous;

const BETA1: f32 = 0.9;
const BETA2: f32 = 0.999;
/// Keras's ε.
const EPSILON: f32 = 1e-7;

pub struct Adam {
    params: Vec<Moments>,
    learning_rate: f32,
    /// Steps taken.
    t: i32,
}

/// A parameter and its running first and second moments.
struct Moments {
    var: Var,
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Adam {
    pub fn new(vars: Vec<Var>, learning_rate: f64) -> Adam {
        let params = vars
            .into_iter()
            .map(|var| {
                let n = var.elem_count();
                Moments {
                    var,
                    m: vec![0.0; n],
                    v: vec![0.0; n],
                }
            })
            .collect();
        Adam {
            params,
            learning_rate: learning_rate as f32,
            t: 0,
        }
    }

    /// One update of every parameter that has a gradient in `grads`.
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.t += 1;
        let corrections = (
            (1.0 / (1.0 - f64::from(BETA1).powi(self.t))) as f32,
            (1.0 / (1.0 - f64::from(BETA2).powi(self.t))) as f32,
        );
        for p in &mut self.params {
            let Some(g) = grads.get(p.var.as_tensor()) else {
                continue;
            };
            let update = Update {
                moments: RefCell::new((&mut p.m, &mut p.v)),
                learning_rate: self.learning_rate,
                corrections,
            };
            p.var.as_tensor().inplace_op2(&g.contiguous()?, &update)?;
        }
        Ok(())
    }
}

/// One parameter's update, applied to its storage by candle.
struct Update<'a> {
    moments: RefCell<(&'a mut Vec<f32>, &'a mut Vec<f32>)>,
    learning_rate: f32,
    /// 1 / (1 − β₁ᵗ) and 1 / (1 − β₂ᵗ).
    corrections: (f32, f32),
}

impl InplaceOp2 for Update<'_> {
    fn name(&self) -> &'static str {
        "adam"
    }

    fn cpu_fwd(
        &self,
        s1: &mut CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<()> {
        let g = contiguous(s2, l2)?;
        let CpuStorage::F32(data) = s1 else {
            bail!("Adam updates f32 parameters")
        };
        let Some((from, to)) = l1.contiguous_offsets() else {
            bail!("Adam updates contiguous parameters")
        };
        let theta = &mut data[from..to];
        let mut moments = self.moments.borrow_mut();
        let (m, v) = &mut *moments;
        if theta.len() != g.len() || m.len() != g.len() {
            bail!("Adam: a gradient of {} for {} values", g.len(), theta.len())
        }
        let (cm, cv) = self.corrections;
        for (((theta, &g), m), v) in theta.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            *m = *m * BETA1 + g * (1.0 - BETA1);
            *v = *v * BETA2 + g * g * (1.0 - BETA2);
            *theta -= self.learning_rate * (*m * cm) / ((*v * cv).sqrt() + EPSILON);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Tensor};
    use candle_nn::{AdamW, Optimizer, ParamsAdamW};

    #[test]
    fn it_trains_as_candles_adamw_without_weight_decay() {
        let dev = Device::Cpu;
        // Fixed values, each at most 1.1 from its target, so that 50 steps of at most about
        // the learning rate each can reach it: with random ones the loss now and then fell
        // by less than ten times (a start 3 from its target needs 60 steps).
        let values = |f: fn(usize) -> f32| {
            Tensor::from_vec((0..12).map(f).collect::<Vec<f32>>(), (3, 4), &dev).unwrap()
        };
        let start = values(|i| (i % 5) as f32 * 0.35 - 0.7);
        let target = values(|i| ((i * 7) % 4) as f32 * 0.25 - 0.4);
        let (ours, theirs) = (
            Var::from_tensor(&start).unwrap(),
            Var::from_tensor(&start).unwrap(),
        );
        let mut adam = Adam::new(vec![ours.clone()], 0.05);
        let params = ParamsAdamW {
            lr: 0.05,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-7,
            weight_decay: 0.0,
        };
        let mut adamw = AdamW::new(vec![theirs.clone()], params).unwrap();
        let loss = |v: &Var| {
            v.as_tensor()
                .sub(&target)
                .unwrap()
                .sqr()
                .unwrap()
                .sum_all()
                .unwrap()
        };
        let first = loss(&ours).to_scalar::<f32>().unwrap();
        for _ in 0..50 {
            adam.step(&loss(&ours).backward().unwrap()).unwrap();
            adamw.step(&loss(&theirs).backward().unwrap()).unwrap();
        }
        let (a, b): (Vec<f32>, Vec<f32>) = (
            ours.flatten_all().unwrap().to_vec1().unwrap(),
            theirs.flatten_all().unwrap().to_vec1().unwrap(),
        );
        for (p, q) in a.iter().zip(&b) {
            assert!((p - q).abs() < 1e-5, "{p} vs {q}");
        }
        let last = loss(&ours).to_scalar::<f32>().unwrap();
        assert!(last < first / 10.0, "the loss went from {first} to {last}");
    }

    #[test]
    fn a_parameter_without_a_gradient_is_left_as_it_is() {
        let dev = Device::Cpu;
        let (used, unused) = (
            Var::from_tensor(&Tensor::ones(3, candle_core::DType::F32, &dev).unwrap()).unwrap(),
            Var::from_tensor(&Tensor::ones(2, candle_core::DType::F32, &dev).unwrap()).unwrap(),
        );
        let mut adam = Adam::new(vec![used.clone(), unused.clone()], 0.1);
        let grads = used.as_tensor().sum_all().unwrap().backward().unwrap();
        adam.step(&grads).unwrap();
        let moved: Vec<f32> = used.to_vec1().unwrap();
        // The first step moves each value by the learning rate (m̂ / √v̂ = sign g).
        assert!(moved.iter().all(|v| (v - 0.9).abs() < 1e-5), "{moved:?}");
        assert_eq!(unused.to_vec1::<f32>().unwrap(), [1.0, 1.0]);
    }
}
