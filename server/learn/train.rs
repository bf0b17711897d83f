//! Training and participant-grouped cross-validation (docs/ARCHITECTURE.md, "Models"): Adam (lr 1e-3),
//! categorical cross-entropy, batches of 20, at most 100 epochs, early stopping with
//! patience 10 on validation accuracy restoring the best weights; 6 folds by participant
//! (nobody in two folds); features standardised with the training folds' mean and SD.
//! Validation is a held-out share of the training participants by default; `paper` mode
//! monitors the test fold instead, as the paper did (a leak, labelled as such). Beside each
//! fold's top-1/2/3 accuracy: the ceiling (per frame, the share of test participants who
//! looked at the most common label) and the per-frame lookup baseline (the training
//! participants' most common label for that frame). Runs on the calling thread.

use std::collections::{BTreeMap, HashMap};

use candle_core::{Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::model::{Architecture, Model};
use super::network::Network;
use super::{Samples, WINDOW};
use crate::ids::VideoId;
use crate::scene::FEATURES;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Validation {
    /// A held-out share of the training participants (the default).
    HeldOut,
    /// The test fold, as the paper did: optimistic, and labelled so.
    Paper,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default)]
pub struct TrainConfig {
    pub architecture: Architecture,
    pub max_epochs: usize,
    pub batch: usize,
    pub patience: usize,
    pub learning_rate: f64,
    pub folds: usize,
    /// Keep every n-th window (the `quick` preset's 10; the paper's 1).
    pub window_step: usize,
    pub validation: Validation,
    /// Share of the training participants held out for validation.
    pub validation_share: f64,
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig::paper(Architecture::Lstm)
    }
}

impl TrainConfig {
    /// The paper's protocol: every window, up to 100 epochs, batch 20.
    pub fn paper(architecture: Architecture) -> TrainConfig {
        TrainConfig {
            architecture,
            max_epochs: 100,
            batch: 20,
            patience: 10,
            learning_rate: 1e-3,
            folds: 6,
            window_step: 1,
            validation: Validation::HeldOut,
            validation_share: 0.15,
            seed: 1,
        }
    }

    /// A preset by name: `quick` or `paper`.
    pub fn preset(name: &str, architecture: Architecture) -> Result<TrainConfig, String> {
        match name {
            "quick" => Ok(TrainConfig::quick(architecture)),
            "paper" => Ok(TrainConfig::paper(architecture)),
            other => Err(format!("must be quick or paper, not '{other}'")),
        }
    }

    /// What makes a run impossible, said before it is queued or started.
    pub fn validate(&self) -> Result<(), String> {
        if self.batch == 0
            || self.max_epochs == 0
            || self.max_epochs > 1000
            || self.folds < 2
            || self.window_step == 0
        {
            return Err(
                "batch, epochs (at most 1000) and window step must be at least 1, folds at least 2"
                    .into(),
            );
        }
        Ok(())
    }

