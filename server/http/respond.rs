//! The public respondent flow at `/q/{slug}`: consent, demographics, each video and its
//! statements, thanks. Anonymous: a random token in a cookie (only its hash is stored)
//! resumes the response after a reload; no IP address or user agent is kept.

use askama::Template;
use axum::extract::{Request, State};
use axum::http::header::SET_COOKIE;
use axum::http::{HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum_extra::extract::cookie::{Cookie, SameSite};
use utoipa_axum::{router::OpenApiRouter, routes};

use super::AppState;
use super::auth::ClientIp;
use super::auth::{Manage, StudyAccess};
use super::error::{HttpError, HttpResult};
use super::extract::{Body, Path, Query};
use super::render::{asset_version, redirect};
use crate::account::secret_hash;
use crate::app;
use crate::app::questionnaires::Started;
use crate::ids::QuestionnaireId;
use crate::ids::{ConditionId, StatementId};
use crate::store::now;
use crate::store::questionnaires::{self, Questionnaire, Response as Resp};
use crate::store::{StoreError, attempts, videos};
use crate::survey::respondent::{self, AnswerError, Demographics, GENDERS};
use crate::survey::{Ask, PANEL_ID_PARAMETERS, Stage, Texts};

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(landing))
        .routes(routes!(start))
        .routes(routes!(step))
        .routes(routes!(demographics))
        .routes(routes!(watched))
        .routes(routes!(answers))
        .routes(routes!(back))
        .routes(routes!(video))
        .routes(routes!(preview))
        .layer(axum::extract::DefaultBodyLimit::max(
            super::extract::FORM_BYTES,
        ))
}

/// The respondent's id at a recruitment panel, from the first parameter a panel uses.
fn panel_id_of(fields: &[(String, String)]) -> Option<String> {
    PANEL_ID_PARAMETERS
        .iter()
        .find_map(|name| crate::survey::panel_id(respondent::field(fields, name)))
}

fn cookie_name(slug: &str) -> String {
    format!("gazelab_q_{slug}")
}

fn token(headers: &HeaderMap, slug: &str) -> Option<String> {
    let name = cookie_name(slug);
    headers
        .get_all(axum::http::header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| Cookie::split_parse(v.to_owned()))
        .filter_map(Result::ok)
        .find(|c| c.name() == name)
        .map(|c| c.value().to_owned())
}

/// Why a questionnaire takes no new respondents, if it does not.
fn closed_reason(q: &Questionnaire) -> Option<&'static str> {
    let t = q.language.texts();
    if !q.status.is_published() {
        return Some(t.closed);
    }
    if q.closes_at.is_some_and(|at| at <= now()) {
        return Some(t.closed_on_date);
    }
    if q.max_responses.is_some_and(|m| q.complete >= m) {
        return Some(t.closed_full);
    }
    None
}

async fn questionnaire(state: &AppState, slug: &str) -> HttpResult<Questionnaire> {
    match questionnaires::by_slug(&state.store.db, slug).await {
        Ok(q) if !q.status.is_draft() => Ok(q),
        Ok(_) | Err(StoreError::NotFound) => Err(HttpError::NotFound("questionnaire")),
        Err(e) => Err(e.into()),
    }
}

/// The respondent's response, from their cookie.
async fn current(
    state: &AppState,
    q: &Questionnaire,
    headers: &HeaderMap,
) -> HttpResult<Option<Resp>> {
    match token(headers, &q.slug) {
        Some(t) => {
            Ok(questionnaires::response_by_token(&state.store.db, q.id, &secret_hash(&t)).await?)
        }
        None => Ok(None),
    }
}

async fn required(state: &AppState, q: &Questionnaire, headers: &HeaderMap) -> HttpResult<Resp> {
    current(state, q, headers)
        .await?
        .ok_or(HttpError::Forbidden(q.language.texts().cookies))
}

#[derive(Template)]
#[template(path = "respond/consent.html")]
struct ConsentPage<'a> {
    q: &'a Questionnaire,
    t: &'static Texts,
    /// In a preview, where the pages lead instead of the public flow.
    preview: Option<Preview>,
    minutes: u64,
    /// The invitation code from the link, carried into the start form.
    code: String,
    /// A recruitment panel's id for the respondent, from the link, carried likewise.
    panel_id: String,
    needs_code: bool,
    error: Option<String>,
    asset_version: &'static str,
}

