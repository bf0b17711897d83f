//! A video's annotation: the scene document (versioned), and its dense regions and
//! features as JSON, CSV or NumPy `.npy`.

use std::path::PathBuf;

use axum::extract::{DefaultBodyLimit, Request, State};
use axum::response::Response;
use serde::{Deserialize, Serialize};
use utoipa_axum::router::{OpenApiRouter, UtoipaMethodRouterExt};
use utoipa_axum::routes;

use super::auth::{Annotate, StudyAccess, View};
use super::download::Format;
use super::error::{HttpError, HttpResult};
use super::extract::{Json, Query};
use super::scene_access::{SceneAccess, Target, kept, query_of, target};
use super::versions::Versioned;
use super::{AppState, upload};
use crate::app::annotations::{self, Need};
use crate::ids::{AnnotationId, VideoId};
use crate::scene::cvat::CvatTrack;
use crate::scene::{Edit, FEATURES, REGIONS, Scene, Slot, feature_rows, region_rows};
use crate::store::annotations::Annotation;
use crate::store::scenes::SaveKind;
use crate::store::{scenes, videos};
use crate::study::Invalid;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(annotate_page))
        // The CVAT routes stream the file under the upload limit themselves.
        .routes(routes!(cvat_page, cvat_preview_page).layer(DefaultBodyLimit::disable()))
        .routes(routes!(cvat_import_page))
        .routes(routes!(get_scene, put_scene, patch_scene))
        .routes(routes!(get_regions))
        .routes(routes!(get_features))
        .routes(routes!(export_cvat, import_cvat).layer(DefaultBodyLimit::disable()))
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct Which {
    /// A kept version (the scene's history); the current one without it.
    version: Option<i64>,
}

/// The scene's tracks as CVAT for video 1.1 XML: the current version, or a kept one.
#[utoipa::path(get, path = "/api/v1/videos/{video_id}/scene/cvat", tag = "scenes",
    params(("video_id" = i64, Path), Which, Target), responses((status = 200, content_type = "application/xml"), (status = 404)))]
async fn export_cvat(
    State(state): State<AppState>,
    on: SceneAccess<View>,
    Query(which): Query<Which>,
) -> HttpResult<Response> {
    let id = on.video();
    let video = videos::get(&state.store.db, id).await?;
    let scene = match which.version {
        None => on.current(&state).await?.1,
        Some(v) => kept(&state, &on.access, v).await?.1,
    };
    let (width, height, frames) = (
        video.width as u32,
        video.height as u32,
        video.frame_count as u32,
    );
    let xml =
        crate::app::compute::run(move || crate::scene::cvat::export(&scene, width, height, frames))
            .await?;
    Ok(Format::Xml.file(xml.into_bytes(), &format!("video-{id}-cvat.xml")))
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct CvatImport {
    /// The scene version the import replaces (409 when someone saved since).
    version: i64,
    /// JSON object from CVAT track id or label to our slot, e.g. `{"0": "person1.body",
    /// "dog": "box"}`; unmapped labels are guessed from their names.
    mapping: Option<String>,
}

#[derive(Serialize, utoipa::ToSchema)]
struct CvatImported {
    version: i64,
    report: crate::scene::cvat::ImportReport,
}

/// Reads a CVAT export from an uploaded file as a stream, off the async threads.
async fn read_cvat(path: PathBuf) -> HttpResult<Vec<CvatTrack>> {
    let read = tokio::task::spawn_blocking(move || {
        let file = std::fs::File::open(path)?;
        Ok::<_, std::io::Error>(crate::scene::cvat::parse_reader(std::io::BufReader::new(
            file,
        )))
    })
    .await
    .map_err(HttpError::internal)?
    .map_err(HttpError::internal)?;
    read.map_err(|e| Invalid::new("file", e.to_string()).into())
}

/// Replaces the scene's tracks with those of a CVAT for video 1.1 export (the request body,
/// up to the upload limit), and the states of the persons whose body boxes carry state
/// attributes (`waving`, `distance_m`, …).
#[utoipa::path(post, path = "/api/v1/videos/{video_id}/scene/cvat", tag = "scenes",
    request_body(content = upload::FileBody, content_type = "application/xml", description = "the CVAT for video 1.1 export"),
    params(("video_id" = i64, Path), CvatImport, Target), responses((status = 200, body = CvatImported), (status = 409), (status = 413), (status = 422)))]
