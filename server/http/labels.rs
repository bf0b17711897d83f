//! Gaze labels: a recording's label per frame (JSON or CSV), the study's labelling rule,
//! and a video's timeline page (one row of labels per participant under the video).

use askama::Template;
use axum::extract::State;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::{Manage, StudyAccess};
use super::download::Format;
use super::error::HttpResult;
use super::extract::{Form, Json, Query};
use super::render::{PageCtx, redirect};
use super::{AppState, download};
use crate::app;
use crate::gaze::labels::{self, LabelRule, LabelSet, Margin};
use crate::ids::{RecordingId, VideoId};
use crate::store::labels as rules;
use crate::store::studies::Study;
use crate::store::videos::{self, Video};
use crate::study::{Group, Invalid};

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(labels_api))
        .routes(routes!(get_rule, put_rule))
        .routes(routes!(rule_page))
        .routes(routes!(timeline_page))
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct SetQuery {
    /// `L5` (default) or `L13`.
    pub set: Option<String>,
    /// `json` (default) or `csv`.
    pub format: Option<String>,
}

impl SetQuery {
    pub fn set(&self) -> Result<LabelSet, Invalid> {
        self.set
            .as_deref()
            .map_or(Ok(LabelSet::L5), LabelSet::parse)
    }
}

/// A recording's labels and the rule, scene version and margin that produced them.
#[derive(Serialize, utoipa::ToSchema)]
struct Labels {
    recording_id: RecordingId,
    video_id: VideoId,
    set: LabelSet,
    /// The set's label names, in order.
    labels: Vec<String>,
    rule: LabelRule,
    /// The rule's margin in this video's pixels.
    margin_px: f64,
    /// The annotation (the video's reference) whose regions labelled it, and its version.
    annotation_id: Option<crate::ids::AnnotationId>,
    scene_version: i64,
    /// Per frame: a label name, `none`, or null where the gaze is missing.
    frames: Vec<Option<String>>,
}

#[utoipa::path(get, path = "/api/v1/recordings/{recording_id}/labels", tag = "labels",
    params(("recording_id" = i64, Path), SetQuery),
    responses((status = 200, body = Labels), (status = 200, description = "CSV: frame,label,x,y", content_type = "text/csv")))]
async fn labels_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<SetQuery>,
) -> HttpResult<Response> {
    let set = q.set()?;
    let id = RecordingId(access.target);
    let l = app::labels::recording_labels(&state.store, id).await?;
    let names: Vec<Option<String>> = l.labels.iter().map(|x| labels::name(*x, set)).collect();
    match Format::negotiate(q.format.as_deref(), &[Format::Json, Format::Csv])? {
        Format::Json => Ok(Json(Labels {
            recording_id: id,
            video_id: l.video.id,
            set,
            labels: set.names(),
            rule: l.rule,
            margin_px: l.margin_px,
            annotation_id: l.annotation_id,
            scene_version: l.scene_version,
            frames: names,
        })
        .into_response()),
        _ => {
            let mut out = String::from("frame,label,x,y\n");
            for (k, (name, f)) in names.iter().zip(&l.frames).enumerate() {
                let num = |v: Option<f32>| v.map(|v| format!("{v:.2}")).unwrap_or_default();
                out.push_str(&format!(
                    "{k},{},{},{}\n",
                    name.as_deref().unwrap_or(""),
                    num(f.x),
                    num(f.y)
                ));
            }
            Ok(download::csv(
                out,
                &format!("recording-{id}-labels-{set:?}.csv"),
            ))
        }
    }
}

/// The study's labelling rule (the default until one is saved).
#[utoipa::path(get, path = "/api/v1/studies/{study_id}/labelling", tag = "labels",
    params(("study_id" = i64, Path)), responses((status = 200, body = LabelRule)))]
async fn get_rule(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
) -> HttpResult<Json<LabelRule>> {
    Ok(Json(rules::rule(&state.store.db, access.study.id).await?))
}

/// Changes the rule; every label, metric and comparison uses it from then on.
#[utoipa::path(put, path = "/api/v1/studies/{study_id}/labelling", tag = "labels",
    params(("study_id" = i64, Path)), request_body = LabelRule,
    responses((status = 200, body = LabelRule), (status = 422)))]
async fn put_rule(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Json(rule): Json<LabelRule>,
) -> HttpResult<Json<LabelRule>> {
    rule.validate()?;
    rules::set_rule(&state.store.db, access.study.id, &rule).await?;
    Ok(Json(rule))
}

#[derive(Deserialize)]
struct RuleForm {
    margin_unit: String,
    margin_value: String,
    screen_width_mm: String,
    viewing_distance_mm: String,
    /// Empty: the paper's rule.
    #[serde(default)]
    split_runs_after_ms: String,
}

fn number(field: &'static str, text: &str) -> Result<f64, Invalid> {
    text.trim()
        .parse()
        .map_err(|_| Invalid::new(field, format!("must be a number, not '{text}'")))
}

