//! Building, publishing and reading questionnaires (experimenters), with the results laid
//! out like the paper's Table 4 and exported in long format for R, JASP or SPSS.

use askama::Template;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use utoipa_axum::router::{OpenApiRouter, UtoipaMethodRouterExt};
use utoipa_axum::routes;

use super::auth::{Manage, StudyAccess};
use super::error::{HttpError, HttpResult};
use super::extract::{Form, Json, Query};
use super::render::{PageCtx, redirect};
use super::{AppState, download};
use crate::app;
use crate::ids::{QuestionnaireId, VideoId};
use crate::store::blobs::Pending;
use crate::store::questionnaires::{self, Questionnaire};
use crate::store::studies::Study;
use crate::store::videos::{self, Video};
use crate::study::Invalid;
use crate::survey::{ConditionDraft, Question, QuestionKind, QuestionnaireDraft};
use crate::survey::{Language, Results};

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_api, create_api))
        .routes(routes!(get_api))
        .routes(routes!(publish_api))
        .routes(routes!(close_api))
        .routes(routes!(results_api))
        .routes(routes!(export_csv))
        .routes(routes!(list_page, create_page))
        .routes(routes!(show_page))
        .routes(routes!(update_page))
        .routes(routes!(publish_page))
        .routes(routes!(close_page))
        .routes(routes!(qr_code))
        .routes(routes!(invitations_api))
        .routes(routes!(invitations_page))
        // Imports stream the file under the upload limit themselves.
        .routes(routes!(import_api).layer(DefaultBodyLimit::disable()))
        .routes(routes!(import_page).layer(DefaultBodyLimit::disable()))
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct ImportQuery {
    /// Add respondents already in the questionnaire (the same orders and answers) as new
    /// ones; without it such a file is refused (409) naming them.
    #[serde(default)]
    add_as_new: bool,
}

#[derive(serde::Serialize, utoipa::ToSchema)]
struct ImportResult {
    imported: usize,
}

/// Checks an uploaded import file and stores its responses, or names every problem row.
async fn import_csv(
    state: &AppState,
    id: QuestionnaireId,
    file: Pending,
    add_as_new: bool,
) -> HttpResult<usize> {
    let imported =
        app::questionnaires::import(&state.store, id, file.path().to_owned(), add_as_new).await;
    // The upload's temporary file goes once the import is over, stored or refused.
    drop(file);
    Ok(imported?)
}

/// Imports complete responses from CSV in the long format of the export (responses
/// collected on paper or in another tool). A file with any bad row is refused whole.
#[utoipa::path(post, path = "/api/v1/questionnaires/{questionnaire_id}/import", tag = "questionnaires",
    request_body(content = super::upload::FileBody, content_type = "text/csv", description = "responses in the long format of the export"),
    params(("questionnaire_id" = i64, Path), ImportQuery), responses((status = 201, body = ImportResult), (status = 409), (status = 413), (status = 422)))]
async fn import_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<ImportQuery>,
    request: Request,
) -> HttpResult<(StatusCode, Json<ImportResult>)> {
    let file = super::upload::receive_body(&state, request, "the CSV").await?;
    let imported = import_csv(&state, QuestionnaireId(access.target), file, q.add_as_new).await?;
    Ok((StatusCode::CREATED, Json(ImportResult { imported })))
}

#[utoipa::path(post, path = "/questionnaires/{questionnaire_id}/import", tag = "pages", params(("questionnaire_id" = i64, Path)), responses((status = 303), (status = 422)))]
async fn import_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
    request: Request,
) -> HttpResult<Response> {
    let id = QuestionnaireId(access.target);
    let upload = super::upload::receive(&state, request, "a CSV file").await?;
    let add_as_new = upload.field("add_as_new") == "on";
    match import_csv(&state, id, upload.file, add_as_new).await {
        Ok(n) => Ok(redirect(
            &format!("/questionnaires/{id}"),
            Some(&format!("{n} responses imported.")),
        )),
        Err(HttpError::Invalid(invalid)) => {
            show(&state, &ctx, access.study, id, Some(invalid), Vec::new()).await
        }
        // Already here: said beside the form, with the box that adds them anyway.
        Err(HttpError::Conflict(why)) => {
            let invalid = Invalid::new("file", why);
            show(&state, &ctx, access.study, id, Some(invalid), Vec::new()).await
        }
        Err(e) => Err(e),
    }
}

