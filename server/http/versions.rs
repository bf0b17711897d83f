//! A scene's history: every kept version listed (who, when, how many keyframes), any one
//! read back or exported, and any one restored, which saves it as a new version so that
//! nothing is ever rewritten.

use axum::extract::State;
use axum::response::Response;
use serde::Serialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Annotate, Manage, StudyAccess, View};
use super::error::{HttpError, HttpResult};
use super::extract::{Json, Path};
use super::render::{redirect, utc_minute};
use super::scene_access::{SceneAccess, Target, kept, query_of, target};
use crate::app::annotations::Need;
use crate::ids::{AnnotationId, VideoId};
use crate::store::scenes::{self, SceneVersion};

/// A scene document and the version it is (or is based on).
#[derive(serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub(super) struct Versioned {
    /// The version this document is based on (0 for a video never annotated).
    pub(super) version: i64,
    pub(super) scene: crate::scene::Scene,
    /// The annotation it is (none for a video never annotated; ignored in a request: the
    /// `annotation` parameter names it).
    #[serde(default)]
    pub(super) annotation_id: Option<AnnotationId>,
}

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_api))
        .routes(routes!(get_api))
        .routes(routes!(restore_api))
        .routes(routes!(restore_page))
        .routes(routes!(agreement_api))
        .routes(routes!(agreement_many_api))
}

#[derive(serde::Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct ManyQuery {
    /// Three or more kept versions, comma-separated (`1,4,7`).
    versions: String,
}

/// How far three or more kept versions of the scene agree: per slot presence Fleiss' κ;
/// per person the states' Fleiss' κ and distance and angle Krippendorff's α (interval).
#[utoipa::path(get, path = "/api/v1/videos/{video_id}/scene/agreement/many", tag = "scenes",
    params(("video_id" = i64, Path), ManyQuery),
    responses((status = 200, body = crate::scene::agreement::ManyAgreement), (status = 404), (status = 422)))]
async fn agreement_many_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    super::extract::Query(q): super::extract::Query<ManyQuery>,
) -> HttpResult<Json<crate::scene::agreement::ManyAgreement>> {
    let versions = q
        .versions
        .split(',')
        .map(|v| v.trim().parse::<i64>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|_| {
            crate::study::Invalid::new("versions", "must be version numbers, comma-separated")
        })?;
    Ok(Json(
        crate::app::agreement::many_versions(&state.store, VideoId(access.target), &versions)
            .await?,
    ))
}

#[derive(serde::Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct AgreementQuery {
    /// The two kept versions to compare.
    a: i64,
    b: i64,
}

/// How far two kept versions of the scene agree (one annotator's and another's, say): per
/// slot the frames both, one or neither have the box, presence κ, IoU (mean, median, shares
/// ≥ 0.5 and ≥ 0.75), centre distance in pixels and degrees (the video across the labelling
/// rule's screen); per person the states' κ and distance and angle (mean absolute
/// difference, ICC(2,1)); and downstream, every recording of the video labelled under each:
/// the share of frames whose label differs (L5, L13) and the paper's metrics under both.
#[utoipa::path(get, path = "/api/v1/videos/{video_id}/scene/agreement", tag = "scenes",
    params(("video_id" = i64, Path), AgreementQuery),
    responses((status = 200, body = crate::app::agreement::VersionAgreement), (status = 404)))]
async fn agreement_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    super::extract::Query(q): super::extract::Query<AgreementQuery>,
) -> HttpResult<Json<crate::app::agreement::VersionAgreement>> {
    Ok(Json(
        crate::app::agreement::versions(&state.store, VideoId(access.target), q.a, q.b).await?,
    ))
}

/// The kept versions of the reference (or of `annotation`), newest first: explicit saves,
/// imports, copies and restores each, the autosave's edits one per minute of editing.
#[utoipa::path(get, path = "/api/v1/videos/{video_id}/scene/versions", tag = "scenes",
    params(("video_id" = i64, Path), Target), responses((status = 200, body = [SceneVersion]), (status = 404)))]
