//! Deletes that take other rows with them ask first: the API refuses (409, naming what
//! would go) unless the request says `?cascade=true`, and the pages show a confirmation
//! with the counts before anything is deleted.

use askama::Template;
use serde::Deserialize;

use super::error::{HttpError, HttpResult};
use super::render::PageCtx;
use crate::store::Dependents;

/// Whether the caller agreed that the row's dependents go with it.
#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct Cascade {
    /// Delete what depends on the row too (recordings, annotations); without it a row with
    /// dependents is refused with 409.
    #[serde(default)]
    pub cascade: bool,
}

/// Refuses to delete `what` while it has dependents the caller did not agree to lose.
pub fn check(what: &str, dependents: &Dependents, agreed: &Cascade) -> HttpResult<()> {
    if agreed.cascade || dependents.is_empty() {
        return Ok(());
    }
    Err(HttpError::Conflict(format!(
        "{what} has {dependents}, which would be deleted with it; send the delete again with ?cascade=true to delete them too"
    )))
}

/// The page that says what a delete takes with it, with the button that does it.
#[derive(Template)]
#[template(path = "confirm_delete.html")]
pub struct ConfirmPage {
    pub ctx: PageCtx,
    /// "the video “Animation”".
    pub what: String,
    pub dependents: Dependents,
    /// Where the form posts.
    pub action: String,
    /// Where "Keep it" leads.
    pub back: String,
}