#[derive(Debug, Default, serde::Deserialize)]
struct CodeForm {
    #[serde(default)]
    code: String,
}

/// About how long the questionnaire takes: the videos plus a few seconds per statement.
async fn minutes(state: &AppState, q: &Questionnaire) -> HttpResult<u64> {
    let mut seconds = 0.0;
    for c in &q.conditions {
        seconds += videos::get(&state.store.db, c.video_id).await?.duration_s;
    }
    seconds += 6.0 * (q.statements.len() * q.conditions.len()) as f64;
    Ok((seconds / 60.0).ceil().max(1.0) as u64)
}

#[derive(Template)]
#[template(path = "respond/closed.html")]
struct ClosedPage<'a> {
    q: &'a Questionnaire,
    t: &'static Texts,
    preview: Option<Preview>,
    reason: String,
    asset_version: &'static str,
}

fn html(status: StatusCode, page: &impl Template) -> Response {
    match page.render() {
        Ok(body) => (status, axum::response::Html(body)).into_response(),
        Err(e) => HttpError::internal(e).into_response(),
    }
}

/// A returning respondent goes back to their step; a closed questionnaire says so.
async fn resume_or_closed(
    state: &AppState,
    q: &Questionnaire,
    headers: &HeaderMap,
) -> HttpResult<Option<Response>> {
    if current(state, q, headers).await?.is_some() {
        return Ok(Some(redirect(&format!("/q/{}/step", q.slug), None)));
    }
    Ok(closed_reason(q).map(|reason| {
        html(
            StatusCode::GONE,
            &ClosedPage {
                q,
                t: q.language.texts(),
                preview: None,
                reason: reason.to_owned(),
                asset_version: asset_version(),
            },
        )
    }))
}

/// The public link: consent, or back to where the respondent was.
#[utoipa::path(get, path = "/q/{slug}", tag = "pages", security(()), params(("slug" = String, Path)), responses((status = 200)))]
async fn landing(
    State(state): State<AppState>,
    Path(slug): Path<String>,
    Query(link): Query<Vec<(String, String)>>,
    headers: HeaderMap,
) -> HttpResult<Response> {
    let q = questionnaire(&state, &slug).await?;
    if link.iter().any(|(k, _)| k == "declined") {
        // "I do not agree": nothing was started, nothing is kept.
        return Ok(declined(&q, None));
    }
    if let Some(answer) = resume_or_closed(&state, &q, &headers).await? {
        return Ok(answer);
    }
    let (codes, _) = questionnaires::invitation_counts(&state.store.db, q.id).await?;
    let page = ConsentPage {
        q: &q,
        t: q.language.texts(),
        preview: None,
        minutes: minutes(&state, &q).await?,
        code: respondent::field(&link, "code").trim().to_owned(),
        panel_id: panel_id_of(&link).unwrap_or_default(),
        needs_code: codes > 0,
        error: None,
        asset_version: asset_version(),
    };
    Ok(html(StatusCode::OK, &page))
}

/// The polite end for someone who does not agree.
fn declined(q: &Questionnaire, preview: Option<Preview>) -> Response {
    let t = q.language.texts();
    let page = ClosedPage {
        q,
        t,
        preview,
        reason: t.declined.to_owned(),
        asset_version: asset_version(),
    };
    html(StatusCode::OK, &page)
}

