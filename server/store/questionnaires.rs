//! Questionnaires, their conditions and statements, and respondents' responses.

use super::Db;
use serde::Serialize;

use super::{StoreError, StoreResult, now};
use crate::ids::{ConditionId, QuestionnaireId, ResponseId, StatementId, StudyId, VideoId};
use crate::survey::respondent::Demographics;
use crate::survey::{
    Anchors, Answers, Language, Question, QuestionKind, QuestionnaireDraft, Stage, latin_square,
    least_used, shuffled,
};

#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Condition {
    pub id: ConditionId,
    pub position: i64,
    /// What it is, for the experimenter ("children model").
    pub name: String,
    /// The neutral name respondents see ("Video A").
    pub label: String,
    pub video_id: VideoId,
}

#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Statement {
    pub id: StatementId,
    pub position: i64,
    pub text: String,
}

/// Where a questionnaire is in its life; the column's CHECK allows exactly these.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, sqlx::Type, utoipa::ToSchema)]
#[sqlx(rename_all = "lowercase", type_name = "text")]
#[serde(rename_all = "lowercase")]
pub enum QuestionnaireStatus {
    /// Being written: videos and statements may change; nobody can answer yet.
    Draft,
    /// Open to respondents at its public link.
    Published,
    /// No new respondents.
    Closed,
}

impl QuestionnaireStatus {
    pub fn is_draft(self) -> bool {
        self == QuestionnaireStatus::Draft
    }

    pub fn is_published(self) -> bool {
        self == QuestionnaireStatus::Published
    }
}

crate::study::text_enum!(
    QuestionnaireStatus,
    "status",
    Draft = "draft",
    Published = "published",
    Closed = "closed"
);

#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Questionnaire {
    pub id: QuestionnaireId,
    pub study_id: StudyId,
    /// The public link is `/q/{slug}`.
    pub slug: String,
    pub title: String,
    pub introduction: String,
    pub consent: String,
    pub status: QuestionnaireStatus,
    pub closes_at: Option<i64>,
    pub max_responses: Option<i64>,
    pub inactive_minutes: i64,
    pub attention_text: Option<String>,
    pub attention_answer: Option<i64>,
    /// Who respondents may write to, shown with the consent.
    pub contact: String,
    /// The ethics committee's approval, shown with the consent.
    pub ethics_reference: String,
    /// Shown at the end, for a panel's records.
    pub completion_code: Option<String>,
    /// Where the end sends respondents back to (`{panel_id}` filled in).
    pub completion_url: Option<String>,
    /// The language of the respondent's pages.
    #[sqlx(try_from = "String")]
    pub language: Language,
    /// Its own answer labels 1 … 5; none for the language's standard ones.
    #[sqlx(json(nullable))]
    #[schema(value_type = Option<Vec<String>>, min_items = 5, max_items = 5)]
    pub anchors: Option<Anchors>,
    pub created_at: i64,
    pub published_at: Option<i64>,
    #[sqlx(skip)]
    pub conditions: Vec<Condition>,
    #[sqlx(skip)]
    pub statements: Vec<Statement>,
    #[sqlx(skip)]
    pub questions: Vec<Question>,
    #[sqlx(skip)]
    pub complete: i64,
}

impl Questionnaire {
    /// The labels of the answers 1 … 5 respondents see: its own, or its language's.
    pub fn answer_labels(&self) -> [&str; 5] {
        match &self.anchors {
            Some(own) => std::array::from_fn(|i| own[i].as_str()),
            None => self.language.texts().likert,
        }
    }
}

const COLUMNS: &str =
    "id, study_id, slug, title, introduction, consent, status, closes_at, max_responses,
    inactive_minutes, attention_text, attention_answer, contact, ethics_reference, completion_code,
    completion_url, language, anchors, created_at, published_at";

