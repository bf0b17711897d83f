//! Stimulus videos: streamed upload, metadata read from the container and confirmed by the
//! user, playback with HTTP Range so the browser can seek.

use askama::Template;
use axum::body::Body;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use tower::ServiceExt;
use tower_http::services::ServeFile;
use utoipa_axum::router::{OpenApiRouter, UtoipaMethodRouterExt};
use utoipa_axum::routes;

use super::AppState;
use super::auth::{Manage, StudyAccess, View};
use super::deletion::{self, Cascade};
use super::error::{HttpError, HttpResult};
use super::extract::{Form, Json, Query};
use super::render::{PageCtx, human_bytes, redirect};
use super::upload;
use crate::ids::{StudyId, VideoId};
use crate::media;
use crate::store::studies::Study;
use crate::store::videos::{self, Video};
use crate::study::{Invalid, VideoDraft, VideoKind};

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        // Uploads stream to disk under our own size limit, not axum's 2 MB default.
        .routes(routes!(list_api, upload_api).layer(DefaultBodyLimit::disable()))
        .routes(routes!(get_api, update_api, delete_api))
        .routes(routes!(file))
        .routes(routes!(new_page))
        .routes(routes!(upload_page).layer(DefaultBodyLimit::disable()))
        .routes(routes!(show_page))
        .routes(routes!(update_page))
        .routes(routes!(confirm_delete_page, delete_page))
}

#[utoipa::path(get, path = "/api/v1/studies/{study_id}/videos", tag = "videos",
    params(("study_id" = i64, Path)), responses((status = 200, body = [Video])))]
async fn list_api(
    State(state): State<AppState>,
    access: StudyAccess<View>,
) -> HttpResult<Json<Vec<Video>>> {
    Ok(Json(videos::list(&state.store.db, access.study.id).await?))
}

/// The multipart form of an upload, for the OpenAPI document.
#[derive(utoipa::ToSchema)]
#[allow(dead_code)]
struct UploadForm {
    /// The video (H.264 MP4).
    #[schema(format = Binary, content_media_type = "application/octet-stream")]
    file: String,
    /// Defaults to the file's name.
    title: Option<String>,
    kind: Option<VideoKind>,
}

/// Uploads a video as `multipart/form-data`; width, height, fps and frame count are read
/// from the file and can be corrected afterwards with PUT.
#[utoipa::path(post, path = "/api/v1/studies/{study_id}/videos", tag = "videos",
    request_body(content = UploadForm, content_type = "multipart/form-data"),
    params(("study_id" = i64, Path)),
    responses((status = 201, body = Video), (status = 400, description = "the upload was cut off"),
              (status = 413, description = "over the size limit"), (status = 422, description = "not a readable video")))]
async fn upload_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    request: Request,
) -> HttpResult<(StatusCode, Json<Video>)> {
    let video = receive(&state, access.study.id, request).await?;
    Ok((StatusCode::CREATED, Json(video)))
}

async fn receive(state: &AppState, study: StudyId, request: Request) -> HttpResult<Video> {
    let upload = upload::receive(state, request, "a video file").await?;
    let kind = match upload.field("kind") {
        "" => VideoKind::Other,
        text => VideoKind::parse(text)?,
    };
    let mut title = upload.field("title").to_owned();
    let (pending, original) = (upload.file, upload.file_name);
    let (path, size) = (pending.path().to_owned(), pending.size);
    let probe = tokio::task::spawn_blocking(move || {
        let file = std::fs::File::open(path)?;
        media::probe(std::io::BufReader::new(file), size)
    })
    .await
    .map_err(|_| Invalid::new("file", "the video's container could not be read"))??;
    if title.trim().is_empty() {
        title = title_from_file_name(&original);
    }
    let draft = VideoDraft {
        title,
        kind,
        width: probe.width,
        height: probe.height,
        fps: probe.fps,
        frame_count: probe.frame_count,
    }
    .validate()?;
    let stored = state.store.persist(pending).await?;
    match videos::create(
        &state.store.db,
        study,
        &draft,
        &stored,
        probe.content_type,
        &original,
    )
    .await
    {
        Ok(video) => Ok(video),
        Err(err) => {
            state.store.release(&stored).await;
            Err(err.into())
        }
    }
}