/// Consent given: a new response with the least-used video order.
#[utoipa::path(post, path = "/q/{slug}/start", tag = "pages", security(()), params(("slug" = String, Path)), responses((status = 303)))]
async fn start(
    State(state): State<AppState>,
    ClientIp(ip): ClientIp,
    Path(slug): Path<String>,
    headers: HeaderMap,
    Body(body): Body,
) -> HttpResult<Response> {
    let q = questionnaire(&state, &slug).await?;
    let answer: HttpResult<Response> = async {
        throttle(&state, ip, &q).await?;
        // The form may be empty (no code field at all), so it is read leniently.
        let fields = lenient(&body);
        let invite = CodeForm {
            code: respondent::field(&fields, "code").to_owned(),
        };
        let panel = panel_id_of(&fields);
        if let Some(answer) = resume_or_closed(&state, &q, &headers).await? {
            return Ok(answer);
        }
        let started =
            app::questionnaires::start_response(&state.store, &q, &invite.code, panel.as_deref())
                .await?;
        let (status, refusal) = match started {
            Started::Secret(secret) => {
                let mut response = redirect(&format!("/q/{slug}/step"), None);
                response
                    .headers_mut()
                    .append(SET_COOKIE, respondent_cookie(&state, &slug, secret)?);
                return Ok(response);
            }
            Started::NeedsCode => (StatusCode::FORBIDDEN, Ask::InvitationCode),
            Started::PanelDone => (StatusCode::CONFLICT, Ask::PanelDone),
        };
        let t = q.language.texts();
        let page = ConsentPage {
            q: &q,
            t,
            preview: None,
            minutes: minutes(&state, &q).await?,
            code: invite.code.clone(),
            panel_id: panel.unwrap_or_default(),
            needs_code: matches!(refusal, Ask::InvitationCode),
            error: Some(t.ask(&refusal)),
            asset_version: asset_version(),
        };
        Ok(html(status, &page))
    }
    .await;
    in_language(&q, answer)
}

/// The cookie that carries a respondent's secret, for this questionnaire's pages only.
fn respondent_cookie(state: &AppState, slug: &str, secret: String) -> HttpResult<HeaderValue> {
    let cookie = Cookie::build((cookie_name(slug), secret))
        .path(format!("/q/{slug}"))
        .http_only(true)
        .same_site(SameSite::Lax)
        .secure(state.config.secure_cookies)
        .max_age(time::Duration::days(30));
    HeaderValue::from_str(&cookie.to_string()).map_err(HttpError::internal)
}

enum View {
    Demographics,
    Video {
        label: String,
        seconds: u64,
    },
    Statements {
        label: String,
        /// (form field, text, the answer given before going back) in the order shown, the
        /// attention check among them.
        items: Vec<(String, String, Option<i64>)>,
        /// The last video's statements: their button submits the questionnaire.
        last: bool,
        /// A page after the first: the respondent may go back to the one before.
        back: bool,
    },
    Thanks,
}

/// A preview walks the respondent's pages as links, storing nothing: where each page's
/// buttons lead instead of the public flow's forms.
struct Preview {
    /// `/questionnaires/{id}/preview`.
    base: String,
    next: usize,
    back: usize,
    /// The video shown, from the experimenter's own video route.
    video: String,
}

#[derive(Template)]
#[template(path = "respond/step.html")]
struct StepPage<'a> {
    q: &'a Questionnaire,
    t: &'static Texts,
    preview: Option<Preview>,
    view: View,
    done: usize,
    total: usize,
    error: Option<String>,
    /// (stored value, the language's word) per gender option.
    genders: Vec<(&'static str, &'static str)>,
    scale: Vec<(i64, &'a str)>,
    /// The respondent's id at a recruitment panel, for the return link.
    panel_id: Option<String>,
    /// The stage the page was made for, sent back with its forms: a form from a page the
    /// respondent has since left (the browser's back button, a second tab) is refused
    /// rather than stored under another video.
    stage: String,
    asset_version: &'static str,
}

impl StepPage<'_> {
    /// Where the end sends the respondent back to, their panel id filled in.
    fn completion_link(&self) -> Option<String> {
        let url = self.q.completion_url.as_deref()?;
        Some(crate::survey::completion_link(
            url,
            self.panel_id.as_deref(),
        ))
    }

    /// Where a page's form goes: the public flow's `/q/{slug}/{step}`, or the preview's
    /// next page.
    fn action(&self, step: &str) -> String {
        match &self.preview {
            Some(p) => p.base.clone(),
            None => format!("/q/{}/{step}", self.q.slug),
        }
    }

    /// Whether `value` is the answer given before going back.
    fn checked(before: &Option<i64>, value: &i64) -> bool {
        *before == Some(*value)
    }

    /// Previews only follow links: nothing is sent to be stored.
    fn method(&self) -> &'static str {
        if self.preview.is_some() {
            "get"
        } else {
            "post"
        }
    }

    fn video_src(&self) -> String {
        match &self.preview {
            Some(p) => p.video.clone(),
            None => format!("/q/{}/video", self.q.slug),
        }
    }
}

