//! Queuing training: one run (a dataset, a network architecture, a preset or settings of
//! one's own) or the paper's grid (its eight datasets under each label set × each
//! architecture), each checked and estimated before it is queued. The job runner
//! (`crate::jobs`) trains what is queued here.

use super::AppResult;
use super::datasets::{create_paper, in_study};
use crate::gaze::labels::LabelSet;
use crate::ids::{DatasetId, StudyId, UserId};
use crate::jobs::{Run, TrainParams, estimate};
use crate::learn::model::Architecture;
use crate::learn::train::TrainConfig;
use crate::store::Store;
use crate::store::jobs::{self, Job, JobKind};
use crate::study::Invalid;

/// How the networks are trained.
#[derive(Debug, Clone)]
pub enum Protocol {
    /// `quick` (every 10th window, at most 10 epochs) or `paper`.
    Preset(String),
    /// Settings of one's own; each run's architecture replaces theirs.
    Custom(TrainConfig),
}

impl Default for Protocol {
    fn default() -> Protocol {
        Protocol::Preset("quick".into())
    }
}

impl Protocol {
    /// The checked configuration of a run of `architecture`.
    fn config(&self, architecture: Architecture) -> Result<TrainConfig, Invalid> {
        let config = match self {
            Protocol::Preset(name) => {
                TrainConfig::preset(name, architecture).map_err(|e| Invalid::new("preset", e))?
            }
            Protocol::Custom(c) => TrainConfig {
                architecture,
                ..c.clone()
            },
        };
        config.validate().map_err(|e| Invalid::new("config", e))?;
        Ok(config)
    }
}

/// One run: 6-fold cross-validation (by default) of a network on a dataset of the study.
#[derive(Debug, Clone)]
pub struct NewRun {
    pub dataset: DatasetId,
    /// Default: the custom settings' architecture, else the LSTM.
    pub architecture: Option<Architecture>,
    pub protocol: Protocol,
}

/// The paper's grid: every architecture on the paper's eight datasets under each set.
#[derive(Debug, Clone)]
pub struct NewGrid {
    pub architectures: Vec<Architecture>,
    pub sets: Vec<LabelSet>,
    pub protocol: Protocol,
}

impl Default for NewGrid {
    /// The paper's 32 runs: both architectures, L5 and L13, the quick preset.
    fn default() -> NewGrid {
        NewGrid {
            architectures: vec![Architecture::Lstm, Architecture::Transformer],
            sets: vec![LabelSet::L5, LabelSet::L13],
            protocol: Protocol::default(),
        }
    }
}

pub async fn queue_run(
    store: &Store,
    study: StudyId,
    by: Option<UserId>,
    new: NewRun,
) -> AppResult<Job> {
    in_study(store, study, new.dataset).await?;
    let architecture = match (&new.protocol, new.architecture) {
        (_, Some(a)) => a,
        (Protocol::Custom(c), None) => c.architecture,
        (Protocol::Preset(_), None) => Architecture::Lstm,
    };
    let run = Run {
        dataset_id: new.dataset,
        config: new.protocol.config(architecture)?,
    };
    queue(store, study, by, vec![run]).await
}

pub async fn queue_grid(
    store: &Store,
    study: StudyId,
    by: Option<UserId>,
    new: NewGrid,
) -> AppResult<Job> {
    if new.architectures.is_empty() || new.sets.is_empty() {
        return Err(
            Invalid::new("architectures", "name at least one model and one label set").into(),
        );
    }
    let mut runs = Vec::new();
    for &set in &new.sets {
        for dataset in create_paper(store, study, set).await? {
            for &architecture in &new.architectures {
                runs.push(Run {
                    dataset_id: dataset.id,
                    config: new.protocol.config(architecture)?,
                });
            }
        }
    }
    queue(store, study, by, runs).await
}

/// Queues runs as one job (a `train` job for one run, a `grid` for more) with their time
/// estimate; refuses runs that could not train (too few participants, …) before queuing.
pub async fn queue(
    store: &Store,
    study: StudyId,
    by: Option<UserId>,
    mut runs: Vec<Run>,
) -> AppResult<Job> {
    let estimate = Some(estimate(store, study, &runs).await?);
    let (kind, params) = if runs.len() == 1 {
        let run = runs.pop().expect("one run");
        (JobKind::Train, TrainParams::single(run, estimate))
    } else {
        (JobKind::Grid, TrainParams::grid(runs, estimate))
    };
    let params = serde_json::to_value(params).expect("training parameters are plain data");
    Ok(jobs::enqueue(&store.db, study, kind, &params, by).await?)
}
