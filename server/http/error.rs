//! The HTTP layer's one error type. It renders as `{"error":{"code","message"}}`; for pages
//! the [`super::render`] layer turns the same error into an HTML page.

use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::Serialize;

use crate::admin::AdminError;
use crate::app::AppError;
use crate::infer::InferError;
use crate::media::MediaError;
use crate::store::StoreError;
use crate::study::Invalid;

#[derive(Debug, thiserror::Error)]
pub enum HttpError {
    #[error("log in first")]
    Unauthenticated,
    /// An API token that grants nothing: why.
    #[error("{0}")]
    BadToken(&'static str),
    #[error("{0}")]
    Forbidden(&'static str),
    #[error("{0} not found")]
    NotFound(&'static str),
    #[error("{0}")]
    Invalid(#[from] Invalid),
    #[error("{0}")]
    BadRequest(String),
    #[error("{0}")]
    Conflict(String),
    #[error("{0}")]
    TooLarge(String),
    #[error("{0}")]
    TooManyRequests(String),
    /// A part of the service is not installed here (ONNX Runtime): what to install.
    #[error("{0}")]
    Unavailable(String),
    /// The database was busy past the time a request waits: a 503 that says when to retry.
    #[error("the service is busy with other work; try again in a moment")]
    Busy,
    #[error("internal error")]
    Internal(String),
}

/// The error as rendered, kept on the response so the page layer can re-render it.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct ErrorDetail {
    /// A stable, machine-readable name (`not_found`, `invalid`, …).
    pub code: &'static str,
    /// What went wrong, for a person.
    pub message: String,
    /// The form field at fault, when there is one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<&'static str>,
}

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct ErrorBody {
    pub error: ErrorDetail,
}

impl HttpError {
    pub fn status(&self) -> StatusCode {
        match self {
            HttpError::Unauthenticated | HttpError::BadToken(_) => StatusCode::UNAUTHORIZED,
            HttpError::Forbidden(_) => StatusCode::FORBIDDEN,
            HttpError::NotFound(_) => StatusCode::NOT_FOUND,
            HttpError::Invalid(_) => StatusCode::UNPROCESSABLE_ENTITY,
            HttpError::BadRequest(_) => StatusCode::BAD_REQUEST,
            HttpError::Conflict(_) => StatusCode::CONFLICT,
            HttpError::TooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            HttpError::TooManyRequests(_) => StatusCode::TOO_MANY_REQUESTS,
            HttpError::Unavailable(_) | HttpError::Busy => StatusCode::SERVICE_UNAVAILABLE,
            HttpError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    fn code(&self) -> &'static str {
        match self {
            HttpError::Unauthenticated => "unauthenticated",
            HttpError::BadToken(_) => "bad_token",
            HttpError::Forbidden(_) => "forbidden",
            HttpError::NotFound(_) => "not_found",
            HttpError::Invalid(_) => "invalid",
            HttpError::BadRequest(_) => "bad_request",
            HttpError::Conflict(_) => "conflict",
            HttpError::TooLarge(_) => "too_large",
            HttpError::TooManyRequests(_) => "too_many_requests",
            HttpError::Unavailable(_) => "unavailable",
            HttpError::Busy => "busy",
            HttpError::Internal(_) => "internal",
        }
    }

    pub fn detail(&self) -> ErrorDetail {
        ErrorDetail {
            code: self.code(),
            message: self.to_string(),
            field: match self {
                HttpError::Invalid(inv) => Some(inv.field),
                _ => None,
            },
        }
    }

    pub fn internal(err: impl std::fmt::Display) -> HttpError {
        HttpError::Internal(err.to_string())
    }
}

impl IntoResponse for HttpError {
    fn into_response(self) -> Response {
        if let HttpError::Internal(detail) = &self {
            // The detail goes to the log (inside the request's span), never to the client.
            tracing::error!(%detail, "request failed");
        }
        let detail = self.detail();
        let mut response = (
            self.status(),
            Json(ErrorBody {
                error: detail.clone(),
            }),
        )
            .into_response();
        if matches!(self, HttpError::Busy) {
            response.headers_mut().insert(
                axum::http::header::RETRY_AFTER,
                axum::http::HeaderValue::from_static("2"),
            );
        }
        response.extensions_mut().insert(detail);
        response
    }
}

impl From<StoreError> for HttpError {
    fn from(err: StoreError) -> Self {
        match err {
            StoreError::NotFound => HttpError::NotFound("record"),
            StoreError::Conflict(message) | StoreError::Stale(message) => {
                HttpError::Conflict(message)
            }
            StoreError::Busy => HttpError::Busy,
            other => HttpError::internal(other),
        }
    }
}

impl From<AppError> for HttpError {
    fn from(err: AppError) -> Self {
        match err {
            AppError::Store(e) => e.into(),
            AppError::Invalid(e) => HttpError::Invalid(e),
            // Too few participants, or unpaired: the groups chosen cannot be compared.
            AppError::Stats(e) => HttpError::Invalid(Invalid::new("groups", e.to_string())),
            AppError::Parse(e @ crate::eyelink::ParseError::TooLarge { .. }) => {
                HttpError::TooLarge(format!(
                    "{e}; the server's operator can raise the limit with \
                     --max-decompressed-bytes (GAZELAB_MAX_DECOMPRESSED_BYTES)"
                ))
            }
            AppError::Parse(e) => {
                HttpError::Invalid(Invalid::new("file", format!("cannot be read: {e}")))
            }
            AppError::NotFound(what) => HttpError::NotFound(what),
            AppError::Forbidden(why) => HttpError::Forbidden(why),
            AppError::Infer(e) => e.into(),
            AppError::Internal(detail) => HttpError::Internal(detail),
            AppError::Conflict(why) => HttpError::Conflict(why),
            AppError::Duplicate(ids) => HttpError::Conflict(format!(
                "this file was already imported: {}",
                ids.iter()
                    .map(|id| format!("/recordings/{id}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )),
        }
    }
}

impl From<AdminError> for HttpError {
    fn from(err: AdminError) -> Self {
        match err {
            AdminError::Invalid(invalid) => HttpError::Invalid(invalid),
            AdminError::Store(store) => store.into(),
            AdminError::Refused(why) => HttpError::Conflict(why.into()),
        }
    }
}

impl From<MediaError> for HttpError {
    fn from(err: MediaError) -> Self {
        match err {
            MediaError::Io(io) => HttpError::internal(io),
            other => HttpError::Invalid(Invalid::new("file", other.to_string())),
        }
    }
}

impl From<InferError> for HttpError {
    fn from(err: InferError) -> Self {
        match err {
            InferError::Unavailable(why)
            | InferError::TimedOut(why)
            | InferError::Unhealthy(why)
            | InferError::Busy(why) => HttpError::Unavailable(why),
            InferError::Model(why) => HttpError::Invalid(Invalid::new("model", why)),
            InferError::Run(why) => HttpError::Internal(why),
        }
    }
}

impl HttpError {
    /// For `map_err`: a store's "no such row" becomes "`what` not found"; any other store
    /// failure stays what it is (a database error is never reported as a 404).
    pub fn not_found(what: &'static str) -> impl FnOnce(StoreError) -> HttpError {
        move |err| match err {
            StoreError::NotFound => HttpError::NotFound(what),
            other => other.into(),
        }
    }
}

pub type HttpResult<T> = Result<T, HttpError>;
