//! A video's annotation sets: listed, started (empty or as a copy), the reference chosen,
//! and two or more of them compared (agreement, with what the choice changes downstream).

use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Annotate, Manage, StudyAccess, View};
use super::download::{self, Format};
use super::error::HttpResult;
use super::extract::{Form, Json, Path, Query};
use super::render::{PageCtx, redirect};
use crate::app::agreement::VersionAgreement;
use crate::app::annotations;
use crate::ids::{AnnotationId, VideoId};
use crate::scene::agreement::ManyAgreement;
use crate::store::annotations::Annotation;
use crate::study::Invalid;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_annotations, start_api))
        .routes(routes!(reference_api))
        .routes(routes!(compare_api))
        .routes(routes!(compare_many_api))
        .routes(routes!(start_page))
        .routes(routes!(reference_page))
        .routes(routes!(agreement_page))
}

/// The video's annotations the caller may see (experimenters: all; annotators: their own
/// and the reference), the reference first.
#[utoipa::path(get, path = "/api/v1/videos/{video_id}/annotations", tag = "scenes",
    params(("video_id" = i64, Path)), responses((status = 200, body = [Annotation])))]
async fn list_annotations(
    State(state): State<AppState>,
    access: StudyAccess<View>,
) -> HttpResult<Json<Vec<Annotation>>> {
    Ok(Json(
        annotations::visible(&state.store, &access.user, VideoId(access.target)).await?,
    ))
}

#[derive(Deserialize, Default, utoipa::ToSchema)]
struct Start {
    /// An annotation to start from (its current keyframes and states); empty without it.
    from: Option<AnnotationId>,
}

/// Starts the caller's own annotation of the video, empty or as a copy of one they may
/// read; one each (409 for a second). The video's first annotation is its reference.
#[utoipa::path(post, path = "/api/v1/videos/{video_id}/annotations", tag = "scenes", request_body = Start,
    params(("video_id" = i64, Path)), responses((status = 201, body = Annotation), (status = 404), (status = 409)))]
async fn start_api(
    State(state): State<AppState>,
    access: StudyAccess<Annotate>,
    Json(body): Json<Start>,
) -> HttpResult<(StatusCode, Json<Annotation>)> {
    let a = annotations::start(
        &state.store,
        &access.user,
        VideoId(access.target),
        body.from,
    )
    .await?;
    Ok((StatusCode::CREATED, Json(a)))
}

/// Makes the annotation the video's reference: labels, metrics and datasets use it from
/// now on (each of their answers names it).
#[utoipa::path(post, path = "/api/v1/videos/{video_id}/annotations/{annotation_id}/reference", tag = "scenes",
    params(("video_id" = i64, Path), ("annotation_id" = i64, Path)), responses((status = 200, body = Annotation), (status = 404)))]
async fn reference_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Path((_, id)): Path<(i64, i64)>,
) -> HttpResult<Json<Annotation>> {
    let (video, id) = (VideoId(access.target), AnnotationId(id));
    annotations::choose_reference(&state.store, video, id).await?;
    Ok(Json(
        crate::store::annotations::get(&state.store.db, id).await?,
    ))
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct Pair {
    /// The two annotations to compare, as they are now.
    a: AnnotationId,
    b: AnnotationId,
    /// `json` (default) or `csv` (long: section, name, measure, value).
    format: Option<String>,
}

/// How far two annotations of the video agree (per slot, per person, and downstream: the
/// gaze labels of every recording of the video under each), as JSON or a long CSV.
#[utoipa::path(get, path = "/api/v1/videos/{video_id}/annotations/agreement", tag = "scenes",
    params(("video_id" = i64, Path), Pair),
    responses((status = 200, body = VersionAgreement), (status = 200, content_type = "text/csv"), (status = 404)))]
async fn compare_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<Pair>,
) -> HttpResult<Response> {
    let video = VideoId(access.target);
    let r = crate::app::agreement::annotations(&state.store, video, q.a, q.b).await?;
    Ok(
        match Format::negotiate(q.format.as_deref(), &[Format::Json, Format::Csv])? {
            Format::Csv => download::csv(
                crate::app::agreement::csv(&r),
                &format!("video-{video}-agreement-{}-{}.csv", q.a, q.b),
            ),
            _ => Json(r).into_response(),
        },
    )
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct Several {
    /// Three or more annotations, comma-separated (`3,5,8`).
    ids: String,
}

/// How far three or more annotations of the video agree: presence and states by Fleiss'
/// κ, distance and angle by Krippendorff's α (interval).
#[utoipa::path(get, path = "/api/v1/videos/{video_id}/annotations/agreement/many", tag = "scenes",
    params(("video_id" = i64, Path), Several),
    responses((status = 200, body = ManyAgreement), (status = 404), (status = 422)))]
async fn compare_many_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<Several>,
) -> HttpResult<Json<ManyAgreement>> {
    let ids = q
        .ids
        .split(',')
        .map(|v| v.trim().parse::<i64>().map(AnnotationId))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|_| Invalid::new("ids", "must be annotation ids, comma-separated"))?;
    Ok(Json(
        crate::app::agreement::many_annotations(&state.store, VideoId(access.target), &ids).await?,
    ))
}

#[derive(Deserialize)]
struct StartForm {
    /// Empty: start from nothing.
    #[serde(default)]
    from: String,
}

