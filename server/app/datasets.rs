//! Training windows from a study: dataset sizes for queue-time checks and estimates, the
//! samples of a dataset, and the windows two models are compared on.

use std::collections::{BTreeMap, HashMap};

use serde::{Deserialize, Serialize};

use super::labels::{group_of, study_labels, taken};
use super::{AppError, AppResult};
use crate::gaze::labels::{self, LabelSet};
use crate::ids::{DatasetId, StudyId, VideoId};
use crate::learn::DatasetSpec;
use crate::store::datasets::{self, Dataset};
use crate::store::videos::{self, Video};
use crate::store::{Store, StoreError, scenes};
use crate::study::{Group, Invalid};

/// Saves a dataset of the study: its name and a filter whose videos are the study's.
pub async fn create(
    store: &Store,
    study: StudyId,
    name: &str,
    spec: DatasetSpec,
) -> AppResult<Dataset> {
    let name = name.trim();
    if name.is_empty() || name.chars().count() > 200 {
        return Err(Invalid::new("name", "must be 1 to 200 characters").into());
    }
    spec.validate()?;
    let known = videos::list(&store.db, study).await?;
    // Another study's video is, for this study, no video at all.
    if spec
        .video_ids
        .iter()
        .any(|v| !known.iter().any(|k| k.id == *v))
    {
        return Err(AppError::NotFound("video"));
    }
    Ok(datasets::create(&store.db, study, name, &spec).await?)
}

/// The paper's eight datasets for a label set, made where missing.
pub async fn create_paper(store: &Store, study: StudyId, set: LabelSet) -> AppResult<Vec<Dataset>> {
    let existing = datasets::list(&store.db, study).await?;
    let mut out = Vec::new();
    for (name, spec) in DatasetSpec::paper(set) {
        match existing.iter().find(|d| d.name == name) {
            Some(d) => out.push(d.clone()),
            None => out.push(create(store, study, &name, spec).await?),
        }
    }
    Ok(out)
}

/// A dataset of the study; another study's is not found.
pub async fn in_study(store: &Store, study: StudyId, id: DatasetId) -> AppResult<Dataset> {
    datasets::get(&store.db, study, id)
        .await
        .map_err(AppError::not_found("dataset"))
}

/// What a run would train on, counted without cutting anything: its windows and the
/// participants (with their groups) who have at least one.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DatasetSize {
    pub windows: usize,
    pub people: Vec<(String, Group)>,
}

/// The size of each dataset at a run's window step, labelling the study once: what a
/// run-time estimate and the queue's checks need.
pub async fn dataset_sizes(
    store: &Store,
    study: StudyId,
    runs: &[(&crate::learn::DatasetSpec, usize)],
) -> Result<Vec<DatasetSize>, StoreError> {
    let (_, labelled) = study_labels(store, study, None).await?;
    Ok(runs
        .iter()
        .map(|(spec, window_step)| {
            let mut size = DatasetSize::default();
            let mut people = BTreeMap::new();
            for l in labelled.iter().filter(|l| taken(spec, l)) {
                let windows = crate::learn::dataset::windows(
                    &labels::indices(&l.labels, spec.set),
                    l.video.frame_count as usize,
                    spec.step,
                )
                .iter()
                .filter(|(start, _)| start % window_step == 0)
                .count();
                size.windows += windows;
                if windows > 0 {
                    people.insert(l.recording.participant_code.clone(), group_of(l));
                }
            }
            size.people = people.into_iter().collect();
            size
        })
        .collect())
}

/// Raw windows of scene features of every study video one of `specs` takes, starts `step`
/// frames apart (each window followed by a frame, as a training window is): the inputs on
/// which two models' decisions are compared, whoever watched.
async fn video_windows(
    store: &Store,
    study: StudyId,
    specs: &[&crate::learn::DatasetSpec],
    step: usize,
) -> Result<Vec<f32>, StoreError> {
    let mut x = Vec::new();
    for video in videos::list(&store.db, study).await? {
        if !specs.iter().any(|s| s.takes_video(video.id, video.kind)) {
            continue;
        }
        let (_, scene) = scenes::get(&store.db, video.id).await?;
        let features = crate::scene::features(&scene, video.frame_count as u32);
        let window = crate::learn::WINDOW;
        for start in (0..features.len().saturating_sub(window)).step_by(step.max(1)) {
            for f in &features[start..start + window] {
                x.extend_from_slice(f);
            }
        }
    }
    Ok(x)
}