#[derive(Deserialize, utoipa::ToSchema)]
struct NewInvitations {
    /// How many codes (1–1000).
    count: usize,
}

#[derive(serde::Serialize, utoipa::ToSchema)]
struct Invitations {
    /// Single-use codes, shown this once; only their hashes are stored.
    codes: Vec<String>,
}

fn invitation_count(n: usize) -> Result<usize, Invalid> {
    if (1..=1000).contains(&n) {
        Ok(n)
    } else {
        Err(Invalid::new("count", "must be between 1 and 1000"))
    }
}

/// Creates single-use invitation codes: once a questionnaire has codes, respondents need one
/// (`/q/{slug}?code=…`), and each code is used up by the response that completes with it.
#[utoipa::path(post, path = "/api/v1/questionnaires/{questionnaire_id}/invitations", tag = "questionnaires", request_body = NewInvitations,
    params(("questionnaire_id" = i64, Path)), responses((status = 201, body = Invitations), (status = 422)))]
async fn invitations_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Json(n): Json<NewInvitations>,
) -> HttpResult<(StatusCode, Json<Invitations>)> {
    let count = invitation_count(n.count)?;
    let codes =
        questionnaires::create_invitations(&state.store.db, QuestionnaireId(access.target), count)
            .await?;
    Ok((StatusCode::CREATED, Json(Invitations { codes })))
}

#[derive(Deserialize)]
struct InvitationForm {
    #[serde(default)]
    count: String,
}

#[utoipa::path(post, path = "/questionnaires/{questionnaire_id}/invitations", tag = "pages", params(("questionnaire_id" = i64, Path)), responses((status = 201), (status = 422)))]
async fn invitations_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
    Form(form): Form<InvitationForm>,
) -> HttpResult<Response> {
    let id = QuestionnaireId(access.target);
    match form
        .count
        .trim()
        .parse()
        .map_err(|_| Invalid::new("count", "must be a number"))
        .and_then(invitation_count)
    {
        Ok(count) => {
            let codes = questionnaires::create_invitations(&state.store.db, id, count).await?;
            show(&state, &ctx, access.study, id, None, codes).await
        }
        Err(invalid) => show(&state, &ctx, access.study, id, Some(invalid), Vec::new()).await,
    }
}

#[utoipa::path(get, path = "/api/v1/studies/{study_id}/questionnaires", tag = "questionnaires",
    params(("study_id" = i64, Path)), responses((status = 200, body = [Questionnaire])))]
async fn list_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Vec<Questionnaire>>> {
    Ok(Json(
        questionnaires::list(&state.store.db, access.study.id).await?,
    ))
}

/// Creates a draft. Empty statements mean the paper's ten (Table 1).
#[utoipa::path(post, path = "/api/v1/studies/{study_id}/questionnaires", tag = "questionnaires", request_body = QuestionnaireDraft,
    params(("study_id" = i64, Path)), responses((status = 201, body = Questionnaire), (status = 422)))]
async fn create_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Json(d): Json<QuestionnaireDraft>,
) -> HttpResult<(StatusCode, Json<Questionnaire>)> {
    let id = app::questionnaires::save(&state.store, access.study.id, None, d).await?;
    Ok((
        StatusCode::CREATED,
        Json(questionnaires::get(&state.store.db, id).await?),
    ))
}

#[utoipa::path(get, path = "/api/v1/questionnaires/{questionnaire_id}", tag = "questionnaires",
    params(("questionnaire_id" = i64, Path)), responses((status = 200, body = Questionnaire)))]
async fn get_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Questionnaire>> {
    Ok(Json(
        questionnaires::get(&state.store.db, QuestionnaireId(access.target)).await?,
    ))
}

#[utoipa::path(post, path = "/api/v1/questionnaires/{questionnaire_id}/publish", tag = "questionnaires",
    params(("questionnaire_id" = i64, Path)), responses((status = 200, body = Questionnaire)))]
async fn publish_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Questionnaire>> {
    let id = QuestionnaireId(access.target);
    questionnaires::set_status(
        &state.store.db,
        id,
        questionnaires::QuestionnaireStatus::Published,
    )
    .await?;
    Ok(Json(questionnaires::get(&state.store.db, id).await?))
}

#[utoipa::path(post, path = "/api/v1/questionnaires/{questionnaire_id}/close", tag = "questionnaires",
    params(("questionnaire_id" = i64, Path)), responses((status = 200, body = Questionnaire)))]
