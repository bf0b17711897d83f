//! The job queue's rows: enqueue, claim with a lease, heartbeat, finish, cancel.

use super::Db;
use serde::Serialize;

use super::{StoreResult, now};
use crate::ids::{JobId, StudyId, UserId};

/// Where a job is; the column's CHECK allows exactly these.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, sqlx::Type, utoipa::ToSchema)]
#[sqlx(rename_all = "lowercase", type_name = "text")]
#[serde(rename_all = "lowercase")]
pub enum JobStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl JobStatus {
    /// Queued or running: its page and list row follow it live.
    pub fn is_live(self) -> bool {
        matches!(self, JobStatus::Queued | JobStatus::Running)
    }

    /// Failed or cancelled: it may be queued again.
    pub fn may_retry(self) -> bool {
        matches!(self, JobStatus::Failed | JobStatus::Cancelled)
    }
}

crate::study::text_enum!(
    JobStatus,
    "status",
    Queued = "queued",
    Running = "running",
    Succeeded = "succeeded",
    Failed = "failed",
    Cancelled = "cancelled"
);

/// What a job runs; the column's CHECK allows exactly these.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, sqlx::Type, utoipa::ToSchema)]
#[sqlx(rename_all = "lowercase", type_name = "text")]
#[serde(rename_all = "lowercase")]
pub enum JobKind {
    /// One training run.
    Train,
    /// Several runs in one job (the paper's grid), one results table.
    Grid,
}

crate::study::text_enum!(JobKind, "kind", Train = "train", Grid = "grid");

#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Job {
    pub id: JobId,
    pub study_id: StudyId,
    pub kind: JobKind,
    #[schema(value_type = Object)]
    pub params: sqlx::types::Json<serde_json::Value>,
    pub status: JobStatus,
    #[schema(value_type = Option<Object>)]
    pub progress: Option<sqlx::types::Json<serde_json::Value>>,
    #[schema(value_type = Option<Object>)]
    pub result: Option<sqlx::types::Json<serde_json::Value>>,
    pub error: Option<String>,
    pub attempts: i64,
    pub max_attempts: i64,
    pub cancel_requested: bool,
    pub created_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
}

const COLUMNS: &str =
    "id, study_id, kind, params, status, progress, result, error, attempts, max_attempts,
    cancel_requested, created_at, started_at, finished_at";

pub async fn enqueue(
    db: &Db,
    study: StudyId,
    kind: JobKind,
    params: &serde_json::Value,
    by: Option<UserId>,
) -> StoreResult<Job> {
    let job = crate::on_db!(db, |e| {
        sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "INSERT INTO jobs (study_id, kind, params, created_by, created_at) VALUES ($1, $2, $3, $4, $5) RETURNING {COLUMNS}"
    )))
    .bind(study)
    .bind(kind)
    .bind(sqlx::types::Json(params))
    .bind(by)
    .bind(now())
    .fetch_one(e)
    .await
    })?;
    db.announce_job().await?;
    Ok(job)
}

pub async fn get(db: &Db, id: JobId) -> StoreResult<Job> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("SELECT {COLUMNS} FROM jobs WHERE id = $1")
    ))
    .bind(id)
    .fetch_one(e)
    .await)?)
}

pub async fn list(db: &Db, study: StudyId) -> StoreResult<Vec<Job>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("SELECT {COLUMNS} FROM jobs WHERE study_id = $1 ORDER BY id DESC")
    ))
    .bind(study)
    .fetch_all(e)
    .await)?)
}