/// Which windows two models' decisions are compared on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SimilarityInputs {
    /// The paper's: the windows of both models' datasets that have a valid target, one per
    /// participant who watched them (a scene moment counts as often as it was watched).
    #[default]
    Test,
    /// Every window of the videos either model was trained on, once, whoever watched.
    Video,
}

impl SimilarityInputs {
    pub fn parse(text: &str) -> Result<SimilarityInputs, Invalid> {
        match text {
            "test" => Ok(SimilarityInputs::Test),
            "video" => Ok(SimilarityInputs::Video),
            other => Err(Invalid::new(
                "inputs",
                format!("must be test or video, not '{other}'"),
            )),
        }
    }
}

/// The raw windows two models are compared on, starts `step` frames apart; refused when
/// there are none (agreement over nothing is not 0 %).
pub async fn similarity_windows(
    store: &Store,
    study: StudyId,
    specs: &[&crate::learn::DatasetSpec],
    step: usize,
    inputs: SimilarityInputs,
) -> Result<Vec<f32>, AppError> {
    let x = match inputs {
        SimilarityInputs::Video => video_windows(store, study, specs, step).await?,
        SimilarityInputs::Test => test_windows(store, study, specs, step).await?,
    };
    if x.is_empty() {
        return Err(Invalid::new(
            "inputs",
            match inputs {
                SimilarityInputs::Test => {
                    "the models' datasets have no window with a valid target to compare on"
                }
                SimilarityInputs::Video => "the models' videos are shorter than one window",
            },
        )
        .into());
    }
    Ok(x)
}

/// Scene features per video, read once per use case however many recordings watched it.
type FeatureCache = HashMap<VideoId, Vec<[f32; crate::scene::FEATURES]>>;

async fn features_of<'a>(
    store: &Store,
    cache: &'a mut FeatureCache,
    video: &Video,
) -> Result<&'a [[f32; crate::scene::FEATURES]], StoreError> {
    Ok(match cache.entry(video.id) {
        std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
        std::collections::hash_map::Entry::Vacant(e) => {
            let (_, scene) = scenes::get(&store.db, video.id).await?;
            e.insert(crate::scene::features(&scene, video.frame_count as u32))
        }
    })
}

/// Every window with a valid target of the recordings either spec takes, `step` frames
/// apart, once per recording: the test data of the paper's comparison.
async fn test_windows(
    store: &Store,
    study: StudyId,
    specs: &[&crate::learn::DatasetSpec],
    step: usize,
) -> Result<Vec<f32>, StoreError> {
    let (_, labelled) = study_labels(store, study, None).await?;
    let mut features = FeatureCache::new();
    let mut x = Vec::new();
    for l in &labelled {
        let Some(spec) = specs.iter().find(|s| taken(s, l)) else {
            continue;
        };
        let f = features_of(store, &mut features, &l.video).await?;
        let indices = labels::indices(&l.labels, spec.set);
        for (start, _) in crate::learn::dataset::windows(&indices, f.len(), step) {
            for frame in &f[start..start + crate::learn::WINDOW] {
                x.extend_from_slice(frame);
            }
        }
    }
    Ok(x)
}

/// The windows of a dataset: every recording the spec takes, labelled under the study's
/// rule, over its video's scene features.
pub async fn dataset_samples(
    store: &Store,
    study: StudyId,
    spec: &crate::learn::DatasetSpec,
) -> Result<crate::learn::Samples, StoreError> {
    let (_, labelled) = study_labels(store, study, None).await?;
    let mut features = FeatureCache::new();
    let mut samples = crate::learn::Samples::default();
    for l in labelled.into_iter().filter(|l| taken(spec, l)) {
        let f = features_of(store, &mut features, &l.video).await?;
        samples.push_recording(
            f,
            &labels::indices(&l.labels, spec.set),
            spec.step,
            (&l.recording.participant_code, group_of(&l)),
            l.video.id,
        );
    }
    Ok(samples)
}