async fn fill(db: &Db, mut q: Questionnaire) -> StoreResult<Questionnaire> {
    q.conditions = crate::on_db!(db, |e| {
        sqlx::query_as(
        "SELECT id, position, name, label, video_id FROM questionnaire_conditions WHERE questionnaire_id = $1 ORDER BY position",
    )
    .bind(q.id)
    .fetch_all(e)
    .await
    })?;
    q.statements = crate::on_db!(db, |e| {
        sqlx::query_as("SELECT id, position, text FROM questionnaire_statements WHERE questionnaire_id = $1 ORDER BY position")
            .bind(q.id)
            .fetch_all(e)
            .await
    })?;
    // The kind column's CHECK allows exactly the kinds' names.
    let questions: Vec<(i64, String, String, String)> = crate::on_db!(db, |e| {
        sqlx::query_as(
        "SELECT id, kind, label, options FROM questionnaire_questions WHERE questionnaire_id = $1 ORDER BY position",
    )
    .bind(q.id)
    .fetch_all(e)
    .await
    })?;
    q.questions = questions
        .into_iter()
        .map(|(id, kind, label, options)| {
            Ok(Question {
                id,
                kind: QuestionKind::parse(&kind)
                    .map_err(|e| StoreError::Db(sqlx::Error::Decode(Box::new(e))))?,
                label,
                options,
            })
        })
        .collect::<StoreResult<_>>()?;
    q.complete = crate::on_db!(db, |e| {
        sqlx::query_scalar(
        "SELECT COUNT(*) FROM responses WHERE questionnaire_id = $1 AND completed_at IS NOT NULL",
    )
    .bind(q.id)
    .fetch_one(e)
    .await
    })?;
    Ok(q)
}

pub async fn get(db: &Db, id: QuestionnaireId) -> StoreResult<Questionnaire> {
    let q = crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {COLUMNS} FROM questionnaires WHERE id = $1"
    )))
    .bind(id)
    .fetch_one(e)
    .await)?;
    fill(db, q).await
}

pub async fn by_slug(db: &Db, slug: &str) -> StoreResult<Questionnaire> {
    let q = crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {COLUMNS} FROM questionnaires WHERE slug = $1"
    )))
    .bind(slug)
    .fetch_one(e)
    .await)?;
    fill(db, q).await
}

pub async fn list(db: &Db, study: StudyId) -> StoreResult<Vec<Questionnaire>> {
    let rows: Vec<Questionnaire> = crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("SELECT {COLUMNS} FROM questionnaires WHERE study_id = $1 ORDER BY id")
    ))
    .bind(study)
    .fetch_all(e)
    .await)?;
    let mut out = Vec::with_capacity(rows.len());
    for q in rows {
        out.push(fill(db, q).await?);
    }
    Ok(out)
}