/// The order a respondent sees things in: their videos, each video's statements.
struct Walk<'a> {
    video_order: &'a [usize],
    statement_orders: &'a [Vec<usize>],
    /// Where the attention item goes among the first video's statements: fixed per
    /// response, so a reload shows the same page.
    attention_seed: usize,
}

impl<'a> Walk<'a> {
    fn of(r: &'a Resp) -> Walk<'a> {
        Walk {
            video_order: &r.video_order.0,
            statement_orders: &r.statement_orders.0,
            attention_seed: r.id.0 as usize,
        }
    }
}

/// The page for `stage`; `given` the answers already stored for a page gone back to.
async fn view(
    state: &AppState,
    q: &Questionnaire,
    walk: &Walk<'_>,
    stage: Stage,
    given: &[(StatementId, i64)],
) -> HttpResult<View> {
    let condition = |k: usize| &q.conditions[walk.video_order[k]];
    Ok(match stage {
        Stage::Demographics => View::Demographics,
        Stage::Video(k) => {
            let v = videos::get(&state.store.db, condition(k).video_id).await?;
            View::Video {
                label: condition(k).label.clone(),
                seconds: v.duration_s.ceil() as u64,
            }
        }
        Stage::Statements(k) | Stage::Review { at: k, .. } => {
            let order = &walk.statement_orders[walk.video_order[k]];
            let mut items: Vec<(String, String, Option<i64>)> = order
                .iter()
                .map(|&i| {
                    let s = &q.statements[i];
                    let before = given.iter().find(|(id, _)| *id == s.id).map(|g| g.1);
                    (format!("s{}", s.id), s.text.clone(), before)
                })
                .collect();
            // Shown at a position that differs between respondents but not between reloads,
            // and only the first time: a page gone back to does not ask it again, so the
            // check can be neither retaken nor read off the page.
            if let Some(text) = attention_item(q, stage) {
                let at = walk.attention_seed % (items.len() + 1);
                items.insert(at, ("attention".to_owned(), text, None));
            }
            View::Statements {
                label: condition(k).label.clone(),
                items,
                last: k + 1 == q.conditions.len(),
                back: k > 0,
            }
        }
        Stage::Done => View::Thanks,
    })
}

fn step_page<'a>(
    q: &'a Questionnaire,
    stage: Stage,
    view: View,
    error: Option<String>,
    panel_id: Option<String>,
    preview: Option<Preview>,
) -> StepPage<'a> {
    let t = q.language.texts();
    let (done, total) = stage.progress(q.conditions.len());
    StepPage {
        q,
        t,
        preview,
        view,
        done,
        total,
        error,
        genders: GENDERS.into_iter().zip(t.genders).collect(),
        scale: (1..).zip(q.answer_labels()).collect(),
        panel_id,
        stage: stage.encode(),
        asset_version: asset_version(),
    }
}

/// The attention item's text where `stage` asks it: the first video's statements, the
/// first time.
fn attention_item(q: &Questionnaire, stage: Stage) -> Option<String> {
    q.attention_text
        .clone()
        .filter(|_| stage == Stage::Statements(0))
}

async fn render_step(
    state: &AppState,
    q: &Questionnaire,
    r: &Resp,
    error: Option<String>,
    status: StatusCode,
) -> HttpResult<Response> {
    let stage = r.stage();
    // A page gone back to shows what was answered on it.
    let given = match stage {
        Stage::Review { at, .. } => {
            let condition = q.conditions[r.video_order.0[at]].id;
            questionnaires::given_answers(&state.store.db, r.id, condition).await?
        }
        _ => Vec::new(),
    };
    let view = view(state, q, &Walk::of(r), stage, &given).await?;
    let page = step_page(q, stage, view, error, r.panel_id.clone(), None);
    Ok(html(status, &page))
}

#[utoipa::path(get, path = "/q/{slug}/step", tag = "pages", security(()), params(("slug" = String, Path)), responses((status = 200)))]
async fn step(
    State(state): State<AppState>,
    Path(slug): Path<String>,
    headers: HeaderMap,
) -> HttpResult<Response> {
    let q = questionnaire(&state, &slug).await?;
    match current(&state, &q, &headers).await? {
        Some(r) => render_step(&state, &q, &r, None, StatusCode::OK).await,
        None => Ok(redirect(&format!("/q/{slug}"), None)),
    }
}

