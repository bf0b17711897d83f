//! `/healthz`: is the service up and its database answering.

use axum::extract::State;
use axum::http::StatusCode;
use utoipa_axum::{router::OpenApiRouter, routes};

use super::AppState;
use super::error::{HttpError, HttpResult};

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(healthz))
}

/// Checks that the database answers a query.
#[utoipa::path(get, path = "/healthz", tag = "health", security(()),
    responses((status = 200, description = "the service and its database are up"), (status = 500, description = "the database does not answer")))]
async fn healthz(State(state): State<AppState>) -> HttpResult<(StatusCode, &'static str)> {
    state.store.db.ping().await.map_err(HttpError::internal)?;
    Ok((StatusCode::OK, "ok"))
}
