//! API tokens for scripts and robots: created on a page, shown once, stored hashed, sent as
//! `Authorization: Bearer`.

use askama::Template;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::response::Response;
use serde::{Deserialize, Serialize};
use utoipa_axum::{router::OpenApiRouter, routes};

use super::AppState;
use super::auth::CurrentUser;
use super::error::HttpResult;
use super::extract::{Form, Json};
use super::render::{PageCtx, redirect};
use crate::ids::TokenId;
use crate::store::tokens::{self, ApiToken};
use crate::study::{Invalid, required_text};

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_api, create_api))
        .routes(routes!(delete_api))
        .routes(routes!(list_page, create_page))
        .routes(routes!(delete_page))
}

#[derive(Deserialize, utoipa::ToSchema)]
struct NewToken {
    /// What the token is for, e.g. "Nao robot in lab 2".
    name: String,
}

#[derive(Serialize, utoipa::ToSchema)]
struct CreatedToken {
    token: ApiToken,
    /// The token itself. It is not stored and cannot be shown again.
    secret: String,
}

#[utoipa::path(get, path = "/api/v1/tokens", tag = "tokens", responses((status = 200, body = [ApiToken])))]
async fn list_api(
    State(state): State<AppState>,
    CurrentUser(user): CurrentUser,
) -> HttpResult<Json<Vec<ApiToken>>> {
    Ok(Json(tokens::list(&state.store.db, user.id).await?))
}

#[utoipa::path(post, path = "/api/v1/tokens", tag = "tokens", request_body = NewToken, responses((status = 201, body = CreatedToken)))]
async fn create_api(
    State(state): State<AppState>,
    CurrentUser(user): CurrentUser,
    Json(new): Json<NewToken>,
) -> HttpResult<(StatusCode, Json<CreatedToken>)> {
    let name = required_text("name", &new.name, 100)?;
    let (token, secret) = tokens::create(&state.store.db, user.id, &name).await?;
    Ok((StatusCode::CREATED, Json(CreatedToken { token, secret })))
}

/// Revokes one of the caller's own tokens.
#[utoipa::path(delete, path = "/api/v1/tokens/{token_id}", tag = "tokens",
    params(("token_id" = i64, Path)), responses((status = 204), (status = 404)))]
async fn delete_api(
    State(state): State<AppState>,
    CurrentUser(user): CurrentUser,
    Path(id): Path<i64>,
) -> HttpResult<StatusCode> {
    tokens::delete(&state.store.db, user.id, TokenId(id)).await?;
    Ok(StatusCode::NO_CONTENT)
}

#[derive(Template)]
#[template(path = "tokens.html")]
struct TokensPage {
    ctx: PageCtx,
    tokens: Vec<ApiToken>,
    created: Option<String>,
    error: Option<Invalid>,
}

#[utoipa::path(get, path = "/tokens", tag = "pages", responses((status = 200)))]
async fn list_page(
    State(state): State<AppState>,
    CurrentUser(user): CurrentUser,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let tokens = tokens::list(&state.store.db, user.id).await?;
    Ok(ctx.ok(&TokensPage {
        ctx: ctx.clone(),
        tokens,
        created: None,
        error: None,
    }))
}

#[derive(Deserialize)]
struct TokenForm {
    #[serde(default)]
    name: String,
}

/// Creates a token and shows it on the answer page, the only time it is visible.
#[utoipa::path(post, path = "/tokens", tag = "pages", responses((status = 201), (status = 422)))]
async fn create_page(
    State(state): State<AppState>,
    CurrentUser(user): CurrentUser,
    ctx: PageCtx,
    Form(form): Form<TokenForm>,
) -> HttpResult<Response> {
    let (status, created, error) = match required_text("name", &form.name, 100) {
        Ok(name) => (
            StatusCode::CREATED,
            Some(tokens::create(&state.store.db, user.id, &name).await?.1),
            None,
        ),
        Err(invalid) => (StatusCode::UNPROCESSABLE_ENTITY, None, Some(invalid)),
    };
    let tokens = tokens::list(&state.store.db, user.id).await?;
    Ok(ctx.render(
        status,
        &TokensPage {
            ctx: ctx.clone(),
            tokens,
            created,
            error,
        },
    ))
}

#[utoipa::path(post, path = "/tokens/{token_id}/delete", tag = "pages", params(("token_id" = i64, Path)), responses((status = 303)))]
async fn delete_page(
    State(state): State<AppState>,
    CurrentUser(user): CurrentUser,
    Path(id): Path<i64>,
) -> HttpResult<Response> {
    tokens::delete(&state.store.db, user.id, TokenId(id)).await?;
    Ok(redirect(
        "/tokens",
        Some("Token revoked. Scripts using it can no longer sign in."),
    ))
}