    /// Minutes instead of hours: every 10th window, at most 10 epochs.
    pub fn quick(architecture: Architecture) -> TrainConfig {
        TrainConfig {
            max_epochs: 10,
            window_step: 10,
            ..TrainConfig::paper(architecture)
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("{0}")]
    Invalid(String),
    #[error("training failed: {0}")]
    Engine(#[from] candle_core::Error),
    #[error("cancelled")]
    Cancelled,
}

/// Where training is, for a progress bar.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Progress {
    /// 1 to `folds`; `folds + 1` while the network on everybody trains.
    pub fold: usize,
    pub folds: usize,
    pub epoch: usize,
    pub max_epochs: usize,
    pub loss: f64,
    pub accuracy: f64,
    pub validation_accuracy: f64,
    /// Training windows per second so far (the batches' time alone, without validation).
    pub windows_per_second: f64,
    /// This network's epochs so far: (loss, accuracy, validation accuracy), for the curves.
    pub history: Vec<[f64; 3]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct FoldResult {
    pub fold: usize,
    pub test_participants: Vec<String>,
    pub epochs: usize,
    pub best_epoch: usize,
    /// Top-1, top-2 and top-3 accuracy on the test fold.
    pub top: [f64; 3],
    pub loss: f64,
    /// `confusion[true][predicted]`, top-1.
    pub confusion: Vec<Vec<usize>>,
    pub ceiling: f64,
    pub baseline: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct CvResult {
    pub config: TrainConfig,
    pub windows: usize,
    pub folds: Vec<FoldResult>,
    /// Mean and SD over the folds of top-1, top-2, top-3.
    pub top_mean: [f64; 3],
    pub top_sd: [f64; 3],
    pub ceiling_mean: f64,
    pub baseline_mean: f64,
    pub windows_per_second: f64,
}

fn mean_sd(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, var.sqrt())
}

/// Per-feature mean and SD over the windows `rows` (all 30 steps); an SD of 0 counts as 1.
pub fn standardisation(s: &Samples, rows: &[usize]) -> ([f32; FEATURES], [f32; FEATURES]) {
    let (mut sum, mut sq) = ([0f64; FEATURES], [0f64; FEATURES]);
    for &i in rows {
        for t in 0..WINDOW {
            let at = (i * WINDOW + t) * FEATURES;
            for f in 0..FEATURES {
                let v = f64::from(s.x[at + f]);
                sum[f] += v;
                sq[f] += v * v;
            }
        }
    }
    let n = (rows.len() * WINDOW).max(1) as f64;
    let (mut mean, mut sd) = ([0f32; FEATURES], [1f32; FEATURES]);
    for f in 0..FEATURES {
        let m = sum[f] / n;
        let v = (sq[f] / n - m * m).max(0.0).sqrt();
        mean[f] = m as f32;
        sd[f] = if v > 1e-9 { v as f32 } else { 1.0 };
    }
    (mean, sd)
}

struct Data<'a> {
    s: &'a Samples,
    mean: [f32; FEATURES],
    sd: [f32; FEATURES],
    dev: &'a Device,
}

impl Data<'_> {
    fn batch(&self, rows: &[usize]) -> candle_core::Result<(Tensor, Tensor)> {
        let mut x = Vec::with_capacity(rows.len() * WINDOW * FEATURES);
        for &i in rows {
            let from = i * WINDOW * FEATURES;
            for (k, v) in self.s.x[from..from + WINDOW * FEATURES].iter().enumerate() {
                let f = k % FEATURES;
                x.push((v - self.mean[f]) / self.sd[f]);
            }
        }
        let y: Vec<u32> = rows.iter().map(|&i| self.s.y[i]).collect();
        Ok((
            Tensor::from_vec(x, (rows.len(), WINDOW, FEATURES), self.dev)?,
            Tensor::from_vec(y, rows.len(), self.dev)?,
        ))
    }
}

/// Top-k hits and the summed loss of `model` on `rows`, with the top-1 confusion matrix.
fn evaluate(
    model: &Model,
    data: &Data,
    rows: &[usize],
) -> candle_core::Result<([usize; 3], f64, Vec<Vec<usize>>)> {
    let mut hits = [0usize; 3];
    let mut loss = 0.0;
    let mut confusion = vec![vec![0; model.labels]; model.labels];
    for chunk in rows.chunks(256) {
        let (x, y) = data.batch(chunk)?;
        let logits = model.forward(&x)?.detach();
        loss += f64::from(candle_nn::loss::cross_entropy(&logits, &y)?.to_scalar::<f32>()?)
            * chunk.len() as f64;
        let probs: Vec<Vec<f32>> = candle_nn::ops::softmax(&logits, 1)?.to_vec2()?;
        for (p, &i) in probs.iter().zip(chunk) {
            let truth = data.s.y[i] as usize;
            let mut order: Vec<usize> = (0..p.len()).collect();
            order.sort_by(|a, b| p[*b].total_cmp(&p[*a]));
            for (k, hit) in hits.iter_mut().enumerate() {
                if order[..=k].contains(&truth) {
                    *hit += 1;
                }
            }
            confusion[truth][order[0]] += 1;
        }
    }
    Ok((hits, loss, confusion))
}

fn accuracy(model: &Model, data: &Data, rows: &[usize]) -> candle_core::Result<f64> {
    Ok(evaluate(model, data, rows)?.0[0] as f64 / rows.len().max(1) as f64)
}

/// The frame a window predicts: its video and the frame after it.
fn target_frame(s: &Samples, i: usize) -> (VideoId, u32) {
    (s.video[i], s.start[i] + WINDOW as u32)
}