/// Creates a draft, or replaces a draft's content; published ones keep theirs.
pub async fn save(
    db: &Db,
    study: StudyId,
    id: Option<QuestionnaireId>,
    d: &QuestionnaireDraft,
) -> StoreResult<QuestionnaireId> {
    let mut tx = db.begin().await?;
    let id = match id {
        None => {
            let slug = crate::account::new_secret()[..10].to_owned();
            crate::on_tx!(tx, |e| {
                sqlx::query_scalar(
                "INSERT INTO questionnaires (study_id, slug, title, introduction, consent, closes_at, max_responses,
                                            inactive_minutes, attention_text, attention_answer, contact,
                                            ethics_reference, completion_code, completion_url, created_at)
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15) RETURNING id",
            )
            .bind(study)
            .bind(slug)
            .bind(&d.title)
            .bind(&d.introduction)
            .bind(&d.consent)
            .bind(d.closes_at)
            .bind(d.max_responses)
            .bind(d.inactive_minutes.unwrap_or(60))
            .bind(d.attention.as_ref().map(|a| a.0.clone()))
            .bind(d.attention.as_ref().map(|a| i64::from(a.1)))
            .bind(&d.contact)
            .bind(&d.ethics_reference)
            .bind(&d.completion_code)
            .bind(&d.completion_url)
            .bind(now())
            .fetch_one(e)
            .await
            })?
        }
        Some(id) => {
            let status: QuestionnaireStatus = crate::on_tx!(tx, |e| sqlx::query_scalar(
                "SELECT status FROM questionnaires WHERE id = $1"
            )
            .bind(id)
            .fetch_one(e)
            .await)?;
            if !status.is_draft() {
                return Err(StoreError::Conflict(
                    "a published questionnaire keeps its videos and statements, so its answers stay comparable; make a new one".into(),
                ));
            }
            crate::on_tx!(tx, |e| {
                sqlx::query(
                "UPDATE questionnaires SET title = $1, introduction = $2, consent = $3, closes_at = $4, max_responses = $5,
                    inactive_minutes = $6, attention_text = $7, attention_answer = $8, contact = $9,
                    ethics_reference = $10, completion_code = $11, completion_url = $12 WHERE id = $13",
            )
            .bind(&d.title)
            .bind(&d.introduction)
            .bind(&d.consent)
            .bind(d.closes_at)
            .bind(d.max_responses)
            .bind(d.inactive_minutes.unwrap_or(60))
            .bind(d.attention.as_ref().map(|a| a.0.clone()))
            .bind(d.attention.as_ref().map(|a| i64::from(a.1)))
            .bind(&d.contact)
            .bind(&d.ethics_reference)
            .bind(&d.completion_code)
            .bind(&d.completion_url)
            .bind(id)
                .execute(e)
                .await.map(crate::store::Done::from)
            })?;
            // The draft's parts are written anew below.
            for table in [
                "questionnaire_conditions",
                "questionnaire_questions",
                "questionnaire_statements",
            ] {
                crate::on_tx!(tx, |e| sqlx::query(sqlx::AssertSqlSafe(format!(
                    "DELETE FROM {table} WHERE questionnaire_id = $1"
                )))
                .bind(id)
                .execute(e)
                .await
                .map(crate::store::Done::from))?;
            }
            id
        }
    };
    crate::on_tx!(tx, |e| sqlx::query(
        "UPDATE questionnaires SET language = $1, anchors = $2 WHERE id = $3"
    )
    .bind(d.language.as_str())
    .bind(d.anchors.as_ref().map(sqlx::types::Json))
    .bind(id)
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    for (i, c) in d.conditions.iter().enumerate() {
        crate::on_tx!(tx, |e| {
            sqlx::query("INSERT INTO questionnaire_conditions (questionnaire_id, position, name, label, video_id) VALUES ($1, $2, $3, $4, $5)")
            .bind(id)
            .bind(i as i64)
            .bind(&c.name)
            .bind(&c.label)
            .bind(c.video_id)
            .execute(e)
            .await.map(crate::store::Done::from)
        })?;
    }
    for (i, text) in d.statements.iter().enumerate() {
        crate::on_tx!(tx, |e| {
            sqlx::query("INSERT INTO questionnaire_statements (questionnaire_id, position, text) VALUES ($1, $2, $3)")
            .bind(id)
            .bind(i as i64)
            .bind(text)
            .execute(e)
            .await.map(crate::store::Done::from)
        })?;
    }
    for (i, question) in d.questions.iter().enumerate() {
        crate::on_tx!(tx, |e| {
            sqlx::query("INSERT INTO questionnaire_questions (questionnaire_id, position, kind, label, options) VALUES ($1, $2, $3, $4, $5)")
            .bind(id)
            .bind(i as i64)
            .bind(question.kind.as_str())
            .bind(&question.label)
            .bind(&question.options)
            .execute(e)
            .await.map(crate::store::Done::from)
        })?;
    }
    tx.commit().await?;
    Ok(id)
}

pub async fn set_status(
    db: &Db,
    id: QuestionnaireId,
    status: QuestionnaireStatus,
) -> StoreResult<()> {
    let published = status.is_published().then(now);
    // In a transaction, for the writer lock: a draft's save checks the status and rewrites
    // the draft in one, and a publish must not land between the two.
    let mut tx = db.begin().await?;
    crate::on_tx!(tx, |e| {
        sqlx::query("UPDATE questionnaires SET status = $1, published_at = COALESCE($2, published_at) WHERE id = $3")
        .bind(status)
        .bind(published)
        .bind(id)
        .execute(e)
        .await.map(crate::store::Done::from)
    })?;
    tx.commit().await
}

