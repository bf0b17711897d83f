//! Training and participant-grouped cross-validation (docs/ARCHITECTURE.md, "Models"): Adam (lr 1e-3),
//! categorical cross-entropy, batches of 20, at most 100 epochs, early stopping with
//! patience 10 on validation accuracy; 6 folds by participant (nobody in two folds, each
//! fold as balanced in groups as the counts allow); features standardised with the
//! training folds' mean and SD. Validation is a held-out share of the training participants
//! by default, and the best epoch's weights are restored; `paper` mode monitors the test
//! fold instead, as the paper did (a leak, labelled as such), and keeps the last epoch's
//! weights as Keras's `EarlyStopping` does by default. Beside each
//! fold's top-1/2/3 accuracy: the ceiling (per frame, the share of test participants who
//! looked at the most common label) and the per-frame lookup baseline (the training
//! participants' most common label for that frame). Runs on the calling thread.

use std::collections::{BTreeMap, HashMap};

use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::model::{Architecture, Layers};
use super::network::Network;
use super::{Samples, WINDOW};
use crate::ids::VideoId;
use crate::scene::FEATURES;
use crate::study::Group;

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
    /// Whether a network ends with the weights of its best validation epoch (held-out
    /// mode's default) or of its last (paper mode's: restoring the best test-fold epoch
    /// would report the best test accuracy over the epochs). A stored configuration without
    /// the field restored them: every run did before it existed.
    #[serde(default = "restored_before_the_option")]
    pub restore_best: bool,
    pub seed: u64,
}

fn restored_before_the_option() -> bool {
    true
}

impl Validation {
    /// Whether a network validated this way restores its best epoch unless told otherwise.
    pub fn restores_best(self) -> bool {
        self == Validation::HeldOut
    }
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
            restore_best: true,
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

    /// A configuration sent by a client: fields left out take the paper preset's values,
    /// and `restore_best` the default of the validation mode given.
    pub fn from_json(value: serde_json::Value) -> Result<TrainConfig, String> {
        let explicit = value.get("restore_best").is_some();
        let mut config: TrainConfig = serde_json::from_value(value)
            .map_err(|e| format!("is not a training configuration: {e}"))?;
        if !explicit {
            config.restore_best = config.validation.restores_best();
        }
        Ok(config)
    }

    /// Monitors `validation`, restoring the best epoch as that mode does by default.
    pub fn validated_on(self, validation: Validation) -> TrainConfig {
        TrainConfig {
            validation,
            restore_best: validation.restores_best(),
            ..self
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
    /// Where the batches' time went so far, for the training benchmark.
    #[serde(skip)]
    #[schema(ignore)]
    pub steps: StepTimes,
}

/// The time of the training steps so far, by phase, in seconds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepTimes {
    /// Gathering and standardising the batch's windows.
    pub batch: f64,
    pub forward: f64,
    /// The loss's gradients.
    pub backward: f64,
    /// Adam's update of every parameter.
    pub optimiser: f64,
    /// The batch's loss and hits for the epoch's report.
    pub report: f64,
}

impl StepTimes {
    pub fn total(&self) -> f64 {
        self.batch + self.forward + self.backward + self.optimiser + self.report
    }