async fn close_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Questionnaire>> {
    let id = QuestionnaireId(access.target);
    questionnaires::set_status(
        &state.store.db,
        id,
        questionnaires::QuestionnaireStatus::Closed,
    )
    .await?;
    Ok(Json(questionnaires::get(&state.store.db, id).await?))
}

/// Per statement: mean (SD) per condition, paired t-test of the first two conditions, CI,
/// d_z, Wilcoxon and Holm-adjusted p; the order check; n complete.
#[utoipa::path(get, path = "/api/v1/questionnaires/{questionnaire_id}/results", tag = "questionnaires",
    params(("questionnaire_id" = i64, Path)), responses((status = 200, body = Results)))]
async fn results_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<Results>> {
    let q = questionnaires::get(&state.store.db, QuestionnaireId(access.target)).await?;
    Ok(Json(app::questionnaires::compute(&state.store, &q).await?))
}

/// Every answer of every complete response, one row each (long format).
#[utoipa::path(get, path = "/api/v1/questionnaires/{questionnaire_id}/export.csv", tag = "questionnaires",
    params(("questionnaire_id" = i64, Path)), responses((status = 200, content_type = "text/csv")))]
async fn export_csv(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Response> {
    let q = questionnaires::get(&state.store.db, QuestionnaireId(access.target)).await?;
    let body = app::questionnaires::export(&state.store, &q).await?;
    Ok(download::csv(
        body,
        &format!("questionnaire-{}-responses.csv", q.id),
    ))
}

#[derive(Template)]
#[template(path = "questionnaires/index.html")]
struct ListPage {
    ctx: PageCtx,
    study: Study,
    questionnaires: Vec<Questionnaire>,
    videos: Vec<Video>,
    error: Option<Invalid>,
}

#[utoipa::path(get, path = "/studies/{study_id}/questionnaires", tag = "pages", params(("study_id" = i64, Path)), responses((status = 200)))]
async fn list_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let db = &state.store.db;
    let questionnaires = questionnaires::list(db, access.study.id).await?;
    let videos = videos::list(db, access.study.id).await?;
    Ok(ctx.ok(&ListPage {
        ctx: ctx.clone(),
        study: access.study,
        questionnaires,
        videos,
        error: None,
    }))
}

/// The builder form: two conditions, statements one per line (reorder by moving lines).
#[derive(Debug, Default, Deserialize)]
struct DraftForm {
    #[serde(default)]
    title: String,
    #[serde(default)]
    introduction: String,
    #[serde(default)]
    consent: String,
    #[serde(default)]
    statements: String,
    #[serde(default)]
    name_a: String,
    #[serde(default)]
    video_a: String,
    #[serde(default)]
    name_b: String,
    #[serde(default)]
    video_b: String,
    #[serde(default)]
    max_responses: String,
    /// `YYYY-MM-DD`: the last day new respondents may start (UTC).
    #[serde(default)]
    closes_on: String,
    #[serde(default)]
    inactive_minutes: String,
    /// One extra question per line: `choice: Label | option, option`, `number: Label` or
    /// `text: Label`.
    #[serde(default)]
    questions: String,
    #[serde(default)]
    contact: String,
    #[serde(default)]
    ethics_reference: String,
    #[serde(default)]
    completion_code: String,
    #[serde(default)]
    completion_url: String,
    #[serde(default)]
    attention_text: String,
    #[serde(default)]
    attention_answer: String,
    /// `en` or `de`; empty for English.
    #[serde(default)]
    language: String,
    /// The questionnaire's own answer labels 1 … 5 (all blank: the language's).
    #[serde(default)]
    anchor_1: String,
    #[serde(default)]
    anchor_2: String,
    #[serde(default)]
    anchor_3: String,
    #[serde(default)]
    anchor_4: String,
    #[serde(default)]
    anchor_5: String,
}

/// `choice: Handedness | left, right` → a choice question with two options.
fn parse_question(line: &str) -> Result<Question, Invalid> {
    let (kind, rest) = line.split_once(':').ok_or_else(|| {
        Invalid::new(
            "questions",
            format!("'{line}' needs a kind: choice:, number: or text:"),
        )
    })?;
    let (label, options) = rest.split_once('|').unwrap_or((rest, ""));
    Ok(Question {
        id: 0,
        kind: QuestionKind::parse(&kind.trim().to_lowercase())?,
        label: label.trim().to_owned(),
        options: options
            .split(',')
            .map(str::trim)
            .filter(|o| !o.is_empty())
            .collect::<Vec<_>>()
            .join("\n"),
    })
}

