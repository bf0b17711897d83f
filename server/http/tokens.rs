//! API tokens for scripts and robots: created in a signed-in browser (never with another
//! token), shown once, stored hashed, sent as `Authorization: Bearer`. A token is `full`
//! (what its owner may do) or `inference` (the models of the studies it names), and may
//! expire.

use askama::Template;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::Response;
use serde::{Deserialize, Serialize};
use utoipa_axum::{router::OpenApiRouter, routes};

use super::AppState;
use super::auth::{CurrentUser, Infer, SessionUser, StudyAccess};
use super::error::{HttpError, HttpResult};
use super::extract::{Json, ListForm, Path};
use super::render::{PageCtx, redirect};
use crate::account::Scope;
use crate::ids::{StudyId, TokenId};
use crate::store::studies::{self, Study};
use crate::store::tokens::{self, ApiToken};
use crate::store::users::User;
use crate::study::{Invalid, required_text};

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_api, create_api))
        .routes(routes!(delete_api))
        .routes(routes!(list_page, create_page))
        .routes(routes!(delete_page))
}

/// Tokens live at most ten years; a robot's lab outlives few of them.
const MAX_DAYS: u32 = 3650;

#[derive(Deserialize, utoipa::ToSchema)]
struct NewToken {
    /// What the token is for, e.g. "Nao robot in lab 2".
    name: String,
    /// `full` (the default): what you may do, except making tokens; `inference`: download,
    /// predict with and stream the models of `studies`, nothing else.
    #[serde(default)]
    scope: Scope,
    /// The studies an inference token is for (at least one); none for a full token.
    #[serde(default)]
    studies: Vec<StudyId>,
    /// Days until the token stops working (1 to 3650); without it, until it is revoked.
    #[serde(default)]
    expires_in_days: Option<u32>,
}

#[derive(Serialize, utoipa::ToSchema)]
struct CreatedToken {
    token: ApiToken,
    /// The token itself. It is not stored and cannot be shown again.
    secret: String,
}

/// Checks what a token is asked for and creates it.
async fn create(state: &AppState, user: &User, new: &NewToken) -> HttpResult<(ApiToken, String)> {
    let name = required_text("name", &new.name, 100)?;
    match (new.scope, new.studies.is_empty()) {
        (Scope::Inference, true) => {
            return Err(
                Invalid::new("studies", "name the studies whose models the robot may use").into(),
            );
        }
        (Scope::Full, false) => {
            return Err(Invalid::new(
                "studies",
                "a full token reaches every study you do; name studies only for an inference token",
            )
            .into());
        }
        _ => {}
    }
    // A study the user cannot use the models of is "not found", as everywhere.
    for study in &new.studies {
        StudyAccess::<Infer>::check(state, user.clone(), *study, study.0, "study").await?;
    }
    let expires_at = match new.expires_in_days {
        None => None,
        Some(days @ 1..=MAX_DAYS) => Some(crate::store::now() + i64::from(days) * 86_400),
        Some(_) => {
            return Err(Invalid::new(
                "expires_in_days",
                format!(
                    "must be 1 to {MAX_DAYS} days, or left out for a token that lasts until revoked"
                ),
            )
            .into());
        }
    };
    let new = tokens::NewToken {
        name: &name,
        scope: new.scope,
        studies: &new.studies,
        expires_at,
    };
    Ok(tokens::create_scoped(&state.store.db, user.id, &new).await?)
}

#[utoipa::path(get, path = "/api/v1/tokens", tag = "tokens", responses((status = 200, body = [ApiToken])))]
async fn list_api(
    State(state): State<AppState>,
    CurrentUser(user): CurrentUser,
) -> HttpResult<Json<Vec<ApiToken>>> {
    Ok(Json(tokens::list(&state.store.db, user.id).await?))
}

/// Makes a token. Only from a signed-in browser session: a token cannot make another.
#[utoipa::path(post, path = "/api/v1/tokens", tag = "tokens", request_body = NewToken,
    responses((status = 201, body = CreatedToken), (status = 403), (status = 404), (status = 422)))]
async fn create_api(
    State(state): State<AppState>,
    SessionUser(user): SessionUser,
    Json(new): Json<NewToken>,
) -> HttpResult<(StatusCode, Json<CreatedToken>)> {
    let (token, secret) = create(&state, &user, &new).await?;
    Ok((StatusCode::CREATED, Json(CreatedToken { token, secret })))
}

/// Revokes one of the caller's own tokens; streams it opened end.
#[utoipa::path(delete, path = "/api/v1/tokens/{token_id}", tag = "tokens",
    params(("token_id" = i64, Path)), responses((status = 204), (status = 404)))]
async fn delete_api(
    State(state): State<AppState>,
    CurrentUser(user): CurrentUser,
    Path(id): Path<i64>,
) -> HttpResult<StatusCode> {
    tokens::delete(&state.store.db, user.id, TokenId(id)).await?;
    state.revoked();
    Ok(StatusCode::NO_CONTENT)
}