fn title_from_file_name(name: &str) -> String {
    let base = name.rsplit(['/', '\\']).next().unwrap_or(name);
    let stem = base.rsplit_once('.').map_or(base, |(stem, _)| stem);
    if stem.trim().is_empty() {
        "Untitled video".to_owned()
    } else {
        stem.to_owned()
    }
}

#[utoipa::path(get, path = "/api/v1/videos/{video_id}", tag = "videos",
    params(("video_id" = i64, Path)), responses((status = 200, body = Video), (status = 404)))]
async fn get_api(
    State(state): State<AppState>,
    access: StudyAccess<View>,
) -> HttpResult<Json<Video>> {
    Ok(Json(
        videos::get(&state.store.db, VideoId(access.target)).await?,
    ))
}

/// Corrects the title, kind or the geometry and timing read from the container.
#[utoipa::path(put, path = "/api/v1/videos/{video_id}", tag = "videos", request_body = VideoDraft,
    params(("video_id" = i64, Path)), responses((status = 200, body = Video), (status = 422)))]
async fn update_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Json(draft): Json<VideoDraft>,
) -> HttpResult<Json<Video>> {
    Ok(Json(
        videos::update(&state.store.db, VideoId(access.target), &draft.validate()?).await?,
    ))
}

/// Deletes the video; with recordings or an annotation, only with `?cascade=true` (409
/// naming them otherwise).
#[utoipa::path(delete, path = "/api/v1/videos/{video_id}", tag = "videos",
    params(("video_id" = i64, Path), Cascade), responses((status = 204), (status = 404), (status = 409)))]
async fn delete_api(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Query(agreed): Query<Cascade>,
) -> HttpResult<StatusCode> {
    delete(&state, &access, &agreed).await?;
    Ok(StatusCode::NO_CONTENT)
}

async fn delete(
    state: &AppState,
    access: &StudyAccess<Manage>,
    agreed: &Cascade,
) -> HttpResult<()> {
    let id = VideoId(access.target);
    let dependents = videos::dependents(&state.store.db, id).await?;
    deletion::check("the video", &dependents, agreed)?;
    Ok(videos::delete(&state.store, id).await?)
}

/// The video file itself, with `Range` support so players can seek.
#[utoipa::path(get, path = "/api/v1/videos/{video_id}/file", tag = "videos",
    params(("video_id" = i64, Path)),
    responses((status = 200, description = "the whole file", content_type = "video/mp4"), (status = 206, description = "the requested range")))]
async fn file(
    State(state): State<AppState>,
    access: StudyAccess<View>,
    request: Request,
) -> HttpResult<Response> {
    let video = videos::get(&state.store.db, VideoId(access.target)).await?;
    serve(&state, &video, request).await
}

/// Streams a video's file, answering `Range` requests (also for questionnaire respondents).
pub async fn serve(state: &AppState, video: &Video, request: Request) -> HttpResult<Response> {
    let mime: mime::Mime = video
        .content_type
        .parse()
        .unwrap_or(mime::APPLICATION_OCTET_STREAM);
    if let Some(bucket) = state.store.blobs.bucket() {
        return from_bucket(bucket, video, &mime, request.headers()).await;
    }
    let served = ServeFile::new_with_mime(
        state
            .store
            .blobs
            .path_of(&video.sha256)
            .map_err(|_| HttpError::NotFound("video file"))?,
        &mime,
    )
    .oneshot(request)
    .await
    .map_err(HttpError::internal)?;
    Ok(served.map(Body::new).into_response())
}

