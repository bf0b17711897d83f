//! Gaze-behaviour metrics per participant and video, and group comparisons laid out like
//! the paper's Tables 2 and 3 (with box and strip plots and CSV).

use askama::Template;
use axum::extract::State;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::{Manage, StudyAccess};
use super::download::Format;
use super::error::{HttpError, HttpResult};
use super::extract::{Json, Query};
use super::labels::{SetQuery, describe_rule};
use super::render::PageCtx;
use super::{AppState, download};
use crate::app;
use crate::app::compare::{
    AreaColumn, AreaMeasure, CompareRequest, Comparison, Metric, Selection, TestKind,
};
use crate::gaze::labels::{LabelRule, LabelSet, Margin};
use crate::ids::VideoId;
use crate::plot::BoxStrip;
use crate::store::labels as rules;
use crate::store::studies::Study;
use crate::store::videos::{self, Video};
use crate::study::{Group, Invalid};

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(metrics_api))
        .routes(routes!(compare_api))
        .routes(routes!(metrics_page))
        .routes(routes!(compare_page))
        .routes(routes!(compare_csv_page))
}

fn metrics_csv(m: &app::metrics::StudyMetrics) -> Vec<u8> {
    let mut w = crate::sheet::Sheet::default();
    let mut header: Vec<String> = [
        "recording_id",
        "participant",
        "group",
        "video_id",
        "video",
        "video_kind",
        "frames",
        "max_label_frame",
        "total_label_shifts",
        "mean_label_frame",
        "max_label_s",
        "mean_label_s",
    ]
    .map(String::from)
    .to_vec();
    header.extend(m.labels.iter().map(|l| format!("share_{l}")));
    header.push("labelling_rule".into());
    w.row(&header);
    let rule = super::labels::describe_rule(&m.rule);
    for r in &m.rows {
        let mut rec = vec![
            r.recording_id.to_string(),
            r.participant_code.clone(),
            r.group.as_str().to_owned(),
            r.video_id.to_string(),
            r.video_title.clone(),
            r.video_kind.as_str().to_owned(),
            r.metrics.frames.to_string(),
            r.metrics.max_label_frame.to_string(),
            r.metrics.total_label_shifts.to_string(),
            r.metrics.mean_label_frame.to_string(),
            format!("{:.3}", r.metrics.max_label_frame as f64 / r.video_fps),
            format!("{:.3}", r.metrics.mean_label_frame / r.video_fps),
        ];
        rec.extend(r.metrics.dwell_share.iter().map(|s| s.to_string()));
        rec.push(rule.clone());
        w.row(&rec);
    }
    w.finish()
}

/// Per participant × video, on the label sequence with missing and `none` frames dropped:
/// Max Label Frame, Total Label Shifts, Mean Label Frame, dwell share per label and the
/// transition counts (JSON only).
#[utoipa::path(get, path = "/api/v1/studies/{study_id}/metrics", tag = "metrics",
    params(("study_id" = i64, Path), SetQuery),
    responses((status = 200, body = app::metrics::StudyMetrics), (status = 200, description = "CSV", content_type = "text/csv")))]
async fn metrics_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<SetQuery>,
) -> HttpResult<Response> {
    let set = q.set()?;
    let m = app::metrics::study_metrics(&state.store, access.study.id, set).await?;
    Ok(
        match Format::negotiate(q.format.as_deref(), &[Format::Json, Format::Csv])? {
            Format::Json => Json(m).into_response(),
            _ => download::csv(
                metrics_csv(&m),
                &format!("study-{}-metrics-{set:?}.csv", access.study.id),
            ),
        },
    )
}

async fn run_compare(
    state: &AppState,
    study: &Study,
    request: &CompareRequest,
) -> HttpResult<(Comparison, Vec<Video>)> {
    let all = videos::list(&state.store.db, study.id).await?;
    for v in [request.a.video_id, request.b.video_id]
        .into_iter()
        .flatten()
    {
        // Another study's video is, for this study, no video at all.
        if !all.iter().any(|x| x.id == v) {
            return Err(HttpError::NotFound("video"));
        }
    }
    let m = app::metrics::study_metrics(&state.store, study.id, request.set).await?;
    for measure in &request.areas {
        // Before the report is made for it.
        measure.check()?;
    }
    // The interest-area report only when one of its figures is compared.
    let report = if request.areas.is_empty() {
        None
    } else {
        let ask = app::areas::Ask {
            detection: None,
            period: crate::gaze::areas::PeriodRule::Whole,
        };
        Some(app::areas::study_report(&state.store, study.id, None, ask).await?)
    };
    let c = app::compare::compare(&m.rows, report.as_ref(), request, &all, m.rule)?;
    Ok((c, all))
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct FormatQuery {
    /// `json` (default) or `csv`.
    format: Option<String>,
}

/// Compares two selections of recordings (a group, a video or a video kind each) on the
/// gaze metrics with the chosen test; one value per participant. Welch's t-test by default.
#[utoipa::path(post, path = "/api/v1/studies/{study_id}/compare", tag = "metrics",
    params(("study_id" = i64, Path), FormatQuery), request_body = CompareRequest,
    responses((status = 200, body = Comparison), (status = 422, description = "too few participants, or a bad selection")))]