/// A token as the page lists it.
struct TokenRow {
    token: ApiToken,
    /// The names of an inference token's studies.
    studies: String,
    /// When it stops working, in words.
    expires: String,
}

impl TokenRow {
    fn created(&self) -> String {
        super::render::utc_minute(self.token.created_at)
    }

    /// When a request last came with it, or "never".
    fn used(&self) -> String {
        self.token
            .last_used_at
            .map_or_else(|| "never".into(), super::render::utc_minute)
    }
}

/// "never", the day it expires (UTC), or "expired on" that day.
fn expiry(at: Option<i64>) -> String {
    let Some(at) = at else {
        return "never".into();
    };
    let day = time::OffsetDateTime::from_unix_timestamp(at)
        .map(|t| t.date().to_string())
        .unwrap_or_default();
    if at <= crate::store::now() {
        format!("expired on {day}")
    } else {
        day
    }
}

#[derive(Template)]
#[template(path = "tokens.html")]
struct TokensPage {
    ctx: PageCtx,
    tokens: Vec<TokenRow>,
    /// The studies an inference token may be made for.
    studies: Vec<Study>,
    created: Option<String>,
    error: Option<Invalid>,
}

impl TokensPage {
    async fn new(state: &AppState, user: &User, ctx: &PageCtx) -> HttpResult<TokensPage> {
        let studies: Vec<Study> = studies::list_for(&state.store.db, user)
            .await?
            .into_iter()
            .filter(|_| user.role.runs_studies())
            .collect();
        let name_of = |id: &StudyId| {
            studies
                .iter()
                .find(|s| s.id == *id)
                .map_or_else(|| format!("study {id}"), |s| s.name.clone())
        };
        let tokens = tokens::list(&state.store.db, user.id)
            .await?
            .into_iter()
            .map(|token| TokenRow {
                studies: token
                    .studies
                    .iter()
                    .map(name_of)
                    .collect::<Vec<_>>()
                    .join(", "),
                expires: expiry(token.expires_at),
                token,
            })
            .collect();
        Ok(TokensPage {
            ctx: ctx.clone(),
            tokens,
            studies,
            created: None,
            error: None,
        })
    }
}

#[utoipa::path(get, path = "/tokens", tag = "pages", responses((status = 200)))]
async fn list_page(
    State(state): State<AppState>,
    CurrentUser(user): CurrentUser,
    ctx: PageCtx,
) -> HttpResult<Response> {
    Ok(ctx.ok(&TokensPage::new(&state, &user, &ctx).await?))
}

#[derive(Deserialize)]
struct TokenForm {
    #[serde(default)]
    name: String,
    #[serde(default)]
    scope: String,
    #[serde(default, rename = "study")]
    studies: Vec<i64>,
    /// Days, or empty for a token that lasts until revoked.
    #[serde(default)]
    expires_in_days: String,
}

impl TokenForm {
    fn parse(self) -> Result<NewToken, Invalid> {
        let scope = match self.scope.as_str() {
            "" => Scope::Full,
            s => s.parse()?,
        };
        let expires_in_days = match self.expires_in_days.trim() {
            "" => None,
            d => Some(d.parse().map_err(|_| {
                Invalid::new("expires_in_days", "must be a number of days, or empty")
            })?),
        };
        Ok(NewToken {
            name: self.name,
            scope,
            studies: self.studies.into_iter().map(StudyId).collect(),
            expires_in_days,
        })
    }
}

/// Creates a token and shows it on the answer page, the only time it is visible.
#[utoipa::path(post, path = "/tokens", tag = "pages", responses((status = 201), (status = 422)))]
async fn create_page(
    State(state): State<AppState>,
    SessionUser(user): SessionUser,
    ctx: PageCtx,
    ListForm(form): ListForm<TokenForm>,
) -> HttpResult<Response> {
    let made = match form.parse() {
        Ok(new) => create(&state, &user, &new).await,
        Err(invalid) => Err(invalid.into()),
    };
    let (status, created, error) = match made {
        Ok((_, secret)) => (StatusCode::CREATED, Some(secret), None),
        Err(HttpError::Invalid(invalid)) => (StatusCode::UNPROCESSABLE_ENTITY, None, Some(invalid)),
        Err(other) => return Err(other),
    };
    let page = TokensPage {
        created,
        error,
        ..TokensPage::new(&state, &user, &ctx).await?
    };
    Ok(ctx.render(status, &page))
}

#[utoipa::path(post, path = "/tokens/{token_id}/delete", tag = "pages", params(("token_id" = i64, Path)), responses((status = 303)))]
async fn delete_page(
    State(state): State<AppState>,
    CurrentUser(user): CurrentUser,
    Path(id): Path<i64>,
) -> HttpResult<Response> {
    tokens::delete(&state.store.db, user.id, TokenId(id)).await?;
    state.revoked();
    Ok(redirect(
        "/tokens",
        Some(
            "Token revoked. Scripts and robots using it can no longer sign in, and their open streams end.",
        ),
    ))
}
