//! Annotation sets: a video's scenes, each one person's own, one of them the reference
//! that labels, metrics and datasets use. The documents and their history are in `scenes`.

use super::{Db, Tx};
use serde::Serialize;

use super::{StoreError, StoreResult, now};
use crate::ids::{AnnotationId, UserId, VideoId};
use crate::scene::Scene;

/// One annotation of a video, as lists show it (the document is read on its own).
#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Annotation {
    pub id: AnnotationId,
    pub video_id: VideoId,
    pub owner_id: Option<UserId>,
    /// The owner's e-mail address (none once the account is gone).
    pub owner: Option<String>,
    /// Whether labels, metrics and datasets use this one.
    pub is_reference: bool,
    /// Its current version (0: started, nothing saved yet).
    pub version: i64,
    /// Box keyframes over every track.
    pub keyframes: i64,
    /// The annotation it was started from, if it was copied.
    pub copied_from: Option<AnnotationId>,
    pub updated_at: i64,
    pub created_at: i64,
}

const SELECT: &str = "SELECT a.id, a.video_id, a.owner_id, u.email AS owner, a.is_reference, a.version,
        coalesce((SELECT v.keyframes FROM scene_versions v WHERE v.video_id = a.video_id AND v.version = a.version), 0) AS keyframes,
        a.copied_from, a.updated_at, a.created_at
    FROM annotations a LEFT JOIN users u ON u.id = a.owner_id";

/// The video's annotations, the reference first, then by owner.
pub async fn list(db: &Db, video: VideoId) -> StoreResult<Vec<Annotation>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("{SELECT} WHERE a.video_id = $1 ORDER BY a.is_reference DESC, u.email, a.id")
    ))
    .bind(video)
    .fetch_all(e)
    .await)?)
}

pub async fn get(db: &Db, id: AnnotationId) -> StoreResult<Annotation> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("{SELECT} WHERE a.id = $1")
    ))
    .bind(id)
    .fetch_one(e)
    .await)?)
}

/// The annotation labels use; none for a video never annotated.
pub async fn reference(db: &Db, video: VideoId) -> StoreResult<Option<Annotation>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("{SELECT} WHERE a.video_id = $1 AND a.is_reference = TRUE")
    ))
    .bind(video)
    .fetch_optional(e)
    .await)?)
}

/// `user`'s own annotation of the video, if they started one.
pub async fn of_owner(db: &Db, video: VideoId, user: UserId) -> StoreResult<Option<Annotation>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("{SELECT} WHERE a.video_id = $1 AND a.owner_id = $2")
    ))
    .bind(video)
    .bind(user)
    .fetch_optional(e)
    .await)?)
}

/// Starts `owner`'s annotation of the video, empty or as a copy of `from`'s current scene
/// (saved as its first version, kind `copy`). The video's first annotation is its reference.
pub async fn create(
    db: &Db,
    video: VideoId,
    owner: UserId,
    from: Option<AnnotationId>,
) -> StoreResult<AnnotationId> {
    let mut tx = db.begin_immediate().await?;
    if let Some(existing) = owned_in(&mut tx, video, owner).await? {
        return Err(StoreError::Conflict(format!(
            "you have an annotation of this video already (annotation {existing}); one each"
        )));
    }
    let id = insert(&mut tx, video, owner).await?;
    if let Some(from) = from {
        let (source_video, document): (VideoId, super::scenes::Document) = crate::on_tx!(
            tx,
            |e| sqlx::query_as("SELECT video_id, document FROM annotations WHERE id = $1")
                .bind(from)
                .fetch_optional(e)
                .await
        )?
        .ok_or(StoreError::NotFound)?;
        if source_video != video {
            return Err(StoreError::NotFound);
        }
        let document = super::scenes::decode(document).await?;
        super::scenes::write(
            &mut tx,
            video,
            id,
            0,
            &document,
            owner,
            super::scenes::SaveKind::Copy,
        )
        .await?;
        crate::on_tx!(tx, |e| sqlx::query(
            "UPDATE annotations SET copied_from = $1 WHERE id = $2"
        )
        .bind(from)
        .bind(id)
        .execute(e)
        .await
        .map(crate::store::Done::from))?;
    }
    tx.commit().await?;
    Ok(id)
}

async fn owned_in(
    mut tx: &mut Tx<'_>,
    video: VideoId,
    owner: UserId,
) -> StoreResult<Option<AnnotationId>> {
    Ok(crate::on_tx!(tx, |e| sqlx::query_scalar(
        "SELECT id FROM annotations WHERE video_id = $1 AND owner_id = $2"
    )
    .bind(video)
    .bind(owner)
    .fetch_optional(e)
    .await)?)
}

/// A new empty annotation; the reference when the video has none.
pub(super) async fn insert(
    mut tx: &mut Tx<'_>,
    video: VideoId,
    owner: UserId,
) -> StoreResult<AnnotationId> {
    let t = now();
    let empty = sqlx::types::Json(Scene::default());
    Ok(crate::on_tx!(tx, |e| {
        sqlx::query_scalar(
        "INSERT INTO annotations (video_id, owner_id, is_reference, version, document, updated_by, updated_at, created_at)
         VALUES ($1, $2, NOT EXISTS (SELECT 1 FROM annotations WHERE video_id = $1 AND is_reference = TRUE), 0, $3, $2, $4, $4)
         RETURNING id",
    )
    .bind(video)
    .bind(owner)
    .bind(empty)
    .bind(t)
    .fetch_one(e)
    .await
    })?)
}

/// Makes `id` the video's reference (the one before stops being it).
pub async fn set_reference(db: &Db, video: VideoId, id: AnnotationId) -> StoreResult<()> {
    let mut tx = db.begin_immediate().await?;
    let found: Option<i64> = crate::on_tx!(tx, |e| sqlx::query_scalar(
        "SELECT CAST(1 AS BIGINT) FROM annotations WHERE id = $1 AND video_id = $2"
    )
    .bind(id)
    .bind(video)
    .fetch_optional(e)
    .await)?;
    found.ok_or(StoreError::NotFound)?;
    crate::on_tx!(tx, |e| sqlx::query(
        "UPDATE annotations SET is_reference = FALSE WHERE video_id = $1 AND is_reference = TRUE"
    )
    .bind(video)
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    crate::on_tx!(tx, |e| sqlx::query(
        "UPDATE annotations SET is_reference = TRUE WHERE id = $1"
    )
    .bind(id)
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    tx.commit().await?;
    Ok(())
}

/// The reference a video's labels come from, as answers built on them name it.
#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct SceneUsed {
    pub video_id: VideoId,
    pub annotation_id: AnnotationId,
    pub scene_version: i64,
    /// Whose annotation it is (none once the account is gone).
    pub annotator: Option<String>,
}

/// The study's videos' references, by video.
pub async fn references(db: &Db, study: crate::ids::StudyId) -> StoreResult<Vec<SceneUsed>> {
    Ok(crate::on_db!(db, |e| {
        sqlx::query_as(
        "SELECT a.video_id, a.id AS annotation_id, a.version AS scene_version, u.email AS annotator
         FROM annotations a JOIN videos v ON v.id = a.video_id LEFT JOIN users u ON u.id = a.owner_id
         WHERE v.study_id = $1 AND a.is_reference = TRUE ORDER BY a.video_id",
    )
    .bind(study)
    .fetch_all(e)
    .await
    })?)
}