#[utoipa::path(post, path = "/studies/{study_id}/labelling", tag = "pages", params(("study_id" = i64, Path)), responses((status = 303)))]
async fn rule_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Form(form): Form<RuleForm>,
) -> HttpResult<Response> {
    let value = number("margin_value", &form.margin_value)?;
    let rule = LabelRule {
        margin: match form.margin_unit.as_str() {
            "degrees" => Margin::Degrees(value),
            "pixels" => Margin::Pixels(value),
            other => {
                return Err(Invalid::new(
                    "margin_unit",
                    format!("must be degrees or pixels, not '{other}'"),
                )
                .into());
            }
        },
        screen_width_mm: number("screen_width_mm", &form.screen_width_mm)?,
        viewing_distance_mm: number("viewing_distance_mm", &form.viewing_distance_mm)?,
        split_runs_after_ms: match form.split_runs_after_ms.trim() {
            "" => None,
            text => Some(number("split_runs_after_ms", text)?),
        },
    };
    rule.validate()?;
    rules::set_rule(&state.store.db, access.study.id, &rule).await?;
    Ok(redirect(
        &format!("/studies/{}/metrics", access.study.id),
        Some("Labelling rule saved: labels, metrics and comparisons now use it."),
    ))
}

/// One participant's row of the timeline.
pub struct TimelineRow {
    pub recording_id: RecordingId,
    pub code: String,
    pub y: f32,
    pub runs: Vec<(f32, f32, &'static str, String)>,
}

#[derive(Template)]
#[template(path = "videos/timeline.html")]
struct TimelinePage {
    ctx: PageCtx,
    study: Study,
    video: Video,
    set: LabelSet,
    timeline: Timeline,
    rule: String,
    /// The scanpath asked for, and the query that asked (to fill its form).
    scanpath: Option<super::areas::Scanpath>,
    asked: super::areas::ScanpathQuery,
}

impl TimelinePage {
    fn field(v: &Option<String>) -> &str {
        v.as_deref().unwrap_or_default()
    }

    fn picked(&self, id: &RecordingId) -> bool {
        self.scanpath.as_ref().is_some_and(|s| s.recording == *id)
    }
}

const ROW_H: f32 = 14.0;
const GROUP_GAP: f32 = 22.0;

/// The rows of a timeline (`web/templates/videos/rows.html`): children's, then adults',
/// starting at `top`, with the label colours' legend and the height they take.
pub struct Timeline {
    pub legend: Vec<(String, &'static str)>,
    pub groups: Vec<(String, f32, Vec<TimelineRow>)>,
    pub height: f32,
    /// The time axis under the rows: (position, seconds).
    pub ticks: Vec<(f32, String)>,
}

/// A row's coloured runs of labels over the video's width (0–1000).
pub fn runs(indices: &[Option<usize>], set: LabelSet) -> Vec<(f32, f32, &'static str, String)> {
    let names = set.names();
    crate::plot::label_runs(indices)
        .into_iter()
        .map(|(x, w, i)| (x, w, crate::plot::label_colour(set, i), names[i].clone()))
        .collect()
}

pub fn timeline(labelled: &[app::labels::Labelled], set: LabelSet, top: f32) -> Timeline {
    let mut groups: Vec<(String, f32, Vec<TimelineRow>)> = Vec::new();
    let mut y = top;
    for (group, title) in [(Group::Child, "Children"), (Group::Adult, "Adults")] {
        let mut rows = Vec::new();
        let start = y;
        y += GROUP_GAP;
        for l in labelled
            .iter()
            .filter(|l| l.recording.participant_group == group)
        {
            rows.push(TimelineRow {
                recording_id: l.recording.id,
                code: l.recording.participant_code.clone(),
                y,
                runs: runs(&labels::indices(&l.labels, set), set),
            });
            y += ROW_H;
        }
        if rows.is_empty() {
            y = start;
        } else {
            groups.push((title.to_owned(), start, rows));
        }
    }
    let legend = set
        .names()
        .into_iter()
        .enumerate()
        .map(|(i, n)| (n, crate::plot::label_colour(set, i)))
        .collect();
    let seconds = labelled
        .first()
        .map_or(0.0, |l| l.video.frame_count as f64 / l.video.fps);
    Timeline {
        legend,
        groups,
        height: y.max(top + ROW_H),
        ticks: crate::plot::time_ticks(seconds),
    }
}

/// Where everyone looked over the video: one row of labels per participant, children and
/// adults apart, under the playing video with a cursor; a row's gaze dot on click.
#[utoipa::path(get, path = "/videos/{video_id}/timeline", tag = "pages",
    params(("video_id" = i64, Path), SetQuery, super::areas::ScanpathQuery), responses((status = 200)))]
async fn timeline_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<SetQuery>,
    Query(asked): Query<super::areas::ScanpathQuery>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let set = q.set()?;
    let video = videos::get(&state.store.db, VideoId(access.target)).await?;
    let (rule, labelled) =
        app::labels::study_labels(&state.store, access.study.id, Some(video.id)).await?;
    let timeline = timeline(&labelled, set, 0.0);
    let scanpath = super::areas::scanpath_for(&state, access.study.id, &video, &asked).await?;
    Ok(ctx.ok(&TimelinePage {
        ctx: ctx.clone(),
        study: access.study,
        video,
        set,
        timeline,
        rule: describe_rule(&rule),
        scanpath,
        asked,
    }))
}

/// "1° (at 600 mm from a 531 mm wide screen)", for pages.
pub fn describe_rule(rule: &LabelRule) -> String {
    let margin = match rule.margin {
        Margin::Degrees(d) => format!(
            "margin {d}° of visual angle (screen {} mm wide at {} mm)",
            rule.screen_width_mm, rule.viewing_distance_mm
        ),
        Margin::Pixels(p) => format!("margin {p} screen pixels"),
    };
    let runs = match rule.split_runs_after_ms {
        None => "runs bridge missing and none frames (the paper's rule)".to_owned(),
        Some(ms) => format!("runs end at gaps over {ms} ms"),
    };
    format!("{margin}; {runs}")
}