/// Takes the oldest claimable job for `worker`: a queued one, or a running one whose lease
/// ran out (its worker died) with attempts left. One statement, so two workers never take
/// the same job (on PostgreSQL the inner select skips rows another claim holds, so two
/// claims at once take two jobs). Jobs out of attempts are failed first.
pub async fn claim(db: &Db, worker: &str, lease_ms: i64) -> StoreResult<Option<Job>> {
    let now = db.clock_ms().await?;
    let skip_locked = super::Dialect::skip_locked(db.engine());
    crate::on_db!(db, |e| {
        sqlx::query(
        "UPDATE jobs SET status = 'failed', error = 'its worker stopped answering ' || attempts || ' time(s)',
            finished_at = $1 WHERE status = 'running' AND lease_until_ms < $2 AND attempts >= max_attempts",
    )
    .bind(super::now())
    .bind(now)
    .execute(e)
    .await.map(crate::store::Done::from)
    })?;
    Ok(crate::on_db!(db, |e| {
        sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "UPDATE jobs SET status = 'running', lease_owner = $1, lease_until_ms = $2, attempts = attempts + 1,
            started_at = COALESCE(started_at, $3)
         WHERE id = (SELECT id FROM jobs
                     WHERE status = 'queued' OR (status = 'running' AND lease_until_ms < $4)
                     ORDER BY id LIMIT 1{skip_locked})
         RETURNING {COLUMNS}"
    )))
    .bind(worker)
    .bind(now + lease_ms)
    .bind(super::now())
    .bind(now)
    .fetch_optional(e)
    .await
    })?)
}

/// Renews `worker`'s lease and records the progress; answers whether a cancel was asked for,
/// or `None` when the job is no longer this worker's.
pub async fn heartbeat(
    db: &Db,
    id: JobId,
    worker: &str,
    lease_ms: i64,
    progress: Option<&serde_json::Value>,
) -> StoreResult<Option<bool>> {
    Ok(crate::on_db!(db, |e| sqlx::query_scalar(
        "UPDATE jobs SET lease_until_ms = $1, progress = COALESCE($2, progress)
         WHERE id = $3 AND lease_owner = $4 AND status = 'running' RETURNING cancel_requested",
    )
    .bind(db.clock_ms().await? + lease_ms)
    .bind(progress.map(sqlx::types::Json))
    .bind(id)
    .bind(worker)
    .fetch_optional(e)
    .await)?)
}

/// Ends a job `worker` holds: succeeded with a result, failed or cancelled with a reason.
pub async fn finish(
    db: &Db,
    id: JobId,
    worker: &str,
    status: JobStatus,
    result: Option<&serde_json::Value>,
    error: Option<&str>,
) -> StoreResult<bool> {
    let done = crate::on_db!(db, |e| {
        sqlx::query(
        "UPDATE jobs SET status = $1, result = $2, error = $3, finished_at = $4, lease_owner = NULL
         WHERE id = $5 AND lease_owner = $6 AND status = 'running'",
    )
    .bind(status)
    .bind(result.map(sqlx::types::Json))
    .bind(error)
    .bind(now())
    .bind(id)
    .bind(worker)
    .execute(e)
    .await.map(crate::store::Done::from)
    })?;
    Ok(done.rows_affected() == 1)
}

