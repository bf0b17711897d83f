//! Server-side login sessions. The cookie holds a random secret; the row is keyed by its
//! hash and carries the session's CSRF token. A session ends at its end of life, after a
//! time without use, when its user logs out, or when an admin revokes it or disables the
//! account.

use super::Db;
use sqlx::{FromRow, Row};

use super::users::User;
use super::{StoreResult, now};
use crate::account::{new_secret, secret_hash};
use crate::ids::UserId;

/// A session's last use is written at most this often (seconds): every page asks for the
/// session, and a write per request would serialise them all on the database.
const TOUCH_EVERY_S: i64 = 60;

/// A fresh session: the cookie value (shown to the browser once) and its CSRF token.
pub struct NewSession {
    pub cookie_value: String,
    pub csrf_token: String,
}

/// How long sessions last: from login, and since their last use.
#[derive(Debug, Clone, Copy)]
pub struct Lifetime {
    pub ttl_s: i64,
    pub idle_s: i64,
}

pub async fn create(db: &Db, user: UserId, life: Lifetime) -> StoreResult<NewSession> {
    let cookie_value = new_secret();
    let csrf_token = new_secret();
    let t = now();
    // Ended sessions are swept here rather than by a timer: logins are rare and cheap.
    crate::on_db!(db, |e| sqlx::query(
        "DELETE FROM sessions WHERE expires_at < $1 OR last_seen_at < $2"
    )
    .bind(t)
    .bind(t - life.idle_s)
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    crate::on_db!(db, |e| {
        sqlx::query("INSERT INTO sessions (id_hash, user_id, csrf_token, created_at, expires_at, last_seen_at) VALUES ($1, $2, $3, $4, $5, $6)")
        .bind(secret_hash(&cookie_value))
        .bind(user)
        .bind(&csrf_token)
        .bind(t)
        .bind(t + life.ttl_s)
        .bind(t)
        .execute(e)
        .await.map(crate::store::Done::from)
    })?;
    Ok(NewSession {
        cookie_value,
        csrf_token,
    })
}

/// The live session's user and CSRF token, if the cookie value names one; its use is noted.
pub async fn resolve(
    db: &Db,
    cookie_value: &str,
    idle_s: i64,
) -> StoreResult<Option<(User, String)>> {
    let hash = secret_hash(cookie_value);
    let t = now();
    // Every page asks this, so user, token and last use come in one query.
    let row = crate::on_db!(db, |e| {
        sqlx::query(
        "SELECT u.id, u.email, u.role, u.created_at, s.csrf_token, s.last_seen_at
         FROM sessions s JOIN users u ON u.id = s.user_id
         WHERE s.id_hash = $1 AND s.expires_at >= $2 AND s.last_seen_at >= $3 AND u.disabled_at IS NULL",
    )
    .bind(&hash)
    .bind(t)
    .bind(t - idle_s)
    .fetch_optional(e)
    .await
    .and_then(|row| row
        .map(|row| Ok((User::from_row(&row)?, row.try_get::<String, _>("csrf_token")?, row.try_get::<i64, _>("last_seen_at")?)))
        .transpose())
    })?;
    let Some((user, csrf, last_seen_at)) = row else {
        return Ok(None);
    };
    if t - last_seen_at >= TOUCH_EVERY_S {
        crate::on_db!(db, |e| sqlx::query(
            "UPDATE sessions SET last_seen_at = $1 WHERE id_hash = $2"
        )
        .bind(t)
        .bind(&hash)
        .execute(e)
        .await
        .map(crate::store::Done::from))?;
    }
    Ok(Some((user, csrf)))
}

/// Whether the session (by its hash) still works, for streams that outlive the request
/// that opened them. An open stream is use, so the idle limit does not end it; revoking
/// it, disabling its user or its end of life does.
pub async fn is_live(db: &Db, id_hash: &str) -> StoreResult<bool> {
    Ok(crate::on_db!(db, |e| sqlx::query(
        "SELECT CAST(1 AS BIGINT) FROM sessions s JOIN users u ON u.id = s.user_id
         WHERE s.id_hash = $1 AND s.expires_at >= $2 AND u.disabled_at IS NULL",
    )
    .bind(id_hash)
    .bind(now())
    .fetch_optional(e)
    .await
    .map(|row| row.is_some()))?)
}

pub async fn delete(db: &Db, cookie_value: &str) -> StoreResult<()> {
    crate::on_db!(db, |e| sqlx::query(
        "DELETE FROM sessions WHERE id_hash = $1"
    )
    .bind(secret_hash(cookie_value))
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    Ok(())
}

/// Ends every session of the user; how many there were.
pub async fn delete_all(db: &Db, user: UserId) -> StoreResult<u64> {
    Ok(crate::on_db!(db, |e| sqlx::query(
        "DELETE FROM sessions WHERE user_id = $1"
    )
    .bind(user)
    .execute(e)
    .await
    .map(crate::store::Done::from))?
    .rows_affected())
}