async fn list_api(
    State(state): State<AppState>,
    on: SceneAccess<View>,
) -> HttpResult<Json<Vec<SceneVersion>>> {
    Ok(Json(match on.open {
        Some(a) => scenes::versions(&state.store.db, a.id).await?,
        None => Vec::new(),
    }))
}

/// One kept version's scene (CVAT XML: `…/scene/cvat?version=`).
#[utoipa::path(get, path = "/api/v1/videos/{video_id}/scene/versions/{version}", tag = "scenes",
    params(("video_id" = i64, Path), ("version" = i64, Path)), responses((status = 200, body = Versioned), (status = 404)))]
async fn get_api(
    State(state): State<AppState>,
    access: StudyAccess<View>,
    Path((_, version)): Path<(i64, i64)>,
) -> HttpResult<Json<Versioned>> {
    let (a, scene) = kept(&state, &access, version).await?;
    Ok(Json(Versioned {
        version,
        scene,
        annotation_id: Some(a.id),
    }))
}

/// Makes a kept version current again, saved as a new version; the answer is the scene as
/// now stored.
#[utoipa::path(post, path = "/api/v1/videos/{video_id}/scene/versions/{version}/restore", tag = "scenes",
    params(("video_id" = i64, Path), ("version" = i64, Path)), responses((status = 200, body = Versioned), (status = 404)))]
async fn restore_api(
    State(state): State<AppState>,
    access: StudyAccess<Annotate>,
    Path((_, version)): Path<(i64, i64)>,
) -> HttpResult<Json<Versioned>> {
    let (a, version, scene) = restore(&state, &access, version).await?;
    Ok(Json(Versioned {
        version,
        scene,
        annotation_id: Some(a),
    }))
}

/// Restores a kept version into its annotation, when the caller may edit that.
async fn restore(
    state: &AppState,
    access: &StudyAccess<Annotate>,
    version: i64,
) -> HttpResult<(AnnotationId, i64, crate::scene::Scene)> {
    let (a, _) = kept(state, access, version).await?;
    target(state, access, Some(a.id), Need::Edit).await?;
    scenes::restore(
        &state.store.db,
        VideoId(access.target),
        version,
        access.user.id,
    )
    .await
    .map_err(HttpError::not_found("version"))
}

/// The history panel's restore button: back to the annotator with the restored scene.
#[utoipa::path(post, path = "/videos/{video_id}/scene/versions/{version}/restore", tag = "pages",
    params(("video_id" = i64, Path), ("version" = i64, Path)), responses((status = 303), (status = 404)))]
async fn restore_page(
    State(state): State<AppState>,
    access: StudyAccess<Annotate>,
    Path((_, version)): Path<(i64, i64)>,
) -> HttpResult<Response> {
    let (a, new, _) = restore(&state, &access, version).await?;
    let open = crate::store::annotations::get(&state.store.db, a).await?;
    Ok(redirect(
        &format!(
            "/videos/{}/annotate{}",
            access.target,
            query_of(Some(&open))
        ),
        Some(&format!(
            "Version {version} restored as version {new}. The versions since are kept in the history."
        )),
    ))
}

/// A version as the history panel shows it.
#[derive(Serialize)]
pub(super) struct VersionRow {
    pub version: i64,
    pub kind: String,
    pub keyframes: i64,
    pub by: String,
    pub when: String,
}

/// The history panel's rows of an annotation, newest first (the first is its current scene).
pub(super) async fn rows(
    state: &AppState,
    annotation: AnnotationId,
) -> HttpResult<Vec<VersionRow>> {
    Ok(scenes::versions(&state.store.db, annotation)
        .await?
        .into_iter()
        .map(|v| VersionRow {
            version: v.version,
            kind: v.kind,
            keyframes: v.keyframes,
            by: v.saved_by.unwrap_or_else(|| "a removed account".into()),
            when: utc_minute(v.saved_at),
        })
        .collect())
}