#[derive(Debug, Clone, sqlx::FromRow)]
pub struct Response {
    pub id: ResponseId,
    pub questionnaire_id: QuestionnaireId,
    pub order_row: i64,
    pub video_order: sqlx::types::Json<Vec<usize>>,
    pub statement_orders: sqlx::types::Json<Vec<Vec<usize>>>,
    pub stage: String,
    pub stage_since_ms: i64,
    pub age: Option<i64>,
    pub gender: Option<String>,
    pub started_at: i64,
    pub completed_at: Option<i64>,
    pub invitation_hash: Option<String>,
    /// The recruitment panel's id for this respondent, when the link carried one.
    pub panel_id: Option<String>,
}

impl Response {
    pub fn stage(&self) -> Stage {
        Stage::decode(&self.stage).unwrap_or(Stage::Done)
    }
}

const RESPONSE_COLUMNS: &str =
    "id, questionnaire_id, order_row, video_order, statement_orders, stage, stage_since_ms, age,
    gender, started_at, completed_at, invitation_hash, panel_id";

/// Starts a response with the least-used video order. The count and the insert happen in
/// one write transaction, so concurrent respondents cannot both take the same "least".
/// `None` when `panel_id` has already completed this questionnaire.
pub async fn start(
    db: &Db,
    q: &Questionnaire,
    token_hash: &str,
    invitation_hash: Option<&str>,
    panel_id: Option<&str>,
) -> StoreResult<Option<Response>> {
    let rows = latin_square(q.conditions.len());
    // On the database's clock: the server that checks the stage may not be this one.
    let since_ms = db.clock_ms().await?;
    let mut tx = db.begin_immediate().await?;
    // A panel pays each of its members once: a second start by a panel id that already
    // completed (from a fresh browser, say) is refused, checked inside the write lock so two
    // starts at once cannot both pass.
    if let Some(panel_id) = panel_id {
        let completed: bool = crate::on_tx!(tx, |e| {
            sqlx::query_scalar(
                "SELECT EXISTS (SELECT 1 FROM responses
                 WHERE questionnaire_id = $1 AND panel_id = $2 AND completed_at IS NOT NULL)",
            )
            .bind(q.id)
            .bind(panel_id)
            .fetch_one(e)
            .await
        })?;
        if completed {
            return Ok(None);
        }
    }
    let t = now();
    let active_since = t - q.inactive_minutes * 60;
    let used: Vec<(i64, i64)> = crate::on_tx!(tx, |e| {
        sqlx::query_as(
        "SELECT order_row, COUNT(*) FROM responses
         WHERE questionnaire_id = $1 AND (completed_at IS NOT NULL OR last_active_at >= $2) GROUP BY order_row",
    )
    .bind(q.id)
    .bind(active_since)
    .fetch_all(e)
    .await
    })?;
    let loads: Vec<usize> = (0..rows.len())
        .map(|r| {
            used.iter()
                .find(|(row, _)| *row == r as i64)
                .map_or(0, |(_, n)| *n as usize)
        })
        .collect();
    let row = least_used(&loads);
    let orders: Vec<Vec<usize>> = q
        .conditions
        .iter()
        .map(|_| shuffled(q.statements.len()))
        .collect();
    let id: ResponseId = crate::on_tx!(tx, |e| {
        sqlx::query_scalar(
        "INSERT INTO responses (questionnaire_id, token_hash, order_row, video_order, statement_orders, stage, stage_since_ms,
                                started_at, last_active_at, invitation_hash, panel_id)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11) RETURNING id",
    )
    .bind(q.id)
    .bind(token_hash)
    .bind(row as i64)
    .bind(sqlx::types::Json(&rows[row]))
    .bind(sqlx::types::Json(&orders))
    .bind(Stage::Demographics.encode())
    .bind(since_ms)
    .bind(t)
    .bind(t)
    .bind(invitation_hash)
    .bind(panel_id)
    .fetch_one(e)
    .await
    })?;
    tx.commit().await?;
    Ok(Some(response(db, id).await?))
}

pub async fn response(db: &Db, id: ResponseId) -> StoreResult<Response> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("SELECT {RESPONSE_COLUMNS} FROM responses WHERE id = $1")
    ))
    .bind(id)
    .fetch_one(e)
    .await)?)
}

