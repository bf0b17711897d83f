//! Files handed to the browser to save (CSV tables, binary arrays, XML), named, and the one
//! way an endpoint answers in the `format` asked for.

use axum::http::header::{CONTENT_DISPOSITION, CONTENT_TYPE};
use axum::response::{IntoResponse, Response};

use super::error::{HttpError, HttpResult};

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
    Format::Csv.file(body, name)
}

/// The formats an endpoint can answer in (`?format=`); JSON when none is asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Json,
    Csv,
    Npy,
    Xml,
}

impl Format {
    /// A file's extension in this format.
    pub fn extension(self) -> &'static str {
        self.name()
    }

    fn name(self) -> &'static str {
        match self {
            Format::Json => "json",
            Format::Csv => "csv",
            Format::Npy => "npy",
            Format::Xml => "xml",
        }
    }

    fn content_type(self) -> &'static str {
        match self {
            Format::Json => "application/json",
            Format::Csv => "text/csv; charset=utf-8",
            Format::Npy => "application/octet-stream",
            Format::Xml => "application/xml; charset=utf-8",
        }
    }

    /// The format asked for among those `offered`, or a 400 that lists them.
    pub fn negotiate(asked: Option<&str>, offered: &[Format]) -> HttpResult<Format> {
        let asked = asked.unwrap_or("json");
        offered
            .iter()
            .copied()
            .find(|f| f.name() == asked)
            .ok_or_else(|| {
                let names: Vec<&str> = offered.iter().map(|f| f.name()).collect();
                let list = match names.split_last() {
                    Some((last, [])) => (*last).to_owned(),
                    Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
                    None => String::new(),
                };
                HttpError::BadRequest(format!("format must be {list}, not '{asked}'"))
            })
    }

    /// `body` as a download in this format, named `name`.
    pub fn file(self, body: impl Into<Vec<u8>>, name: &str) -> Response {
        file(body, self.content_type(), name)
    }

    /// An answer in this format whose body streams from `chunks` as they are made
    /// (`app::compute::stream`); a download named `name` when one is given. A chunk that
    /// is an error closes the connection, so a client never takes a cut answer for whole.
    pub fn streamed(
        self,
        chunks: tokio::sync::mpsc::Receiver<std::io::Result<bytes::Bytes>>,
        name: Option<&str>,
    ) -> Response {
        let body = axum::body::Body::from_stream(futures_util::stream::unfold(
            chunks,
            |mut chunks| async move { chunks.recv().await.map(|chunk| (chunk, chunks)) },
        ));
        let mut response = ([(CONTENT_TYPE, self.content_type())], body).into_response();
        if let Some(name) = name
            && let Ok(value) = format!("attachment; filename=\"{name}\"").parse()
        {
            response.headers_mut().insert(CONTENT_DISPOSITION, value);
        }
        response
    }
}

#[cfg(test)]
mod tests {
    use super::Format::{self, *};

    #[test]
    fn a_format_is_one_offered_or_a_refusal_naming_them() {
        assert_eq!(Format::negotiate(None, &[Json, Csv]).unwrap(), Json);
        assert_eq!(
            Format::negotiate(Some("npy"), &[Json, Csv, Npy]).unwrap(),
            Npy
        );
        let refused = |asked, offered: &[Format]| {
            Format::negotiate(Some(asked), offered)
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            refused("xls", &[Json, Csv]),
            "format must be json or csv, not 'xls'"
        );
        assert_eq!(
            refused("npy", &[Json, Csv, Xml]),
            "format must be json, csv or xml, not 'npy'"
        );
    }
}
