//! Participants: pseudonymous codes with group, age and sex.

use askama::Template;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::Response;
use serde::Deserialize;
use utoipa_axum::{router::OpenApiRouter, routes};

use super::AppState;
use super::auth::{Manage, StudyAccess};
use super::deletion::{self, Cascade};
use super::error::{HttpError, HttpResult};
use super::extract::{Form, Json, Query};
use super::render::{PageCtx, redirect};
use crate::ids::ParticipantId;
use crate::store::participants::{self, Participant};
use crate::store::studies::Study;
use crate::study::{Group, Invalid, ParticipantDraft, Sex};

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_api, create_api))
        .routes(routes!(get_api, update_api, delete_api))
        .routes(routes!(new_page))
        .routes(routes!(create_page))
        .routes(routes!(edit_page, update_page))
        .routes(routes!(confirm_delete_page, delete_page))
}

#[utoipa::path(get, path = "/api/v1/studies/{study_id}/participants", tag = "participants",
    params(("study_id" = i64, Path)), responses((status = 200, body = [Participant])))]
async fn list_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Vec<Participant>>> {
    Ok(Json(
        participants::list(&state.store.db, access.study.id).await?,
    ))
}

#[utoipa::path(post, path = "/api/v1/studies/{study_id}/participants", tag = "participants", request_body = ParticipantDraft,
    params(("study_id" = i64, Path)),
    responses((status = 201, body = Participant), (status = 409, description = "the code is taken"), (status = 422)))]
async fn create_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Json(draft): Json<ParticipantDraft>,
) -> HttpResult<(StatusCode, Json<Participant>)> {
    let p = participants::create(&state.store.db, access.study.id, &draft.validate()?).await?;
    Ok((StatusCode::CREATED, Json(p)))
}

#[utoipa::path(get, path = "/api/v1/participants/{participant_id}", tag = "participants",
    params(("participant_id" = i64, Path)), responses((status = 200, body = Participant), (status = 404)))]
async fn get_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Participant>> {
    Ok(Json(
        participants::get(&state.store.db, ParticipantId(access.target)).await?,
    ))
}

/// Replaces the participant's fields.
#[utoipa::path(put, path = "/api/v1/participants/{participant_id}", tag = "participants", request_body = ParticipantDraft,
    params(("participant_id" = i64, Path)), responses((status = 200, body = Participant), (status = 409), (status = 422)))]
async fn update_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Json(draft): Json<ParticipantDraft>,
) -> HttpResult<Json<Participant>> {
    let id = ParticipantId(access.target);
    Ok(Json(
        participants::update(&state.store.db, id, &draft.validate()?).await?,
    ))
}

/// Deletes the participant; with recordings, only with `?cascade=true` (409 naming them
/// otherwise).
#[utoipa::path(delete, path = "/api/v1/participants/{participant_id}", tag = "participants",
    params(("participant_id" = i64, Path), Cascade), responses((status = 204), (status = 404), (status = 409)))]
async fn delete_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(agreed): Query<Cascade>,
) -> HttpResult<StatusCode> {
    delete(&state, &access, &agreed).await?;
    Ok(StatusCode::NO_CONTENT)
}

async fn delete(
    state: &AppState,
    access: &StudyAccess<Manage>,
    agreed: &Cascade,
) -> HttpResult<()> {
    let id = ParticipantId(access.target);
    let dependents = participants::dependents(&state.store.db, id).await?;
    deletion::check("the participant", &dependents, agreed)?;
    Ok(participants::delete(&state.store, id).await?)
}

/// The form as typed: kept as text so it can be shown again with an error.
#[derive(Debug, Clone, Default, Deserialize)]
struct ParticipantForm {
    #[serde(default)]
    code: String,
    #[serde(default)]
    group: String,
    #[serde(default)]
    age_years: String,
    #[serde(default)]
    sex: String,
    #[serde(default)]
    notes: String,
}

impl ParticipantForm {
    fn parse(&self) -> Result<ParticipantDraft, Invalid> {
        let age = self.age_years.trim();
        let age_years = if age.is_empty() {
            None
        } else {
            Some(
                age.parse()
                    .map_err(|_| Invalid::new("age_years", "must be a whole number of years"))?,
            )
        };
        ParticipantDraft {
            code: self.code.clone(),
            group: Group::parse(&self.group)?,
            age_years,
            sex: if self.sex.trim().is_empty() {
                Sex::Unknown
            } else {
                Sex::parse(&self.sex)?
            },
            notes: self.notes.clone(),
        }
        .validate()
    }

    fn of(p: &Participant) -> ParticipantForm {
        ParticipantForm {
            code: p.code.clone(),
            group: p.group.as_str().into(),
            age_years: p.age_years.map(|a| a.to_string()).unwrap_or_default(),
            sex: p.sex.as_str().into(),
            notes: p.notes.clone(),
        }
    }
}

