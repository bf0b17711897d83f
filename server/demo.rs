//! `gazelab demo`: a data folder with an admin account and a demo study shaped like the
//! paper's (12 children, 12 adults, a stimulus video), so a newcomer sees a working service.

use crate::account::{Password, Role};
use crate::admin::{AdminError, add_user};
use crate::ids::StudyId;
use crate::store::blobs::Stored;
use crate::store::{Store, participants, studies, users, videos};
use crate::study::{Group, ParticipantDraft, Sex, StudyDraft, VideoDraft, VideoKind};

pub const DEMO_EMAIL: &str = "admin@demo.gazelab";
/// Printed at start; the demo folder is for trying gazelab out, not for real data.
pub const DEMO_PASSWORD: &str = "gazelab-demo";
const DEMO_STUDY: &str = "Demo: social gaze of children and adults";
const FIXTURE_VIDEO: &[u8] = include_bytes!("../fixtures/tiny.mp4");

/// Creates what is missing; running it again changes nothing.
pub async fn seed(store: &Store) -> Result<StudyId, AdminError> {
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
                      A stand-in for the paper's study: 12 children, 12 adults, one stimulus video."
            .into(),
    };
    let study = studies::create(&store.db, &draft, &admin).await?;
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
        participants::create(&store.db, study.id, &p).await?;
    }
    let mut writer = store
        .blobs
        .writer()
        .await
        .map_err(crate::store::StoreError::from)?;
    writer
        .write(FIXTURE_VIDEO)
        .await
        .map_err(crate::store::StoreError::from)?;
    let pending = writer
        .finish()
        .await
        .map_err(crate::store::StoreError::from)?;
    let probe = crate::media::probe(
        std::io::Cursor::new(FIXTURE_VIDEO),
        FIXTURE_VIDEO.len() as u64,
    )
    .map_err(|e| crate::study::Invalid::new("file", e.to_string()))?;
    let stored: Stored = store
        .blobs
        .persist(pending)
        .await
        .map_err(crate::store::StoreError::from)?;
    let video = VideoDraft {
        title: "Test pattern (fixture)".into(),
        kind: VideoKind::Animation,
        width: probe.width,
        height: probe.height,
        fps: probe.fps,
        frame_count: probe.frame_count,
    };
    videos::create(
        &store.db,
        study.id,
        &video,
        &stored,
        probe.content_type,
        "tiny.mp4",
    )
    .await?;
    Ok(study.id)
}
