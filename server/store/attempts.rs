//! Attempts counted in a sliding window (the login limiter's, the questionnaire throttle's),
//! kept in the database so that every server of one installation counts the same ones. The
//! table's name is the first use's; the keys of each use begin with their own prefix before
//! they are hashed.

use std::time::Duration;

/// No window is longer: rows older than this are dropped whatever their key, so keys never
/// seen again (a questionnaire's one-off respondents) do not stay.
pub const LONGEST_WINDOW: Duration = Duration::from_secs(60 * 60);

use super::{Db, StoreResult};

/// Checks every `(key, max)` and, only when all allow it, counts one attempt for each, in
/// one write transaction: parallel requests, on one server or several, cannot all pass a
/// check made before any is counted. `Err(wait)` says how long until the fullest key frees a
/// place. The keys' attempts older than the window are dropped first (and anyone's older than
/// [`LONGEST_WINDOW`]), so the table holds at most `max` rows per key seen within it.
pub async fn hit_all(
    db: &Db,
    keys: &[(&str, u32)],
    window: Duration,
) -> StoreResult<Result<(), Duration>> {
    let now = db.clock_ms().await?;
    let window_ms = window.as_millis() as i64;
    // A flood of attempts already over the limit is refused by a read, without the write
    // lock, so that it cannot hold up the logins (and every other write) that may pass.
    if let Some(wait) = full(db, keys, now, window_ms).await? {
        return Ok(Err(wait));
    }
    debug_assert!(window <= LONGEST_WINDOW);
    let mut tx = db.begin_immediate().await?;
    crate::on_tx!(tx, |e| sqlx::query(
        "DELETE FROM login_attempts WHERE at_ms <= $1"
    )
    .bind(now - LONGEST_WINDOW.as_millis() as i64)
    .execute(e)
    .await
    .map(super::Done::from))?;
    for (key, _) in keys {
        crate::on_tx!(tx, |e| sqlx::query(
            "DELETE FROM login_attempts WHERE key = $1 AND at_ms <= $2"
        )
        .bind(key)
        .bind(now - window_ms)
        .execute(e)
        .await
        .map(super::Done::from))?;
    }
    for (key, max) in keys {
        let (n, oldest): (i64, Option<i64>) = crate::on_tx!(tx, |e| sqlx::query_as(
            "SELECT count(*), min(at_ms) FROM login_attempts WHERE key = $1"
        )
        .bind(key)
        .fetch_one(e)
        .await)?;
        if n >= i64::from(*max) {
            let left = window_ms - (now - oldest.unwrap_or(now));
            return Ok(Err(Duration::from_millis(left.max(0) as u64)));
        }
    }
    for (key, _) in keys {
        crate::on_tx!(tx, |e| sqlx::query(
            "INSERT INTO login_attempts (key, at_ms) VALUES ($1, $2)"
        )
        .bind(key)
        .bind(now)
        .execute(e)
        .await
        .map(super::Done::from))?;
    }
    tx.commit().await?;
    Ok(Ok(()))
}

/// How long until the fullest of `keys` frees a place, if one is full (a read, no lock).
async fn full(
    db: &Db,
    keys: &[(&str, u32)],
    now: i64,
    window_ms: i64,
) -> StoreResult<Option<Duration>> {
    for (key, max) in keys {
        let (n, oldest): (i64, Option<i64>) = crate::on_db!(db, |e| sqlx::query_as(
            "SELECT count(*), min(at_ms) FROM login_attempts WHERE key = $1 AND at_ms > $2"
        )
        .bind(key)
        .bind(now - window_ms)
        .fetch_one(e)
        .await)?;
        if n >= i64::from(*max) {
            let left = window_ms - (now - oldest.unwrap_or(now));
            return Ok(Some(Duration::from_millis(left.max(0) as u64)));
        }
    }
    Ok(None)
}

/// Takes back the latest attempt of `key` (a counted attempt that turned out not to be one).
pub async fn forget_latest(db: &Db, key: &str) -> StoreResult<()> {
    crate::on_db!(db, |e| sqlx::query(
        "DELETE FROM login_attempts WHERE id =
            (SELECT id FROM login_attempts WHERE key = $1 ORDER BY at_ms DESC, id DESC LIMIT 1)"
    )
    .bind(key)
    .execute(e)
    .await
    .map(super::Done::from))?;
    Ok(())
}

/// Forgets every attempt of `key`.
pub async fn clear(db: &Db, key: &str) -> StoreResult<()> {
    crate::on_db!(db, |e| sqlx::query(
        "DELETE FROM login_attempts WHERE key = $1"
    )
    .bind(key)
    .execute(e)
    .await
    .map(super::Done::from))?;
    Ok(())
}
