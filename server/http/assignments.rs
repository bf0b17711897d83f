//! Assignments: experimenters give videos to annotators (with a note); annotators find
//! them on their start page and move them from to do to done; the study's page shows the
//! progress per video and annotator.

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::Response;
use serde::Deserialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{CurrentUser, Manage, StudyAccess, View};
use super::error::HttpResult;
use super::extract::{Form, Json, Path};
use super::render::{PageCtx, redirect};
use crate::app::annotations;
use crate::ids::{UserId, VideoId};
use crate::store::assignments::{self, Assignment};
use crate::store::{members, users, videos};
use crate::study::{AssignmentState, Invalid};

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_api, assign_api))
        .routes(routes!(update_api, remove_api))
        .routes(routes!(mine_api))
        .routes(routes!(study_page, assign_page))
        .routes(routes!(update_page))
        .routes(routes!(remove_page))
}

/// The study's assignments, by video then annotator.
#[utoipa::path(get, path = "/api/v1/studies/{study_id}/assignments", tag = "assignments",
    params(("study_id" = i64, Path)), responses((status = 200, body = [Assignment])))]
async fn list_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Vec<Assignment>>> {
    Ok(Json(
        assignments::of_study(&state.store.db, access.study.id).await?,
    ))
}

#[derive(Deserialize, utoipa::ToSchema)]
struct NewAssignment {
    video_id: VideoId,
    /// A member of the study, by e-mail address.
    email: String,
    #[serde(default)]
    note: String,
}

/// Assigns one of the study's videos to a member (to do); assigning it again changes the
/// note and keeps the state.
#[utoipa::path(post, path = "/api/v1/studies/{study_id}/assignments", tag = "assignments", request_body = NewAssignment,
    params(("study_id" = i64, Path)), responses((status = 201, body = Assignment), (status = 404), (status = 422)))]
async fn assign_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Json(new): Json<NewAssignment>,
) -> HttpResult<(StatusCode, Json<Assignment>)> {
    let user = super::members::account(&state, &new.email).await?;
    let a = annotations::assign(
        &state.store,
        access.study.id,
        new.video_id,
        &user,
        &new.note,
        &access.user,
    )
    .await?;
    Ok((StatusCode::CREATED, Json(a)))
}

#[derive(Deserialize, Default, utoipa::ToSchema)]
struct Change {
    /// `to_do`, `in_progress`, `done`, or (experimenters) `reviewed`.
    state: Option<String>,
    /// The experimenters' note.
    note: Option<String>,
}

impl Change {
    fn state(&self) -> Result<Option<AssignmentState>, Invalid> {
        self.state
            .as_deref()
            .filter(|s| !s.is_empty())
            .map(AssignmentState::parse)
            .transpose()
    }
}

async fn change(
    state: &AppState,
    access: &StudyAccess<View>,
    user_id: i64,
    change: &Change,
) -> HttpResult<Assignment> {
    Ok(annotations::update(
        &state.store,
        &access.user,
        VideoId(access.target),
        UserId(user_id),
        change.state()?,
        change.note.as_deref(),
    )
    .await?)
}

/// Moves an assignment on: the assignee between to do, in progress and done (their own
/// only); experimenters also to reviewed, and change the note.
#[utoipa::path(patch, path = "/api/v1/videos/{video_id}/assignments/{user_id}", tag = "assignments", request_body = Change,
    params(("video_id" = i64, Path), ("user_id" = i64, Path)), responses((status = 200, body = Assignment), (status = 403), (status = 404), (status = 422)))]
async fn update_api(
    State(state): State<AppState>,
    access: StudyAccess<View>,
    Path((_, user_id)): Path<(i64, i64)>,
    Json(body): Json<Change>,
) -> HttpResult<Json<Assignment>> {
    Ok(Json(change(&state, &access, user_id, &body).await?))
}

/// Takes an assignment back (the annotation made for it is kept).
#[utoipa::path(delete, path = "/api/v1/videos/{video_id}/assignments/{user_id}", tag = "assignments",
    params(("video_id" = i64, Path), ("user_id" = i64, Path)), responses((status = 204), (status = 404)))]
async fn remove_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Path((_, user_id)): Path<(i64, i64)>,
) -> HttpResult<StatusCode> {
    assignments::remove(&state.store.db, VideoId(access.target), UserId(user_id))
        .await
        .map_err(super::error::HttpError::not_found("assignment"))?;
    Ok(StatusCode::NO_CONTENT)
}