async fn compare_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<FormatQuery>,
    Json(request): Json<CompareRequest>,
) -> HttpResult<Response> {
    let (c, _) = run_compare(&state, &access.study, &request).await?;
    Ok(
        match Format::negotiate(q.format.as_deref(), &[Format::Json, Format::Csv])? {
            Format::Json => Json(c).into_response(),
            _ => download::csv(
                app::compare::comparison_csv(&c),
                &format!("study-{}-comparison.csv", access.study.id),
            ),
        },
    )
}

#[derive(Template)]
#[template(path = "studies/metrics.html")]
struct MetricsPage {
    ctx: PageCtx,
    study: Study,
    set: LabelSet,
    metrics: app::metrics::StudyMetrics,
    videos: Vec<Video>,
    rule: LabelRule,
    rule_text: String,
    margin_value: f64,
    degrees: bool,
}

#[utoipa::path(get, path = "/studies/{study_id}/metrics", tag = "pages",
    params(("study_id" = i64, Path), SetQuery), responses((status = 200)))]
async fn metrics_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<SetQuery>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let set = q.set()?;
    let metrics = app::metrics::study_metrics(&state.store, access.study.id, set).await?;
    let videos = videos::list(&state.store.db, access.study.id).await?;
    let rule = rules::rule(&state.store.db, access.study.id).await?;
    let (margin_value, degrees) = match rule.margin {
        Margin::Degrees(d) => (d, true),
        Margin::Pixels(p) => (p, false),
    };
    Ok(ctx.ok(&MetricsPage {
        ctx: ctx.clone(),
        study: access.study,
        set,
        rule_text: describe_rule(&rule),
        metrics,
        videos,
        rule,
        margin_value,
        degrees,
    }))
}

/// The comparison form's fields, as query parameters (so a comparison can be bookmarked).
#[derive(Debug, Default, Deserialize)]
#[serde(default)]
struct CompareQuery {
    set: Option<String>,
    test: Option<String>,
    a_group: Option<String>,
    a_video: Option<String>,
    b_group: Option<String>,
    b_video: Option<String>,
    /// An interest area's figure to compare beside the metrics: the area (`person1`, …)
    /// and the figure (`dwell_pct_visible`, …).
    area: Option<String>,
    area_column: Option<String>,
}

impl CompareQuery {
    fn is_empty(&self) -> bool {
        self.a_group.is_none()
            && self.a_video.is_none()
            && self.b_group.is_none()
            && self.b_video.is_none()
    }

    fn selection(
        group: &Option<String>,
        video: &Option<String>,
        side: &'static str,
    ) -> Result<Selection, Invalid> {
        let group = match group.as_deref().unwrap_or("") {
            "" => None,
            g => Some(Group::parse(g).map_err(|_| {
                Invalid::new(side, format!("group must be child or adult, not '{g}'"))
            })?),
        };
        let video_id = match video.as_deref().unwrap_or("") {
            "" => None,
            v => Some(VideoId(v.parse().map_err(|_| {
                Invalid::new(side, format!("video must be a video id, not '{v}'"))
            })?)),
        };
        Ok(Selection {
            group,
            video_id,
            video_kind: None,
        })
    }

    fn request(&self) -> Result<CompareRequest, Invalid> {
        let test = match self.test.as_deref().unwrap_or("welch") {
            "welch" => TestKind::Welch,
            "student" => TestKind::Student,
            "paired" => TestKind::Paired,
            "wilcoxon" => TestKind::Wilcoxon,
            "mann_whitney" => TestKind::MannWhitney,
            other => return Err(Invalid::new("test", format!("unknown test '{other}'"))),
        };
        Ok(CompareRequest {
            set: self
                .set
                .as_deref()
                .map_or(Ok(LabelSet::L5), LabelSet::parse)?,
            test,
            a: Self::selection(&self.a_group, &self.a_video, "a")?,
            b: Self::selection(&self.b_group, &self.b_video, "b")?,
            metrics: Metric::ALL.to_vec(),
            areas: match self.area.as_deref().map(str::trim) {
                None | Some("") => Vec::new(),
                Some(area) => {
                    let raw = self.area_column.as_deref().unwrap_or("dwell_pct_visible");
                    let column = AreaColumn::parse(raw).ok_or_else(|| {
                        Invalid::new(
                            "area_column",
                            format!("'{raw}' is no figure of the interest-area report"),
                        )
                    })?;
                    vec![AreaMeasure {
                        area: area.to_owned(),
                        column,
                    }]
                }
            },
        })
    }
}

/// A metric's row of the comparison page, with its plot.
struct CompareRow {
    title: String,
    /// The value axis's unit.
    unit: &'static str,
    groups: [crate::stats::Group; 2],
    result: Option<crate::stats::TestResult>,
    not_testable: Option<String>,
    p_holm: Option<f64>,
    plot: BoxStrip,
}