pub async fn response_by_token(
    db: &Db,
    q: QuestionnaireId,
    token_hash: &str,
) -> StoreResult<Option<Response>> {
    Ok(crate::on_db!(db, |e| {
        sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {RESPONSE_COLUMNS} FROM responses WHERE questionnaire_id = $1 AND token_hash = $2"
    )))
    .bind(q)
    .bind(token_hash)
    .fetch_optional(e)
    .await
    })?)
}

/// Moves a response from `from` to `to`, with its demographics or answers, in one
/// transaction. A response no longer at `from` (a replayed or double submission) is a
/// conflict and nothing is written.
pub async fn advance(
    db: &Db,
    r: &Response,
    from: Stage,
    to: Stage,
    demographics: Option<&Demographics>,
    answers: &[(ConditionId, StatementId, i64, u8)],
    attention_ok: Option<bool>,
) -> StoreResult<()> {
    let since_ms = db.clock_ms().await?;
    let mut tx = db.begin().await?;
    let t = now();
    let done = crate::on_tx!(tx, |e| sqlx::query(
        "UPDATE responses SET stage = $1, stage_since_ms = $2, last_active_at = $3,
            completed_at = CASE WHEN $4 THEN $5 ELSE completed_at END
         WHERE id = $6 AND stage = $7",
    )
    .bind(to.encode())
    .bind(since_ms)
    .bind(t)
    .bind(to == Stage::Done)
    .bind(t)
    .bind(r.id)
    .bind(from.encode())
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    if done.rows_affected() == 0 {
        return Err(StoreError::Stale("this step was already submitted".into()));
    }
    // Completing uses up the invitation code, once: a second response with the same code
    // cannot complete.
    if let (Stage::Done, Some(code)) = (to, &r.invitation_hash) {
        let used = crate::on_tx!(tx, |e| {
            sqlx::query(
            "UPDATE invitations SET used_at = $1, response_id = $2 WHERE questionnaire_id = $3 AND code_hash = $4 AND used_at IS NULL",
        )
        .bind(t)
        .bind(r.id)
        .bind(r.questionnaire_id)
        .bind(code)
        .execute(e)
        .await.map(crate::store::Done::from)
        })?;
        if used.rows_affected() == 0 {
            return Err(StoreError::Conflict(
                "this invitation code has already been used by another response".into(),
            ));
        }
    }
    if let Some(ok) = attention_ok {
        crate::on_tx!(tx, |e| sqlx::query(
            "UPDATE responses SET attention_ok = $1 WHERE id = $2"
        )
        .bind(ok)
        .bind(r.id)
        .execute(e)
        .await
        .map(crate::store::Done::from))?;
    }
    if let Some(d) = demographics {
        crate::on_tx!(tx, |e| sqlx::query(
            "UPDATE responses SET age = $1, gender = $2 WHERE id = $3"
        )
        .bind(d.age)
        .bind(&d.gender)
        .bind(r.id)
        .execute(e)
        .await
        .map(crate::store::Done::from))?;
        for (question, value) in &d.extra {
            crate::on_tx!(tx, |e| {
                sqlx::query(
                "INSERT INTO question_answers (response_id, question_id, value) VALUES ($1, $2, $3)",
            )
            .bind(r.id)
            .bind(question)
            .bind(value)
            .execute(e)
            .await.map(crate::store::Done::from)
            })?;
        }
    }
    for (condition, statement, position, value) in answers {
        // A page answered again after going back replaces what it had.
        crate::on_tx!(tx, |e| {
            sqlx::query(
            "INSERT INTO answers (response_id, condition_id, statement_id, position, value, answered_at) VALUES ($1, $2, $3, $4, $5, $6)
             ON CONFLICT (response_id, condition_id, statement_id)
             DO UPDATE SET position = excluded.position, value = excluded.value, answered_at = excluded.answered_at",
        )
            .bind(r.id)
            .bind(condition)
            .bind(statement)
            .bind(position)
            .bind(i64::from(*value))
            .bind(t)
            .execute(e)
            .await.map(crate::store::Done::from)
        })?;
    }
    tx.commit().await?;
    Ok(())
}

/// The answers a response has given to one video's statements (statement, value), to show
/// a page again after the respondent went back to it.
pub async fn given_answers(
    db: &Db,
    response: ResponseId,
    condition: ConditionId,
) -> StoreResult<Vec<(StatementId, i64)>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(
        "SELECT statement_id, value FROM answers WHERE response_id = $1 AND condition_id = $2",
    )
    .bind(response)
    .bind(condition)
    .fetch_all(e)
    .await)?)
}