/// The builder's text form of a question, the inverse of [`parse_question`].
fn question_line(q: &Question) -> String {
    match q.kind {
        QuestionKind::Choice => format!("choice: {} | {}", q.label, q.choices().join(", ")),
        kind => format!("{kind}: {}", q.label),
    }
}

impl DraftForm {
    fn closes_at(&self) -> Result<Option<i64>, Invalid> {
        let raw = self.closes_on.trim();
        if raw.is_empty() {
            return Ok(None);
        }
        let day = time::Date::parse(
            raw,
            time::macros::format_description!("[year]-[month]-[day]"),
        )
        .map_err(|_| Invalid::new("closes_on", "must be a date such as 2027-03-31"))?;
        let next = day
            .next_day()
            .ok_or_else(|| Invalid::new("closes_on", "is too far in the future"))?;
        Ok(Some(next.midnight().assume_utc().unix_timestamp()))
    }

    fn draft(&self) -> Result<QuestionnaireDraft, Invalid> {
        let video = |raw: &str| {
            raw.trim()
                .parse::<i64>()
                .map(VideoId)
                .map_err(|_| Invalid::new("conditions", "choose a video for each condition"))
        };
        let max_responses = match self.max_responses.trim() {
            "" => None,
            n => Some(
                n.parse()
                    .map_err(|_| Invalid::new("max_responses", "must be a whole number"))?,
            ),
        };
        Ok(QuestionnaireDraft {
            title: self.title.clone(),
            introduction: self.introduction.replace("\r\n", "\n"),
            consent: self.consent.replace("\r\n", "\n"),
            conditions: vec![
                ConditionDraft {
                    name: self.name_a.clone(),
                    label: "Video A".into(),
                    video_id: video(&self.video_a)?,
                },
                ConditionDraft {
                    name: self.name_b.clone(),
                    label: "Video B".into(),
                    video_id: video(&self.video_b)?,
                },
            ],
            statements: self.statements.lines().map(str::to_owned).collect(),
            closes_at: self.closes_at()?,
            max_responses,
            questions: self
                .questions
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .map(parse_question)
                .collect::<Result<_, _>>()?,
            attention: match self.attention_text.trim() {
                "" => None,
                text => Some((
                    text.to_owned(),
                    crate::survey::likert(&self.attention_answer)
                        .ok_or_else(|| Invalid::new("attention_answer", "must be 1 to 5"))?,
                )),
            },
            inactive_minutes: match self.inactive_minutes.trim() {
                "" => None,
                n => Some(n.parse().ok().filter(|m| *m > 0).ok_or_else(|| {
                    Invalid::new("inactive_minutes", "must be a whole number of minutes")
                })?),
            },
            contact: self.contact.clone(),
            ethics_reference: self.ethics_reference.clone(),
            completion_code: Some(self.completion_code.clone()),
            completion_url: Some(self.completion_url.clone()),
            language: match self.language.trim() {
                "" => Language::default(),
                code => Language::parse(code)?,
            },
            anchors: Some(
                [
                    &self.anchor_1,
                    &self.anchor_2,
                    &self.anchor_3,
                    &self.anchor_4,
                    &self.anchor_5,
                ]
                .map(|a| a.clone()),
            ),
        })
    }
}

#[utoipa::path(post, path = "/studies/{study_id}/questionnaires", tag = "pages", params(("study_id" = i64, Path)), responses((status = 303), (status = 422)))]
async fn create_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
    Form(form): Form<DraftForm>,
) -> HttpResult<Response> {
    let saved = match form.draft() {
        Ok(d) => app::questionnaires::save(&state.store, access.study.id, None, d)
            .await
            .map_err(HttpError::from),
        Err(e) => Err(e.into()),
    };
    match saved {
        Ok(id) => Ok(redirect(
            &format!("/questionnaires/{id}"),
            Some("Questionnaire created as a draft. Check it, then publish."),
        )),
        Err(HttpError::Invalid(invalid)) => {
            let db = &state.store.db;
            let page = ListPage {
                ctx: ctx.clone(),
                questionnaires: questionnaires::list(db, access.study.id).await?,
                videos: videos::list(db, access.study.id).await?,
                study: access.study,
                error: Some(invalid),
            };
            Ok(ctx.render(StatusCode::UNPROCESSABLE_ENTITY, &page))
        }
        Err(e) => Err(e),
    }
}