#[derive(Template)]
#[template(path = "studies/compare.html")]
struct ComparePage {
    ctx: PageCtx,
    study: Study,
    videos: Vec<Video>,
    request: CompareRequest,
    query: String,
    a_label: String,
    b_label: String,
    rows: Vec<CompareRow>,
    error: Option<String>,
    rule: String,
}

impl ComparePage {
    fn test_name(&self) -> &'static str {
        self.request.test.title()
    }

    /// The metrics Holm's adjustment ran over: those that could be tested.
    fn holm_family(&self) -> usize {
        self.rows.iter().filter(|r| r.result.is_some()).count()
    }

    fn selected_group(&self, side: &str, g: &str) -> bool {
        let s = if side == "a" {
            &self.request.a
        } else {
            &self.request.b
        };
        s.group.map(|x| x.as_str()) == Some(g)
    }

    /// The interest areas a figure can be compared for, (name, words), and whether chosen.
    fn areas(&self) -> Vec<(String, String, bool)> {
        let chosen = self.request.areas.first().map(|a| a.area.as_str());
        crate::gaze::areas::Area::all()
            .into_iter()
            .map(|a| (a.name(), a.words(), chosen == Some(a.name().as_str())))
            .collect()
    }

    /// The report's figures, (slug, title), and whether chosen.
    fn area_columns(&self) -> Vec<(&'static str, &'static str, bool)> {
        let chosen = self.request.areas.first().map(|a| a.column);
        AreaColumn::ALL
            .into_iter()
            .map(|c| (c.slug(), c.title(), chosen == Some(c)))
            .collect()
    }

    fn selected_video(&self, side: &str, v: &VideoId) -> bool {
        let s = if side == "a" {
            &self.request.a
        } else {
            &self.request.b
        };
        s.video_id == Some(*v)
    }
}

impl CompareQuery {
    /// What the page proposes when nothing is chosen: children against adults on the
    /// study's first video.
    fn children_against_adults(videos: &[Video]) -> CompareQuery {
        let first = videos.first().map(|v| v.id.to_string());
        CompareQuery {
            a_group: Some("child".into()),
            b_group: Some("adult".into()),
            a_video: first.clone(),
            b_video: first,
            ..CompareQuery::default()
        }
    }
}

/// The page's rows: each metric's test with a box and strip plot of both selections.
fn compare_rows(c: &Comparison) -> Vec<CompareRow> {
    c.rows
        .iter()
        .map(|m| CompareRow {
            title: m.title.clone(),
            unit: m.unit,
            groups: m.groups,
            result: m.result.clone(),
            not_testable: m.not_testable.clone(),
            p_holm: m.p_holm,
            plot: crate::plot::box_strip(&[
                (c.a_label.clone(), m.a.clone()),
                (c.b_label.clone(), m.b.clone()),
            ]),
        })
        .collect()
}

fn query_string(q: &CompareQuery) -> String {
    let mut s = form_urlencoded::Serializer::new(String::new());
    for (k, v) in [
        ("set", &q.set),
        ("test", &q.test),
        ("a_group", &q.a_group),
        ("a_video", &q.a_video),
        ("b_group", &q.b_group),
        ("b_video", &q.b_video),
        ("area", &q.area),
        ("area_column", &q.area_column),
    ] {
        if let Some(v) = v {
            s.append_pair(k, v);
        }
    }
    s.finish()
}

/// Pick two groups of recordings and a test; see the paper's table, a box and strip plot
/// per metric, and a CSV. Empty, it proposes children against adults on the first video.
#[utoipa::path(get, path = "/studies/{study_id}/compare", tag = "pages",
    params(("study_id" = i64, Path)), responses((status = 200)))]
async fn compare_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(mut q): Query<CompareQuery>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let videos = videos::list(&state.store.db, access.study.id).await?;
    if q.is_empty() {
        q = CompareQuery::children_against_adults(&videos);
    }
    let request = q.request()?;
    let (rows, labels, error) = match run_compare(&state, &access.study, &request).await {
        Ok((c, _)) => (compare_rows(&c), (c.a_label, c.b_label), None),
        Err(HttpError::Invalid(e)) => (
            Vec::new(),
            (request.a.describe(&videos), request.b.describe(&videos)),
            Some(e.message),
        ),
        Err(e) => return Err(e),
    };
    let rule = describe_rule(&rules::rule(&state.store.db, access.study.id).await?);
    Ok(ctx.ok(&ComparePage {
        ctx: ctx.clone(),
        study: access.study,
        videos,
        query: query_string(&q),
        request,
        a_label: labels.0,
        b_label: labels.1,
        rows,
        error,
        rule,
    }))
}

#[utoipa::path(get, path = "/studies/{study_id}/compare.csv", tag = "pages",
    params(("study_id" = i64, Path)), responses((status = 200, content_type = "text/csv")))]
async fn compare_csv_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<CompareQuery>,
) -> HttpResult<Response> {
    let request = q.request()?;
    let (c, _) = run_compare(&state, &access.study, &request).await?;
    Ok(download::csv(
        app::compare::comparison_csv(&c),
        &format!("study-{}-comparison.csv", access.study.id),
    ))
}