async fn import_cvat(
    State(state): State<AppState>,
    on: SceneAccess<Annotate>,
    Query(q): Query<CvatImport>,
    request: Request,
) -> HttpResult<Json<CvatImported>> {
    let file = upload::receive_body(&state, request, "the CVAT XML").await?;
    let mapping: std::collections::BTreeMap<String, String> = match q.mapping.as_deref() {
        None | Some("") => Default::default(),
        Some(json) => {
            serde_json::from_str(json).map_err(|e| Invalid::new("mapping", e.to_string()))?
        }
    };
    let tracks = read_cvat(file.path().to_owned()).await?;
    drop(file);
    let (_, now) = on.current(&state).await?;
    let (scene, report) = crate::scene::cvat::import(&tracks, &mapping)
        .into_scene(now)
        .map_err(|e| Invalid::new("mapping", e.to_string()))?;
    let saved = save(&state, &on, q.version, scene, SaveKind::Import).await?;
    Ok(Json(CvatImported {
        version: saved.0.version,
        report,
    }))
}

/// The reference scene (labels, metrics and datasets use it), or with `annotation` one of
/// the video's annotations the caller may read.
#[utoipa::path(get, path = "/api/v1/videos/{video_id}/scene", tag = "scenes",
    params(("video_id" = i64, Path), Target), responses((status = 200, body = Versioned), (status = 404)))]
async fn get_scene(
    State(state): State<AppState>,
    on: SceneAccess<View>,
) -> HttpResult<Json<Versioned>> {
    let (version, scene) = on.current(&state).await?;
    Ok(Json(Versioned {
        version,
        scene,
        annotation_id: on.open.map(|a| a.id),
    }))
}

/// Replaces the scene (the reference, or the caller's own `annotation`). The body names
/// the version it was edited from; if someone saved since, the answer is 409 and nothing
/// changes. A bad document is refused whole; another annotator's annotation is 403.
#[utoipa::path(put, path = "/api/v1/videos/{video_id}/scene", tag = "scenes", request_body = Versioned,
    params(("video_id" = i64, Path), Target), responses((status = 200, body = Versioned), (status = 403), (status = 409), (status = 422)))]
async fn put_scene(
    State(state): State<AppState>,
    on: SceneAccess<Annotate>,
    Json(body): Json<Versioned>,
) -> HttpResult<Json<Versioned>> {
    save(&state, &on, body.version, body.scene, SaveKind::Save).await
}

async fn save(
    state: &AppState,
    on: &SceneAccess<Annotate>,
    version: i64,
    scene: Scene,
    kind: SaveKind,
) -> HttpResult<Json<Versioned>> {
    let id = on.video();
    let video = videos::get(&state.store.db, id).await?;
    let scene = scene
        .validate(
            video.width as f32,
            video.height as f32,
            video.frame_count as u32,
        )
        .map_err(|e| Invalid::new("scene", e.to_string()))?;
    let (annotation, version) = scenes::put(
        &state.store.db,
        id,
        on.open.as_ref().map(|a| a.id),
        version,
        &scene,
        on.access.user.id,
        kind,
    )
    .await?;
    Ok(Json(Versioned {
        version,
        scene,
        annotation_id: Some(annotation),
    }))
}

#[derive(Deserialize, utoipa::ToSchema)]
struct Edits {
    /// The version the edits apply to.
    version: i64,
    edits: Vec<Edit>,
}

/// Small edits for autosave (set or delete a keyframe or state keyframe), applied to the
/// stored scene of `version`: cheap to send, and refused with 409 when someone saved since.
#[utoipa::path(patch, path = "/api/v1/videos/{video_id}/scene", tag = "scenes", request_body = Edits,
    params(("video_id" = i64, Path), Target), responses((status = 200, body = Versioned), (status = 403), (status = 409), (status = 422)))]
async fn patch_scene(
    State(state): State<AppState>,
    on: SceneAccess<Annotate>,
    Json(body): Json<Edits>,
) -> HttpResult<Json<Versioned>> {
    let (now, mut scene) = on.current(&state).await?;
    // Stale edits are refused before they are tried on a scene they were not made for.
    if now != body.version {
        return Err(scenes::stale(now, body.version).into());
    }
    for edit in body.edits {
        scene
            .apply(edit)
            .map_err(|e| Invalid::new("edits", e.to_string()))?;
    }
    save(&state, &on, body.version, scene, SaveKind::Autosave).await
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct FormatQuery {
    /// `json` (default), `csv` or `npy`.
    format: Option<String>,
}

/// What the dense per-frame tables are offered as.
const DENSE: &[Format] = &[Format::Json, Format::Csv, Format::Npy];

async fn dense_inputs(state: &AppState, id: VideoId) -> HttpResult<(Scene, u32)> {
    let video = videos::get(&state.store.db, id).await?;
    let (_, scene) = scenes::get(&state.store.db, id).await?;
    Ok((scene, video.frame_count as u32))
}

/// Every slot's box per frame (L13 order); `.npy` is float32 [frames, 13, 4] (x, y, w, h),
/// NaN where not visible. Streamed as it is made, in any format: a million-frame video's
/// table never lies in memory whole.
#[utoipa::path(get, path = "/api/v1/videos/{video_id}/regions", tag = "scenes",
    params(("video_id" = i64, Path), FormatQuery), responses((status = 200, description = "JSON, CSV or .npy")))]