/// One answer of a complete response, for the long export.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct AnswerRow {
    pub response_id: ResponseId,
    pub video_order: sqlx::types::Json<Vec<usize>>,
    pub panel_id: Option<String>,
    pub age: Option<i64>,
    pub gender: Option<String>,
    pub started_at: i64,
    pub completed_at: i64,
    pub condition_position: i64,
    pub statement_position: i64,
    pub position: i64,
    pub value: i64,
    pub answered_at: i64,
}

pub async fn answer_rows(db: &Db, q: QuestionnaireId) -> StoreResult<Vec<AnswerRow>> {
    Ok(crate::on_db!(db, |e| {
        sqlx::query_as(
        "SELECT r.id AS response_id, r.video_order, r.panel_id, r.age, r.gender, r.started_at, r.completed_at,
                c.position AS condition_position, s.position AS statement_position, a.position, a.value, a.answered_at
         FROM answers a JOIN responses r ON r.id = a.response_id
         JOIN questionnaire_conditions c ON c.id = a.condition_id JOIN questionnaire_statements s ON s.id = a.statement_id
         WHERE r.questionnaire_id = $1 AND r.completed_at IS NOT NULL AND COALESCE(r.attention_ok, TRUE)
         ORDER BY r.id, c.position, s.position",
    )
    .bind(q)
    .fetch_all(e)
    .await
    })?)
}

/// The complete responses as the results need them.
pub fn complete_answers(rows: &[AnswerRow], conditions: usize, statements: usize) -> Vec<Answers> {
    let mut out: Vec<Answers> = Vec::new();
    let mut last = None;
    for row in rows {
        if last != Some(row.response_id) {
            out.push(Answers {
                order: row.video_order.0.clone(),
                values: vec![vec![0; statements]; conditions],
            });
            last = Some(row.response_id);
        }
        let r = out.last_mut().expect("pushed above");
        r.values[row.condition_position as usize][row.statement_position as usize] =
            row.value as u8;
    }
    out
}

/// The complete responses as an import reads them (see
/// [`crate::survey::ImportedResponse::content_key`]), each with its id; the respondent is
/// the response's id.
pub fn as_imported(
    rows: &[AnswerRow],
    conditions: usize,
    statements: usize,
) -> Vec<(ResponseId, crate::survey::ImportedResponse)> {
    // Per response: its id, the response being rebuilt, and per condition the statements
    // with the position each was shown at.
    type Shown = Vec<Vec<(i64, usize)>>;
    let mut out: Vec<(ResponseId, crate::survey::ImportedResponse, Shown)> = Vec::new();
    for row in rows {
        if out.last().is_none_or(|(id, _, _)| *id != row.response_id) {
            out.push((
                row.response_id,
                crate::survey::ImportedResponse {
                    respondent: row.response_id.to_string(),
                    order: row.video_order.0.clone(),
                    statement_orders: Vec::new(),
                    values: vec![vec![0; statements]; conditions],
                    age: row.age,
                    gender: row.gender.clone(),
                },
                vec![Vec::new(); conditions],
            ));
        }
        let (_, r, shown) = out.last_mut().expect("pushed above");
        let (c, s) = (
            row.condition_position as usize,
            row.statement_position as usize,
        );
        r.values[c][s] = row.value as u8;
        shown[c].push((row.position, s));
    }
    out.into_iter()
        .map(|(id, mut r, mut shown)| {
            r.statement_orders = shown
                .iter_mut()
                .map(|s| {
                    s.sort_unstable();
                    s.iter().map(|(_, statement)| *statement).collect()
                })
                .collect();
            (id, r)
        })
        .collect()
}

