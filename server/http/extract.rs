//! Our wrappers around axum's body extractors, so a malformed body is answered in our error
//! format with serde's explanation of what is wrong.

use axum::extract::FromRequest;
use axum::extract::rejection::{FormRejection, JsonRejection};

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
        HttpError::BadRequest(rejection.body_text())
    }
}

impl<T: serde::Serialize> axum::response::IntoResponse for Json<T> {
    fn into_response(self) -> axum::response::Response {
        axum::Json(self.0).into_response()
    }
}
