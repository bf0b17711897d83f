//! The interest-area report: per participant × video × area, from fixations over the
//! scene's moving regions, as a page (group means, a plot) and as JSON or CSV with EyeLink
//! Data Viewer's column names; and a recording's scanpath.

use askama::Template;
use axum::extract::State;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Manage, StudyAccess};
use super::download::{self, Format};
use super::error::HttpResult;
use super::extract::{Json, Query};
use super::render::PageCtx;
use crate::app::areas::{self as report, AreaSummary, Ask, Report};
use crate::gaze::areas::{Area, AreaRow, PeriodRule, RULE};
use crate::gaze::fixations::Detection;
use crate::gaze::labels::LabelRule;
use crate::ids::{RecordingId, VideoId};
use crate::store::studies::Study;
use crate::store::videos::{self, Video};
use crate::study::Invalid;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(report_api))
        .routes(routes!(report_page))
        .routes(routes!(fixations_api))
}

/// What a report is asked for. Every field may be left out (or empty, as a form sends it).
#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct AreaQuery {
    /// One video of the study (default: every video).
    video: Option<String>,
    /// `file` (the EyeLink parser's fixations), `ivt` or `idt`; default `file` where the
    /// file has fixation events, else `ivt`.
    method: Option<String>,
    /// I-VT's velocity (°/s, default 30) or I-DT's dispersion (°, default 1).
    threshold: Option<String>,
    /// The shortest fixation (ms, default 100).
    min_duration_ms: Option<String>,
    /// The interest period: from and to this many seconds into the video …
    from_s: Option<String>,
    to_s: Option<String>,
    /// … or the frames where a person does something, as `person2.speaking` (`waving`,
    /// `pointing`, `speaking`).
    #[serde(rename = "while")]
    during: Option<String>,
    /// `json` (default) or `csv`.
    format: Option<String>,
}

/// A form's optional number: empty is none.
fn number(field: &'static str, raw: &Option<String>) -> Result<Option<f64>, Invalid> {
    match raw.as_deref().map(str::trim) {
        None | Some("") => Ok(None),
        Some(v) => v
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .map(Some)
            .ok_or_else(|| Invalid::new(field, "must be a number")),
    }
}

impl AreaQuery {
    fn ask(&self) -> Result<Ask, Invalid> {
        let detection = match self.method.as_deref().map(str::trim) {
            None | Some("") | Some("auto") => None,
            Some(m) => Some(Detection::parse(
                m,
                number("threshold", &self.threshold)?,
                number("min_duration_ms", &self.min_duration_ms)?,
            )?),
        };
        let period = PeriodRule::parse(
            number("from_s", &self.from_s)?,
            number("to_s", &self.to_s)?,
            self.during.as_deref(),
        )?;
        Ok(Ask { detection, period })
    }

    fn video(&self) -> Result<Option<VideoId>, Invalid> {
        match self.video.as_deref().map(str::trim) {
            None | Some("") => Ok(None),
            Some(v) => v
                .parse()
                .map(|id| Some(VideoId(id)))
                .map_err(|_| Invalid::new("video", "must be a video's id")),
        }
    }
}

/// The report of the study's recordings (or one video's) for `q`, the video checked to be
/// the study's.
async fn run(state: &AppState, study: &Study, q: &AreaQuery) -> HttpResult<(Report, Vec<Video>)> {
    let ask = q.ask()?;
    let all = videos::list(&state.store.db, study.id).await?;
    let only = q.video()?;
    if only.is_some_and(|v| !all.iter().any(|x| x.id == v)) {
        // Another study's video is, for this study, no video at all.
        return Err(super::error::HttpError::NotFound("video"));
    }
    Ok((
        report::study_report(&state.store, study.id, only, ask).await?,
        all,
    ))
}

#[derive(Serialize, utoipa::ToSchema)]
struct SceneVersion {
    video_id: VideoId,
    version: i64,
}

#[derive(Serialize, utoipa::ToSchema)]
struct ReportRow {
    recording_id: RecordingId,
    participant: String,
    group: String,
    video_id: VideoId,
    video: String,
    /// How this recording's fixations were found.
    detection: Detection,
    #[serde(flatten)]
    row: AreaRow,
}