/// A video from the bucket: the bytes a single `Range` asks for (206), else all of them;
/// a range outside the file is a 416, as from the folder.
async fn from_bucket(
    bucket: &crate::store::bucket::Bucket,
    video: &Video,
    mime: &mime::Mime,
    headers: &axum::http::HeaderMap,
) -> HttpResult<Response> {
    use axum::http::{StatusCode, header};
    let asked = headers
        .get(header::RANGE)
        .and_then(|v| v.to_str().ok())
        .and_then(byte_range);
    let size = video.size_bytes as u64;
    if let Some(range) = &asked {
        let start = match range {
            object_store::GetRange::Bounded(r) => r.start,
            object_store::GetRange::Offset(o) => *o,
            object_store::GetRange::Suffix(n) if *n > 0 => 0,
            object_store::GetRange::Suffix(_) => size,
        };
        if start >= size {
            return Ok((
                StatusCode::RANGE_NOT_SATISFIABLE,
                [(header::CONTENT_RANGE, format!("bytes */{size}"))],
            )
                .into_response());
        }
    }
    let partial = asked.is_some();
    let got = match bucket.read_range(&video.sha256, asked).await {
        Ok(got) => got,
        // As from the folder: a video whose file is gone is not found, not a server error.
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(HttpError::NotFound("video file"));
        }
        Err(e) => return Err(HttpError::internal(e)),
    };
    let mut response = Response::builder()
        .header(header::CONTENT_TYPE, mime.as_ref())
        .header(header::ACCEPT_RANGES, "bytes")
        .header(header::CONTENT_LENGTH, got.range.end - got.range.start);
    response = if partial {
        response.status(StatusCode::PARTIAL_CONTENT).header(
            header::CONTENT_RANGE,
            format!(
                "bytes {}-{}/{}",
                got.range.start,
                got.range.end - 1,
                got.size
            ),
        )
    } else {
        response.status(StatusCode::OK)
    };
    response
        .body(Body::from_stream(got.body))
        .map_err(HttpError::internal)
}

/// A single `bytes=` range (`a-b`, `a-`, `-n`); none for several ranges or a malformed one,
/// which are answered with the whole file.
fn byte_range(header: &str) -> Option<object_store::GetRange> {
    let spec = header.trim().strip_prefix("bytes=")?;
    if spec.contains(',') {
        return None;
    }
    let (from, to) = spec.split_once('-')?;
    let (from, to) = (from.trim(), to.trim());
    match (from.is_empty(), to.is_empty()) {
        (true, false) => Some(object_store::GetRange::Suffix(to.parse().ok()?)),
        (false, true) => Some(object_store::GetRange::Offset(from.parse().ok()?)),
        (false, false) => {
            let (a, b): (u64, u64) = (from.parse().ok()?, to.parse().ok()?);
            let end = b.checked_add(1)?;
            (a <= b).then_some(object_store::GetRange::Bounded(a..end))
        }
        (true, true) => None,
    }
}

#[derive(Template)]
#[template(path = "videos/new.html")]
struct NewPage {
    ctx: PageCtx,
    study: Study,
    kinds: &'static [VideoKind],
    limit: String,
    error: Option<String>,
}

#[utoipa::path(get, path = "/studies/{study_id}/videos/new", tag = "pages", params(("study_id" = i64, Path)), responses((status = 200)))]
async fn new_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
) -> Response {
    let limit = human_bytes(state.config.max_upload_bytes);
    ctx.ok(&NewPage {
        ctx: ctx.clone(),
        study: access.study,
        kinds: VideoKind::ALL,
        limit,
        error: None,
    })
}

/// The upload form without JavaScript: the same upload, answered with the video's page.
#[utoipa::path(post, path = "/studies/{study_id}/videos", tag = "pages", params(("study_id" = i64, Path)), responses((status = 303)))]
async fn upload_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
    request: Request,
) -> HttpResult<Response> {
    match receive(&state, access.study.id, request).await {
        Ok(video) => Ok(redirect(
            &format!("/videos/{}", video.id),
            Some("Video uploaded. Check the values read from the file."),
        )),
        Err(err) => {
            let status = err.status();
            let limit = human_bytes(state.config.max_upload_bytes);
            let page = NewPage {
                ctx: ctx.clone(),
                study: access.study,
                kinds: VideoKind::ALL,
                limit,
                error: Some(err.to_string()),
            };
            Ok(ctx.render(status, &page))
        }
    }
}

#[derive(Template)]
#[template(path = "videos/show.html")]
struct ShowPage {
    ctx: PageCtx,
    study: Study,
    video: Video,
    manage: bool,
    kinds: &'static [VideoKind],
    error: Option<Invalid>,
}

impl ShowPage {
    fn size(&self) -> String {
        human_bytes(self.video.size_bytes as u64)
    }
}

#[utoipa::path(get, path = "/videos/{video_id}", tag = "pages", params(("video_id" = i64, Path)), responses((status = 200)))]
async fn show_page(
    State(state): State<AppState>,
    access: StudyAccess<View>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let video = videos::get(&state.store.db, VideoId(access.target)).await?;
    let manage = access.user.role.runs_studies();
    Ok(ctx.ok(&ShowPage {
        ctx: ctx.clone(),
        study: access.study,
        video,
        manage,
        kinds: VideoKind::ALL,
        error: None,
    }))
}