async fn get_regions(
    State(state): State<AppState>,
    access: StudyAccess<View>,
    Query(f): Query<FormatQuery>,
) -> HttpResult<Response> {
    let id = VideoId(access.target);
    let format = Format::negotiate(f.format.as_deref(), DENSE)?;
    let (scene, frames) = dense_inputs(&state, id).await?;
    let chunks = crate::app::compute::stream(move |out| {
        let rows = region_rows(&scene, frames);
        match format {
            Format::Json => {
                let slots: Vec<String> = Slot::ALL.iter().map(|s| s.name()).collect();
                json_rows(out, frames, ("slots", &slots), rows)
            }
            Format::Csv => crate::scene::table::write_regions_csv(rows, out),
            _ => crate::npy::write_f32(
                out,
                &[frames as usize, REGIONS, 4],
                rows.flatten()
                    .flat_map(|r| r.map_or([f32::NAN; 4], |r| [r.x, r.y, r.w, r.h])),
            ),
        }
    })
    .await?;
    let name = format!("video-{id}-regions.{}", format.extension());
    Ok(format.streamed(chunks, (format != Format::Json).then_some(name.as_str())))
}

/// `{"frame_count": …, "<names>": […], "frames": [row, …]}` written row by row.
fn json_rows<R: serde::Serialize>(
    out: &mut dyn std::io::Write,
    frames: u32,
    (key, names): (&str, &[String]),
    rows: impl Iterator<Item = R>,
) -> std::io::Result<()> {
    write!(out, "{{\"frame_count\":{frames},\"{key}\":")?;
    serde_json::to_writer(&mut *out, names)?;
    out.write_all(b",\"frames\":[")?;
    for (k, row) in rows.enumerate() {
        if k > 0 {
            out.write_all(b",")?;
        }
        serde_json::to_writer(&mut *out, &row)?;
    }
    out.write_all(b"]}")
}

/// The 28 scene features per frame (person-major); `.npy` is float32 [frames, 28]. Streamed
/// as it is made, like the regions.
#[utoipa::path(get, path = "/api/v1/videos/{video_id}/features", tag = "scenes",
    params(("video_id" = i64, Path), FormatQuery), responses((status = 200, description = "JSON, CSV or .npy")))]
async fn get_features(
    State(state): State<AppState>,
    access: StudyAccess<View>,
    Query(f): Query<FormatQuery>,
) -> HttpResult<Response> {
    let id = VideoId(access.target);
    let format = Format::negotiate(f.format.as_deref(), DENSE)?;
    let (scene, frames) = dense_inputs(&state, id).await?;
    let chunks = crate::app::compute::stream(move |out| {
        let rows = feature_rows(&scene, frames);
        match format {
            Format::Json => {
                let names = crate::scene::table::feature_names();
                json_rows(out, frames, ("names", &names), rows)
            }
            Format::Csv => crate::scene::table::write_features_csv(rows, out),
            _ => crate::npy::write_f32(out, &[frames as usize, FEATURES], rows.flatten()),
        }
    })
    .await?;
    let name = format!("video-{id}-features.{}", format.extension());
    Ok(format.streamed(chunks, (format != Format::Json).then_some(name.as_str())))
}