/// Creates `n` single-use invitation codes (8 characters), returned this once.
pub async fn create_invitations(db: &Db, q: QuestionnaireId, n: usize) -> StoreResult<Vec<String>> {
    let mut tx = db.begin().await?;
    let mut codes = Vec::with_capacity(n);
    for _ in 0..n {
        let code = crate::survey::invitation::new_code();
        crate::on_tx!(tx, |e| sqlx::query(
            "INSERT INTO invitations (questionnaire_id, code_hash, created_at) VALUES ($1, $2, $3)",
        )
        .bind(q)
        .bind(crate::account::secret_hash(
            &crate::survey::invitation::normalise(&code),
        ))
        .bind(now())
        .execute(e)
        .await
        .map(crate::store::Done::from))?;
        codes.push(code);
    }
    tx.commit().await?;
    Ok(codes)
}

/// (codes, used codes) of a questionnaire; with no codes, anyone with the link may answer.
pub async fn invitation_counts(db: &Db, q: QuestionnaireId) -> StoreResult<(i64, i64)> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(
        "SELECT COUNT(*), COUNT(used_at) FROM invitations WHERE questionnaire_id = $1",
    )
    .bind(q)
    .fetch_one(e)
    .await)?)
}

pub async fn invitation_open(db: &Db, q: QuestionnaireId, code_hash: &str) -> StoreResult<bool> {
    let found: Option<i64> = crate::on_db!(db, |e| {
        sqlx::query_scalar("SELECT CAST(1 AS BIGINT) FROM invitations WHERE questionnaire_id = $1 AND code_hash = $2 AND used_at IS NULL")
            .bind(q)
            .bind(code_hash)
            .fetch_optional(e)
            .await
    })?;
    Ok(found.is_some())
}

/// Respondents an import writes per transaction: the writer lock is held for one batch at
/// a time, so logins and respondents go on between batches (25,000 respondents in one
/// transaction held it for 34 s, and other writers then failed).
const IMPORT_BATCH: usize = 500;

/// The pause between an import's batches. SQLite's waiting writers look for the lock again
/// every 100 ms at most; an import that took it back at once would keep them out until it
/// ended, so it leaves it free for longer than that.
const IMPORT_PAUSE: std::time::Duration = std::time::Duration::from_millis(150);

/// An imported respondent staged this long ago and never made complete was left by an
/// import that died: [`sweep_unfinished_imports`] removes it.
const STAGED_FOR_S: i64 = 3600;

/// Stores imported complete responses, all or none. They are written in batches, each
/// staged (stored but not yet complete, so no result, export or balance counts them), and
/// made complete together in one short last transaction; a failure on the way removes what
/// was staged, and a crash leaves only staged rows, which the next start removes.
pub async fn import_responses(
    db: &Db,
    q: &Questionnaire,
    imported: &[crate::survey::ImportedResponse],
) -> StoreResult<usize> {
    let mut staged: Vec<ResponseId> = Vec::with_capacity(imported.len());
    let written = stage_and_complete(db, q, imported, &mut staged).await;
    if written.is_err() {
        for chunk in staged.chunks(500) {
            let list = id_list(chunk);
            let _ = crate::on_db!(db, |e| sqlx::query(sqlx::AssertSqlSafe(format!(
                "DELETE FROM responses WHERE id IN ({list}) AND completed_at IS NULL"
            )))
            .execute(e)
            .await
            .map(crate::store::Done::from));
        }
    }
    written.map(|()| imported.len())
}