/// The report as the API gives it: what produced it, then one row per recording and area.
#[derive(Serialize, utoipa::ToSchema)]
struct AreaReport {
    /// How a fixation is given its area.
    rule: &'static str,
    labelling_rule: LabelRule,
    period: PeriodRule,
    period_words: String,
    scenes: Vec<SceneVersion>,
    rows: Vec<ReportRow>,
}

fn rows(r: &Report) -> Vec<ReportRow> {
    r.recordings
        .iter()
        .flat_map(|rec| {
            rec.rows.iter().map(move |row| ReportRow {
                recording_id: rec.recording.id,
                participant: rec.recording.participant_code.clone(),
                group: rec.recording.participant_group.as_str().to_owned(),
                video_id: rec.recording.video_id,
                video: rec.recording.video_title.clone(),
                detection: rec.detection,
                row: row.clone(),
            })
        })
        .collect()
}

/// Data Viewer's column names where it has the figure; `IA_DWELL_TIME_%_VISIBLE`,
/// `IA_REVISITS`, `IA_AVERAGE_FIX_DURATION` and `IA_VISIBLE_TIME` are gazelab's.
const CSV_HEADER: [&str; 19] = [
    "RECORDING_SESSION_LABEL",
    "GROUP",
    "VIDEO",
    "RECORDING_ID",
    "DETECTION",
    "IA_LABEL",
    "IA_DWELL_TIME",
    "IA_DWELL_TIME_%",
    "IA_DWELL_TIME_%_VISIBLE",
    "IA_FIXATION_COUNT",
    "IA_FIRST_FIXATION_TIME",
    "IA_FIRST_FIXATION_DURATION",
    "IA_RUN_COUNT",
    "IA_REVISITS",
    "IA_FIRST_RUN_DWELL_TIME",
    "IA_AVERAGE_FIX_DURATION",
    "IA_SKIP",
    "IA_VISIBLE_TIME",
    "PERIOD",
];

fn report_csv(r: &Report) -> Vec<u8> {
    let mut w = crate::sheet::Sheet::default();
    w.row(CSV_HEADER);
    let opt = |v: Option<f64>| v.map_or_else(|| ".".to_owned(), |v| format!("{v:.1}"));
    let period = r.period.describe();
    for row in rows(r) {
        let a = &row.row;
        w.row([
            row.participant.clone(),
            row.group.clone(),
            row.video.clone(),
            row.recording_id.to_string(),
            row.detection.describe(),
            a.area.clone(),
            format!("{:.1}", a.dwell_ms),
            format!("{:.2}", a.dwell_pct),
            a.dwell_pct_visible
                .map_or_else(|| ".".into(), |v| format!("{v:.2}")),
            a.fixations.to_string(),
            opt(a.first_fixation_ms),
            opt(a.first_fixation_duration_ms),
            a.runs.to_string(),
            a.revisits.to_string(),
            opt(a.first_run_dwell_ms),
            opt(a.mean_fixation_ms),
            u8::from(a.skipped).to_string(),
            format!("{:.1}", a.visible_ms),
            period.clone(),
        ]);
    }
    w.finish()
}

/// The interest-area report: per recording and area (each region, each person with their
/// hands, elsewhere) dwell time, fixation count, first fixation time and duration, runs,
/// revisits, first-run dwell, mean fixation duration, skipped, time on screen; from the
/// file's fixations or I-VT/I-DT, over the whole video or an interest period.
#[utoipa::path(get, path = "/api/v1/studies/{study_id}/interest-areas", tag = "metrics",
    params(("study_id" = i64, Path), AreaQuery),
    responses((status = 200, body = AreaReport), (status = 200, description = "CSV", content_type = "text/csv"), (status = 422)))]
async fn report_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<AreaQuery>,
) -> HttpResult<Response> {
    let format = Format::negotiate(q.format.as_deref(), &[Format::Json, Format::Csv])?;
    let (r, _) = run(&state, &access.study, &q).await?;
    Ok(match format {
        Format::Json => Json(AreaReport {
            rule: RULE,
            labelling_rule: r.rule,
            period: r.period,
            period_words: r.period.describe(),
            scenes: r
                .scenes
                .iter()
                .map(|&(video_id, version)| SceneVersion { video_id, version })
                .collect(),
            rows: rows(&r),
        })
        .into_response(),
        _ => download::csv(
            report_csv(&r),
            &format!("study-{}-interest-areas.csv", access.study.id),
        ),
    })
}

