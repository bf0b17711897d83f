//! Studies: the list (the home page), one study's dashboard, create, edit, delete.

use askama::Template;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::Response;
use utoipa_axum::{router::OpenApiRouter, routes};

use super::AppState;
use super::auth::{CurrentUser, Manage, Staff, StudyAccess, View};
use super::error::{HttpError, HttpResult};
use super::extract::{Form, Json};
use super::render::{PageCtx, redirect};
use crate::ids::StudyId;
use crate::store::members;
use crate::store::participants::{self, Participant};
use crate::store::studies::{self, Study};
use crate::store::users::{self, User};
use crate::store::videos::{self, Video};
use crate::study::{Invalid, StudyDraft};

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_api, create_api))
        .routes(routes!(get_api, update_api, delete_api))
        .routes(routes!(home_page))
        .routes(routes!(new_page))
        .routes(routes!(create_page))
        .routes(routes!(show_page))
        .routes(routes!(edit_page, update_page))
        .routes(routes!(delete_page))
}

/// Lists the studies the caller may see.
#[utoipa::path(get, path = "/api/v1/studies", tag = "studies", responses((status = 200, body = [Study])))]
async fn list_api(
    State(state): State<AppState>,
    CurrentUser(user): CurrentUser,
) -> HttpResult<Json<Vec<Study>>> {
    Ok(Json(studies::list_for(&state.store.db, &user).await?))
}

/// Creates a study; its creator becomes its first member.
#[utoipa::path(post, path = "/api/v1/studies", tag = "studies", request_body = StudyDraft,
    responses((status = 201, body = Study), (status = 422, body = super::error::ErrorBody)))]
async fn create_api(
    State(state): State<AppState>,
    Staff(user): Staff,
    Json(draft): Json<StudyDraft>,
) -> HttpResult<(StatusCode, Json<Study>)> {
    let study = studies::create(&state.store.db, &draft.validate()?, &user).await?;
    Ok((StatusCode::CREATED, Json(study)))
}

#[utoipa::path(get, path = "/api/v1/studies/{study_id}", tag = "studies",
    params(("study_id" = i64, Path)), responses((status = 200, body = Study), (status = 404)))]
async fn get_api(access: StudyAccess<View>) -> Json<Study> {
    Json(access.study)
}

#[utoipa::path(put, path = "/api/v1/studies/{study_id}", tag = "studies", request_body = StudyDraft,
    params(("study_id" = i64, Path)), responses((status = 200, body = Study), (status = 422)))]
async fn update_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Json(draft): Json<StudyDraft>,
) -> HttpResult<Json<Study>> {
    Ok(Json(
        studies::update(&state.store.db, access.study.id, &draft.validate()?).await?,
    ))
}

/// Deletes the study with its participants, videos and their files.
#[utoipa::path(delete, path = "/api/v1/studies/{study_id}", tag = "studies",
    params(("study_id" = i64, Path)), responses((status = 204), (status = 404)))]
async fn delete_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<StatusCode> {
    studies::delete(&state.store, access.study.id).await?;
    Ok(StatusCode::NO_CONTENT)
}

#[derive(Template)]
#[template(path = "studies/index.html")]
struct HomePage {
    ctx: PageCtx,
    studies: Vec<Study>,
    /// The caller's assignments ("my videos"), unfinished first.
    assigned: Vec<crate::store::assignments::Assignment>,
    annotator: bool,
}

impl HomePage {
    fn states() -> &'static [crate::study::AssignmentState] {
        crate::study::AssignmentState::ALL
    }
}

#[utoipa::path(get, path = "/", tag = "pages", responses((status = 200, description = "the studies you work on")))]
async fn home_page(
    State(state): State<AppState>,
    CurrentUser(user): CurrentUser,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let studies = studies::list_for(&state.store.db, &user).await?;
    Ok(ctx.ok(&HomePage {
        ctx: ctx.clone(),
        studies,
        assigned: crate::store::assignments::of_user(&state.store.db, user.id).await?,
        annotator: !user.role.runs_studies(),
    }))
}

#[derive(Template)]
#[template(path = "studies/form.html")]
struct FormPage {
    ctx: PageCtx,
    study: Option<Study>,
    name: String,
    description: String,
    error: Option<Invalid>,
}

