//! Scene documents, one per annotation (`annotations`), versioned for optimistic
//! concurrency, with every saved version kept (`scene_versions`): a save never destroys the
//! work before it. Version numbers count per video, so one names an annotation's state.

use super::{Db, Tx};
use serde::Serialize;

use super::{StoreError, StoreResult, annotations, now};
use crate::ids::{AnnotationId, UserId, VideoId};
use crate::scene::Scene;
/// How a version came to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum SaveKind {
    /// The annotator page's small edits, kept one version per minute of editing.
    Autosave,
    /// A whole scene sent (`PUT`).
    Save,
    /// A CVAT export read in.
    Import,
    /// An earlier version made current again.
    Restore,
    /// A new annotation started from another's scene.
    Copy,
}

impl SaveKind {
    pub fn as_str(self) -> &'static str {
        match self {
            SaveKind::Autosave => "autosave",
            SaveKind::Save => "save",
            SaveKind::Import => "import",
            SaveKind::Restore => "restore",
            SaveKind::Copy => "copy",
        }
    }
}

/// How long an autosave version keeps absorbing the same annotator's next edits.
const AUTOSAVE_WINDOW_S: i64 = 60;

/// The reference scene and its version; a video never annotated has the empty scene,
/// version 0.
/// A scene document as the database holds it, not yet decoded.
pub(crate) type Document = sqlx::types::Json<Box<serde_json::value::RawValue>>;

/// A stored document as a scene. A long video's scene runs to tens of megabytes (13 tracks
/// of 30,000 keyframes: 20 MB), whose decoding would hold an async thread, and every
/// request behind it, for a second: a large one is decoded on a blocking thread.
pub(crate) async fn decode(document: Document) -> StoreResult<Scene> {
    fn parse(raw: &serde_json::value::RawValue) -> StoreResult<Scene> {
        serde_json::from_str(raw.get()).map_err(|e| {
            StoreError::Io(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("a stored scene does not read back: {e}"),
            ))
        })
    }
    let raw = document.0;
    if raw.get().len() < 256 << 10 {
        return parse(&raw);
    }
    tokio::task::spawn_blocking(move || parse(&raw))
        .await
        .map_err(|e| StoreError::Io(std::io::Error::other(e.to_string())))?
}

pub async fn get(db: &Db, video: VideoId) -> StoreResult<(i64, Scene)> {
    let (_, version, scene) = reference(db, video).await?;
    Ok((version, scene))
}

/// The reference annotation (none for a video never annotated), its version and scene.
pub async fn reference(db: &Db, video: VideoId) -> StoreResult<(Option<AnnotationId>, i64, Scene)> {
    let row: Option<(AnnotationId, i64, Document)> = crate::on_db!(db, |e| {
        sqlx::query_as(
        "SELECT id, version, document FROM annotations WHERE video_id = $1 AND is_reference = TRUE",
    )
    .bind(video)
    .fetch_optional(e)
    .await
    })?;
    match row {
        None => Ok((None, 0, Scene::default())),
        Some((id, v, d)) => Ok((Some(id), v, decode(d).await?)),
    }
}

/// One annotation's current scene and version.
pub async fn of_annotation(db: &Db, id: AnnotationId) -> StoreResult<(i64, Scene)> {
    let (version, document): (i64, Document) = crate::on_db!(db, |e| sqlx::query_as(
        "SELECT version, document FROM annotations WHERE id = $1"
    )
    .bind(id)
    .fetch_one(e)
    .await)?;
    Ok((version, decode(document).await?))
}

/// The answer to an edit of `expected` when the stored scene is at `current`.
pub fn stale(current: i64, expected: i64) -> StoreError {
    StoreError::Stale(format!(
        "the scene was changed by someone else (version {current}, you edited version {expected}); reload it and apply your change again"
    ))
}