#[derive(Deserialize)]
struct VideoForm {
    #[serde(default)]
    title: String,
    #[serde(default)]
    kind: String,
    #[serde(default)]
    width: String,
    #[serde(default)]
    height: String,
    #[serde(default)]
    fps: String,
    #[serde(default)]
    frame_count: String,
}

impl VideoForm {
    fn parse(&self) -> Result<VideoDraft, Invalid> {
        fn number<T: std::str::FromStr>(field: &'static str, raw: &str) -> Result<T, Invalid> {
            raw.trim()
                .parse()
                .map_err(|_| Invalid::new(field, "must be a number"))
        }
        VideoDraft {
            title: self.title.clone(),
            kind: VideoKind::parse(&self.kind)?,
            width: number("width", &self.width)?,
            height: number("height", &self.height)?,
            fps: number("fps", &self.fps)?,
            frame_count: number("frame_count", &self.frame_count)?,
        }
        .validate()
    }
}

#[utoipa::path(post, path = "/videos/{video_id}/edit", tag = "pages", params(("video_id" = i64, Path)), responses((status = 303), (status = 422)))]
async fn update_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
    Form(form): Form<VideoForm>,
) -> HttpResult<Response> {
    let id = VideoId(access.target);
    match form.parse() {
        Ok(draft) => {
            videos::update(&state.store.db, id, &draft).await?;
            Ok(redirect(&format!("/videos/{id}"), Some("Video saved.")))
        }
        Err(invalid) => {
            let video = videos::get(&state.store.db, id).await?;
            let page = ShowPage {
                ctx: ctx.clone(),
                study: access.study,
                video,
                manage: true,
                kinds: VideoKind::ALL,
                error: Some(invalid),
            };
            Ok(ctx.render(StatusCode::UNPROCESSABLE_ENTITY, &page))
        }
    }
}

/// What deleting the video takes with it, and the button that does it.
#[utoipa::path(get, path = "/videos/{video_id}/delete", tag = "pages", params(("video_id" = i64, Path)), responses((status = 200)))]
async fn confirm_delete_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let video = videos::get(&state.store.db, VideoId(access.target)).await?;
    Ok(ctx.ok(&deletion::ConfirmPage {
        ctx: ctx.clone(),
        what: format!("the video “{}”", video.title),
        dependents: videos::dependents(&state.store.db, video.id).await?,
        action: format!("/videos/{}/delete", video.id),
        back: format!("/videos/{}", video.id),
    }))
}

#[utoipa::path(post, path = "/videos/{video_id}/delete", tag = "pages", params(("video_id" = i64, Path)), responses((status = 303), (status = 409)))]
async fn delete_page(
    State(state): State<AppState>,
    access: StudyAccess<Manage>,
    Form(agreed): Form<Cascade>,
) -> HttpResult<Response> {
    delete(&state, &access, &agreed).await?;
    Ok(redirect(
        &format!("/studies/{}#videos", access.study.id),
        Some("Video deleted."),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn titles_default_to_the_file_name_without_extension() {
        assert_eq!(
            title_from_file_name("C:\\clips\\animation.mp4"),
            "animation"
        );
        assert_eq!(title_from_file_name("live.action.mp4"), "live.action");
        assert_eq!(title_from_file_name(""), "Untitled video");
    }

    #[test]
    fn single_byte_ranges_are_read_and_others_are_not() {
        assert!(
            matches!(byte_range("bytes=0-99"), Some(object_store::GetRange::Bounded(r)) if r == (0..100))
        );
        assert!(matches!(
            byte_range("bytes=100-"),
            Some(object_store::GetRange::Offset(100))
        ));
        assert!(matches!(
            byte_range("bytes=-500"),
            Some(object_store::GetRange::Suffix(500))
        ));
        assert!(byte_range("bytes=5-1").is_none());
        assert!(byte_range("bytes=0-1,4-5").is_none());
        assert!(byte_range("items=0-1").is_none());
        assert!(byte_range("bytes=-").is_none());
        assert!(byte_range("bytes=0-18446744073709551615").is_none());
    }
}