impl FormPage {
    fn render(
        ctx: &PageCtx,
        study: Option<Study>,
        draft: StudyDraft,
        error: Option<Invalid>,
    ) -> Response {
        let page = FormPage {
            ctx: ctx.clone(),
            study,
            name: draft.name,
            description: draft.description,
            error,
        };
        ctx.form(&page.error, &page)
    }
}

#[utoipa::path(get, path = "/studies/new", tag = "pages", responses((status = 200)))]
async fn new_page(Staff(_): Staff, ctx: PageCtx) -> Response {
    FormPage::render(&ctx, None, StudyDraft::default(), None)
}

#[utoipa::path(post, path = "/studies", tag = "pages", responses((status = 303), (status = 422)))]
async fn create_page(
    State(state): State<AppState>,
    Staff(user): Staff,
    ctx: PageCtx,
    Form(draft): Form<StudyDraft>,
) -> HttpResult<Response> {
    match draft.clone().validate() {
        Ok(valid) => {
            let study = studies::create(&state.store.db, &valid, &user).await?;
            Ok(redirect(
                &format!("/studies/{}", study.id),
                Some("Study created."),
            ))
        }
        Err(invalid) => Ok(FormPage::render(&ctx, None, draft, Some(invalid))),
    }
}

#[derive(Template)]
#[template(path = "studies/show.html")]
struct ShowPage {
    ctx: PageCtx,
    study: Study,
    manage: bool,
    participants: Vec<Participant>,
    videos: Vec<Video>,
    members: Vec<User>,
    non_members: Vec<User>,
    /// Annotation progress: how many assignments are in each state (experimenters).
    progress: Vec<(crate::study::AssignmentState, usize)>,
}

impl ShowPage {
    fn children(&self) -> usize {
        self.participants
            .iter()
            .filter(|p| p.group == crate::study::Group::Child)
            .count()
    }
}

/// A study's dashboard: participants, videos and members at a glance.
#[utoipa::path(get, path = "/studies/{study_id}", tag = "pages", params(("study_id" = i64, Path)), responses((status = 200)))]
async fn show_page(
    State(state): State<AppState>,
    access: StudyAccess<View>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let db = &state.store.db;
    let manage = access.user.role.runs_studies();
    let id: StudyId = access.study.id;
    let (participants, members, non_members) = if manage {
        let members = members::list(db, id).await?;
        let non_members = users::list(db)
            .await?
            .into_iter()
            .filter(|u| !members.iter().any(|m| m.id == u.id))
            .collect();
        (participants::list(db, id).await?, members, non_members)
    } else {
        (Vec::new(), Vec::new(), Vec::new())
    };
    let videos = videos::list(db, id).await?;
    let progress = if manage {
        let all = crate::store::assignments::of_study(db, id).await?;
        crate::study::tally(all.iter().map(|a| a.state))
    } else {
        Vec::new()
    };
    let page = ShowPage {
        ctx: ctx.clone(),
        study: access.study,
        manage,
        participants,
        videos,
        members,
        non_members,
        progress,
    };
    Ok(ctx.ok(&page))
}

#[utoipa::path(get, path = "/studies/{study_id}/edit", tag = "pages", params(("study_id" = i64, Path)), responses((status = 200)))]
async fn edit_page(access: StudyAccess<Manage>, ctx: PageCtx) -> Response {
    let draft = StudyDraft {
        name: access.study.name.clone(),
        description: access.study.description.clone(),
    };
    FormPage::render(&ctx, Some(access.study), draft, None)
}

#[utoipa::path(post, path = "/studies/{study_id}/edit", tag = "pages", params(("study_id" = i64, Path)), responses((status = 303), (status = 422)))]
async fn update_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
    Form(draft): Form<StudyDraft>,
) -> HttpResult<Response> {
    match draft.clone().validate() {
        Ok(valid) => {
            studies::update(&state.store.db, access.study.id, &valid).await?;
            Ok(redirect(
                &format!("/studies/{}", access.study.id),
                Some("Study saved."),
            ))
        }
        Err(invalid) => Ok(FormPage::render(
            &ctx,
            Some(access.study),
            draft,
            Some(invalid),
        )),
    }
}

#[utoipa::path(post, path = "/studies/{study_id}/delete", tag = "pages", params(("study_id" = i64, Path)), responses((status = 303)))]
async fn delete_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Response> {
    studies::delete(&state.store, access.study.id)
        .await
        .map_err(HttpError::from)?;
    Ok(redirect(
        "/",
        Some(&format!("Study “{}” deleted.", access.study.name)),
    ))
}
