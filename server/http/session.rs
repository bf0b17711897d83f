//! Logging in and out of the browser pages.

use std::sync::OnceLock;

use askama::Template;
use axum::extract::State;
use axum::http::header::SET_COOKIE;
use axum::http::{HeaderValue, StatusCode};
use axum::response::Response;
use axum_extra::extract::cookie::{Cookie, SameSite};
use serde::Deserialize;
use utoipa_axum::{router::OpenApiRouter, routes};

use super::AppState;
use super::auth::{ClientIp, SESSION_COOKIE, session_cookie};
use super::error::{HttpError, HttpResult};
use super::extract::{Form, Query};
use super::render::{PageCtx, redirect};
use crate::account::{Password, normalise_email};
use crate::ids::UserId;
use crate::store::users::User;
use crate::store::{sessions, users};

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(login_page, login))
        .routes(routes!(logout))
        .layer(axum::extract::DefaultBodyLimit::max(
            super::extract::FORM_BYTES,
        ))
}

#[derive(Template)]
#[template(path = "login.html")]
struct LoginPage {
    ctx: PageCtx,
    email: String,
    next: String,
    error: Option<String>,
}

#[derive(Deserialize)]
struct NextQuery {
    next: Option<String>,
}

/// Only a path on this site: never an open redirect to another host.
fn safe_next(next: Option<&str>) -> String {
    match next {
        Some(n) if is_local_path(n) => n.to_owned(),
        _ => "/".to_owned(),
    }
}

/// A path on this site, as a browser would read it. Browsers drop tabs and line breaks
/// anywhere in a URL, trim spaces and control characters around it and read `\` as `/`, so
/// `/\t/evil.example` would lead to another site: such characters are refused outright
/// (the service's own links never contain them raw), then the path must start with one `/`.
fn is_local_path(next: &str) -> bool {
    let plain = !next
        .chars()
        .any(|c| c.is_control() || c.is_whitespace() || c == '\\');
    plain && next.starts_with('/') && !next.starts_with("//")
}

#[utoipa::path(get, path = "/login", tag = "pages", security(()), responses((status = 200, description = "login form")))]
async fn login_page(ctx: PageCtx, Query(q): Query<NextQuery>) -> Response {
    let next = safe_next(q.next.as_deref());
    if ctx.user.is_some() {
        return redirect(&next, None);
    }
    ctx.ok(&LoginPage {
        ctx: ctx.clone(),
        email: String::new(),
        next,
        error: None,
    })
}

#[derive(Deserialize)]
struct LoginForm {
    #[serde(default)]
    email: String,
    #[serde(default)]
    password: String,
    next: Option<String>,
}

#[utoipa::path(post, path = "/login", tag = "pages", security(()),
    responses((status = 303, description = "logged in"), (status = 401, description = "wrong e-mail or password"), (status = 429, description = "too many failed attempts")))]
async fn login(
    State(state): State<AppState>,
    ClientIp(ip): ClientIp,
    ctx: PageCtx,
    Form(form): Form<LoginForm>,
) -> HttpResult<Response> {
    let next = safe_next(form.next.as_deref());
    let email = normalise_email(&form.email).unwrap_or_else(|_| form.email.trim().to_lowercase());
    let again = |status: StatusCode, error: String| {
        ctx.render(
            status,
            &LoginPage {
                ctx: ctx.clone(),
                email: email.clone(),
                next: next.clone(),
                error: Some(error),
            },
        )
    };
    let user = match authenticate(&state, &email, ip, form.password).await? {
        Ok(user) => user,
        Err((status, why)) => return Ok(again(status, why)),
    };
    let mut response = redirect(&next, None);
    response
        .headers_mut()
        .append(SET_COOKIE, new_session_cookie(&state, user.id).await?);
    Ok(response)
}

/// Whether a login may go on and its password is right: the user, or the status and words
/// of the refusal. Every attempt counts against the address and the account first.
async fn authenticate(
    state: &AppState,
    email: &str,
    ip: Option<std::net::IpAddr>,
    password: String,
) -> HttpResult<Result<User, (StatusCode, String)>> {
    if let Err(wait) = state.logins.reserve(&state.store.db, email, ip).await? {
        let minutes = wait.as_secs().div_ceil(60).max(1);
        return Ok(Err((
            StatusCode::TOO_MANY_REQUESTS,
            format!("Too many failed logins. Try again in {minutes} minute(s)."),
        )));
    }
    let found = users::credentials(&state.store.db, email).await?;
    let password = Password::new(password);
    let (user, hash) = match found {
        Some((user, hash)) => (Some(user), hash),
        // Verify against a dummy hash so an unknown address takes as long as a known one.
        None => (None, dummy_hash().to_owned()),
    };
    let Some(_turn) = state.logins.verifier(&state.store.db, email, ip).await? else {
        return Ok(Err((
            StatusCode::TOO_MANY_REQUESTS,
            "The server is busy checking other logins. Try again in a moment.".into(),
        )));
    };
    let verified = tokio::task::spawn_blocking(move || password.verify(&hash))
        .await
        .map_err(HttpError::internal)?;
    let Some(user) = user.filter(|_| verified) else {
        return Ok(Err((
            StatusCode::UNAUTHORIZED,
            "Wrong e-mail address or password.".into(),
        )));
    };
    state.logins.succeeded(&state.store.db, email, ip).await?;
    // Said only to someone who knows the password.
    if users::is_disabled(&state.store.db, user.id).await? {
        return Ok(Err((
            StatusCode::FORBIDDEN,
            "This account is disabled. Ask an admin of this installation to enable it.".into(),
        )));
    }
    Ok(Ok(user))
}

/// A new login session for the user, as its cookie.
async fn new_session_cookie(state: &AppState, user: UserId) -> HttpResult<HeaderValue> {
    let ttl_s = state.config.session_hours * 3600;
    let life = sessions::Lifetime {
        ttl_s,
        idle_s: state.config.session_idle_minutes * 60,
    };
    let session = sessions::create(&state.store.db, user, life).await?;
    let cookie = Cookie::build((SESSION_COOKIE, session.cookie_value))
        .path("/")
        .http_only(true)
        .same_site(SameSite::Lax)
        .secure(state.config.secure_cookies)
        .max_age(time::Duration::seconds(ttl_s));
    HeaderValue::from_str(&cookie.to_string()).map_err(HttpError::internal)
}

fn dummy_hash() -> &'static str {
    static HASH: OnceLock<String> = OnceLock::new();
    HASH.get_or_init(|| Password::new("no such account, no such password").hash())
}

#[utoipa::path(post, path = "/logout", tag = "pages", responses((status = 303, description = "logged out")))]
async fn logout(
    State(state): State<AppState>,
    headers: axum::http::HeaderMap,
) -> HttpResult<Response> {
    if let Some(value) = session_cookie(&headers) {
        sessions::delete(&state.store.db, &value).await?;
        state.revoked();
    }
    let gone = Cookie::build((SESSION_COOKIE, ""))
        .path("/")
        .max_age(time::Duration::ZERO);
    let mut response = redirect("/login", Some("You are logged out."));
    response.headers_mut().append(
        SET_COOKIE,
        HeaderValue::from_str(&gone.to_string()).map_err(HttpError::internal)?,
    );
    Ok(response)
}