#[derive(Serialize, utoipa::ToSchema)]
pub(super) struct FixationOut {
    pub onset_ms: f64,
    pub duration_ms: f64,
    /// The mean position of its samples in video pixels.
    pub x: f32,
    pub y: f32,
}

#[derive(Serialize, utoipa::ToSchema)]
struct RecordingFixations {
    recording_id: RecordingId,
    detection: Detection,
    fixations: Vec<FixationOut>,
}

/// A recording's fixations on its video's clock (ms from the video's start) in video
/// pixels: the scanpath's data.
#[utoipa::path(get, path = "/api/v1/recordings/{recording_id}/fixations", tag = "recordings",
    params(("recording_id" = i64, Path), AreaQuery),
    responses((status = 200, body = RecordingFixations)))]
async fn fixations_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(q): Query<AreaQuery>,
) -> HttpResult<Json<RecordingFixations>> {
    let ask = q.ask()?;
    let (r, found) = report::scanpath(
        &state.store,
        RecordingId(access.target),
        access.study.id,
        None,
        ask.detection,
    )
    .await?;
    Ok(Json(RecordingFixations {
        recording_id: r.id,
        detection: found.detection,
        fixations: scanpath_points(&found.fixations),
    }))
}

/// Each fixation's onset, duration and mean position.
pub(super) fn scanpath_points(fixations: &[crate::gaze::areas::VideoFixation]) -> Vec<FixationOut> {
    fixations
        .iter()
        .filter(|f| !f.samples.is_empty())
        .map(|f| {
            let n = f.samples.len() as f32;
            FixationOut {
                onset_ms: f.onset_ms,
                duration_ms: f.duration_ms,
                x: f.samples.iter().map(|s| s.1).sum::<f32>() / n,
                y: f.samples.iter().map(|s| s.2).sum::<f32>() / n,
            }
        })
        .collect()
}

#[derive(Template)]
#[template(path = "studies/areas.html")]
struct ReportPage {
    ctx: PageCtx,
    study: Study,
    videos: Vec<Video>,
    video: Option<VideoId>,
    q: AreaQuery,
    summary: Vec<AreaSummary>,
    recordings: usize,
    /// How the recordings' fixations were found, once per method used.
    detections: Vec<String>,
    period: String,
    rule: &'static str,
    csv_link: String,
    json_link: String,
}

impl ReportPage {
    fn chosen(video: &Option<VideoId>, id: &VideoId) -> bool {
        *video == Some(*id)
    }

    fn words(area: &Area) -> String {
        area.words()
    }

    fn ms(v: &Option<f64>) -> String {
        v.map_or_else(|| "–".into(), |v| format!("{v:.0}"))
    }

    fn pct(v: &Option<f64>) -> String {
        v.map_or_else(|| "–".into(), |v| format!("{v:.1}\u{a0}%"))
    }

    /// A bar's width for a share in percent, 0 to 100 px.
    fn bar(v: &Option<f64>) -> f64 {
        v.unwrap_or(0.0).clamp(0.0, 100.0)
    }

    fn field(v: &Option<String>) -> &str {
        v.as_deref().unwrap_or_default()
    }
}

/// The report's page: per area the group means (dwell, dwell % of the time on screen,
/// fixations, first fixation time, skipped), the settings in a form, CSV and JSON links.
#[utoipa::path(get, path = "/studies/{study_id}/interest-areas", tag = "pages",
    params(("study_id" = i64, Path), AreaQuery), responses((status = 200)))]
