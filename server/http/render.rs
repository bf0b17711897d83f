//! Server-rendered pages: the context every page shows (who is logged in, the CSRF token,
//! a flash message), HTML rendering of errors, and the embedded static files.

use std::sync::OnceLock;

use askama::Template;
use axum::extract::{FromRequestParts, Request};
use axum::http::header::{CACHE_CONTROL, CONTENT_TYPE, LOCATION, SET_COOKIE};
use axum::http::request::Parts;
use axum::http::{HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Response};
use axum_extra::extract::cookie::{Cookie, SameSite};
use serde::Deserialize;
use sha2::{Digest, Sha256};

use super::auth::Identity;
use super::error::{ErrorDetail, HttpError};
use super::extract::{Path, Query};
use crate::account::Role;
use crate::store::users::User;

const FLASH_COOKIE: &str = "gazelab_flash";

/// What the base layout needs on every page.
#[derive(Debug, Clone)]
pub struct PageCtx {
    pub user: Option<User>,
    pub csrf: String,
    pub flash: Option<String>,
}

impl PageCtx {
    fn from_parts(parts: &Parts) -> PageCtx {
        let identity = parts.extensions.get::<Identity>();
        let flash = parts
            .headers
            .get_all(axum::http::header::COOKIE)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| Cookie::split_parse_encoded(v.to_owned()))
            .filter_map(Result::ok)
            .find(|c| c.name() == FLASH_COOKIE)
            .map(|c| c.value().to_owned())
            .filter(|v| !v.is_empty());
        PageCtx {
            user: identity.map(|i| i.user.clone()),
            csrf: identity.and_then(|i| i.csrf.clone()).unwrap_or_default(),
            flash,
        }
    }

    pub fn is_admin(&self) -> bool {
        self.user.as_ref().is_some_and(|u| u.role == Role::Admin)
    }

    pub fn runs_studies(&self) -> bool {
        self.user.as_ref().is_some_and(|u| u.role.runs_studies())
    }

    /// The cache-busting suffix for static file URLs.
    pub fn asset_version(&self) -> &'static str {
        asset_version()
    }

    /// Renders a page with `status`, clearing a flash message it has shown.
    pub fn render(&self, status: StatusCode, page: &impl Template) -> Response {
        match page.render() {
            Ok(html) => {
                let mut response = (status, Html(html)).into_response();
                if self.flash.is_some() {
                    let gone = Cookie::build((FLASH_COOKIE, ""))
                        .path("/")
                        .max_age(time::Duration::ZERO);
                    if let Ok(v) = HeaderValue::from_str(&gone.to_string()) {
                        response.headers_mut().append(SET_COOKIE, v);
                    }
                }
                response
            }
            Err(err) => HttpError::internal(err).into_response(),
        }
    }

    pub fn ok(&self, page: &impl Template) -> Response {
        self.render(StatusCode::OK, page)
    }

    /// A form page: 422 when it is shown again because of `error`.
    pub fn form<E>(&self, error: &Option<E>, page: &impl Template) -> Response {
        let status = if error.is_some() {
            StatusCode::UNPROCESSABLE_ENTITY
        } else {
            StatusCode::OK
        };
        self.render(status, page)
    }
}

impl<S: Send + Sync> FromRequestParts<S> for PageCtx {
    type Rejection = std::convert::Infallible;
    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        Ok(PageCtx::from_parts(parts))
    }
}

/// `303 See Other` to `to`, carrying a message for the next page.
pub fn redirect(to: &str, flash: Option<&str>) -> Response {
    let mut response = (StatusCode::SEE_OTHER, [(LOCATION, to.to_owned())]).into_response();
    if let Some(message) = flash {
        let cookie = Cookie::build((FLASH_COOKIE, message.to_owned()))
            .path("/")
            .http_only(true)
            .same_site(SameSite::Lax)
            .max_age(time::Duration::minutes(1));
        if let Ok(v) = HeaderValue::from_str(&cookie.build().encoded().to_string()) {
            response.headers_mut().append(SET_COOKIE, v);
        }
    }
    response
}

#[derive(Template)]
#[template(path = "error.html")]
struct ErrorPage {
    ctx: PageCtx,
    status: u16,
    detail: ErrorDetail,
}

