//! The web service: JSON API under `/api/v1` and server-rendered pages, one file per
//! resource. Handlers are thin: extract, call the domain and the store, render.

mod annotations;
mod areas;
mod assignments;
pub mod auth;
mod datasets;
mod deletion;
mod download;
pub mod error;
pub mod extract;
mod health;
mod inference;
mod jobs;
mod labels;
pub mod limit;
mod members;
mod metrics;
mod models;
mod participants;
mod password;
mod questionnaires;
mod recordings;
pub mod render;
mod replay;
mod respond;
mod scene_access;
mod scenes;
mod session;
mod studies;
mod tokens;
mod upload;
mod users;
mod versions;
mod videos;

use std::ops::Deref;
use std::sync::Arc;

use axum::extract::{MatchedPath, Request};
use axum::http::header::{
    CONTENT_SECURITY_POLICY, REFERRER_POLICY, STRICT_TRANSPORT_SECURITY, X_CONTENT_TYPE_OPTIONS,
    X_FRAME_OPTIONS,
};
use axum::http::{HeaderValue, Method};
use axum::routing::get;
use axum::{Router, middleware};
use tower_http::set_header::SetResponseHeaderLayer;
use tower_http::trace::TraceLayer;
use utoipa::openapi::OpenApi as OpenApiDoc;
use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityScheme};
use utoipa::{Modify, OpenApi};
use utoipa_axum::router::OpenApiRouter;

use crate::config::Config;
use crate::store::Store;
use auth::LoginLimiter;
use error::HttpError;

/// Everything a handler may need, cheap to clone.
#[derive(Clone)]
pub struct AppState(Arc<Inner>);

pub struct Inner {
    pub store: Store,
    pub config: Config,
    pub logins: LoginLimiter,
    /// ONNX Runtime, or why it is missing (the inference endpoints then answer 503).
    pub runtime: crate::infer::Runtime,
    /// Sessions of the models robots have asked, by model file.
    pub pools: crate::infer::Pools,
    /// Bumped whenever this process revokes a credential, so open streams check theirs.
    pub revocations: tokio::sync::watch::Sender<u64>,
}

impl AppState {
    pub fn new(store: Store, config: Config) -> AppState {
        let logins = LoginLimiter::new(config.login_attempts);
        let runtime = crate::infer::Runtime::load(config.onnxruntime.as_deref());
        let pools = crate::infer::Pools::new(config.inference_bounds());
        AppState(Arc::new(Inner {
            store,
            config,
            logins,
            runtime,
            pools,
            revocations: tokio::sync::watch::Sender::new(0),
        }))
    }

    /// The store, ONNX Runtime and the sessions, for the use cases that run models.
    pub fn inference(&self) -> crate::app::inference::Inference<'_> {
        crate::app::inference::Inference {
            store: &self.store,
            runtime: self.runtime,
            pools: &self.pools,
        }
    }

    /// Tells open streams that a credential may have been revoked.
    pub fn revoked(&self) {
        self.revocations.send_modify(|n| *n += 1);
    }
}

impl Deref for AppState {
    type Target = Inner;
    fn deref(&self) -> &Inner {
        &self.0
    }
}

#[derive(OpenApi)]
#[openapi(
    info(title = "gazelab API", description = "Eye-tracking studies of social gaze. Authenticate with `Authorization: Bearer <token>` (create tokens on the Tokens page)."),
    modifiers(&BearerAuth),
    security(("bearer" = [])),
    components(schemas(error::ErrorBody))
)]
struct ApiDoc;

struct BearerAuth;

impl Modify for BearerAuth {
    fn modify(&self, doc: &mut OpenApiDoc) {
        doc.components
            .get_or_insert_with(Default::default)
            .add_security_scheme(
                "bearer",
                SecurityScheme::Http(Http::new(HttpAuthScheme::Bearer)),
            );
    }
}

/// Every documented route, pages included, with the OpenAPI description of each.
fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .merge(health::routes())
        .merge(session::routes())
        .merge(password::routes())
        .merge(studies::routes())
        .merge(members::routes())
        .merge(participants::routes())
        .merge(videos::routes())
        .merge(scenes::routes())
        .merge(versions::routes())
        .merge(annotations::routes())
        .merge(assignments::routes())
        .merge(recordings::routes())
        .merge(labels::routes())
        .merge(metrics::routes())
        .merge(areas::routes())
        .merge(datasets::routes())
        .merge(jobs::routes())
        .merge(models::routes())
        .merge(inference::routes())
        .merge(replay::routes())
        .merge(respond::routes())
        .merge(questionnaires::routes())
        .merge(tokens::routes())
        .merge(users::routes())
}

/// The published OpenAPI document: the JSON API only, not the HTML pages.
pub fn openapi() -> OpenApiDoc {
    let mut doc = routes().into_openapi();
    doc.paths.paths.retain(|path, _| !is_page(path));
    describe_responses(&mut doc);
    unique_operation_ids(&mut doc);
    doc.tags = doc
        .tags
        .map(|tags| tags.into_iter().filter(|t| t.name != "pages").collect());
    doc
}

