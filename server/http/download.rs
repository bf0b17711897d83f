//! Files handed to the browser to save: CSV tables and binary arrays, named, and the one
//! message for a `format` the endpoint does not offer.

use axum::http::header::{CONTENT_DISPOSITION, CONTENT_TYPE};
use axum::response::{IntoResponse, Response};

use super::error::HttpError;

pub fn file(body: impl Into<Vec<u8>>, content_type: &str, name: &str) -> Response {
    (
        [
            (CONTENT_TYPE, content_type.to_owned()),
            (
                CONTENT_DISPOSITION,
                format!("attachment; filename=\"{name}\""),
            ),
        ],
        body.into(),
    )
        .into_response()
}

pub fn csv(body: impl Into<Vec<u8>>, name: &str) -> Response {
    file(body, "text/csv; charset=utf-8", name)
}

/// `formats` as the endpoint lists them ("json or csv").
pub fn unknown_format(other: &str, formats: &str) -> HttpError {
    HttpError::BadRequest(format!("format must be {formats}, not '{other}'"))
}
