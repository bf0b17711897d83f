//! Receiving an upload, as a multipart form or as a raw request body: the file streams to a
//! temporary file (hashed as it goes, never held in memory) under the configured size limit
//! (`--max-upload-bytes`); a form's other parts are small text fields. Whatever fails, the
//! temporary file is removed.

use std::collections::HashMap;

use axum::extract::multipart::MultipartError;
use axum::extract::{FromRequest, Multipart, Request};
use axum::http::StatusCode;
use axum::http::header::CONTENT_LENGTH;

use super::AppState;
use super::error::{HttpError, HttpResult};
use super::render::human_bytes;
use crate::store::blobs::Pending;
use crate::study::Invalid;

/// A text field longer than this is not a form value but a mistake.
const MAX_FIELD: usize = 64 * 1024;
/// Our forms have a handful of fields; a form with more, or with more text in all, is not
/// one of ours (and each would cost memory).
const MAX_FIELDS: usize = 100;
const MAX_FORM_TEXT: usize = 256 * 1024;

/// A file sent as the whole request body (a CVAT XML, a response CSV), for the OpenAPI
/// document: a binary string, so that generated clients send the file's bytes.
pub struct FileBody;

impl utoipa::PartialSchema for FileBody {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{KnownFormat, ObjectBuilder, SchemaFormat, Type};
        ObjectBuilder::new()
            .schema_type(Type::String)
            .format(Some(SchemaFormat::KnownFormat(KnownFormat::Binary)))
            .into()
    }
}

impl utoipa::ToSchema for FileBody {}

pub struct Upload {
    pub file: Pending,
    /// The name on the uploader's machine, for display only.
    pub file_name: String,
    fields: HashMap<String, Vec<String>>,
}

impl Upload {
    /// The first value of a text field, trimmed; empty when absent.
    pub fn field(&self, name: &str) -> &str {
        self.fields
            .get(name)
            .and_then(|v| v.first())
            .map_or("", |s| s.trim())
    }

    /// Every value of a repeated field, with comma-separated lists split.
    pub fn list(&self, name: &str) -> Vec<String> {
        self.fields
            .get(name)
            .into_iter()
            .flatten()
            .flat_map(|v| v.split(','))
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(str::to_owned)
            .collect()
    }
}

/// How large a file an upload route takes, and how a file over it is answered.
#[derive(Clone, Copy)]
pub struct Limit {
    bytes: u64,
    /// Why the limit is what it is, or how to raise it.
    reason: &'static str,
}

impl Limit {
    /// The configured limit, which the operator can raise.
    pub fn configured(state: &AppState) -> Limit {
        Limit {
            bytes: state.config.max_upload_bytes,
            reason: "the server's operator can raise it with --max-upload-bytes \
                     (GAZELAB_MAX_UPLOAD_BYTES)",
        }
    }

    /// A kind of file's own ceiling (`reason` says why), or the configured limit where
    /// that is lower.
    pub fn at_most(state: &AppState, bytes: u64, reason: &'static str) -> Limit {
        let configured = Limit::configured(state);
        if configured.bytes < bytes {
            configured
        } else {
            Limit { bytes, reason }
        }
    }
}

fn multipart_error(err: MultipartError, limit: Limit) -> HttpError {
    if err.status() == StatusCode::PAYLOAD_TOO_LARGE {
        too_large(limit)
    } else {
        HttpError::BadRequest(format!(
            "the upload was cut off or is not a valid form: {}",
            err.body_text()
        ))
    }
}

/// The answer to a file over `limit`: it names the limit and what raises it, or why not.
fn too_large(limit: Limit) -> HttpError {
    HttpError::TooLarge(format!(
        "the file is larger than the upload limit of {} ({} bytes); {}",
        human_bytes(limit.bytes),
        limit.bytes,
        limit.reason
    ))
}