/// Submissions per client (`limit::client`) are limited, so one client cannot flood the
/// study with responses; the limit is per minute and configurable, and counted in the
/// database so that every server of an installation counts the same submissions.
async fn throttle(
    state: &AppState,
    ip: Option<std::net::IpAddr>,
    q: &Questionnaire,
) -> HttpResult<()> {
    let max = state.config.survey_posts_per_minute;
    if max == 0 {
        return Ok(());
    }
    let key = secret_hash(&format!("survey:{}", super::limit::client(ip)));
    attempts::hit_all(&state.store.db, &[(&key, max)], SURVEY_WINDOW)
        .await?
        .map_err(|wait| {
            let seconds = wait.as_secs().max(1);
            HttpError::TooManyRequests(q.language.texts().ask(&Ask::Wait(seconds)))
        })
}

/// The window questionnaire submissions are counted in.
const SURVEY_WINDOW: std::time::Duration = std::time::Duration::from_secs(60);

/// The same step again with `message` (422): something the respondent can fix.
async fn ask_again(
    state: &AppState,
    q: &Questionnaire,
    r: &Resp,
    message: impl Into<String>,
) -> HttpResult<Response> {
    render_step(
        state,
        q,
        r,
        Some(message.into()),
        StatusCode::UNPROCESSABLE_ENTITY,
    )
    .await
}

/// A form's fields, read whatever its content type (a button's form may send nothing).
fn lenient(body: &[u8]) -> Vec<(String, String)> {
    form_urlencoded::parse(body).into_owned().collect()
}

/// Whether a form sent `stage` from a page other than the response's current one.
fn stale(form: &[(String, String)], r: &Resp) -> bool {
    form.iter()
        .find(|(k, _)| k == "stage")
        .is_some_and(|(_, v)| *v != r.stage().encode())
}

/// The respondent's refusals (out of turn, no cookie, too many submissions) as a page of
/// the questionnaire in its language, with their status, rather than the experimenters'
/// error page.
fn in_language(q: &Questionnaire, answer: HttpResult<Response>) -> HttpResult<Response> {
    match answer {
        Err(
            e @ (HttpError::Conflict(_) | HttpError::Forbidden(_) | HttpError::TooManyRequests(_)),
        ) => {
            let page = ClosedPage {
                q,
                t: q.language.texts(),
                preview: None,
                reason: e.to_string(),
                asset_version: asset_version(),
            };
            Ok(html(e.status(), &page))
        }
        other => other,
    }
}

/// A step submitted out of turn (a replay, a second tab, a tampered form).
fn out_of_turn(q: &Questionnaire) -> HttpError {
    HttpError::Conflict(q.language.texts().ask(&Ask::OutOfTurn))
}

#[utoipa::path(post, path = "/q/{slug}/demographics", tag = "pages", security(()), params(("slug" = String, Path)), responses((status = 303), (status = 422)))]
async fn demographics(
    State(state): State<AppState>,
    ClientIp(ip): ClientIp,
    Path(slug): Path<String>,
    headers: HeaderMap,
    Body(body): Body,
) -> HttpResult<Response> {
    let q = questionnaire(&state, &slug).await?;
    let answer: HttpResult<Response> = async {
        throttle(&state, ip, &q).await?;
        // Parsed only now: an unknown questionnaire or a throttled client costs no parse.
        let form = lenient(&body);
        let r = required(&state, &q, &headers).await?;
        if r.stage() != Stage::Demographics {
            return Err(out_of_turn(&q));
        }
        match respondent::demographics(&form, &q.questions) {
            Ok(given) => {
                advance(&state, &q, &r, Some(&given), &[], None).await?;
                Ok(redirect(&format!("/q/{slug}/step"), None))
            }
            Err(ask) => ask_again(&state, &q, &r, q.language.texts().ask(&ask)).await,
        }
    }
    .await;
    in_language(&q, answer)
}

async fn advance(
    state: &AppState,
    q: &Questionnaire,
    r: &Resp,
    demographics: Option<&Demographics>,
    answers: &[(ConditionId, StatementId, i64, u8)],
    attention_ok: Option<bool>,
) -> HttpResult<()> {
    let from = r.stage();
    move_to(
        state,
        q,
        r,
        from.next(q.conditions.len()),
        demographics,
        answers,
        attention_ok,
    )
    .await
}