    /// Adds `other`'s phases, each times `scale`.
    pub fn add(&mut self, other: &StepTimes, scale: f64) {
        self.batch += other.batch * scale;
        self.forward += other.forward * scale;
        self.backward += other.backward * scale;
        self.optimiser += other.optimiser * scale;
        self.report += other.report * scale;
    }
}

/// Adds the time since `*mark` to `phase` and moves the mark to now.
pub(super) fn lap(phase: &mut f64, mark: &mut std::time::Instant) {
    let now = std::time::Instant::now();
    *phase += (now - *mark).as_secs_f64();
    *mark = now;
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct FoldResult {
    pub fold: usize,
    pub test_participants: Vec<String>,
    /// Test participants per group (`child`, `adult`); empty in results made before folds
    /// were stratified by group.
    #[serde(default)]
    pub groups: BTreeMap<Group, usize>,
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

impl CvResult {
    /// The network's first choice is right less often than the lookup baseline: it has not
    /// learnt more than where people most often look at each moment.
    pub fn below_baseline(&self) -> bool {
        self.top_mean[0] < self.baseline_mean
    }

    /// Whether the folds were dealt per group (results made before that have no counts).
    pub fn stratified(&self) -> bool {
        self.folds.iter().any(|f| !f.groups.is_empty())
    }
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

/// The windows a network trains on, standardised as they are batched.
pub(super) struct Data<'a> {
    pub(super) s: &'a Samples,
    pub(super) mean: [f32; FEATURES],
    pub(super) sd: [f32; FEATURES],
    pub(super) dev: &'a Device,
}

impl Data<'_> {
    pub(super) fn batch(&self, rows: &[usize]) -> candle_core::Result<(Tensor, Tensor)> {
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
    model: &Layers,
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

fn accuracy(model: &Layers, data: &Data, rows: &[usize]) -> candle_core::Result<f64> {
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

/// Holds out `share` of `people` (at least one, never all) for validation; `people` has
/// two or more (`check_people` refuses the configurations that would leave fewer).
fn hold_out<'a>(people: &mut Vec<&'a str>, share: f64, rng: &mut ChaCha8Rng) -> Vec<&'a str> {
    people.sort_unstable();
    people.shuffle(rng);
    let n = ((people.len() as f64 * share).round() as usize).clamp(1, people.len().max(2) - 1);
    people[..n].to_vec()
}

/// Deals participants to `folds` folds, stratified by group: each group's participants,
/// shuffled, are dealt round-robin, the next group going on where the last stopped, so every
/// fold holds as even a share of each group as the counts allow and the folds' sizes
/// differ by one at most. A participant's windows always stay together.
pub fn deal_folds(
    people: &[(String, Group)],
    folds: usize,
    rng: &mut ChaCha8Rng,
) -> BTreeMap<String, usize> {
    let mut by_group: BTreeMap<Group, Vec<&str>> = BTreeMap::new();
    for (p, g) in people {
        by_group.entry(*g).or_default().push(p);
    }
    let mut next = 0;
    let mut out = BTreeMap::new();
    for members in by_group.values_mut() {
        members.sort_unstable();
        members.shuffle(rng);
        for p in members.iter() {
            out.insert((*p).to_owned(), next % folds);
            next += 1;
        }
    }
    out
}

/// Whether `config` can be cross-validated on these participants: a fold each at least,
/// and in held-out mode two training participants in every fold (one to train on, one to
/// validate on). Said at queue time, before any work.
pub fn check_people(config: &TrainConfig, people: &[(String, Group)]) -> Result<(), String> {
    let n = people.len();
    if n < config.folds {
        return Err(format!(
            "{} folds need at least {} participants; the dataset has {n}",
            config.folds, config.folds
        ));
    }
    // The largest fold is ⌈n / folds⌉; its complement trains.
    let training = n - n.div_ceil(config.folds);
    if config.validation == Validation::HeldOut && training < 2 {
        return Err(format!(
            "with {n} participants and {} folds a fold trains on {training} participant(s), \
             and a held-out validation share needs two: use fewer folds or paper validation",
            config.folds
        ));
    }
    Ok(())
}

/// One training run with early stopping, as every fold and the final network have it.
struct Run<'a> {
    samples: &'a Samples,
    labels: usize,
    config: &'a TrainConfig,
    stop: &'a std::sync::atomic::AtomicBool,
    progress: &'a mut dyn FnMut(&Progress) -> bool,
    /// The windows the training steps held, over all networks; with the steps' time, the
    /// throughput (validation passes left out, as a training benchmark counts it).
    trained: usize,
    steps: StepTimes,
}

impl Run<'_> {
    /// Trains a network on `train`, stopping early on `validation` and keeping the weights of
    /// its best epoch there when the configuration restores them (else of its last); `fold`
    /// is reported in the progress (folds + 1 for the network on everybody).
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
        let model = Layers::new(
            config.architecture,
            self.labels,
            config.seed + fold as u64 - 1,
            &dev,
        )?;
        // Keras's Adam: β₁ 0.9, β₂ 0.999, ε 1e-7.
        let mut opt = super::adam::Adam::new(model.params.all(), config.learning_rate);
        let (mut best, mut best_epoch, mut best_weights) = (-1.0, 0, model.params.snapshot()?);
        let mut order = train.to_vec();
        let (mut epochs, mut history) = (0, Vec::new());
        for epoch in 1..=config.max_epochs {
            epochs = epoch;
            order.shuffle(rng);
            let (mut loss_sum, mut hits) = (0.0, 0usize);
            for chunk in order.chunks(config.batch) {
                if self.stop.load(std::sync::atomic::Ordering::Relaxed) {
                    return Err(TrainError::Cancelled);
                }
                let (loss, hit) =
                    super::step::step(&model, &data, chunk, &mut opt, &mut self.steps)?;
                loss_sum += loss;
                hits += hit;
                self.trained += chunk.len();
            }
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
                steps: self.steps,
            };
            if !(self.progress)(&report) {
                return Err(TrainError::Cancelled);
            }
            if epoch - best_epoch >= config.patience {
                break;
            }
        }
        if config.restore_best {
            model.params.restore(&best_weights)?;
        }
        Ok((
            Network {
                layers: model,
                mean,
                sd,
            },
            epochs,
            best_epoch,
        ))
    }

    fn throughput(&self) -> f64 {
        self.trained as f64 / self.steps.total().max(1e-9)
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
        .filter(|&i| (samples.start[i] as usize).is_multiple_of(config.window_step))
        .collect();
    let with_windows: std::collections::HashSet<&str> = kept
        .iter()
        .map(|&i| samples.participant[i].as_str())
        .collect();
    let group_of: Vec<(String, Group)> = samples.people();
    let people: Vec<(String, Group)> = group_of
        .iter()
        .filter(|(p, _)| with_windows.contains(p.as_str()))
        .cloned()
        .collect();
    check_people(config, &people).map_err(TrainError::Invalid)?;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let fold_of = deal_folds(&people, config.folds, &mut rng);
    let people: Vec<String> = people.into_iter().map(|(p, _)| p).collect();
    let mut run = Run {
        samples,
        labels,
        config,
        stop,
        progress,
        trained: 0,
        steps: StepTimes::default(),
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
        let in_fold = |i: &usize| fold_of[&samples.participant[*i]] == fold;
        let test: Vec<usize> = kept.iter().copied().filter(in_fold).collect();
        let rest: Vec<usize> = kept.iter().copied().filter(|i| !in_fold(i)).collect();
        let (train, validation) = match config.validation {
            Validation::Paper => (rest.clone(), test.clone()),
            Validation::HeldOut => {
                let mut others: Vec<&str> = people
                    .iter()
                    .map(String::as_str)
                    .filter(|p| fold_of[*p] != fold)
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
        let (hits, loss, confusion) = evaluate(&network.layers, &data, &test)?;
        let n = test.len().max(1) as f64;
        let (ceiling, baseline) = ceiling_and_baseline(samples, &rest, &test, labels);
        let mut test_participants: Vec<String> = test
            .iter()
            .map(|&i| samples.participant[i].clone())
            .collect();
        test_participants.sort();
        test_participants.dedup();
        let mut groups = BTreeMap::new();
        for (p, g) in &group_of {
            if test_participants.contains(p) {
                *groups.entry(*g).or_default() += 1;
            }
        }
        folds.push(FoldResult {
            fold: fold + 1,
            test_participants,
            groups,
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
            let group = if p < 3 { Group::Child } else { Group::Adult };
            s.push_recording(&features, &labels, 4, (&format!("P{p}"), group), VideoId(1));
        }
        s
    }

    fn cohort(children: usize, adults: usize) -> Vec<(String, Group)> {
        (0..children)
            .map(|i| (format!("C{i:02}"), Group::Child))
            .chain((0..adults).map(|i| (format!("A{i:02}"), Group::Adult)))
            .collect()
    }

    #[test]
    fn folds_are_stratified_by_group_whatever_the_seed() {
        for (children, adults, folds) in [(12, 12, 6), (13, 11, 6), (7, 5, 4), (12, 0, 6)] {
            let people = cohort(children, adults);
            for seed in 0..50 {
                let fold_of = deal_folds(&people, folds, &mut ChaCha8Rng::seed_from_u64(seed));
                assert_eq!(fold_of.len(), people.len(), "everyone in exactly one fold");
                let count = |fold: usize, g: Group| {
                    people
                        .iter()
                        .filter(|(p, pg)| *pg == g && fold_of[p] == fold)
                        .count()
                };
                for f in 0..folds {
                    for (g, n) in [(Group::Child, children), (Group::Adult, adults)] {
                        let c = count(f, g);
                        assert!(
                            c == n / folds || c == n.div_ceil(folds),
                            "seed {seed}: fold {f} has {c} of {n} {g:?}"
                        );
                    }
                }
                let sizes: Vec<usize> = (0..folds)
                    .map(|f| fold_of.values().filter(|v| **v == f).count())
                    .collect();
                assert!(sizes.iter().max().unwrap() - sizes.iter().min().unwrap() <= 1);
            }
        }
    }

    #[test]
    fn a_fold_left_with_one_training_participant_is_refused_before_training() {
        let config = TrainConfig {
            folds: 2,
            ..TrainConfig::quick(Architecture::Lstm)
        };
        // Three participants, two folds: the larger fold leaves one to train on.
        let why = check_people(&config, &cohort(2, 1)).unwrap_err();
        assert!(why.contains("trains on 1 participant"), "{why}");
        assert!(check_people(&config, &cohort(2, 2)).is_ok());
        // Monitoring the test fold needs no held-out share.
        let paper = config.clone().validated_on(Validation::Paper);
        assert!(check_people(&paper, &cohort(2, 1)).is_ok());
        assert!(
            check_people(&config, &cohort(1, 0))
                .unwrap_err()
                .contains("at least 2")
        );
        // The same refusal from the trainer itself, not a panic.
        let mut s = learnable();
        let three: Vec<usize> = (0..s.len())
            .filter(|&i| s.participant[i].as_str() < "P3")
            .collect();
        s = Samples {
            x: three
                .iter()
                .flat_map(|&i| s.x[i * WINDOW * FEATURES..(i + 1) * WINDOW * FEATURES].to_vec())
                .collect(),
            y: three.iter().map(|&i| s.y[i]).collect(),
            participant: three.iter().map(|&i| s.participant[i].clone()).collect(),
            group: three.iter().map(|&i| s.group[i]).collect(),
            video: three.iter().map(|&i| s.video[i]).collect(),
            start: three.iter().map(|&i| s.start[i]).collect(),
        };
        let refused = cross_validate(&s, 3, &config, &Default::default(), &mut |_| true);
        assert!(matches!(refused, Err(TrainError::Invalid(m)) if m.contains("trains on 1")));
    }

    #[test]
    fn paper_mode_keeps_the_last_epoch_unless_told_to_restore_the_best() {
        // Validation on the test fold: a fold's reported accuracy is then its validation
        // accuracy of the epoch whose weights it kept.
        let s = learnable();
        let config = TrainConfig {
            max_epochs: 4,
            patience: 100,
            folds: 3,
            learning_rate: 3e-2,
            window_step: 1,
            ..TrainConfig::quick(Architecture::Lstm)
        }
        .validated_on(Validation::Paper);
        assert!(!config.restore_best, "paper mode's default");
        let run = |config: &TrainConfig| {
            let mut curves: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
            let trained = cross_validate(&s, 3, config, &Default::default(), &mut |p| {
                curves.insert(p.fold, p.history.iter().map(|h| h[2]).collect());
                true
            })
            .unwrap();
            (trained.result, curves)
        };
        let (last, curves) = run(&config);
        let mut differs = false;
        for f in &last.folds {
            let curve = &curves[&f.fold];
            assert!(
                (f.top[0] - curve[curve.len() - 1]).abs() < 1e-9,
                "fold {}: {curve:?}",
                f.fold
            );
            let best = curve.iter().copied().fold(0.0, f64::max);
            differs |= best > f.top[0];
        }
        assert!(
            differs,
            "some fold's last epoch is below its best: {curves:?}"
        );
        let restoring = TrainConfig {
            restore_best: true,
            ..config
        };
        let (best, curves) = run(&restoring);
        for f in &best.folds {
            let top = curves[&f.fold].iter().copied().fold(0.0, f64::max);
            assert!((f.top[0] - top).abs() < 1e-9, "fold {}", f.fold);
        }
        assert!(
            last.config.restore_best != best.config.restore_best,
            "the result says which"
        );
    }

    #[test]
    fn a_clients_configuration_takes_its_modes_restore_default() {
        let paper = TrainConfig::from_json(serde_json::json!({"validation": "paper"})).unwrap();
        assert!(!paper.restore_best);
        let held = TrainConfig::from_json(serde_json::json!({"batch": 32})).unwrap();
        assert!(held.restore_best && held.batch == 32);
        let asked = TrainConfig::from_json(
            serde_json::json!({"validation": "paper", "restore_best": true}),
        )
        .unwrap();
        assert!(asked.restore_best);
        // A result stored before the option existed restored its best epoch.
        let mut stored = serde_json::to_value(&paper).unwrap();
        stored.as_object_mut().unwrap().remove("restore_best");
        let old: TrainConfig = serde_json::from_value(stored).unwrap();
        assert!(old.restore_best);
        assert!(TrainConfig::from_json(serde_json::json!({"batch": "big"})).is_err());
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
        for f in &result.folds {
            assert_eq!(
                f.groups,
                BTreeMap::from([(Group::Child, 1), (Group::Adult, 1)]),
                "fold {} is one child and one adult",
                f.fold
            );
        }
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