/// The annotator page's "start my own annotation": empty or a copy, then open it.
#[utoipa::path(post, path = "/videos/{video_id}/annotations", tag = "pages",
    params(("video_id" = i64, Path)), responses((status = 303), (status = 404), (status = 409)))]
async fn start_page(
    State(state): State<AppState>,
    access: StudyAccess<Annotate>,
    Form(form): Form<StartForm>,
) -> HttpResult<Response> {
    let from = match form.from.trim() {
        "" => None,
        n => {
            Some(AnnotationId(n.parse().map_err(|_| {
                Invalid::new("from", "must be an annotation id")
            })?))
        }
    };
    let video = VideoId(access.target);
    let a = annotations::start(&state.store, &access.user, video, from).await?;
    Ok(redirect(
        &format!("/videos/{video}/annotate?annotation={}", a.id),
        Some(match from {
            Some(_) => "Your annotation starts as a copy: change what you see differently.",
            None => "Your annotation starts empty: draw the scene as you see it.",
        }),
    ))
}

/// The page's "use for labels" button.
#[utoipa::path(post, path = "/videos/{video_id}/annotations/{annotation_id}/reference", tag = "pages",
    params(("video_id" = i64, Path), ("annotation_id" = i64, Path)), responses((status = 303), (status = 404)))]
async fn reference_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Path((_, id)): Path<(i64, i64)>,
) -> HttpResult<Response> {
    let video = VideoId(access.target);
    annotations::choose_reference(&state.store, video, AnnotationId(id)).await?;
    Ok(redirect(
        &format!("/videos/{video}/annotate?annotation={id}"),
        Some("This annotation is now the reference: labels, metrics and datasets use it."),
    ))
}

#[derive(askama::Template)]
#[template(path = "videos/agreement.html")]
struct AgreementPage {
    ctx: PageCtx,
    study: crate::store::studies::Study,
    video: crate::store::videos::Video,
    annotations: Vec<Annotation>,
    /// The two compared, when the video has two.
    pair: Option<(AnnotationId, AnnotationId)>,
    result: Option<VersionAgreement>,
    /// Three or more: all of them at once.
    many: Option<ManyAgreement>,
}

impl AgreementPage {
    fn num(v: &Option<f64>, digits: usize) -> String {
        v.map_or_else(|| "–".into(), |v| format!("{v:.digits$}"))
    }

    fn pct(v: &Option<f64>) -> String {
        v.map_or_else(|| "–".into(), |v| format!("{:.1}\u{a0}%", v * 100.0))
    }

    fn who(a: &Annotation) -> String {
        let owner = a.owner.as_deref().unwrap_or("a removed account");
        if a.is_reference {
            format!("{owner} (reference)")
        } else {
            owner.to_owned()
        }
    }

    fn chosen(&self, id: &AnnotationId, first: bool) -> bool {
        self.pair
            .is_some_and(|(a, b)| if first { a == *id } else { b == *id })
    }

    /// The annotator with the first annotation open and the second over it, at a frame.
    fn open_at(&self, frame: &usize) -> String {
        let (a, b) = self.pair.unwrap_or((AnnotationId(0), AnnotationId(0)));
        format!(
            "/videos/{}/annotate?annotation={a}&compare={b}&frame={frame}",
            self.video.id
        )
    }

    /// A stretch's place on the timeline, in the SVG's units (one per frame).
    fn span(s: &crate::scene::agreement::Stretch) -> usize {
        s.to - s.from
    }

    fn kind(s: &crate::scene::agreement::Stretch) -> &'static str {
        use crate::scene::agreement::Disagreement::*;
        match s.kind {
            OnlyFirst => "only-first",
            OnlySecond => "only-second",
            LowOverlap => "low-overlap",
        }
    }
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct PagePair {
    a: Option<AnnotationId>,
    b: Option<AnnotationId>,
}

/// Agreement between the video's annotations: two chosen (the reference and another by
/// default), with the disagreement timeline per slot whose stretches open both in the
/// annotator; all of them at once when there are three or more.
#[utoipa::path(get, path = "/videos/{video_id}/agreement", tag = "pages",
    params(("video_id" = i64, Path), PagePair), responses((status = 200), (status = 404)))]
async fn agreement_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<PagePair>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let video = VideoId(access.target);
    let list = annotations::visible(&state.store, &access.user, video).await?;
    let pair = match (q.a, q.b) {
        (Some(a), Some(b)) => Some((a, b)),
        _ => (list.len() >= 2).then(|| (list[0].id, list[1].id)),
    };
    let result = match pair {
        Some((a, b)) => Some(crate::app::agreement::annotations(&state.store, video, a, b).await?),
        None => None,
    };
    // All at once for 3 to 20 (beyond, pairs only: the statistics' limit).
    let many = if (3..=20).contains(&list.len()) {
        let ids: Vec<AnnotationId> = list.iter().map(|a| a.id).collect();
        Some(crate::app::agreement::many_annotations(&state.store, video, &ids).await?)
    } else {
        None
    };
    Ok(ctx.ok(&AgreementPage {
        ctx: ctx.clone(),
        video: crate::store::videos::get(&state.store.db, video).await?,
        study: access.study,
        annotations: list,
        pair,
        result,
        many,
    }))
}
