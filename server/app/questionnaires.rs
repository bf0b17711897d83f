//! A study's questionnaires as the experimenter handles them: drafts checked against the
//! study's videos and saved, responses imported from CSV, the results (paper Table 4) and
//! the long-format export. The respondent's side is `http/respond.rs` over
//! `store::questionnaires`; the rules are `survey/`.

use std::path::PathBuf;

use super::{AppError, AppResult};
use crate::account::{new_secret, secret_hash};
use crate::ids::{QuestionnaireId, StudyId};
use crate::store::Store;
use crate::store::questionnaires::{self, Questionnaire};
use crate::store::videos;
use crate::study::Invalid;
use crate::survey::{DraftError, QuestionnaireDraft, Results, results};

/// Checks a draft against the study (its videos, the survey's rules) and saves it: a new
/// draft when `id` is none, else the draft `id` (a published one keeps its content).
pub async fn save(
    store: &Store,
    study: StudyId,
    id: Option<QuestionnaireId>,
    draft: QuestionnaireDraft,
) -> AppResult<QuestionnaireId> {
    let known = videos::list(&store.db, study).await?;
    let title_of = |v| known.iter().find(|k| k.id == v).map(|k| k.title.clone());
    let draft = draft.validate(title_of).map_err(|e| match e {
        DraftError::Invalid(e) => AppError::Invalid(e),
        DraftError::UnknownVideo(_) => AppError::NotFound("video"),
    })?;
    Ok(questionnaires::save(&store.db, study, id, &draft).await?)
}

/// What a respondent's start came to.
#[derive(Debug)]
pub enum Started {
    /// A new response, resumed by this secret (the respondent's cookie).
    Secret(String),
    /// The questionnaire takes invitation codes, and none that is open was given.
    NeedsCode,
    /// The panel id has already completed the questionnaire: a panel pays each member once.
    PanelDone,
}

/// A respondent's consent: a new response with the least-used video order, when the
/// questionnaire takes anyone or `code` is one of its open invitations. The secret the
/// respondent's cookie carries (only its hash is stored), or none when the code is refused.
pub async fn start_response(
    store: &Store,
    q: &Questionnaire,
    code: &str,
    panel_id: Option<&str>,
) -> AppResult<Started> {
    let (codes, _) = questionnaires::invitation_counts(&store.db, q.id).await?;
    let invitation = if codes > 0 {
        let code = crate::survey::invitation::normalise(code);
        let hash = secret_hash(&code);
        if code.is_empty() || !questionnaires::invitation_open(&store.db, q.id, &hash).await? {
            return Ok(Started::NeedsCode);
        }
        Some(hash)
    } else {
        None
    };
    let secret = new_secret();
    let started = questionnaires::start(
        &store.db,
        q,
        &secret_hash(&secret),
        invitation.as_deref(),
        panel_id,
    )
    .await?;
    Ok(match started {
        Some(_) => Started::Secret(secret),
        None => Started::PanelDone,
    })
}

/// The results of the complete responses.
pub async fn compute(store: &Store, q: &Questionnaire) -> AppResult<Results> {
    let rows = questionnaires::answer_rows(&store.db, q.id).await?;
    let answers = questionnaires::complete_answers(&rows, q.conditions.len(), q.statements.len());
    Ok(results(q.statements.len(), q.conditions.len(), &answers))
}