#[derive(askama::Template)]
#[template(path = "videos/annotate.html")]
struct AnnotatePage {
    ctx: crate::http::render::PageCtx,
    study: crate::store::studies::Study,
    video: crate::store::videos::Video,
    /// (code, words) per slot, in L13 order.
    slots: Vec<(String, String)>,
    /// The annotation open here (none: the video's first save starts its reference).
    open: Option<Annotation>,
    /// `?annotation=N` for the open annotation's URLs (empty for the reference-to-be).
    query: String,
    /// Whether the caller may change it; otherwise the page only shows it.
    editable: bool,
    /// The caller's own annotation, when the one open is someone else's.
    own: Option<Annotation>,
    /// Whether the annotation open is the caller's.
    mine: bool,
    /// The open annotation's id (0: none).
    open_id: i64,
    /// The annotations the caller may see, for the switcher.
    annotations: Vec<Annotation>,
    /// Another annotation drawn read-only over this one (dashed), and its scene's URL.
    compare: Option<(Annotation, String)>,
    /// The frame to open at.
    frame: i64,
    manager: bool,
    /// The open annotation's kept versions, newest first (the history panel).
    versions: Vec<super::versions::VersionRow>,
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
struct AnnotateQuery {
    /// The annotation to open: the caller's own (annotators) or the reference without it.
    annotation: Option<AnnotationId>,
    /// Another annotation to draw dashed and read-only beside it.
    compare: Option<AnnotationId>,
    /// The frame to open at.
    frame: Option<i64>,
}

/// The annotator: the video with a drawing overlay, per-track timelines, the persons'
/// states, keyboard control and autosave through `PATCH …/scene`; another annotation can
/// be drawn over it, dashed and read-only (`compare`).
#[utoipa::path(get, path = "/videos/{video_id}/annotate", tag = "pages",
    params(("video_id" = i64, Path), AnnotateQuery), responses((status = 200), (status = 404)))]
async fn annotate_page(
    State(state): State<AppState>,
    access: StudyAccess<Annotate>,
    Query(q): Query<AnnotateQuery>,
    ctx: crate::http::render::PageCtx,
) -> HttpResult<Response> {
    let id = VideoId(access.target);
    let video = videos::get(&state.store.db, id).await?;
    let manager = access.user.role.runs_studies();
    let own = crate::store::annotations::of_owner(&state.store.db, id, access.user.id).await?;
    let open = match (q.annotation, &own) {
        (Some(n), _) => target(&state, &access, Some(n), Need::Read).await?,
        (None, Some(own)) if !manager => Some(own.clone()),
        (None, _) => target(&state, &access, None, Need::Read).await?,
    };
    let editable = open
        .as_ref()
        .is_none_or(|a| annotations::may(&access.user, a, Need::Edit));
    let compare = match q.compare {
        Some(n) => {
            let other = target(&state, &access, Some(n), Need::Read)
                .await?
                .ok_or(HttpError::NotFound("annotation"))?;
            let url = format!("/api/v1/videos/{id}/scene?annotation={n}");
            Some((other, url))
        }
        None => None,
    };
    let versions = match &open {
        Some(a) => super::versions::rows(&state, a.id).await?,
        None => Vec::new(),
    };
    let mine = open
        .as_ref()
        .is_some_and(|a| a.owner_id == Some(access.user.id));
    let own = own.filter(|o| open.as_ref().is_none_or(|a| a.id != o.id));
    Ok(ctx.ok(&AnnotatePage {
        ctx: ctx.clone(),
        annotations: annotations::visible(&state.store, &access.user, id).await?,
        study: access.study,
        frame: q
            .frame
            .unwrap_or(0)
            .clamp(0, (video.frame_count - 1).max(0)),
        video,
        slots: Slot::ALL.iter().map(|s| (s.name(), s.title())).collect(),
        query: query_of(open.as_ref()),
        open_id: open.as_ref().map_or(0, |a| a.id.0),
        open,
        editable,
        own,
        mine,
        compare,
        manager,
        versions,
    }))
}

/// One CVAT track on the mapping form.
struct CvatRow {
    id: String,
    label: String,
    keyframes: usize,
    attributes: Vec<String>,
    guess: String,
}

#[derive(askama::Template)]
#[template(path = "videos/cvat.html")]
struct CvatPage {
    ctx: crate::http::render::PageCtx,
    study: crate::store::studies::Study,
    video: crate::store::videos::Video,
    /// `?annotation=N` of the annotation imported into (empty: the reference).
    query: String,
    version: i64,
    slots: Vec<String>,
    rows: Vec<CvatRow>,
    /// The name the file read in step 2 is kept under until step 3 imports it.
    upload: String,
    error: Option<String>,
}

/// What step 2 made of the chosen file: its tracks and where it is kept, or why it is not
/// a CVAT for video export.
type CvatRead = Result<(Vec<CvatTrack>, String), String>;