fn id_list(ids: &[ResponseId]) -> String {
    ids.iter()
        .map(|id| id.0.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

async fn stage_and_complete(
    db: &Db,
    q: &Questionnaire,
    imported: &[crate::survey::ImportedResponse],
    staged: &mut Vec<ResponseId>,
) -> StoreResult<()> {
    let rows = latin_square(q.conditions.len());
    let t = now();
    for (n, batch) in imported.chunks(IMPORT_BATCH).enumerate() {
        if n > 0 {
            tokio::time::sleep(IMPORT_PAUSE).await;
        }
        let mut tx = db.begin().await?;
        for r in batch {
            let order_row = rows.iter().position(|row| *row == r.order).unwrap_or(0);
            let token = crate::account::secret_hash(&crate::account::new_secret());
            // Staged: not complete, and never active, so that nothing counts it yet.
            let id: ResponseId = crate::on_tx!(tx, |e| {
                sqlx::query_scalar(
                "INSERT INTO responses (questionnaire_id, token_hash, order_row, video_order, statement_orders, stage, stage_since_ms,
                                        age, gender, started_at, last_active_at, completed_at, source)
                 VALUES ($1, $2, $3, $4, $5, 'done', $6, $7, $8, $9, 0, NULL, 'import') RETURNING id",
            )
            .bind(q.id)
            .bind(token)
            .bind(order_row as i64)
            .bind(sqlx::types::Json(&r.order))
            .bind(sqlx::types::Json(&r.statement_orders))
            .bind(t * 1000)
            .bind(r.age)
            .bind(&r.gender)
            .bind(t)
            .fetch_one(e)
            .await
            })?;
            staged.push(id);
            for (c, shown) in r.statement_orders.iter().enumerate() {
                for (position, &s) in shown.iter().enumerate() {
                    crate::on_tx!(tx, |e| {
                        sqlx::query("INSERT INTO answers (response_id, condition_id, statement_id, position, value, answered_at) VALUES ($1, $2, $3, $4, $5, $6)")
                        .bind(id)
                        .bind(q.conditions[c].id)
                        .bind(q.statements[s].id)
                        .bind(position as i64)
                        .bind(i64::from(r.values[c][s]))
                        .bind(t)
                        .execute(e)
                        .await.map(crate::store::Done::from)
                    })?;
                }
            }
        }
        tx.commit().await?;
    }
    // All staged: complete at once, in one short transaction.
    let mut tx = db.begin().await?;
    let mut completed = 0u64;
    for chunk in staged.chunks(500) {
        let list = id_list(chunk);
        let done = crate::on_tx!(tx, |e| sqlx::query(sqlx::AssertSqlSafe(format!(
            "UPDATE responses SET completed_at = $1, last_active_at = $1
             WHERE id IN ({list}) AND completed_at IS NULL"
        )))
        .bind(t)
        .execute(e)
        .await
        .map(crate::store::Done::from))?;
        completed += done.rows_affected();
    }
    if completed != staged.len() as u64 {
        // Some were removed meanwhile (the questionnaire deleted, a sweep): all or none.
        tx.rollback().await?;
        return Err(StoreError::Conflict(
            "the questionnaire changed during the import; nothing was imported, try again"
                .to_owned(),
        ));
    }
    tx.commit().await?;
    Ok(())
}

/// Removes imported respondents that an import staged over an hour ago and never made
/// complete: it died on the way (run at start).
pub async fn sweep_unfinished_imports(db: &Db) -> StoreResult<u64> {
    let done = crate::on_db!(db, |e| {
        sqlx::query(
        "DELETE FROM responses WHERE source = 'import' AND completed_at IS NULL AND started_at < $1"
    )
    .bind(now() - STAGED_FOR_S)
    .execute(e)
    .await
    .map(crate::store::Done::from)
    })?;
    Ok(done.rows_affected())
}

/// Complete responses that failed the attention check: left out of results and exports.
pub async fn failed_attention(db: &Db, q: QuestionnaireId) -> StoreResult<i64> {
    Ok(crate::on_db!(db, |e| {
        sqlx::query_scalar("SELECT COUNT(*) FROM responses WHERE questionnaire_id = $1 AND completed_at IS NOT NULL AND attention_ok = FALSE")
        .bind(q)
        .fetch_one(e)
        .await
    })?)
}

/// The extra questions' answers of complete responses: (response, question, value).
pub async fn question_answers(
    db: &Db,
    q: QuestionnaireId,
) -> StoreResult<Vec<(ResponseId, i64, String)>> {
    Ok(crate::on_db!(db, |e| {
        sqlx::query_as(
        "SELECT a.response_id, a.question_id, a.value FROM question_answers a JOIN responses r ON r.id = a.response_id
         WHERE r.questionnaire_id = $1 ORDER BY a.response_id",
    )
    .bind(q)
    .fetch_all(e)
    .await
    })?)
}
