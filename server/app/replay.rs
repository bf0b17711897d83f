//! A model replayed over a video of its study: its decision on every frame that has a full
//! window behind it, beside the participants' labels, and the agreement between the two.

use super::AppResult;
use super::import::study_videos;
use super::inference::Inference;
use super::labels::{Labelled, study_labels};
use crate::gaze::labels::{self, LabelSet};
use crate::ids::{ModelId, StudyId, VideoId};
use crate::infer::replay::{Agreement, ReplayFrame, replay};
use crate::infer::target::Decision;
use crate::learn::WINDOW;
use crate::store::models::{self, Model};
use crate::store::{scenes, videos};
use crate::study::Invalid;

/// In batches of this many windows, the batch ONNX Runtime runs fastest at, each one call
/// under the inference bounds.
const BATCH: usize = 256;

/// A model's decisions over a video and the participants' labels.
pub struct Replay {
    pub model: Model,
    pub video: videos::Video,
    pub set: LabelSet,
    /// The decision for frame 30 + k at k.
    pub decisions: Vec<Decision>,
    pub people: Vec<Labelled>,
    pub frames: Vec<ReplayFrame>,
    pub agreement: Agreement,
}

impl Replay {
    /// The decision made on a frame: none before the first full window.
    pub fn decision(&self, frame: usize) -> Option<&Decision> {
        frame
            .checked_sub(WINDOW)
            .and_then(|k| self.decisions.get(k))
    }
}

pub async fn run(
    inference: Inference<'_>,
    study: StudyId,
    model: ModelId,
    video: VideoId,
) -> AppResult<Replay> {
    let store = inference.store;
    let model = models::get(&store.db, model).await?;
    let video = study_videos(store, study, &[video])
        .await?
        .pop()
        .expect("one video asked, one found");
    let set = model.label_set;
    let (_, scene) = scenes::get(&store.db, video.id).await?;
    let features = crate::scene::features(&scene, video.frame_count as u32);
    if features.len() <= WINDOW {
        return Err(Invalid::new(
            "video",
            format!(
                "a replay needs more than {WINDOW} frames; this video has {}",
                features.len()
            ),
        )
        .into());
    }
    let loaded = inference.loaded(&model).await?;
    let starts: Vec<usize> = (0..features.len() - WINDOW).collect();
    let mut decisions = Vec::with_capacity(starts.len());
    for batch in starts.chunks(BATCH) {
        let x: Vec<f32> = batch
            .iter()
            .flat_map(|s| features[*s..s + WINDOW].iter().flatten().copied())
            .collect();
        decisions.extend(inference.decisions(&model, &loaded, x).await?);
    }
    let (_, people) = study_labels(store, study, Some(video.id)).await?;
    let indices: Vec<Vec<Option<usize>>> = people
        .iter()
        .map(|l| labels::indices(&l.labels, set))
        .collect();
    let targets: Vec<usize> = decisions.iter().map(|d| d.index).collect();
    let (frames, agreement) = replay(&targets, &indices, video.frame_count as usize);
    Ok(Replay {
        model,
        video,
        set,
        decisions,
        people,
        frames,
        agreement,
    })
}