async fn cvat_form(
    state: &AppState,
    on: SceneAccess<Annotate>,
    ctx: crate::http::render::PageCtx,
    read: Option<CvatRead>,
) -> HttpResult<Response> {
    let video = videos::get(&state.store.db, on.video()).await?;
    let (version, _) = on.current(state).await?;
    let (rows, error, upload) = match read {
        None => (Vec::new(), None, String::new()),
        Some(read) => match read {
            Ok((tracks, upload)) => {
                let rows = tracks
                    .iter()
                    .map(|t| {
                        let mut attributes: Vec<String> = t
                            .keyframes
                            .iter()
                            .flat_map(|b| b.attributes.iter().map(|a| a.0.clone()))
                            .collect();
                        attributes.sort();
                        attributes.dedup();
                        CvatRow {
                            id: t.id.clone(),
                            label: t.label.clone(),
                            keyframes: t.keyframes.len(),
                            attributes,
                            guess: crate::scene::cvat::guess_slot(&t.label)
                                .map_or_else(|| crate::scene::cvat::SKIP.to_owned(), |s| s.name()),
                        }
                    })
                    .collect();
                (rows, None, upload)
            }
            Err(e) => (Vec::new(), Some(e), String::new()),
        },
    };
    let page = CvatPage {
        ctx: ctx.clone(),
        query: on.query(),
        study: on.access.study,
        video,
        version,
        slots: Slot::ALL.iter().map(|s| s.name()).collect(),
        rows,
        upload,
        error,
    };
    Ok(ctx.form(&page.error.clone(), &page))
}

/// Import from CVAT, step 1: choose the "CVAT for video 1.1" export.
#[utoipa::path(get, path = "/videos/{video_id}/cvat", tag = "pages",
    params(("video_id" = i64, Path), Target), responses((status = 200), (status = 403)))]
async fn cvat_page(
    State(state): State<AppState>,
    on: SceneAccess<Annotate>,
    ctx: crate::http::render::PageCtx,
) -> HttpResult<Response> {
    cvat_form(&state, on, ctx, None).await
}

/// Step 2: each CVAT track with the slot guessed from its name, to confirm or change.
#[utoipa::path(post, path = "/videos/{video_id}/cvat", tag = "pages",
    params(("video_id" = i64, Path), Target), responses((status = 200), (status = 403), (status = 422)))]
async fn cvat_preview_page(
    State(state): State<AppState>,
    on: SceneAccess<Annotate>,
    ctx: crate::http::render::PageCtx,
    request: Request,
) -> HttpResult<Response> {
    let upload = upload::receive(&state, request, "a CVAT XML file").await?;
    let read = match read_cvat(upload.file.path().to_owned()).await {
        Ok(tracks) => Ok((
            tracks,
            state
                .store
                .blobs
                .keep(upload.file, on.access.user.id)
                .await
                .map_err(HttpError::internal)?,
        )),
        Err(HttpError::Invalid(invalid)) => Err(invalid.message),
        Err(e) => return Err(e),
    };
    cvat_form(&state, on, ctx, Some(read)).await
}

/// Step 3: import with the chosen mapping, then back to the annotator.
#[utoipa::path(post, path = "/videos/{video_id}/cvat/import", tag = "pages",
    params(("video_id" = i64, Path), Target), responses((status = 303), (status = 403), (status = 409), (status = 422)))]
async fn cvat_import_page(
    State(state): State<AppState>,
    on: SceneAccess<Annotate>,
    super::extract::Form(form): super::extract::Form<std::collections::BTreeMap<String, String>>,
) -> HttpResult<Response> {
    let version: i64 = form
        .get("version")
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| Invalid::new("version", "is missing"))?;
    let name = form.get("upload").map_or("", String::as_str);
    let kept = state
        .store
        .blobs
        .kept(name, on.access.user.id)
        .await
        .map_err(HttpError::internal)?
        .ok_or_else(|| {
            Invalid::new(
                "file",
                "read in the previous step is no longer here: choose it again",
            )
        })?;
    let mapping = form
        .iter()
        .filter_map(|(k, v)| Some((k.strip_prefix("map.")?.to_owned(), v.clone())))
        .collect();
    let tracks = read_cvat(kept.clone()).await?;
    let (_, now) = on.current(&state).await?;
    let (scene, report) = crate::scene::cvat::import(&tracks, &mapping)
        .into_scene(now)
        .map_err(|e| Invalid::new("mapping", e.to_string()))?;
    save(&state, &on, version, scene, SaveKind::Import).await?;
    // Imported: the kept file has served its purpose (a failed save keeps it for a retry).
    state.store.blobs.forget_kept(name, on.access.user.id).await;
    let mut message = format!("Imported {} track(s) from CVAT.", report.imported_tracks);
    if !report.skipped.is_empty() {
        message.push_str(&format!(" Left out: {}.", report.skipped.join("; ")));
    }
    Ok(crate::http::render::redirect(
        &format!("/videos/{}/annotate{}", on.video(), on.query()),
        Some(&message),
    ))
}