/// Moves the response from where it is to `to`, refusing if another request moved it first.
async fn move_to(
    state: &AppState,
    q: &Questionnaire,
    r: &Resp,
    to: Stage,
    demographics: Option<&Demographics>,
    answers: &[(ConditionId, StatementId, i64, u8)],
    attention_ok: Option<bool>,
) -> HttpResult<()> {
    match questionnaires::advance(
        &state.store.db,
        r,
        r.stage(),
        to,
        demographics,
        answers,
        attention_ok,
    )
    .await
    {
        Err(StoreError::Stale(_)) => Err(out_of_turn(q)),
        // The invitation code was used up by another response meanwhile.
        Err(StoreError::Conflict(_)) => Err(HttpError::Conflict(
            q.language.texts().ask(&Ask::InvitationCode),
        )),
        other => Ok(other?),
    }
}

/// The video played to the end. The server checks that the time since the video was shown
/// is at least the video's length, so the statements cannot be reached by skipping.
#[utoipa::path(post, path = "/q/{slug}/watched", tag = "pages", security(()), params(("slug" = String, Path)), responses((status = 303), (status = 409)))]
async fn watched(
    State(state): State<AppState>,
    ClientIp(ip): ClientIp,
    Path(slug): Path<String>,
    headers: HeaderMap,
) -> HttpResult<Response> {
    let q = questionnaire(&state, &slug).await?;
    let answer: HttpResult<Response> = async {
        throttle(&state, ip, &q).await?;
        let r = required(&state, &q, &headers).await?;
        let Stage::Video(k) = r.stage() else {
            return Err(out_of_turn(&q));
        };
        let v = videos::get(&state.store.db, q.conditions[r.video_order.0[k]].video_id).await?;
        // A quarter second of slack for the player's and the network's timing.
        let elapsed_s = (state.store.db.clock_ms().await? - r.stage_since_ms) as f64 / 1000.0;
        if elapsed_s < v.duration_s - 0.25 {
            return render_step(
                &state,
                &q,
                &r,
                Some(q.language.texts().ask(&Ask::WholeVideo)),
                StatusCode::CONFLICT,
            )
            .await;
        }
        advance(&state, &q, &r, None, &[], None).await?;
        Ok(redirect(&format!("/q/{slug}/step"), None))
    }
    .await;
    in_language(&q, answer)
}

/// The statements of one video: every one answered 1–5, none unknown.
#[utoipa::path(post, path = "/q/{slug}/answers", tag = "pages", security(()), params(("slug" = String, Path)), responses((status = 303), (status = 409), (status = 422)))]
async fn answers(
    State(state): State<AppState>,
    ClientIp(ip): ClientIp,
    Path(slug): Path<String>,
    headers: HeaderMap,
    Body(body): Body,
) -> HttpResult<Response> {
    let q = questionnaire(&state, &slug).await?;
    let answer: HttpResult<Response> = async {
        throttle(&state, ip, &q).await?;
        // Parsed only now: an unknown questionnaire or a throttled client costs no parse.
        let form = lenient(&body);
        let r = required(&state, &q, &headers).await?;
        let Some(k) = r.stage().statements().filter(|_| !stale(&form, &r)) else {
            return Err(out_of_turn(&q));
        };
        let condition = &q.conditions[r.video_order.0[k]];
        let shown: Vec<StatementId> = r.statement_orders.0[r.video_order.0[k]]
            .iter()
            .map(|&i| q.statements[i].id)
            .collect();
        // The attention check sits among the first video's statements, the first time.
        let attention = q
            .attention_answer
            .filter(|_| attention_item(&q, r.stage()).is_some());
        let (rated, attention_ok) = match respondent::ratings(&form, &shown, attention) {
            Ok(rated) => rated,
            Err(AnswerError::Unknown) => return Err(HttpError::NotFound("statement")),
            Err(AnswerError::Invalid(e)) => return Err(e.into()),
            Err(AnswerError::Incomplete) => {
                let message = q.language.texts().ask(&Ask::EveryStatement);
                return ask_again(&state, &q, &r, message).await;
            }
        };
        let chosen: Vec<_> = rated
            .into_iter()
            .map(|(s, position, value)| (condition.id, s, position, value))
            .collect();
        advance(&state, &q, &r, None, &chosen, attention_ok).await?;
        Ok(redirect(&format!("/q/{slug}/step"), None))
    }
    .await;
    in_language(&q, answer)
}