/// Stores the responses of a CSV file in the export's long format, or refuses the whole
/// file naming its problem rows (the first twenty). Read as a stream, off the async
/// threads: an export of many respondents is large.
/// A file whose respondents are already there (by content: the same orders, answers, age
/// and gender) is refused naming them, unless `add_as_new`: re-importing a questionnaire's
/// own export would count every respondent twice in every paired test.
pub async fn import(
    store: &Store,
    id: QuestionnaireId,
    csv: PathBuf,
    add_as_new: bool,
) -> AppResult<usize> {
    let q = questionnaires::get(&store.db, id).await?;
    let labels: Vec<String> = q.conditions.iter().map(|c| c.label.clone()).collect();
    let statements = q.statements.len();
    let parsed = tokio::task::spawn_blocking(move || {
        let input = std::io::BufReader::new(std::fs::File::open(csv)?);
        Ok::<_, std::io::Error>(crate::survey::parse_import(input, &labels, statements))
    })
    .await
    .map_err(AppError::internal)?
    .map_err(AppError::internal)?;
    let imported = parsed.map_err(|problems| {
        let shown: Vec<&str> = problems.iter().take(20).map(String::as_str).collect();
        let more = problems.len().saturating_sub(shown.len());
        let tail = if more > 0 {
            format!(" (and {more} more)")
        } else {
            String::new()
        };
        Invalid::new(
            "file",
            format!("was not imported: {}{tail}", shown.join("; ")),
        )
    })?;
    if !add_as_new {
        let rows = questionnaires::answer_rows(&store.db, q.id).await?;
        let stored: std::collections::HashMap<String, crate::ids::ResponseId> =
            questionnaires::as_imported(&rows, q.conditions.len(), q.statements.len())
                .into_iter()
                .map(|(id, r)| (r.content_key(), id))
                .collect();
        let again: Vec<String> = imported
            .iter()
            .filter_map(|r| {
                let id = stored.get(&r.content_key())?;
                Some(format!("{} (response {id})", r.respondent))
            })
            .collect();
        if !again.is_empty() {
            let shown = again
                .iter()
                .take(20)
                .cloned()
                .collect::<Vec<_>>()
                .join(", ");
            let more = again.len().saturating_sub(20);
            let tail = if more > 0 {
                format!(" and {more} more")
            } else {
                String::new()
            };
            return Err(AppError::Conflict(format!(
                "{} of the file's {} respondents are already in this questionnaire, with the \
                 same orders and answers: {shown}{tail}. Nothing was imported (is it this \
                 questionnaire's own export?); to add them as new respondents all the same, \
                 import with \"add as new\" (add_as_new=true)",
                again.len(),
                imported.len()
            )));
        }
    }
    Ok(questionnaires::import_responses(&store.db, &q, &imported).await?)
}

/// Every answer of every complete response, one row each (long format), as CSV.
pub async fn export(store: &Store, q: &Questionnaire) -> AppResult<Vec<u8>> {
    let rows = questionnaires::answer_rows(&store.db, q.id).await?;
    let mut out = crate::sheet::Sheet::default();
    let header = [
        "respondent",
        "order",
        "condition",
        "condition_label",
        "statement",
        "statement_text",
        "position_shown",
        "answer",
        "age",
        "gender",
        "started_at",
        "completed_at",
        "answered_at",
        "panel_id",
    ];
    // The extra questions' answers repeat on every row of their respondent, one column each.
    let extra = questionnaires::question_answers(&store.db, q.id).await?;
    let header: Vec<String> = header
        .iter()
        .map(|h| (*h).to_owned())
        .chain(q.questions.iter().map(|x| x.label.clone()))
        .collect();
    out.row(&header);
    let stamp = |t: i64| {
        time::OffsetDateTime::from_unix_timestamp(t)
            .ok()
            .and_then(|d| {
                d.format(&time::format_description::well_known::Rfc3339)
                    .ok()
            })
            .unwrap_or_default()
    };
    for r in &rows {
        let c = &q.conditions[r.condition_position as usize];
        let order: String = r
            .video_order
            .0
            .iter()
            .map(|&i| {
                q.conditions[i]
                    .label
                    .trim_start_matches("Video ")
                    .to_owned()
            })
            .collect::<Vec<_>>()
            .join("");
        out.row(
            [
                r.response_id.to_string(),
                order,
                c.name.clone(),
                c.label.clone(),
                (r.statement_position + 1).to_string(),
                q.statements[r.statement_position as usize].text.clone(),
                (r.position + 1).to_string(),
                r.value.to_string(),
                r.age.map(|a| a.to_string()).unwrap_or_default(),
                r.gender.clone().unwrap_or_default(),
                stamp(r.started_at),
                stamp(r.completed_at),
                stamp(r.answered_at),
                r.panel_id.clone().unwrap_or_default(),
            ]
            .into_iter()
            .chain(q.questions.iter().map(|x| {
                extra
                    .iter()
                    .find(|(resp, qid, _)| *resp == r.response_id && *qid == x.id)
                    .map(|(_, _, v)| v.clone())
                    .unwrap_or_default()
            })),
        );
    }
    Ok(out.finish())
}
