//! Our wrappers around axum's extractors, so a malformed body, path or query is answered in
//! our error format with serde's explanation of what is wrong. axum's own `Path` and `Query`
//! are disallowed elsewhere (`clippy.toml`): their rejections are plain text.

use axum::extract::FromRequest;
use axum::extract::rejection::{FormRejection, JsonRejection, PathRejection, QueryRejection};

use super::error::HttpError;

#[derive(Debug, Clone, Copy, Default, FromRequest)]
#[from_request(via(axum::Json), rejection(HttpError))]
pub struct Json<T>(pub T);

#[derive(Debug, Clone, Copy, Default, FromRequest)]
#[from_request(via(axum::Form), rejection(HttpError))]
pub struct Form<T>(pub T);

/// A form whose fields may repeat (`study=1&study=2` into a `Vec`), which axum's `Form`
/// cannot read.
#[derive(Debug, Clone, Copy, Default, FromRequest)]
#[from_request(via(axum_extra::extract::Form), rejection(HttpError))]
pub struct ListForm<T>(pub T);

/// A request's body as bytes, for forms read only after the request is known to be wanted
/// (a public questionnaire's, found and throttled first); beyond the route's body limit, a
/// 413 in our format.
#[derive(Debug, Clone, Default)]
pub struct Body(pub axum::body::Bytes);

impl<S: Send + Sync> FromRequest<S> for Body {
    type Rejection = HttpError;

    async fn from_request(request: axum::extract::Request, state: &S) -> Result<Self, HttpError> {
        Ok(Body(axum::body::Bytes::from_request(request, state).await?))
    }
}

pub use parts::{Path, Query};

/// The one place axum's `Path` and `Query` are named: the wrappers are built on them.
#[allow(clippy::disallowed_types)]
mod parts {
    use axum::extract::FromRequestParts;

    use super::HttpError;

    #[derive(Debug, Clone, Copy, Default, FromRequestParts)]
    #[from_request(via(axum::extract::Path), rejection(HttpError))]
    pub struct Path<T>(pub T);

    #[derive(Debug, Clone, Copy, Default, FromRequestParts)]
    #[from_request(via(axum::extract::Query), rejection(HttpError))]
    pub struct Query<T>(pub T);
}

impl From<PathRejection> for HttpError {
    fn from(rejection: PathRejection) -> Self {
        HttpError::BadRequest(rejection.body_text())
    }
}

impl From<QueryRejection> for HttpError {
    fn from(rejection: QueryRejection) -> Self {
        HttpError::BadRequest(rejection.body_text())
    }
}

impl From<axum_extra::extract::FormRejection> for HttpError {
    fn from(rejection: axum_extra::extract::FormRejection) -> Self {
        HttpError::BadRequest(rejection.body_text())
    }
}

impl From<JsonRejection> for HttpError {
    fn from(rejection: JsonRejection) -> Self {
        match rejection {
            JsonRejection::JsonDataError(e) => {
                HttpError::Invalid(crate::study::Invalid::new("body", e.body_text()))
            }
            other => HttpError::BadRequest(other.body_text()),
        }
    }
}

impl From<FormRejection> for HttpError {
    fn from(rejection: FormRejection) -> Self {
        unreadable(rejection.status(), rejection.body_text())
    }
}

impl From<axum::extract::rejection::BytesRejection> for HttpError {
    fn from(rejection: axum::extract::rejection::BytesRejection) -> Self {
        unreadable(rejection.status(), rejection.body_text())
    }
}

/// A body that could not be read: too large for the route (413, naming the limit's
/// reason), else a 400 with axum's explanation.
fn unreadable(status: axum::http::StatusCode, text: String) -> HttpError {
    if status == axum::http::StatusCode::PAYLOAD_TOO_LARGE {
        HttpError::TooLarge(format!(
            "the form is larger than this page takes ({} KiB at most)",
            FORM_BYTES >> 10
        ))
    } else {
        HttpError::BadRequest(text)
    }
}

/// The most a form of the pages that anyone may post (a questionnaire's, the login) may
/// hold: their forms are a few hundred bytes, and without a small limit one anonymous
/// request makes the server read and parse 2 MB.
pub const FORM_BYTES: usize = 64 << 10;

impl<T: serde::Serialize> axum::response::IntoResponse for Json<T> {
    fn into_response(self) -> axum::response::Response {
        axum::Json(self.0).into_response()
    }
}
