//! A video's annotation sets and assignments: who may read and edit which scene, starting
//! one's own (empty or copied), choosing the reference, assigning videos to annotators.
//!
//! The rule: experimenters and admins of the study see and edit every annotation; an
//! annotator sees their own and the reference (the study's published regions), and edits
//! only their own. A video's first save makes its reference, owned by whoever saved it.

use super::{AppError, AppResult};
use crate::ids::{AnnotationId, StudyId, UserId, VideoId};
use crate::store::annotations::{self, Annotation};
use crate::store::assignments::{self, Assignment};
use crate::store::users::User;
use crate::store::{Store, members, videos};
use crate::study::{AssignmentState, Invalid, MAX_NOTE};

/// What the caller wants to do with a scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Need {
    Read,
    Edit,
}

const NOT_YOURS: &str = "this is another annotator's annotation: annotators edit their own (start yours from the video's annotator page)";

/// Whether `user` may `need` the annotation (a member of its study, checked before).
pub fn may(user: &User, a: &Annotation, need: Need) -> bool {
    let own = a.owner_id == Some(user.id);
    user.role.runs_studies() || own || (need == Need::Read && a.is_reference)
}

/// The annotation a scene request is about — `requested`, or the video's reference (none
/// for a video never annotated: its first save starts it) — checked against the caller.
/// Annotations the caller may not read are "not found", as rows of another study are.
pub async fn resolve(
    store: &Store,
    user: &User,
    video: VideoId,
    requested: Option<AnnotationId>,
    need: Need,
) -> AppResult<Option<Annotation>> {
    let found = match requested {
        Some(id) => Some(
            annotations::get(&store.db, id)
                .await
                .map_err(AppError::not_found("annotation"))?,
        )
        .filter(|a| a.video_id == video),
        None => annotations::reference(&store.db, video).await?,
    };
    match found {
        None if requested.is_some() => Err(AppError::NotFound("annotation")),
        None => Ok(None),
        Some(a) if !may(user, &a, Need::Read) => Err(AppError::NotFound("annotation")),
        Some(a) if !may(user, &a, need) => Err(AppError::Forbidden(NOT_YOURS)),
        Some(a) => Ok(Some(a)),
    }
}

/// The video's annotations `user` may see.
pub async fn visible(store: &Store, user: &User, video: VideoId) -> AppResult<Vec<Annotation>> {
    Ok(annotations::list(&store.db, video)
        .await?
        .into_iter()
        .filter(|a| may(user, a, Need::Read))
        .collect())
}

/// Starts `user`'s own annotation of the video, empty or from a copy of one they may read.
pub async fn start(
    store: &Store,
    user: &User,
    video: VideoId,
    from: Option<AnnotationId>,
) -> AppResult<Annotation> {
    if let Some(from) = from {
        resolve(store, user, video, Some(from), Need::Read).await?;
    }
    let id = annotations::create(&store.db, video, user.id, from)
        .await
        .map_err(AppError::not_found("annotation"))?;
    Ok(annotations::get(&store.db, id).await?)
}

/// Makes `id` the video's reference: labels, metrics and datasets use it from now on.
pub async fn choose_reference(store: &Store, video: VideoId, id: AnnotationId) -> AppResult<()> {
    annotations::set_reference(&store.db, video, id)
        .await
        .map_err(AppError::not_found("annotation"))
}

/// Assigns one of the study's videos to one of its members (to do, or the note changed
/// when it is theirs already).
pub async fn assign(
    store: &Store,
    study: StudyId,
    video: VideoId,
    user: &User,
    note: &str,
    by: &User,
) -> AppResult<Assignment> {
    let note = checked_note(note)?;
    let v = videos::get(&store.db, video)
        .await
        .map_err(AppError::not_found("video"))?;
    if v.study_id != study {
        return Err(AppError::NotFound("video"));
    }
    if !members::is_member(&store.db, study, user.id).await? {
        return Err(Invalid::new(
            "email",
            "is not a member of this study: add them on the study page first",
        )
        .into());
    }
    Ok(assignments::assign(&store.db, video, user.id, note, by.id).await?)
}

fn checked_note(note: &str) -> Result<&str, Invalid> {
    let note = note.trim();
    if note.chars().count() > MAX_NOTE {
        return Err(Invalid::new(
            "note",
            format!("is longer than {MAX_NOTE} characters"),
        ));
    }
    Ok(note)
}

/// A change of an assignment: the assignee moves their own between to do, in progress and
/// done; the study's experimenters also review, take back and change notes.
pub async fn update(
    store: &Store,
    caller: &User,
    video: VideoId,
    assignee: UserId,
    state: Option<AssignmentState>,
    note: Option<&str>,
) -> AppResult<Assignment> {
    let manager = caller.role.runs_studies();
    if !manager {
        if assignee != caller.id {
            return Err(AppError::NotFound("assignment"));
        }
        if note.is_some() {
            return Err(AppError::Forbidden(
                "the note is the study's experimenters' to write",
            ));
        }
        let now = assignments::get(&store.db, video, assignee)
            .await
            .map_err(AppError::not_found("assignment"))?;
        // A review is not undone by the one reviewed.
        if state.is_some_and(|s| !s.set_by_assignee()) || now.state == AssignmentState::Reviewed {
            return Err(AppError::Forbidden(
                "a review is the study's experimenters' to mark or take back",
            ));
        }
    }
    let note = note.map(checked_note).transpose()?;
    assignments::update(&store.db, video, assignee, state, note)
        .await
        .map_err(AppError::not_found("assignment"))
}