/// The current video, for this respondent only, with Range support.
#[utoipa::path(get, path = "/q/{slug}/video", tag = "pages", security(()), params(("slug" = String, Path)), responses((status = 200), (status = 206)))]
async fn video(
    State(state): State<AppState>,
    Path(slug): Path<String>,
    request: Request,
) -> HttpResult<Response> {
    let q = questionnaire(&state, &slug).await?;
    let r = required(&state, &q, request.headers()).await?;
    let k = match r.stage() {
        Stage::Video(k) | Stage::Statements(k) | Stage::Review { at: k, .. } => k,
        _ => return Err(HttpError::NotFound("video")),
    };
    let v = videos::get(&state.store.db, q.conditions[r.video_order.0[k]].video_id).await?;
    super::videos::serve(&state, &v, request).await
}

/// Back to the previous video's statements, their answers shown and changeable; the pages
/// after it are answered again on the way forward, their videos not watched again.
#[utoipa::path(post, path = "/q/{slug}/back", tag = "pages", security(()), params(("slug" = String, Path)), responses((status = 303), (status = 409)))]
async fn back(
    State(state): State<AppState>,
    ClientIp(ip): ClientIp,
    Path(slug): Path<String>,
    headers: HeaderMap,
    Body(body): Body,
) -> HttpResult<Response> {
    let q = questionnaire(&state, &slug).await?;
    let answer: HttpResult<Response> = async {
        throttle(&state, ip, &q).await?;
        let r = required(&state, &q, &headers).await?;
        // A Back button's form has only the page's stage, if that.
        let form = lenient(&body);
        if stale(&form, &r) {
            return Err(out_of_turn(&q));
        }
        let to = r.stage().back().ok_or_else(|| out_of_turn(&q))?;
        move_to(&state, &q, &r, to, None, &[], None).await?;
        Ok(redirect(&format!("/q/{slug}/step"), None))
    }
    .await;
    in_language(&q, answer)
}

#[derive(Debug, Default, serde::Deserialize)]
struct PreviewQuery {
    /// The page: 0 the consent, then as the progress bar counts them.
    #[serde(default)]
    step: usize,
    declined: Option<String>,
}

/// The questionnaire as a respondent sees it, page by page, for its experimenters (drafts
/// too): videos in the first order, statements as listed, nothing stored.
#[utoipa::path(get, path = "/questionnaires/{questionnaire_id}/preview", tag = "pages", params(("questionnaire_id" = i64, Path), ("step" = Option<usize>, Query)), responses((status = 200)))]
async fn preview(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(at): Query<PreviewQuery>,
) -> HttpResult<Response> {
    let id = QuestionnaireId(access.target);
    let q = questionnaires::get(&state.store.db, id).await?;
    let videos = q.conditions.len();
    let video_order: Vec<usize> = (0..videos).collect();
    let shown: Vec<usize> = (0..q.statements.len()).collect();
    let statement_orders = vec![shown; videos];
    let walk = Walk {
        video_order: &video_order,
        statement_orders: &statement_orders,
        attention_seed: 0,
    };
    let stage = Stage::at_step(at.step, videos);
    let video = match stage {
        Some(Stage::Video(k)) => q.conditions[k].video_id,
        _ => q.conditions[0].video_id,
    };
    let preview = Some(Preview {
        base: format!("/questionnaires/{id}/preview"),
        next: at.step.saturating_add(1),
        back: at.step.saturating_sub(2),
        video: format!("/api/v1/videos/{video}/file"),
    });
    if at.declined.is_some() {
        return Ok(declined(&q, preview));
    }
    let Some(stage) = stage else {
        let page = ConsentPage {
            q: &q,
            t: q.language.texts(),
            preview,
            minutes: minutes(&state, &q).await?,
            code: String::new(),
            panel_id: String::new(),
            needs_code: false,
            error: None,
            asset_version: asset_version(),
        };
        return Ok(html(StatusCode::OK, &page));
    };
    let view = view(&state, &q, &walk, stage, &[]).await?;
    Ok(html(
        StatusCode::OK,
        &step_page(&q, stage, view, None, None, preview),
    ))
}
