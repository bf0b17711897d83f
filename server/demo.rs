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
    // One example recording, so the quality page has something to show.
    let asc = write_asc(&example_session(video.duration_s, 1000.0, video.fps));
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