/// The ceiling and the lookup baseline on the test rows.
fn ceiling_and_baseline(s: &Samples, train: &[usize], test: &[usize], labels: usize) -> (f64, f64) {
    let counts = |rows: &[usize]| {
        let mut m: HashMap<(VideoId, u32), Vec<usize>> = HashMap::new();
        for &i in rows {
            m.entry(target_frame(s, i))
                .or_insert_with(|| vec![0; labels])[s.y[i] as usize] += 1;
        }
        m
    };
    let mode = |c: &[usize]| {
        (0..c.len())
            .max_by_key(|l| (c[*l], std::cmp::Reverse(*l)))
            .unwrap_or(0)
    };
    let (test_counts, train_counts) = (counts(test), counts(train));
    let best: usize = test_counts.values().map(|c| c[mode(c)]).sum();
    let mut overall = vec![0; labels];
    for &i in train {
        overall[s.y[i] as usize] += 1;
    }
    let fallback = mode(&overall);
    let right = test
        .iter()
        .filter(|&&i| {
            let guess = train_counts
                .get(&target_frame(s, i))
                .map_or(fallback, |c| mode(c));
            guess == s.y[i] as usize
        })
        .count();
    let n = test.len().max(1) as f64;
    (best as f64 / n, right as f64 / n)
}

/// A cross-validation's figures and its networks: one per fold, and one trained on every
/// participant (the one to deploy; the folds' figures are its expected accuracy).
pub struct Trained {
    pub result: CvResult,
    pub folds: Vec<Network>,
    pub everyone: Network,
}

/// Holds out `share` of `people` (at least one, never all) for validation.
fn hold_out<'a>(people: &mut Vec<&'a str>, share: f64, rng: &mut ChaCha8Rng) -> Vec<&'a str> {
    people.sort_unstable();
    people.shuffle(rng);
    let n = ((people.len() as f64 * share).round() as usize).clamp(1, people.len() - 1);
    people[..n].to_vec()
}

/// One training run with early stopping, as every fold and the final network have it.
struct Run<'a> {
    samples: &'a Samples,
    labels: usize,
    config: &'a TrainConfig,
    stop: &'a std::sync::atomic::AtomicBool,
    progress: &'a mut dyn FnMut(&Progress) -> bool,
    /// Time spent in training batches and the windows they held, over all networks, for
    /// the throughput (validation passes left out, as a training benchmark counts it).
    training: std::time::Duration,
    trained: usize,
}

impl Run<'_> {
    /// Trains a network on `train`, keeping the weights of its best epoch on `validation`;
    /// `fold` is reported in the progress (folds + 1 for the network on everybody).
    fn fit(
        &mut self,
        fold: usize,
        train: &[usize],
        validation: &[usize],
        rng: &mut ChaCha8Rng,
    ) -> Result<(Network, usize, usize), TrainError> {
        let (config, samples) = (self.config, self.samples);
        let dev = Device::Cpu;
        let (mean, sd) = standardisation(samples, train);
        let data = Data {
            s: samples,
            mean,
            sd,
            dev: &dev,
        };
        let model = Model::new(
            config.architecture,
            self.labels,
            config.seed + fold as u64 - 1,
            &dev,
        )?;
        let mut opt = AdamW::new(
            model.params.all(),
            ParamsAdamW {
                lr: config.learning_rate,
                beta1: 0.9,
                beta2: 0.999,
                // Keras's epsilon.
                eps: 1e-7,
                weight_decay: 0.0,
            },
        )?;
        let (mut best, mut best_epoch, mut best_weights) = (-1.0, 0, model.params.snapshot()?);
        let mut order = train.to_vec();
        let (mut epochs, mut history) = (0, Vec::new());
        for epoch in 1..=config.max_epochs {
            epochs = epoch;
            order.shuffle(rng);
            let batches = std::time::Instant::now();
            let (mut loss_sum, mut hits) = (0.0, 0usize);
            for chunk in order.chunks(config.batch) {
                if self.stop.load(std::sync::atomic::Ordering::Relaxed) {
                    return Err(TrainError::Cancelled);
                }
                let (x, y) = data.batch(chunk)?;
                let logits = model.forward(&x)?;
                let loss = candle_nn::loss::cross_entropy(&logits, &y)?;
                opt.backward_step(&loss)?;
                loss_sum += f64::from(loss.to_scalar::<f32>()?) * chunk.len() as f64;
                let predicted: Vec<u32> = logits.argmax(1)?.to_vec1()?;
                hits += predicted
                    .iter()
                    .zip(chunk)
                    .filter(|(p, i)| **p == samples.y[**i])
                    .count();
                self.trained += chunk.len();
            }
            self.training += batches.elapsed();
            let val = accuracy(&model, &data, validation)?;
            if val > best {
                (best, best_epoch, best_weights) = (val, epoch, model.params.snapshot()?);
            }
            let (loss, train_accuracy) = (
                loss_sum / order.len().max(1) as f64,
                hits as f64 / order.len().max(1) as f64,
            );
            history.push([loss, train_accuracy, val]);
            let report = Progress {
                fold,
                folds: config.folds,
                epoch,
                max_epochs: config.max_epochs,
                loss,
                accuracy: train_accuracy,
                validation_accuracy: val,
                windows_per_second: self.throughput(),
                history: history.clone(),
            };
            if !(self.progress)(&report) {
                return Err(TrainError::Cancelled);
            }
            if epoch - best_epoch >= config.patience {
                break;
            }
        }
        model.params.restore(&best_weights)?;
        Ok((Network { model, mean, sd }, epochs, best_epoch))
    }

    fn throughput(&self) -> f64 {
        self.trained as f64 / self.training.as_secs_f64().max(1e-9)
    }
}

