//! `gazelab demo`: a data folder with an admin account and the synthetic study (12
//! children, 12 adults, two annotated stimulus videos, 48 recordings) and a published
//! questionnaire with responses, so a newcomer sees a working service.

use crate::account::{Password, Role};
use crate::admin::{AdminError, add_user};
use std::io::Write as _;

use crate::app::AppError;
use crate::app::import::{self, ImportSettings};
use crate::eyelink::writer::write_asc;
use crate::ids::StudyId;
use crate::store::StoreError;
use crate::store::blobs::Stored;
use crate::store::videos::Video;
use crate::store::{Store, datasets, participants, scenes, studies, users, videos};
use crate::study::Invalid;
use crate::study::{Group, ParticipantDraft, Sex, StudyDraft, VideoDraft, VideoKind};
use crate::synth;

pub const DEMO_EMAIL: &str = "admin@demo.gazelab";
/// The demo's second annotator, who drew the animation's scene again (same password), so
/// that the agreement page has two annotators to compare on first start.
pub const DEMO_ANNOTATOR: &str = "annotator@demo.gazelab";
/// Printed at start; the demo folder is for trying gazelab out, not for real data.
pub const DEMO_PASSWORD: &str = "gazelab-demo";
const DEMO_STUDY: &str = "Demo: social gaze of children and adults";
const ROBOT_VIDEO: &[u8] = include_bytes!("../fixtures/tiny.mp4");
/// The synthetic study's videos at 640×360 (`fixtures/synth/README.md`), in the order of
/// [`synth::Style::BOTH`].
const FIXTURE_STIMULI: [&[u8]; 2] = [
    include_bytes!("../fixtures/synth/animation.mp4"),
    include_bytes!("../fixtures/synth/live_action.mp4"),
];

