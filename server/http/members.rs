//! Who works on a study. Experimenters and annotators see only the studies they are members
//! of; admins see all.

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::Response;
use serde::Deserialize;
use utoipa_axum::{router::OpenApiRouter, routes};

use super::AppState;
use super::auth::{Manage, StudyAccess};
use super::error::{HttpError, HttpResult};
use super::extract::{Form, Json, Path};
use super::render::redirect;
use crate::account::normalise_email;
use crate::ids::UserId;
use crate::store::members;
use crate::store::users::{self, User};

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_api, add_api))
        .routes(routes!(remove_api))
        .routes(routes!(add_page))
        .routes(routes!(remove_page))
}

#[derive(Deserialize, utoipa::ToSchema)]
struct NewMember {
    /// The e-mail address of an existing account.
    email: String,
}

#[utoipa::path(get, path = "/api/v1/studies/{study_id}/members", tag = "members",
    params(("study_id" = i64, Path)), responses((status = 200, body = [User])))]
async fn list_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Vec<User>>> {
    Ok(Json(members::list(&state.store.db, access.study.id).await?))
}

#[utoipa::path(post, path = "/api/v1/studies/{study_id}/members", tag = "members", request_body = NewMember,
    params(("study_id" = i64, Path)), responses((status = 201, body = User), (status = 422)))]
async fn add_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Json(new): Json<NewMember>,
) -> HttpResult<(StatusCode, Json<User>)> {
    let user = account(&state, &new.email).await?;
    members::add(&state.store.db, access.study.id, user.id).await?;
    Ok((StatusCode::CREATED, Json(user)))
}

/// The account with this e-mail address, or why there is none.
pub(super) async fn account(state: &AppState, email: &str) -> HttpResult<User> {
    let email = normalise_email(email)?;
    users::find_by_email(&state.store.db, &email)
        .await?
        .ok_or_else(|| {
            HttpError::Invalid(crate::study::Invalid::new(
                "email",
                "has no account; an admin creates accounts first",
            ))
        })
}

#[utoipa::path(delete, path = "/api/v1/studies/{study_id}/members/{user_id}", tag = "members",
    params(("study_id" = i64, Path), ("user_id" = i64, Path)), responses((status = 204), (status = 404)))]
async fn remove_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Path((_, user_id)): Path<(i64, i64)>,
) -> HttpResult<StatusCode> {
    members::remove(&state.store.db, access.study.id, UserId(user_id))
        .await
        .map_err(HttpError::not_found("member"))?;
    Ok(StatusCode::NO_CONTENT)
}

#[derive(Deserialize)]
struct MemberForm {
    user_id: i64,
}

#[utoipa::path(post, path = "/studies/{study_id}/members", tag = "pages", params(("study_id" = i64, Path)), responses((status = 303)))]
async fn add_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Form(form): Form<MemberForm>,
) -> HttpResult<Response> {
    let user = users::get(&state.store.db, UserId(form.user_id)).await?;
    members::add(&state.store.db, access.study.id, user.id).await?;
    Ok(redirect(
        &format!("/studies/{}#members", access.study.id),
        Some(&format!("{} added to the study.", user.email)),
    ))
}

#[utoipa::path(post, path = "/studies/{study_id}/members/{user_id}/delete", tag = "pages",
    params(("study_id" = i64, Path), ("user_id" = i64, Path)), responses((status = 303)))]
async fn remove_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Path((_, user_id)): Path<(i64, i64)>,
) -> HttpResult<Response> {
    members::remove(&state.store.db, access.study.id, UserId(user_id))
        .await
        .map_err(HttpError::not_found("member"))?;
    Ok(redirect(
        &format!("/studies/{}#members", access.study.id),
        Some("Member removed."),
    ))
}