/// Cross-validates `config` on the samples, then trains the network on everybody;
/// `progress` hears every epoch and stops the run by answering false; `stop`, checked
/// between batches, stops it sooner.
pub fn cross_validate(
    samples: &Samples,
    labels: usize,
    config: &TrainConfig,
    stop: &std::sync::atomic::AtomicBool,
    progress: &mut dyn FnMut(&Progress) -> bool,
) -> Result<Trained, TrainError> {
    config.validate().map_err(TrainError::Invalid)?;
    let kept: Vec<usize> = (0..samples.len())
        .filter(|&i| samples.start[i] as usize % config.window_step == 0)
        .collect();
    let mut people: Vec<String> = kept
        .iter()
        .map(|&i| samples.participant[i].clone())
        .collect();
    people.sort();
    people.dedup();
    if people.len() < config.folds {
        return Err(TrainError::Invalid(format!(
            "{} folds need at least {} participants; the dataset has {}",
            config.folds,
            config.folds,
            people.len()
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    people.shuffle(&mut rng);
    let fold_of: BTreeMap<&str, usize> = people
        .iter()
        .enumerate()
        .map(|(j, p)| (p.as_str(), j % config.folds))
        .collect();
    let mut run = Run {
        samples,
        labels,
        config,
        stop,
        progress,
        training: std::time::Duration::ZERO,
        trained: 0,
    };
    let held_out = |rows: &[usize], held: &[&str]| -> (Vec<usize>, Vec<usize>) {
        let (v, t) = rows
            .iter()
            .partition(|&&i| held.contains(&samples.participant[i].as_str()));
        (t, v)
    };
    let mut folds = Vec::new();
    let mut networks = Vec::new();
    for fold in 0..config.folds {
        let in_fold = |i: &usize| fold_of[samples.participant[*i].as_str()] == fold;
        let test: Vec<usize> = kept.iter().copied().filter(in_fold).collect();
        let rest: Vec<usize> = kept.iter().copied().filter(|i| !in_fold(i)).collect();
        let (train, validation) = match config.validation {
            Validation::Paper => (rest.clone(), test.clone()),
            Validation::HeldOut => {
                let mut others: Vec<&str> = people
                    .iter()
                    .map(String::as_str)
                    .filter(|p| fold_of[p] != fold)
                    .collect();
                let held = hold_out(&mut others, config.validation_share, &mut rng);
                held_out(&rest, &held)
            }
        };
        let (network, epochs, best_epoch) = run.fit(fold + 1, &train, &validation, &mut rng)?;
        let data = Data {
            s: samples,
            mean: network.mean,
            sd: network.sd,
            dev: &Device::Cpu,
        };
        let (hits, loss, confusion) = evaluate(&network.model, &data, &test)?;
        let n = test.len().max(1) as f64;
        let (ceiling, baseline) = ceiling_and_baseline(samples, &rest, &test, labels);
        let mut test_participants: Vec<String> = test
            .iter()
            .map(|&i| samples.participant[i].clone())
            .collect();
        test_participants.sort();
        test_participants.dedup();
        folds.push(FoldResult {
            fold: fold + 1,
            test_participants,
            epochs,
            best_epoch,
            top: [hits[0] as f64 / n, hits[1] as f64 / n, hits[2] as f64 / n],
            loss: loss / n,
            confusion,
            ceiling,
            baseline,
        });
        networks.push(network);
    }
    // The network to deploy learns from everybody, validated on a held-out share as the
    // folds were (there is no test fold left to monitor, even in paper mode).
    let mut everybody: Vec<&str> = people.iter().map(String::as_str).collect();
    let held = hold_out(&mut everybody, config.validation_share, &mut rng);
    let (train, validation) = held_out(&kept, &held);
    let (everyone, _, _) = run.fit(config.folds + 1, &train, &validation, &mut rng)?;
    let stat = |k: usize| mean_sd(&folds.iter().map(|f| f.top[k]).collect::<Vec<_>>());
    let (t1, t2, t3) = (stat(0), stat(1), stat(2));
    let result = CvResult {
        config: config.clone(),
        windows: kept.len(),
        top_mean: [t1.0, t2.0, t3.0],
        top_sd: [t1.1, t2.1, t3.1],
        ceiling_mean: mean_sd(&folds.iter().map(|f| f.ceiling).collect::<Vec<_>>()).0,
        baseline_mean: mean_sd(&folds.iter().map(|f| f.baseline).collect::<Vec<_>>()).0,
        windows_per_second: run.throughput(),
        folds,
    };
    Ok(Trained {
        result,
        folds: networks,
        everyone,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Six participants who all look at label (frame / 10) % 3, which feature 0 announces a
    /// frame ahead: a pattern an LSTM learns in a few epochs.
    fn learnable() -> Samples {
        let mut s = Samples::default();
        for p in 0..6 {
            let frames = 200;
            let features: Vec<[f32; FEATURES]> = (0..frames)
                .map(|k| {
                    let mut f = [0.0; FEATURES];
                    f[0] = ((k / 10) % 3) as f32;
                    f[1] = (p as f32) * 0.1;
                    f
                })
                .collect();
            let labels: Vec<Option<usize>> = (0..frames).map(|k| Some((k / 10) % 3)).collect();
            s.push_recording(&features, &labels, 4, &format!("P{p}"), VideoId(1));
        }
        s
    }

    #[test]
    fn presets_and_impossible_configurations_are_named() {
        let quick = TrainConfig::preset("quick", Architecture::Transformer).unwrap();
        assert_eq!((quick.window_step, quick.max_epochs), (10, 10));
        assert!(
            TrainConfig::preset("slow", Architecture::Lstm)
                .unwrap_err()
                .contains("quick or paper")
        );
        assert!(quick.validate().is_ok());
        assert!(
            TrainConfig {
                folds: 1,
                ..quick.clone()
            }
            .validate()
            .is_err()
        );
        assert!(TrainConfig { batch: 0, ..quick }.validate().is_err());
        assert!(Architecture::parse("gru").is_err());
    }

    #[test]
    fn cross_validation_learns_a_pattern_and_never_tests_a_training_participant() {
        let s = learnable();
        let config = TrainConfig {
            max_epochs: 6,
            folds: 3,
            learning_rate: 1e-2,
            ..TrainConfig::paper(Architecture::Lstm)
        };
        let mut epochs = 0;
        let trained = cross_validate(&s, 3, &config, &Default::default(), &mut |_| {
            epochs += 1;
            true
        })
        .unwrap();
        let result = &trained.result;
        assert_eq!(trained.folds.len(), 3);
        assert!(epochs >= 3);
        assert_eq!(result.folds.len(), 3);
        let mut seen: Vec<String> = result
            .folds
            .iter()
            .flat_map(|f| f.test_participants.clone())
            .collect();
        seen.sort();
        let before = seen.len();
        seen.dedup();
        assert_eq!(
            (before, seen.len()),
            (6, 6),
            "each participant tested exactly once"
        );
        // Everyone looks alike, so the ceiling and the lookup baseline are perfect, and the
        // model gets far above chance (1/3).
        assert!(
            result.ceiling_mean > 0.99 && result.baseline_mean > 0.99,
            "{result:?}"
        );
        assert!(result.top_mean[0] > 0.8, "top-1 {}", result.top_mean[0]);
        assert!(
            result.top_mean[2] >= result.top_mean[1] && result.top_mean[1] >= result.top_mean[0]
        );
        // The network trained on everybody, fed raw features, predicts the pattern too.
        let predicted = trained.everyone.predictions(&s.x).unwrap();
        let right = predicted
            .iter()
            .zip(&s.y)
            .filter(|(p, y)| **p == **y as usize)
            .count();
        assert!(
            right as f64 > 0.8 * s.len() as f64,
            "{right} of {}",
            s.len()
        );
        // A cancel stops at once.
        let cancelled = cross_validate(&s, 3, &config, &Default::default(), &mut |_| false);
        assert!(matches!(cancelled, Err(TrainError::Cancelled)));
        let stop = std::sync::atomic::AtomicBool::new(true);
        let stopped = cross_validate(&s, 3, &config, &stop, &mut |_| true);
        assert!(
            matches!(stopped, Err(TrainError::Cancelled)),
            "the flag stops it before a batch"
        );
        let too_few = TrainConfig { folds: 7, ..config };
        assert!(matches!(
            cross_validate(&s, 3, &too_few, &Default::default(), &mut |_| true),
            Err(TrainError::Invalid(_))
        ));
    }
}