/// Refuses a request whose declared length is already over `limit` (plus `slack` for a
/// form's other fields and boundaries), before reading any of it.
fn check_declared(request: &Request, limit: Limit, slack: u64) -> HttpResult<()> {
    let declared = request
        .headers()
        .get(CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if declared.is_some_and(|len| len > limit.bytes.saturating_add(slack)) {
        return Err(too_large(limit));
    }
    Ok(())
}

/// Reads a raw request body (an XML or CSV file sent as the body) into a temporary file.
pub async fn receive_body(state: &AppState, request: Request, what: &str) -> HttpResult<Pending> {
    use http_body_util::BodyExt;
    let limit = Limit::configured(state);
    check_declared(&request, limit, 0)?;
    let mut body = request.into_body();
    let mut writer = state
        .store
        .blobs
        .writer()
        .await
        .map_err(HttpError::internal)?;
    while let Some(frame) = body.frame().await {
        let frame =
            frame.map_err(|e| HttpError::BadRequest(format!("the upload was cut off: {e}")))?;
        let Ok(chunk) = frame.into_data() else {
            continue;
        };
        if writer.size() + chunk.len() as u64 > limit.bytes {
            return Err(too_large(limit));
        }
        writer.write(&chunk).await.map_err(HttpError::internal)?;
    }
    let file = writer.finish().await.map_err(HttpError::internal)?;
    if file.size == 0 {
        return Err(Invalid::new("file", format!("is required: send {what} as the body")).into());
    }
    Ok(file)
}

/// Reads a `multipart/form-data` request whose file part is named `file`, up to the
/// configured limit.
pub async fn receive(state: &AppState, request: Request, what: &str) -> HttpResult<Upload> {
    receive_within(state, request, what, Limit::configured(state)).await
}

/// [`receive`] up to `limit`.
pub async fn receive_within(
    state: &AppState,
    request: Request,
    what: &str,
    limit: Limit,
) -> HttpResult<Upload> {
    check_declared(&request, limit, 64 * 1024)?;
    let mut multipart = Multipart::from_request(request, state).await.map_err(|e| {
        HttpError::BadRequest(format!(
            "expected a multipart/form-data upload: {}",
            e.body_text()
        ))
    })?;
    let (mut file, mut fields) = (None, HashMap::<String, Vec<String>>::new());
    let (mut count, mut text_bytes) = (0usize, 0usize);
    while let Some(mut field) = multipart
        .next_field()
        .await
        .map_err(|e| multipart_error(e, limit))?
    {
        let name = field.name().unwrap_or_default().to_owned();
        count += 1;
        if count > MAX_FIELDS {
            return Err(HttpError::TooLarge(format!(
                "the form has more than {MAX_FIELDS} fields"
            )));
        }
        if name == "file" {
            if file.is_some() {
                return Err(
                    Invalid::new("file", "is given twice: send one file per upload").into(),
                );
            }
            let file_name = field.file_name().unwrap_or_default().to_owned();
            let mut writer = state
                .store
                .blobs
                .writer()
                .await
                .map_err(HttpError::internal)?;
            while let Some(chunk) = field.chunk().await.map_err(|e| multipart_error(e, limit))? {
                if writer.size() + chunk.len() as u64 > limit.bytes {
                    return Err(too_large(limit));
                }
                writer.write(&chunk).await.map_err(HttpError::internal)?;
            }
            file = Some((
                writer.finish().await.map_err(HttpError::internal)?,
                file_name,
            ));
        } else {
            let mut text = Vec::new();
            while let Some(chunk) = field.chunk().await.map_err(|e| multipart_error(e, limit))? {
                text.extend_from_slice(&chunk);
                text_bytes += chunk.len();
                if text.len() > MAX_FIELD {
                    return Err(HttpError::TooLarge(format!(
                        "the form field '{name}' is longer than 64 KiB"
                    )));
                }
                if text_bytes > MAX_FORM_TEXT {
                    return Err(HttpError::TooLarge(
                        "the form's fields besides the file are longer than 256 KiB in all".into(),
                    ));
                }
            }
            fields
                .entry(name)
                .or_default()
                .push(String::from_utf8_lossy(&text).into_owned());
        }
    }
    let (file, file_name) =
        file.ok_or_else(|| Invalid::new("file", format!("is required: choose {what}")))?;
    if file.size == 0 {
        return Err(Invalid::new("file", "is empty").into());
    }
    Ok(Upload {
        file,
        file_name,
        fields,
    })
}