/// The document as `/api/openapi.json` serves it. A tuple's schema (`prefixItems`) keeps
/// its `items: false` out: OpenAPI 3.1 allows it, but client generators read `items` only
/// as a schema and stop at a boolean.
fn served_openapi() -> serde_json::Value {
    fn open_tuples(value: &mut serde_json::Value) {
        match value {
            serde_json::Value::Object(map) => {
                if map.contains_key("prefixItems") && map.get("items") == Some(&false.into()) {
                    map.remove("items");
                }
                map.values_mut().for_each(open_tuples);
            }
            serde_json::Value::Array(items) => items.iter_mut().for_each(open_tuples),
            _ => {}
        }
    }
    let mut doc = serde_json::to_value(openapi()).expect("the document is plain data");
    open_tuples(&mut doc);
    doc
}

/// The operations of every path item, for the passes over the document below.
fn operations(
    item: &mut utoipa::openapi::PathItem,
) -> impl Iterator<Item = &mut utoipa::openapi::path::Operation> {
    [
        &mut item.get,
        &mut item.put,
        &mut item.post,
        &mut item.delete,
        &mut item.patch,
    ]
    .into_iter()
    .flatten()
}

/// Operation ids come from the handlers' names, which repeat across resources (`get_api`);
/// a repeated one is prefixed with its tag (`models_get_api`), so that every id is unique
/// as OpenAPI requires and generated clients get one function per operation.
fn unique_operation_ids(doc: &mut OpenApiDoc) {
    let mut seen = std::collections::HashMap::<String, usize>::new();
    for item in doc.paths.paths.values_mut() {
        for op in operations(item) {
            if let Some(id) = &op.operation_id {
                *seen.entry(id.clone()).or_default() += 1;
            }
        }
    }
    for item in doc.paths.paths.values_mut() {
        for op in operations(item) {
            let tag = op.tags.as_ref().and_then(|t| t.first()).cloned();
            if let (Some(id), Some(tag)) = (&mut op.operation_id, tag)
                && seen.get(id.as_str()).is_some_and(|n| *n > 1)
            {
                *id = format!("{tag}_{id}");
            }
        }
    }
}

/// OpenAPI requires a description of every response; where a route's annotation gives none,
/// the status's reason phrase ("Conflict", "Unprocessable Entity") says what it is.
fn describe_responses(doc: &mut OpenApiDoc) {
    use utoipa::openapi::RefOr;
    for item in doc.paths.paths.values_mut() {
        for op in operations(item) {
            for (status, response) in op.responses.responses.iter_mut() {
                if let RefOr::T(response) = response
                    && response.description.is_empty()
                {
                    response.description = status
                        .parse::<u16>()
                        .ok()
                        .and_then(|code| axum::http::StatusCode::from_u16(code).ok())
                        .and_then(|code| code.canonical_reason())
                        .unwrap_or("Response")
                        .to_owned();
                }
            }
        }
    }
}

/// Every (method, path template) the service routes, API and pages: the authorisation
/// tests walk this list, so a new route cannot escape them.
pub fn route_table() -> Vec<(Method, String)> {
    let doc = routes().into_openapi();
    let mut table = Vec::new();
    for (path, item) in &doc.paths.paths {
        let methods = [
            (Method::GET, item.get.is_some()),
            (Method::POST, item.post.is_some()),
            (Method::PUT, item.put.is_some()),
            (Method::PATCH, item.patch.is_some()),
            (Method::DELETE, item.delete.is_some()),
        ];
        for (method, present) in methods {
            if present {
                table.push((method, path.clone()));
            }
        }
    }
    table
}

fn is_page(path: &str) -> bool {
    !(path.starts_with("/api/") || path == "/healthz")
}

/// The whole application, ready to serve.
pub fn app(state: AppState) -> Router {
    // Served over https (the operator says so with --secure-cookies): browsers are told to
    // keep to https for a year.
    let hsts = state.config.secure_cookies.then(|| {
        SetResponseHeaderLayer::if_not_present(
            STRICT_TRANSPORT_SECURITY,
            HeaderValue::from_static("max-age=31536000"),
        )
    });
    let (router, _) = routes().split_for_parts();
    router
        .route("/api/openapi.json", get(|| async { axum::Json(served_openapi()) }))
        .route("/static/{name}", get(render::asset))
        .fallback(|| async { HttpError::NotFound("page") })
        .layer(middleware::from_fn(render::pages))
        .layer(middleware::from_fn_with_state(state.clone(), auth::identify))
        .layer(
            TraceLayer::new_for_http().make_span_with(|req: &Request| {
                let route = req.extensions().get::<MatchedPath>().map_or("-", MatchedPath::as_str);
                tracing::info_span!("request", method = %req.method(), route)
            }),
        )
        .layer(SetResponseHeaderLayer::if_not_present(
            CONTENT_SECURITY_POLICY,
            HeaderValue::from_static(
                "default-src 'self'; img-src 'self' data:; media-src 'self' blob:; frame-ancestors 'none'; form-action 'self'; base-uri 'none'",
            ),
        ))
        .layer(SetResponseHeaderLayer::if_not_present(X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff")))
        .layer(SetResponseHeaderLayer::if_not_present(X_FRAME_OPTIONS, HeaderValue::from_static("DENY")))
        // Links to other sites do not carry our paths (ids, questionnaire slugs) with them.
        .layer(SetResponseHeaderLayer::if_not_present(REFERRER_POLICY, HeaderValue::from_static("same-origin")))
        .layer(tower::util::option_layer(hsts))
        .with_state(state)
}
