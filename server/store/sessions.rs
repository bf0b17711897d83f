//! Server-side login sessions. The cookie holds a random secret; the row is keyed by its
//! hash and carries the session's CSRF token.

use sqlx::{FromRow, Row, SqlitePool};

use super::users::User;
use super::{StoreResult, now};
use crate::account::{new_secret, secret_hash};
use crate::ids::UserId;

/// A fresh session: the cookie value (shown to the browser once) and its CSRF token.
pub struct NewSession {
    pub cookie_value: String,
    pub csrf_token: String,
}

pub async fn create(db: &SqlitePool, user: UserId, ttl_s: i64) -> StoreResult<NewSession> {
    let cookie_value = new_secret();
    let csrf_token = new_secret();
    let t = now();
    // Expired sessions are swept here rather than by a timer: logins are rare and cheap.
    sqlx::query("DELETE FROM sessions WHERE expires_at < ?")
        .bind(t)
        .execute(db)
        .await?;
    sqlx::query("INSERT INTO sessions (id_hash, user_id, csrf_token, created_at, expires_at) VALUES (?, ?, ?, ?, ?)")
        .bind(secret_hash(&cookie_value))
        .bind(user)
        .bind(&csrf_token)
        .bind(t)
        .bind(t + ttl_s)
        .execute(db)
        .await?;
    Ok(NewSession {
        cookie_value,
        csrf_token,
    })
}

/// The live session's user and CSRF token, if the cookie value names one.
pub async fn resolve(db: &SqlitePool, cookie_value: &str) -> StoreResult<Option<(User, String)>> {
    // Every page asks this, so user and token come in one query.
    let row = sqlx::query(
        "SELECT u.id, u.email, u.role, u.created_at, s.csrf_token FROM sessions s JOIN users u ON u.id = s.user_id
         WHERE s.id_hash = ? AND s.expires_at >= ?",
    )
    .bind(secret_hash(cookie_value))
    .bind(now())
    .fetch_optional(db)
    .await?;
    row.map(|row| Ok((User::from_row(&row)?, row.try_get("csrf_token")?)))
        .transpose()
}

pub async fn delete(db: &SqlitePool, cookie_value: &str) -> StoreResult<()> {
    sqlx::query("DELETE FROM sessions WHERE id_hash = ?")
        .bind(secret_hash(cookie_value))
        .execute(db)
        .await?;
    Ok(())
}
