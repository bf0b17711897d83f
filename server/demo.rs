//! `gazelab demo`: a data folder with an admin account and a demo study shaped like the
//! paper's (12 children, 12 adults, a stimulus video, an example EyeLink recording), so a
//! newcomer sees a working service.

use crate::account::{Password, Role};
use crate::admin::{AdminError, add_user};
use crate::eyelink::writer::{example_session, write_asc};
use crate::ids::StudyId;
use crate::ingest::{self, ImportSettings, IngestError};
use crate::store::StoreError;
use crate::store::blobs::Stored;
use crate::store::videos::Video;
use crate::store::{Store, participants, studies, users, videos};
use crate::study::Invalid;
use crate::study::{Group, ParticipantDraft, Sex, StudyDraft, VideoDraft, VideoKind};

pub const DEMO_EMAIL: &str = "admin@demo.gazelab";
/// Printed at start; the demo folder is for trying gazelab out, not for real data.
pub const DEMO_PASSWORD: &str = "gazelab-demo";
const DEMO_STUDY: &str = "Demo: social gaze of children and adults";
const FIXTURE_VIDEO: &[u8] = include_bytes!("../fixtures/tiny.mp4");

/// Creates what is missing; running it again changes nothing.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    #[error(transparent)]
    Admin(#[from] AdminError),
    #[error(transparent)]
    Ingest(#[from] IngestError),
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Invalid(#[from] Invalid),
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
                      A stand-in for the paper's study: 12 children, 12 adults, one stimulus video, an example recording."
            .into(),
    };
    let study = studies::create(&store.db, &draft, &admin).await?;
    let mut first_child = None;
    for i in 1..=24 {
        let (group, code, age) = if i <= 12 {
            (Group::Child, format!("C{i:02}"), 6 + i % 7)
        } else {
            (Group::Adult, format!("A{:02}", i - 12), 20 + i)
        };
        let sex = if i % 2 == 0 { Sex::Female } else { Sex::Male };
        let p = ParticipantDraft {
            code,
            group,
            age_years: Some(i64::from(age)),
            sex,
            notes: String::new(),
        };
        let created = participants::create(&store.db, study.id, &p).await?;
        first_child.get_or_insert(created.id);
    }
    let pending = store
        .blobs
        .pending_from(FIXTURE_VIDEO)
        .await
        .map_err(StoreError::from)?;
    let probe = crate::media::probe(
        std::io::Cursor::new(FIXTURE_VIDEO),
        FIXTURE_VIDEO.len() as u64,
    )
    .map_err(|e| Invalid::new("file", e.to_string()))?;
    let stored: Stored = store
        .blobs
        .persist(pending)
        .await
        .map_err(StoreError::from)?;
    let draft = VideoDraft {
        title: "Test pattern (fixture)".into(),
        kind: VideoKind::Animation,
        width: probe.width,
        height: probe.height,
        fps: probe.fps,
        frame_count: probe.frame_count,
    };
    let video = videos::create(
        &store.db,
        study.id,
        &draft,
        &stored,
        probe.content_type,
        "tiny.mp4",
    )
    .await?;
    let second = VideoDraft {
        title: "Test pattern, second robot video (fixture)".into(),
        ..draft
    };
    let second = videos::create(
        &store.db,
        study.id,
        &second,
        &stored,
        probe.content_type,
        "tiny.mp4",
    )
    .await?;
    questionnaire(store, study.id, &video, &second).await?;
    // One example recording, so the quality page has something to show.
    let asc = write_asc(&example_session(2.0, 1000.0, 30.0));
    let pending = store
        .blobs
        .pending_from(&asc)
        .await
        .map_err(StoreError::from)?;
    let c01 = first_child.expect("the demo has children");
    ingest::import(
        store,
        study.id,
        c01,
        vec![video],
        pending,
        "C01.asc",
        ImportSettings::default(),
    )
    .await?;
    Ok(study.id)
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
    use crate::store::questionnaires::{self as qs, ConditionDraft, QuestionnaireDraft};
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
    };
    let id = qs::save(&store.db, study, None, &draft).await?;
    qs::set_status(&store.db, id, "published").await?;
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
        )
        .await?;
        let age = 18 + (uniform() * 20.0) as i64;
        let gender = if uniform() < 0.77 { "male" } else { "female" };
        let mut stage = r.stage();
        qs::advance(
            &store.db,
            &r,
            stage,
            stage.next(2),
            Some(&qs::Demographics {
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