/// Pages answer errors in HTML: "log in first" becomes a redirect to the login form, the
/// rest an error page in the layout. API paths keep their JSON.
pub async fn pages(request: Request, next: Next) -> Response {
    let path = request.uri().path().to_owned();
    if path.starts_with("/api/") || path == "/healthz" {
        return next.run(request).await;
    }
    let back_to = request
        .uri()
        .path_and_query()
        .map_or_else(|| path.clone(), |pq| pq.as_str().to_owned());
    let (parts, body) = request.into_parts();
    let ctx = PageCtx::from_parts(&parts);
    let response = next.run(Request::from_parts(parts, body)).await;
    let Some(detail) = response.extensions().get::<ErrorDetail>().cloned() else {
        return response;
    };
    if response.status() == StatusCode::UNAUTHORIZED {
        let next: String = form_urlencoded::byte_serialize(back_to.as_bytes()).collect();
        return redirect(&format!("/login?next={next}"), None);
    }
    let status = response.status();
    ctx.render(
        status,
        &ErrorPage {
            ctx: ctx.clone(),
            status: status.as_u16(),
            detail,
        },
    )
}

/// Static files are compiled into the binary, so a copied executable is the whole server.
const ASSETS: &[(&str, &str, &[u8])] = &[
    (
        "app.css",
        "text/css; charset=utf-8",
        include_bytes!("../../web/static/css/app.css"),
    ),
    (
        "upload.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../../web/static/js/upload.js"),
    ),
    (
        "respond.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../../web/static/js/respond.js"),
    ),
    (
        "jobs.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../../web/static/js/jobs.js"),
    ),
    (
        "annotate.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../../web/static/js/annotate.js"),
    ),
    (
        "agreement.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../../web/static/js/agreement.js"),
    ),
    (
        "timeline.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../../web/static/js/timeline.js"),
    ),
    (
        "replay.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../../web/static/js/replay.js"),
    ),
    (
        "stage.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../../web/static/js/stage.js"),
    ),
    (
        "recordings.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../../web/static/js/recordings.js"),
    ),
    (
        "confirm.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../../web/static/js/confirm.js"),
    ),
    (
        "favicon.svg",
        "image/svg+xml",
        include_bytes!("../../web/static/favicon.svg"),
    ),
];

pub fn asset_version() -> &'static str {
    static VERSION: OnceLock<String> = OnceLock::new();
    VERSION.get_or_init(|| {
        let mut h = Sha256::new();
        for (_, _, bytes) in ASSETS {
            h.update(bytes);
        }
        format!("{:x}", h.finalize())[..12].to_owned()
    })
}

#[derive(Deserialize)]
pub struct AssetQuery {
    v: Option<String>,
}

/// `GET /static/{name}`: long-cached when the URL carries the current version.
pub async fn asset(Path(name): Path<String>, Query(q): Query<AssetQuery>) -> Response {
    let Some((_, content_type, bytes)) = ASSETS.iter().find(|(n, _, _)| *n == name) else {
        return HttpError::NotFound("file").into_response();
    };
    let cache = if q.v.as_deref() == Some(asset_version()) {
        "public, max-age=31536000, immutable"
    } else {
        "no-cache"
    };
    (
        [(CONTENT_TYPE, *content_type), (CACHE_CONTROL, cache)],
        *bytes,
    )
        .into_response()
}

/// A moment (Unix seconds) as people read it: `2026-12-16 14:05 UTC`.
pub fn utc_minute(t: i64) -> String {
    let format = time::macros::format_description!("[year]-[month]-[day] [hour]:[minute] UTC");
    time::OffsetDateTime::from_unix_timestamp(t)
        .ok()
        .and_then(|t| t.format(&format).ok())
        .unwrap_or_default()
}

/// A size as people read it: "512 bytes", "4.0 GiB".
pub fn human_bytes(n: u64) -> String {
    const UNITS: [&str; 5] = ["bytes", "KiB", "MiB", "GiB", "TiB"];
    let mut value = n as f64;
    let mut unit = 0;
    while value >= 1024.0 && unit < UNITS.len() - 1 {
        value /= 1024.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{n} bytes")
    } else {
        format!("{value:.1} {}", UNITS[unit])
    }
}

#[cfg(test)]
mod size_tests {
    use super::human_bytes;

    #[test]
    fn sizes_read_like_a_file_manager() {
        assert_eq!(human_bytes(512), "512 bytes");
        assert_eq!(human_bytes(4 << 30), "4.0 GiB");
    }
}