#[derive(Template)]
#[template(path = "participants/form.html")]
struct FormPage {
    ctx: PageCtx,
    study: Study,
    participant: Option<ParticipantId>,
    form: ParticipantForm,
    error: Option<Invalid>,
    groups: &'static [Group],
    sexes: &'static [Sex],
}

impl FormPage {
    fn render(
        ctx: &PageCtx,
        study: Study,
        participant: Option<ParticipantId>,
        form: ParticipantForm,
        error: Option<Invalid>,
    ) -> Response {
        let page = FormPage {
            ctx: ctx.clone(),
            study,
            participant,
            form,
            error,
            groups: Group::ALL,
            sexes: Sex::ALL,
        };
        ctx.form(&page.error, &page)
    }
}

#[utoipa::path(get, path = "/studies/{study_id}/participants/new", tag = "pages", params(("study_id" = i64, Path)), responses((status = 200)))]
async fn new_page(access: StudyAccess<Manage>, ctx: PageCtx) -> Response {
    let form = ParticipantForm {
        group: "child".into(),
        sex: "unknown".into(),
        ..Default::default()
    };
    FormPage::render(&ctx, access.study, None, form, None)
}

/// Shows the form again, with the problem named, when the draft or the store refuses it.
async fn save(
    state: &AppState,
    ctx: &PageCtx,
    study: Study,
    participant: Option<ParticipantId>,
    form: ParticipantForm,
) -> HttpResult<Response> {
    let draft = match form.parse() {
        Ok(d) => d,
        Err(invalid) => {
            return Ok(FormPage::render(
                ctx,
                study,
                participant,
                form,
                Some(invalid),
            ));
        }
    };
    let db = &state.store.db;
    let saved = match participant {
        Some(id) => participants::update(db, id, &draft).await,
        None => participants::create(db, study.id, &draft).await,
    };
    match saved.map_err(HttpError::from) {
        Ok(p) => {
            let verb = if participant.is_some() {
                "saved"
            } else {
                "added"
            };
            Ok(redirect(
                &format!("/studies/{}#participants", study.id),
                Some(&format!("Participant {} {verb}.", p.code)),
            ))
        }
        Err(HttpError::Conflict(message)) => {
            let mut page = FormPage::render(
                ctx,
                study,
                participant,
                form,
                Some(Invalid::new("code", message)),
            );
            *page.status_mut() = StatusCode::CONFLICT;
            Ok(page)
        }
        Err(other) => Err(other),
    }
}

#[utoipa::path(post, path = "/studies/{study_id}/participants", tag = "pages", params(("study_id" = i64, Path)), responses((status = 303), (status = 409), (status = 422)))]
async fn create_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
    Form(form): Form<ParticipantForm>,
) -> HttpResult<Response> {
    save(&state, &ctx, access.study, None, form).await
}

#[utoipa::path(get, path = "/participants/{participant_id}/edit", tag = "pages", params(("participant_id" = i64, Path)), responses((status = 200)))]
async fn edit_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let p = participants::get(&state.store.db, ParticipantId(access.target)).await?;
    Ok(FormPage::render(
        &ctx,
        access.study,
        Some(p.id),
        ParticipantForm::of(&p),
        None,
    ))
}

#[utoipa::path(post, path = "/participants/{participant_id}/edit", tag = "pages", params(("participant_id" = i64, Path)), responses((status = 303), (status = 409), (status = 422)))]
async fn update_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
    Form(form): Form<ParticipantForm>,
) -> HttpResult<Response> {
    let id = ParticipantId(access.target);
    save(&state, &ctx, access.study, Some(id), form).await
}

/// What deleting the participant takes with it, and the button that does it.
#[utoipa::path(get, path = "/participants/{participant_id}/delete", tag = "pages", params(("participant_id" = i64, Path)), responses((status = 200)))]
async fn confirm_delete_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let participant = participants::get(&state.store.db, ParticipantId(access.target)).await?;
    Ok(ctx.ok(&deletion::ConfirmPage {
        ctx: ctx.clone(),
        what: format!("participant {}", participant.code),
        dependents: participants::dependents(&state.store.db, participant.id).await?,
        action: format!("/participants/{}/delete", participant.id),
        back: format!("/studies/{}#participants", access.study.id),
    }))
}

#[utoipa::path(post, path = "/participants/{participant_id}/delete", tag = "pages", params(("participant_id" = i64, Path)), responses((status = 303), (status = 409)))]
async fn delete_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Form(agreed): Form<Cascade>,
) -> HttpResult<Response> {
    delete(&state, &access, &agreed).await?;
    Ok(redirect(
        &format!("/studies/{}#participants", access.study.id),
        Some("Participant deleted."),
    ))
}