/// The caller's assignments in the studies they belong to, unfinished first.
#[utoipa::path(get, path = "/api/v1/me/assignments", tag = "assignments",
    responses((status = 200, body = [Assignment])))]
async fn mine_api(
    State(state): State<AppState>,
    CurrentUser(user): CurrentUser,
) -> HttpResult<Json<Vec<Assignment>>> {
    Ok(Json(assignments::of_user(&state.store.db, user.id).await?))
}

/// One video's row on the progress page: each member's state, if assigned.
pub(super) struct ProgressRow {
    pub video: crate::store::videos::Video,
    pub assigned: Vec<Assignment>,
}

#[derive(askama::Template)]
#[template(path = "studies/assignments.html")]
struct StudyPage {
    ctx: PageCtx,
    study: crate::store::studies::Study,
    rows: Vec<ProgressRow>,
    members: Vec<crate::store::users::User>,
    /// How many of the study's assignments are in each state.
    totals: Vec<(AssignmentState, usize)>,
}

impl StudyPage {
    fn states() -> &'static [AssignmentState] {
        AssignmentState::ALL
    }
}

/// Who annotates which video and how far they are, with the form to assign more.
#[utoipa::path(get, path = "/studies/{study_id}/assignments", tag = "pages",
    params(("study_id" = i64, Path)), responses((status = 200)))]
async fn study_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let db = &state.store.db;
    let all = assignments::of_study(db, access.study.id).await?;
    let totals = crate::study::tally(all.iter().map(|a| a.state));
    let rows = videos::list(db, access.study.id)
        .await?
        .into_iter()
        .map(|video| ProgressRow {
            assigned: all
                .iter()
                .filter(|a| a.video_id == video.id)
                .cloned()
                .collect(),
            video,
        })
        .collect();
    Ok(ctx.ok(&StudyPage {
        ctx: ctx.clone(),
        members: members::list(db, access.study.id).await?,
        study: access.study,
        rows,
        totals,
    }))
}

#[derive(Deserialize)]
struct AssignForm {
    video_id: i64,
    user_id: i64,
    #[serde(default)]
    note: String,
}

#[utoipa::path(post, path = "/studies/{study_id}/assignments", tag = "pages",
    params(("study_id" = i64, Path)), responses((status = 303), (status = 404), (status = 422)))]
async fn assign_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Form(form): Form<AssignForm>,
) -> HttpResult<Response> {
    let user = users::get(&state.store.db, UserId(form.user_id))
        .await
        .map_err(super::error::HttpError::not_found("account"))?;
    let a = annotations::assign(
        &state.store,
        access.study.id,
        VideoId(form.video_id),
        &user,
        &form.note,
        &access.user,
    )
    .await?;
    Ok(redirect(
        &format!("/studies/{}/assignments", access.study.id),
        Some(&format!("{} assigned to {}.", a.video, a.email)),
    ))
}

#[derive(Deserialize)]
struct ChangeForm {
    #[serde(default)]
    state: String,
    /// Where to go back to: the start page or the study's progress page.
    #[serde(default)]
    back: String,
}

/// The state buttons of the start page and the progress page.
#[utoipa::path(post, path = "/videos/{video_id}/assignments/{user_id}", tag = "pages",
    params(("video_id" = i64, Path), ("user_id" = i64, Path)), responses((status = 303), (status = 403), (status = 404)))]
async fn update_page(
    State(state): State<AppState>,
    access: StudyAccess<View>,
    Path((_, user_id)): Path<(i64, i64)>,
    Form(form): Form<ChangeForm>,
) -> HttpResult<Response> {
    let body = Change {
        state: Some(form.state),
        note: None,
    };
    let a = change(&state, &access, user_id, &body).await?;
    let back = if form.back == "study" {
        format!("/studies/{}/assignments", a.study_id)
    } else {
        "/".to_owned()
    };
    Ok(redirect(
        &back,
        Some(&format!("{}: {}.", a.video, a.state.words())),
    ))
}

#[utoipa::path(post, path = "/videos/{video_id}/assignments/{user_id}/delete", tag = "pages",
    params(("video_id" = i64, Path), ("user_id" = i64, Path)), responses((status = 303), (status = 404)))]
async fn remove_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Path((_, user_id)): Path<(i64, i64)>,
) -> HttpResult<Response> {
    assignments::remove(&state.store.db, VideoId(access.target), UserId(user_id))
        .await
        .map_err(super::error::HttpError::not_found("assignment"))?;
    Ok(redirect(
        &format!("/studies/{}/assignments", access.study.id),
        Some("Assignment taken back; the annotation made for it is kept."),
    ))
}