struct Row {
    significant: bool,
    number: usize,
    text: String,
    r: crate::survey::StatementResult,
}

#[derive(Template)]
#[template(path = "questionnaires/show.html")]
struct ShowPage {
    ctx: PageCtx,
    study: Study,
    q: Questionnaire,
    videos: Vec<Video>,
    statements_text: String,
    results: Results,
    rows: Vec<Row>,
    bars: Vec<crate::plot::LikertBar>,
    anchors: Vec<String>,
    /// (number, the questionnaire's own label, its language's) for the builder's fields.
    anchor_fields: Vec<(usize, String, &'static str)>,
    error: Option<Invalid>,
    /// Invitation codes just created, shown once.
    codes: Vec<String>,
    invitations: (i64, i64),
    closes_on: String,
    failed_attention: i64,
    questions_text: String,
    attention_options: Vec<(i64, String, bool)>,
    /// "30 watched A then B", per order of the balanced design.
    order_words: Vec<String>,
}

impl ShowPage {
    fn fmt(v: &Option<f64>, digits: usize) -> String {
        match v {
            None => "–".to_owned(),
            Some(v) if v.is_infinite() => if *v > 0.0 { "∞" } else { "−∞" }.to_owned(),
            Some(v) => format!("{v:.digits$}"),
        }
    }
    fn p(v: &Option<f64>) -> String {
        v.map_or_else(
            || "–".to_owned(),
            |v| {
                if v < 0.001 {
                    "< 0.001".to_owned()
                } else {
                    format!("{v:.3}")
                }
            },
        )
    }
}

async fn show(
    state: &AppState,
    ctx: &PageCtx,
    study: Study,
    id: QuestionnaireId,
    error: Option<Invalid>,
    codes: Vec<String>,
) -> HttpResult<Response> {
    let db = &state.store.db;
    let q = questionnaires::get(db, id).await?;
    let results = app::questionnaires::compute(&state.store, &q).await?;
    let rows = results
        .statements
        .iter()
        .map(|r| Row {
            // What survives Holm's adjustment over the statements is what a paper reports.
            significant: r.p_holm.is_some_and(|p| p < 0.05),
            number: r.statement + 1,
            text: q.statements[r.statement].text.clone(),
            r: r.clone(),
        })
        .collect();
    let bar_rows: Vec<(String, [usize; 5])> = results
        .statements
        .iter()
        .flat_map(|r| {
            r.conditions.iter().zip(&q.conditions).map(move |(s, c)| {
                (
                    format!(
                        "S{} {}",
                        r.statement + 1,
                        c.label.trim_start_matches("Video ")
                    ),
                    s.counts,
                )
            })
        })
        .collect();
    let closes_on = q
        .closes_at
        .and_then(|t| time::OffsetDateTime::from_unix_timestamp(t - 1).ok())
        .map(|d| d.date().to_string())
        .unwrap_or_default();
    let letter = |i: usize| {
        q.conditions
            .get(i)
            .map_or("?", |c| c.label.trim_start_matches("Video "))
            .to_owned()
    };
    let order_words = crate::survey::latin_square(q.conditions.len())
        .iter()
        .zip(&results.order_check.n_per_order)
        .map(|(order, n)| {
            let seen: Vec<String> = order.iter().map(|&i| letter(i)).collect();
            format!("{n} watched {}", seen.join(" then "))
        })
        .collect();
    let page = ShowPage {
        anchors: q.answer_labels().map(str::to_owned).to_vec(),
        ctx: ctx.clone(),
        order_words,
        codes,
        failed_attention: questionnaires::failed_attention(db, id).await?,
        questions_text: q
            .questions
            .iter()
            .map(question_line)
            .collect::<Vec<_>>()
            .join("\n"),
        attention_options: (1..)
            .zip(q.answer_labels())
            .map(|(i, a)| (i, a.to_owned(), q.attention_answer == Some(i)))
            .collect(),
        anchor_fields: (1..)
            .zip(q.language.texts().likert)
            .map(|(i, standard)| {
                let own = q.anchors.as_ref().map(|a| a[i - 1].clone());
                (i, own.unwrap_or_default(), standard)
            })
            .collect(),
        invitations: questionnaires::invitation_counts(db, id).await?,
        closes_on,
        videos: videos::list(db, study.id).await?,
        study,
        statements_text: q
            .statements
            .iter()
            .map(|s| s.text.as_str())
            .collect::<Vec<_>>()
            .join("\n"),
        bars: crate::plot::likert_bars(&bar_rows),
        q,
        results,
        rows,
        error,
    };
    let status = if page.error.is_some() {
        StatusCode::UNPROCESSABLE_ENTITY
    } else {
        StatusCode::OK
    };
    Ok(ctx.render(status, &page))
}

#[utoipa::path(get, path = "/questionnaires/{questionnaire_id}", tag = "pages", params(("questionnaire_id" = i64, Path)), responses((status = 200)))]
async fn show_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    show(
        &state,
        &ctx,
        access.study,
        QuestionnaireId(access.target),
        None,
        Vec::new(),
    )
    .await
}

