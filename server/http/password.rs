//! Changing one's own password: an account made by an admin starts with a password handed
//! over once, which its holder replaces here.

use askama::Template;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::Response;
use serde::Deserialize;
use utoipa_axum::{router::OpenApiRouter, routes};

use super::AppState;
use super::auth::{ClientIp, SessionUser};
use super::error::{HttpError, HttpResult};
use super::extract::Form;
use super::render::{PageCtx, redirect};
use crate::account::Password;
use crate::admin;
use crate::study::Invalid;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(page, change))
}

#[derive(Template)]
#[template(path = "password.html")]
struct PasswordPage {
    ctx: PageCtx,
    error: Option<Invalid>,
}

/// The form: the current password and the new one, twice.
#[utoipa::path(get, path = "/password", tag = "pages", responses((status = 200)))]
async fn page(SessionUser(_): SessionUser, ctx: PageCtx) -> HttpResult<Response> {
    Ok(ctx.ok(&PasswordPage {
        ctx: ctx.clone(),
        error: None,
    }))
}

#[derive(Deserialize)]
struct PasswordForm {
    current: String,
    new: String,
    repeat: String,
}

/// Sets the new password and ends every session of the account: the holder logs in again
/// with the new one. Wrong current passwords count against the account as failed logins do.
#[utoipa::path(post, path = "/password", tag = "pages",
    responses((status = 303), (status = 422), (status = 429)))]
async fn change(
    State(state): State<AppState>,
    SessionUser(user): SessionUser,
    ClientIp(ip): ClientIp,
    ctx: PageCtx,
    Form(form): Form<PasswordForm>,
) -> HttpResult<Response> {
    if let Err(wait) = state
        .logins
        .reserve(&state.store.db, &user.email, ip)
        .await?
    {
        let minutes = wait.as_secs().div_ceil(60).max(1);
        return Err(HttpError::TooManyRequests(format!(
            "too many wrong passwords; try again in {minutes} minute(s)"
        )));
    }
    let changed = if form.new != form.repeat {
        Err(Invalid::new("repeat", "is not the same as the new password").into())
    } else {
        admin::change_password(
            &state.store,
            &user,
            Password::new(form.current),
            Password::new(form.new),
        )
        .await
        .map_err(HttpError::from)
    };
    match changed {
        Ok(()) => {
            state
                .logins
                .succeeded(&state.store.db, &user.email, ip)
                .await?;
            state.revoked();
            Ok(redirect(
                "/login",
                Some("Password changed: log in with the new one."),
            ))
        }
        Err(HttpError::Invalid(error)) => Ok(ctx.render(
            StatusCode::UNPROCESSABLE_ENTITY,
            &PasswordPage {
                ctx: ctx.clone(),
                error: Some(error),
            },
        )),
        Err(e) => Err(e),
    }
}