/// A queued job is cancelled at once; a running one is asked to stop (its worker checks
/// between batches). Answers the job as it is now.
pub async fn cancel(db: &Db, id: JobId) -> StoreResult<Job> {
    crate::on_db!(db, |e| sqlx::query(
        "UPDATE jobs SET status = CASE status WHEN 'queued' THEN 'cancelled' ELSE status END,
            finished_at = CASE status WHEN 'queued' THEN $1 ELSE finished_at END,
            cancel_requested = CASE status WHEN 'running' THEN TRUE ELSE cancel_requested END
         WHERE id = $2",
    )
    .bind(now())
    .bind(id)
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    get(db, id).await
}

/// Puts a failed or cancelled job back in the queue with fresh attempts.
pub async fn retry(db: &Db, id: JobId) -> StoreResult<Job> {
    crate::on_db!(db, |e| sqlx::query(
        "UPDATE jobs SET status = 'queued', attempts = 0, cancel_requested = FALSE, error = NULL,
            progress = NULL, result = NULL, finished_at = NULL, lease_owner = NULL
         WHERE id = $1 AND status IN ('failed', 'cancelled')",
    )
    .bind(id)
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    // The job as it was queued: once announced, a worker may take it at once.
    let job = get(db, id).await?;
    db.announce_job().await?;
    Ok(job)
}

/// Takes run `run` of job `id` for `worker`: free, held under a lease that ran out or by
/// this worker already (a retried job), and not yet registered as a model. One statement,
/// so two workers never hold one run.
pub async fn claim_run(
    db: &Db,
    id: JobId,
    run: i64,
    worker: &str,
    lease_ms: i64,
) -> StoreResult<bool> {
    let now = db.clock_ms().await?;
    let done = crate::on_db!(db, |e| {
        sqlx::query(
        "INSERT INTO run_claims (job_id, run, worker, lease_until_ms)
         SELECT $1, $2, $3, $4 WHERE NOT EXISTS (SELECT 1 FROM models WHERE job_id = $1 AND run = $2)
         ON CONFLICT (job_id, run) DO UPDATE SET worker = excluded.worker,
            lease_until_ms = excluded.lease_until_ms
         WHERE run_claims.lease_until_ms < $5 OR run_claims.worker = excluded.worker",
    )
    .bind(id)
    .bind(run)
    .bind(worker)
    .bind(now + lease_ms)
    .bind(now)
    .execute(e)
    .await
    .map(crate::store::Done::from)
    })?;
    Ok(done.rows_affected() == 1)
}

/// Renews `worker`'s lease on a run of a running job; answers whether a cancel was asked
/// for, or `None` when the run is no longer this worker's or the job has ended.
pub async fn heartbeat_run(
    db: &Db,
    id: JobId,
    run: i64,
    worker: &str,
    lease_ms: i64,
) -> StoreResult<Option<bool>> {
    Ok(crate::on_db!(db, |e| sqlx::query_scalar(
        "UPDATE run_claims SET lease_until_ms = $1
         WHERE job_id = $2 AND run = $3 AND worker = $4
            AND EXISTS (SELECT 1 FROM jobs WHERE id = $2 AND status = 'running')
         RETURNING (SELECT cancel_requested FROM jobs WHERE id = $2)",
    )
    .bind(db.clock_ms().await? + lease_ms)
    .bind(id)
    .bind(run)
    .bind(worker)
    .fetch_optional(e)
    .await)?)
}

/// The runs of job `id` held under a live lease now, and by whom.
pub async fn held_runs(db: &Db, id: JobId) -> StoreResult<Vec<(i64, String)>> {
    Ok(crate::on_db!(db, |e| {
        sqlx::query_as(
        "SELECT run, worker FROM run_claims WHERE job_id = $1 AND lease_until_ms >= $2 ORDER BY run",
    )
    .bind(id)
    .bind(db.clock_ms().await?)
    .fetch_all(e)
    .await
    })?)
}

/// Running grid jobs no one has asked to stop, oldest first: those another worker may help.
pub async fn helpable(db: &Db) -> StoreResult<Vec<Job>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!(
            "SELECT {COLUMNS} FROM jobs WHERE status = 'running' AND kind = 'grid'
            AND cancel_requested = FALSE ORDER BY id"
        )
    ))
    .fetch_all(e)
    .await)?)
}

/// Fails a running job from a run a helping worker could not train (its holder's next
/// heartbeat then finds the job ended and stops).
pub async fn fail_running(db: &Db, id: JobId, error: &str) -> StoreResult<bool> {
    let done = crate::on_db!(db, |e| sqlx::query(
        "UPDATE jobs SET status = 'failed', error = $1, finished_at = $2, lease_owner = NULL
         WHERE id = $3 AND status = 'running'",
    )
    .bind(error)
    .bind(now())
    .bind(id)
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    Ok(done.rows_affected() == 1)
}