/// Saves `scene` into the annotation, or, without one, as the video's first annotation
/// (its reference, `by`'s own), if the stored version is still `expected`; answers the
/// annotation and its new version. A save by an assignee whose video is to do marks it in
/// progress.
pub async fn put(
    db: &Db,
    video: VideoId,
    annotation: Option<AnnotationId>,
    expected: i64,
    scene: &Scene,
    by: UserId,
    kind: SaveKind,
) -> StoreResult<(AnnotationId, i64)> {
    let mut tx = db.begin_immediate().await?;
    let (id, current) = match annotation {
        Some(id) => (id, current_version(&mut tx, video, id).await?),
        None => {
            // Someone started the video's annotation since the caller looked: theirs is
            // not written into unseen.
            let started: Option<i64> = crate::on_tx!(tx, |e| sqlx::query_scalar(
                "SELECT version FROM annotations WHERE video_id = $1 AND is_reference = TRUE",
            )
            .bind(video)
            .fetch_optional(e)
            .await)?;
            if let Some(current) = started {
                return Err(stale(current.max(1), expected));
            }
            (annotations::insert(&mut tx, video, by).await?, 0)
        }
    };
    if current != expected {
        return Err(stale(current, expected));
    }
    let version = write(&mut tx, video, id, current, scene, by, kind).await?;
    crate::on_tx!(tx, |e| sqlx::query(
        "UPDATE assignments SET state = 'in_progress', updated_at = $1
         WHERE video_id = $2 AND user_id = $3 AND state = 'to_do'",
    )
    .bind(now())
    .bind(video)
    .bind(by)
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    tx.commit().await?;
    Ok((id, version))
}

/// Makes an earlier version current again in the annotation it belongs to, as a new
/// version (nothing is rewritten).
pub async fn restore(
    db: &Db,
    video: VideoId,
    version: i64,
    by: UserId,
) -> StoreResult<(AnnotationId, i64, Scene)> {
    let mut tx = db.begin_immediate().await?;
    let (id, scene): (AnnotationId, Document) = crate::on_tx!(tx, |e| {
        sqlx::query_as(
        "SELECT annotation_id, document FROM scene_versions WHERE video_id = $1 AND version = $2",
    )
    .bind(video)
    .bind(version)
    .fetch_optional(e)
    .await
    })?
    .ok_or(StoreError::NotFound)?;
    let scene = decode(scene).await?;
    let current = current_version(&mut tx, video, id).await?;
    let new = write(&mut tx, video, id, current, &scene, by, SaveKind::Restore).await?;
    tx.commit().await?;
    Ok((id, new, scene))
}

async fn current_version(
    mut tx: &mut Tx<'_>,
    video: VideoId,
    id: AnnotationId,
) -> StoreResult<i64> {
    crate::on_tx!(tx, |e| sqlx::query_scalar(
        "SELECT version FROM annotations WHERE id = $1 AND video_id = $2"
    )
    .bind(id)
    .bind(video)
    .fetch_optional(e)
    .await)?
    .ok_or(StoreError::NotFound)
}

/// Writes `scene` as the annotation's version after `current` (numbered after every
/// version of the video), and into the history: a new version, or, for an autosave within
/// a minute of the same annotator's last one, that one brought up to date.
pub(super) async fn write(
    mut tx: &mut Tx<'_>,
    video: VideoId,
    annotation: AnnotationId,
    current: i64,
    scene: &Scene,
    by: UserId,
    kind: SaveKind,
) -> StoreResult<i64> {
    let last: i64 = crate::on_tx!(tx, |e| sqlx::query_scalar(
        "SELECT coalesce(max(version), 0) FROM scene_versions WHERE video_id = $1",
    )
    .bind(video)
    .fetch_one(e)
    .await)?;
    let (version, t) = (last.max(current) + 1, now());
    let document = sqlx::types::Json(scene);
    crate::on_tx!(tx, |e| {
        sqlx::query(
        "UPDATE annotations SET version = $1, document = $2, updated_by = $3, updated_at = $4 WHERE id = $5",
    )
    .bind(version)
    .bind(document)
    .bind(by)
    .bind(t)
    .bind(annotation)
    .execute(e)
    .await.map(crate::store::Done::from)
    })?;
    let keyframes: i64 = scene.tracks.iter().map(|t| t.keyframes.len() as i64).sum();
    let absorbed = if kind == SaveKind::Autosave {
        crate::on_tx!(tx, |e| sqlx::query(
            "UPDATE scene_versions SET version = $1, document = $2, keyframes = $3, saved_at = $4
             WHERE video_id = $5 AND version = $6 AND annotation_id = $7 AND kind = 'autosave' AND saved_by = $8 AND started_at > $9",
        )
        .bind(version)
        .bind(document)
        .bind(keyframes)
        .bind(t)
        .bind(video)
        .bind(current)
        .bind(annotation)
        .bind(by)
        .bind(t - AUTOSAVE_WINDOW_S)
        .execute(e)
        .await.map(crate::store::Done::from))?
        .rows_affected()
            == 1
    } else {
        false
    };
    if !absorbed {
        crate::on_tx!(tx, |e| {
            sqlx::query(
            "INSERT INTO scene_versions (video_id, annotation_id, version, document, kind, keyframes, saved_by, started_at, saved_at)
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9)",
        )
        .bind(video)
        .bind(annotation)
        .bind(version)
        .bind(document)
        .bind(kind.as_str())
        .bind(keyframes)
        .bind(by)
        .bind(t)
        .bind(t)
        .execute(e)
        .await.map(crate::store::Done::from)
        })?;
    }
    Ok(version)
}

/// One kept version of a scene, as the history lists it.
#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct SceneVersion {
    pub version: i64,
    /// The annotation it is a version of.
    pub annotation_id: AnnotationId,
    /// `autosave`, `save`, `import`, `restore` or `copy`.
    pub kind: String,
    /// Box keyframes over every track.
    pub keyframes: i64,
    /// The e-mail address of who saved it (none once the account is gone).
    pub saved_by: Option<String>,
    pub saved_at: i64,
}

/// An annotation's kept versions, newest first.
pub async fn versions(db: &Db, annotation: AnnotationId) -> StoreResult<Vec<SceneVersion>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(
        "SELECT v.version, v.annotation_id, v.kind, v.keyframes, u.email AS saved_by, v.saved_at
         FROM scene_versions v LEFT JOIN users u ON u.id = v.saved_by
         WHERE v.annotation_id = $1 ORDER BY v.version DESC",
    )
    .bind(annotation)
    .fetch_all(e)
    .await)?)
}

/// A kept version's scene and the annotation it belongs to.
pub async fn version(db: &Db, video: VideoId, version: i64) -> StoreResult<(AnnotationId, Scene)> {
    let row: Option<(AnnotationId, Document)> = crate::on_db!(db, |e| {
        sqlx::query_as(
        "SELECT annotation_id, document FROM scene_versions WHERE video_id = $1 AND version = $2",
    )
    .bind(video)
    .bind(version)
    .fetch_optional(e)
    .await
    })?;
    let (id, scene) = row.ok_or(StoreError::NotFound)?;
    Ok((id, decode(scene).await?))
}