#[utoipa::path(post, path = "/questionnaires/{questionnaire_id}/edit", tag = "pages", params(("questionnaire_id" = i64, Path)), responses((status = 303), (status = 409), (status = 422)))]
async fn update_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
    Form(form): Form<DraftForm>,
) -> HttpResult<Response> {
    let id = QuestionnaireId(access.target);
    let saved = match form.draft() {
        Ok(d) => app::questionnaires::save(&state.store, access.study.id, Some(id), d)
            .await
            .map_err(HttpError::from),
        Err(e) => Err(e.into()),
    };
    match saved {
        Ok(_) => Ok(redirect(
            &format!("/questionnaires/{id}"),
            Some("Questionnaire saved."),
        )),
        Err(HttpError::Invalid(invalid)) => {
            show(&state, &ctx, access.study, id, Some(invalid), Vec::new()).await
        }
        // Already here: said beside the form, with the box that adds them anyway.
        Err(HttpError::Conflict(why)) => {
            let invalid = Invalid::new("file", why);
            show(&state, &ctx, access.study, id, Some(invalid), Vec::new()).await
        }
        Err(e) => Err(e),
    }
}

#[utoipa::path(post, path = "/questionnaires/{questionnaire_id}/publish", tag = "pages", params(("questionnaire_id" = i64, Path)), responses((status = 303)))]
async fn publish_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Response> {
    let id = QuestionnaireId(access.target);
    questionnaires::set_status(
        &state.store.db,
        id,
        questionnaires::QuestionnaireStatus::Published,
    )
    .await?;
    Ok(redirect(
        &format!("/questionnaires/{id}"),
        Some("Published: share the public link."),
    ))
}

#[utoipa::path(post, path = "/questionnaires/{questionnaire_id}/close", tag = "pages", params(("questionnaire_id" = i64, Path)), responses((status = 303)))]
async fn close_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Response> {
    let id = QuestionnaireId(access.target);
    questionnaires::set_status(
        &state.store.db,
        id,
        questionnaires::QuestionnaireStatus::Closed,
    )
    .await?;
    Ok(redirect(
        &format!("/questionnaires/{id}"),
        Some("Closed: no new respondents can start."),
    ))
}

/// The public link as a QR code (SVG), to print or show on a slide; the address is the
/// configured public one, or the one this request came to.
#[utoipa::path(get, path = "/questionnaires/{questionnaire_id}/qr.svg", tag = "pages", params(("questionnaire_id" = i64, Path)), responses((status = 200, content_type = "image/svg+xml")))]
async fn qr_code(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    headers: HeaderMap,
) -> HttpResult<Response> {
    let q = questionnaires::get(&state.store.db, QuestionnaireId(access.target)).await?;
    let origin = match &state.config.public_url {
        Some(url) => url.trim_end_matches('/').to_owned(),
        None => {
            let host = headers
                .get(axum::http::header::HOST)
                .and_then(|h| h.to_str().ok())
                .ok_or(HttpError::BadRequest("the request names no host".into()))?;
            let scheme = if state.config.secure_cookies {
                "https"
            } else {
                "http"
            };
            format!("{scheme}://{host}")
        }
    };
    let svg = crate::qr::svg(&format!("{origin}/q/{}", q.slug)).ok_or(HttpError::BadRequest(
        "the public address is too long for a QR code".into(),
    ))?;
    // The picture is the study's link: for the signed-in experimenter only, never a shared
    // cache's.
    Ok((
        [
            (axum::http::header::CONTENT_TYPE, "image/svg+xml"),
            (axum::http::header::CACHE_CONTROL, "private, no-store"),
        ],
        svg,
    )
        .into_response())
}
