//! Which of a video's annotations a scene route reads or writes (`?annotation=N`, the
//! reference without it), checked against the caller before the request's body is read:
//! another annotator's annotation is 403 to write and 404 to read.

use axum::extract::FromRequestParts;
use axum::http::request::Parts;
use serde::Deserialize;

use super::AppState;
use super::auth::{Annotate, Permission, StudyAccess, View};
use super::error::{HttpError, HttpResult};
use super::extract::Query;
use crate::app::annotations::{self, Need};
use crate::ids::{AnnotationId, VideoId};
use crate::scene::Scene;
use crate::store::annotations::Annotation;
use crate::store::scenes;

/// The query parameter that names an annotation.
#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct Target {
    /// One of the video's annotations (`…/annotations` lists them); the reference without it.
    pub annotation: Option<AnnotationId>,
}

/// What a scene route needs of its annotation: reading (`View`) or changing (`Annotate`).
pub trait SceneNeed: Permission {
    const NEED: Need;
}

impl SceneNeed for View {
    const NEED: Need = Need::Read;
}

impl SceneNeed for Annotate {
    const NEED: Need = Need::Edit;
}

/// The study access and the annotation a scene route is about: none when the video was
/// never annotated (a first save starts its reference).
pub struct SceneAccess<P> {
    pub access: StudyAccess<P>,
    pub open: Option<Annotation>,
}

impl<P: SceneNeed> FromRequestParts<AppState> for SceneAccess<P> {
    type Rejection = HttpError;
    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, HttpError> {
        let access = StudyAccess::<P>::from_request_parts(parts, state).await?;
        let Query(t) = Query::<Target>::from_request_parts(parts, state).await?;
        let open = target(state, &access, t.annotation, P::NEED).await?;
        Ok(SceneAccess { access, open })
    }
}

impl<P> SceneAccess<P> {
    pub fn video(&self) -> VideoId {
        VideoId(self.access.target)
    }

    /// The annotation's current version and scene (version 0 and empty for none yet).
    pub async fn current(&self, state: &AppState) -> HttpResult<(i64, Scene)> {
        current(state, self.open.as_ref()).await
    }

    /// `?annotation=N` for its URLs.
    pub fn query(&self) -> String {
        query_of(self.open.as_ref())
    }
}

/// The annotation `annotation` names (or the reference), as `access`'s caller may `need` it.
pub async fn target<P>(
    state: &AppState,
    access: &StudyAccess<P>,
    annotation: Option<AnnotationId>,
    need: Need,
) -> HttpResult<Option<Annotation>> {
    Ok(annotations::resolve(
        &state.store,
        &access.user,
        VideoId(access.target),
        annotation,
        need,
    )
    .await?)
}

/// The annotation's current version and scene (version 0 and empty for none yet).
pub async fn current(state: &AppState, open: Option<&Annotation>) -> HttpResult<(i64, Scene)> {
    Ok(match open {
        Some(a) => scenes::of_annotation(&state.store.db, a.id).await?,
        None => (0, Scene::default()),
    })
}

/// A kept version's scene, when the caller may read the annotation it belongs to.
pub async fn kept<P>(
    state: &AppState,
    access: &StudyAccess<P>,
    version: i64,
) -> HttpResult<(Annotation, Scene)> {
    let (id, scene) = scenes::version(&state.store.db, VideoId(access.target), version)
        .await
        .map_err(HttpError::not_found("version"))?;
    let a = target(state, access, Some(id), Need::Read)
        .await?
        .ok_or(HttpError::NotFound("version"))?;
    Ok((a, scene))
}

/// `?annotation=N` for an annotation's scene URLs (empty for the reference-to-be).
pub fn query_of(a: Option<&Annotation>) -> String {
    a.map_or_else(String::new, |a| format!("?annotation={}", a.id))
}