async fn report_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
    Query(q): Query<AreaQuery>,
) -> HttpResult<Response> {
    let (r, videos) = run(&state, &access.study, &q).await?;
    let mut detections: Vec<String> = r
        .recordings
        .iter()
        .map(|x| x.detection.describe())
        .collect();
    detections.sort();
    detections.dedup();
    // The page's settings, carried into its CSV link.
    let mut query = form_urlencoded::Serializer::new(String::new());
    for (k, v) in [
        ("video", &q.video),
        ("method", &q.method),
        ("threshold", &q.threshold),
        ("min_duration_ms", &q.min_duration_ms),
        ("from_s", &q.from_s),
        ("to_s", &q.to_s),
        ("while", &q.during),
    ] {
        if let Some(v) = v.as_deref().filter(|v| !v.trim().is_empty()) {
            query.append_pair(k, v);
        }
    }
    let query = query.finish();
    Ok(ctx.ok(&ReportPage {
        ctx: ctx.clone(),
        video: q.video()?,
        summary: report::summary(&r),
        recordings: r.recordings.len(),
        detections,
        period: r.period.describe(),
        rule: RULE,
        csv_link: format!(
            "/api/v1/studies/{}/interest-areas?format=csv{}{query}",
            access.study.id,
            if query.is_empty() { "" } else { "&" }
        ),
        json_link: format!(
            "/api/v1/studies/{}/interest-areas{}{query}",
            access.study.id,
            if query.is_empty() { "" } else { "?" }
        ),
        study: access.study,
        videos,
        q,
    }))
}

/// The timeline page's scanpath: which recording, from when to when.
#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ScanpathQuery {
    /// The recording whose fixations to draw.
    pub scanpath: Option<String>,
    /// Seconds into the video (default 0 and 10 s later).
    pub from_s: Option<String>,
    pub to_s: Option<String>,
    /// `file`, `ivt` or `idt` (default: the file's where it has them).
    pub method: Option<String>,
}

/// A scanpath drawn over a video frame: one circle per fixation (its area proportional to
/// the duration), numbered and joined in order.
pub struct Scanpath {
    pub recording: RecordingId,
    pub code: String,
    pub from_s: f64,
    pub to_s: f64,
    pub detection: String,
    /// (x, y, radius in video pixels, number, onset s, duration ms).
    pub circles: Vec<(f32, f32, f32, usize, f64, f64)>,
    /// The polyline through them, as SVG points.
    pub path: String,
}

/// The scanpath a timeline page asks for, if any: a recording of `video` in `study`.
pub(super) async fn scanpath_for(
    state: &AppState,
    study: crate::ids::StudyId,
    video: &Video,
    q: &ScanpathQuery,
) -> HttpResult<Option<Scanpath>> {
    let Some(id) = q
        .scanpath
        .as_deref()
        .map(str::trim)
        .filter(|s| !s.is_empty())
    else {
        return Ok(None);
    };
    let id = RecordingId(
        id.parse()
            .map_err(|_| Invalid::new("scanpath", "must be a recording's id"))?,
    );
    let detection = AreaQuery {
        method: q.method.clone(),
        ..AreaQuery::default()
    }
    .ask()?
    .detection;
    let from_s = number("from_s", &q.from_s)?.unwrap_or(0.0).max(0.0);
    let to_s = number("to_s", &q.to_s)?.unwrap_or(from_s + 10.0);
    if to_s <= from_s {
        return Err(Invalid::new("to_s", "must be after from_s").into());
    }
    let (r, found) = report::scanpath(&state.store, id, study, Some(video.id), detection).await?;
    // A 300 ms fixation is a circle of 2.5 % of the picture's width.
    let scale = video.width as f32 * 0.025 / 300f32.sqrt();
    let points: Vec<FixationOut> = scanpath_points(&found.fixations)
        .into_iter()
        .filter(|f| f.onset_ms >= from_s * 1000.0 && f.onset_ms < to_s * 1000.0)
        .collect();
    let circles = points
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let r = (f.duration_ms as f32).sqrt() * scale;
            (f.x, f.y, r, i + 1, f.onset_ms / 1000.0, f.duration_ms)
        })
        .collect();
    let path = points
        .iter()
        .map(|f| format!("{:.1},{:.1}", f.x, f.y))
        .collect::<Vec<_>>()
        .join(" ");
    Ok(Some(Scanpath {
        recording: r.id,
        code: r.participant_code,
        from_s,
        to_s,
        detection: found.detection.describe(),
        circles,
        path,
    }))
}