/// Creates what is missing; running it again changes nothing.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    #[error(transparent)]
    Admin(#[from] AdminError),
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Invalid(#[from] Invalid),
    #[error(transparent)]
    App(#[from] AppError),
}

pub async fn seed(store: &Store) -> Result<StudyId, DemoError> {
    let admin = match users::find_by_email(&store.db, DEMO_EMAIL).await? {
        Some(user) => user,
        None => {
            add_user(
                store,
                DEMO_EMAIL,
                Role::Admin,
                Some(Password::new(DEMO_PASSWORD)),
            )
            .await?
            .0
        }
    };
    if let Some(study) = studies::list_for(&store.db, &admin)
        .await?
        .into_iter()
        .find(|s| s.name == DEMO_STUDY)
    {
        return Ok(study.id);
    }
    let draft = StudyDraft {
        name: DEMO_STUDY.into(),
        description: "Where do children and adults look when several people act at once? \
                      The synthetic stand-in for the paper's study (gazelab synth, seed 2024): \
                      12 children and 12 adults watching an animation and a live-action video, \
                      with the videos' scenes and every participant's EyeLink session."
            .into(),
    };
    let study = studies::create(&store.db, &draft, &admin).await?;
    let synthetic = synth::generate(&synth::fixture_settings());
    let mut stimuli = Vec::new();
    for (video, bytes) in synthetic.videos.iter().zip(FIXTURE_STIMULI) {
        let (title, kind) = match video.style {
            synth::Style::Animation => ("Animation (synthetic)", VideoKind::Animation),
            synth::Style::LiveAction => ("Live action (synthetic)", VideoKind::LiveAction),
        };
        let name = format!("{}.mp4", video.style.name());
        let v = add_video(store, study.id, bytes, &name, title, kind).await?;
        scenes::put(
            &store.db,
            v.id,
            None,
            0,
            &video.scene,
            admin.id,
            scenes::SaveKind::Save,
        )
        .await?;
        stimuli.push(v);
    }
    second_annotator(store, study.id, &admin, &stimuli, &synthetic).await?;
    for p in &synthetic.participants {
        let draft = ParticipantDraft {
            code: p.code.clone(),
            group: if p.child { Group::Child } else { Group::Adult },
            age_years: Some(p.age_years),
            sex: if p.female { Sex::Female } else { Sex::Male },
            notes: String::new(),
        };
        let created = participants::create(&store.db, study.id, &draft).await?;
        // Stored gzipped, as labs often keep their exports: a quarter of the size.
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        gz.write_all(&write_asc(&p.recording))
            .map_err(StoreError::Io)?;
        let bytes = gz.finish().map_err(StoreError::Io)?;
        let pending = store
            .blobs
            .pending_from(&bytes)
            .await
            .map_err(StoreError::from)?;
        import::import(
            store,
            study.id,
            created.id,
            stimuli.clone(),
            pending,
            &format!("{}.asc.gz", p.code),
            ImportSettings::default(),
        )
        .await?;
    }
    // The questionnaire's robot videos: a test pattern stands in for both.
    let a = add_video(
        store,
        study.id,
        ROBOT_VIDEO,
        "robot.mp4",
        "Robot driven by the children model (test pattern)",
        VideoKind::Other,
    )
    .await?;
    let b = add_video(
        store,
        study.id,
        ROBOT_VIDEO,
        "robot.mp4",
        "Robot driven by the adult model (test pattern)",
        VideoKind::Other,
    )
    .await?;
    questionnaire(store, study.id, &a, &b).await?;
    Ok(study.id)
}

/// The demo annotator: a member with their own annotation of the animation (the generator's
/// scene as another person draws it, `synth::annotator`), marked done, and the live-action
/// video still to do.
async fn second_annotator(
    store: &Store,
    study: StudyId,
    admin: &crate::store::users::User,
    stimuli: &[Video],
    synthetic: &synth::Study,
) -> Result<(), DemoError> {
    let annotator = match users::find_by_email(&store.db, DEMO_ANNOTATOR).await? {
        Some(user) => user,
        None => {
            add_user(
                store,
                DEMO_ANNOTATOR,
                Role::Annotator,
                Some(Password::new(DEMO_PASSWORD)),
            )
            .await?
            .0
        }
    };
    crate::store::members::add(&store.db, study, annotator.id).await?;
    let (animation, drawn) = (&stimuli[0], &synthetic.videos[0].scene);
    let second = synth::annotator::second_annotation(
        drawn,
        animation.width as f32,
        animation.height as f32,
        synth::DEFAULT_SEED,
    );
    let id = crate::store::annotations::create(&store.db, animation.id, annotator.id, None).await?;
    scenes::put(
        &store.db,
        animation.id,
        Some(id),
        0,
        &second,
        annotator.id,
        scenes::SaveKind::Save,
    )
    .await?;
    use crate::store::assignments;
    for (video, note) in [
        (
            animation,
            "Draw the scene independently; the reference is the generator's.",
        ),
        (&stimuli[1], "Next: the live-action video."),
    ] {
        assignments::assign(&store.db, video.id, annotator.id, note, admin.id).await?;
    }
    assignments::update(
        &store.db,
        animation.id,
        annotator.id,
        Some(crate::study::AssignmentState::Done),
        None,
    )
    .await?;
    Ok(())
}

/// Name of the dataset the demo's first model learns from.
const FIRST_MODEL_DATASET: &str = "children, animation (L5)";

/// For `gazelab demo`, once: the paper's eight L5 datasets and a training job on the
/// children's gaze on the animation, which the server's worker takes up at once (the quick
/// protocol with three folds), so that the robots' pages (predict, stream, replay) have a
/// model to run a minute or two after the first start, and the jobs page shows a training in
/// progress. A demo study that has datasets already is left as it is.
pub async fn queue_first_model(store: &Store, study: StudyId) -> Result<(), DemoError> {
    use crate::learn::model::Architecture;
    use crate::learn::train::TrainConfig;
    if !datasets::list(&store.db, study).await?.is_empty() {
        return Ok(());
    }
    let admin = users::find_by_email(&store.db, DEMO_EMAIL)
        .await?
        .map(|u| u.id);
    let mut first = None;
    for (name, spec) in crate::learn::DatasetSpec::paper(crate::gaze::labels::LabelSet::L5) {
        let dataset = datasets::create(&store.db, study, &name, &spec).await?;
        if name == FIRST_MODEL_DATASET {
            first = Some(dataset.id);
        }
    }
    let run = crate::jobs::Run {
        dataset_id: first.expect("the paper's datasets include the first model's"),
        config: TrainConfig {
            folds: 3,
            ..TrainConfig::quick(Architecture::Lstm)
        },
    };
    crate::app::training::queue(store, study, admin, vec![run]).await?;
    Ok(())
}

async fn add_video(
    store: &Store,
    study: StudyId,
    bytes: &[u8],
    name: &str,
    title: &str,
    kind: VideoKind,
) -> Result<Video, DemoError> {
    let probe = crate::media::probe(std::io::Cursor::new(bytes), bytes.len() as u64)
        .map_err(|e| Invalid::new("file", e.to_string()))?;
    let pending = store
        .blobs
        .pending_from(bytes)
        .await
        .map_err(StoreError::from)?;
    let stored: Stored = store.persist(pending).await?;
    let draft = VideoDraft {
        title: title.into(),
        kind,
        width: probe.width,
        height: probe.height,
        fps: probe.fps,
        frame_count: probe.frame_count,
    };
    match videos::create(&store.db, study, &draft, &stored, probe.content_type, name).await {
        Ok(video) => Ok(video),
        Err(err) => {
            store.release(&stored).await;
            Err(err.into())
        }
    }
}

/// The paper's Table 4 means (children model, adult model) per statement, which the demo's
/// synthetic answers scatter around.
// 3.14 is statement 4's mean in the paper, not an approximation of π.
#[allow(clippy::approx_constant)]
const TABLE_4_MEANS: [(f64, f64); 10] = [
    (4.05, 4.16),
    (4.21, 4.16),
    (3.81, 3.93),
    (3.14, 3.19),
    (2.86, 3.16),
    (2.81, 3.04),
    (3.95, 4.18),
    (3.53, 3.79),
    (3.95, 4.12),
    (3.84, 3.89),
];

/// A published questionnaire comparing the two demo videos, with 60 complete synthetic
/// responses so its results page has something to show.
async fn questionnaire(
    store: &Store,
    study: StudyId,
    a: &Video,
    b: &Video,
) -> Result<(), DemoError> {
    use crate::store::questionnaires as qs;
    use crate::survey::{ConditionDraft, QuestionnaireDraft};
    let draft = QuestionnaireDraft {
        title: "How does the robot behave?".into(),
        introduction: "You will watch two short videos of a robot among people and say how much you agree with ten statements after each.".into(),
        consent: "Taking part is voluntary and anonymous; you can stop at any time.".into(),
        conditions: vec![
            ConditionDraft { name: "children model".into(), label: "Video A".into(), video_id: a.id },
            ConditionDraft { name: "adult model".into(), label: "Video B".into(), video_id: b.id },
        ],
        statements: crate::survey::PAPER_STATEMENTS.iter().map(|s| (*s).to_owned()).collect(),
        closes_at: None,
        max_responses: None,
        inactive_minutes: None,
        attention: None,
        questions: Vec::new(),
        contact: "gazelab demo, demo@gazelab.invalid".into(),
        ethics_reference: String::new(),
        completion_code: None,
        completion_url: None,
        language: Default::default(),
        anchors: None,
    };
    let id = qs::save(&store.db, study, None, &draft).await?;
    qs::set_status(&store.db, id, qs::QuestionnaireStatus::Published).await?;
    let q = qs::get(&store.db, id).await?;
    // A small deterministic generator: the demo looks the same on every machine.
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut uniform = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for respondent in 0..60 {
        let r = qs::start(
            &store.db,
            &q,
            &crate::account::secret_hash(&format!("demo respondent {respondent}")),
            None,
            None,
        )
        .await?
        .expect("without a panel id a start is never refused");
        let age = 18 + (uniform() * 20.0) as i64;
        let gender = if uniform() < 0.77 { "male" } else { "female" };
        let mut stage = r.stage();
        qs::advance(
            &store.db,
            &r,
            stage,
            stage.next(2),
            Some(&crate::survey::respondent::Demographics {
                age: Some(age),
                gender: Some(gender.into()),
                extra: Vec::new(),
            }),
            &[],
            None,
        )
        .await?;
        stage = stage.next(2);
        while stage != crate::survey::Stage::Done {
            let mut answers = Vec::new();
            if let crate::survey::Stage::Statements(k) = stage {
                let c = r.video_order.0[k];
                for (pos, &s) in r.statement_orders.0[c].iter().enumerate() {
                    let mean = if c == 0 {
                        TABLE_4_MEANS[s].0
                    } else {
                        TABLE_4_MEANS[s].1
                    };
                    let noise = (uniform() + uniform() + uniform() - 1.5) * 1.6;
                    let value = (mean + noise).round().clamp(1.0, 5.0) as u8;
                    answers.push((q.conditions[c].id, q.statements[s].id, pos as i64, value));
                }
            }
            qs::advance(&store.db, &r, stage, stage.next(2), None, &answers, None).await?;
            stage = stage.next(2);
        }
    }
    Ok(())
}
