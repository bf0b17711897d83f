//! Accounts.

use super::Db;
use serde::Serialize;
use sqlx::{FromRow, Row};

use super::{StoreResult, now};
use crate::account::Role;
use crate::ids::UserId;

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct User {
    pub id: UserId,
    pub email: String,
    pub role: Role,
    pub created_at: i64,
}

crate::from_row!(User, |row| {
    Ok(User {
        id: row.try_get("id")?,
        email: row.try_get("email")?,
        role: decode(row.try_get::<String, _>("role")?.parse())?,
        created_at: row.try_get("created_at")?,
    })
});

/// Maps a domain parse error of a stored value to sqlx's decode error.
pub(crate) fn decode<T, E: std::error::Error + Send + Sync + 'static>(
    parsed: Result<T, E>,
) -> Result<T, sqlx::Error> {
    parsed.map_err(|e| sqlx::Error::Decode(Box::new(e)))
}

pub async fn create(db: &Db, email: &str, role: Role, password_hash: &str) -> StoreResult<User> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(
        "INSERT INTO users (email, role, password_hash, created_at) VALUES ($1, $2, $3, $4)
         RETURNING id, email, role, created_at",
    )
    .bind(email)
    .bind(role.as_str())
    .bind(password_hash)
    .bind(now())
    .fetch_one(e)
    .await)?)
}

pub async fn get(db: &Db, id: UserId) -> StoreResult<User> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(
        "SELECT id, email, role, created_at FROM users WHERE id = $1"
    )
    .bind(id)
    .fetch_one(e)
    .await)?)
}

pub async fn find_by_email(db: &Db, email: &str) -> StoreResult<Option<User>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(
        "SELECT id, email, role, created_at FROM users WHERE email = $1"
    )
    .bind(email)
    .fetch_optional(e)
    .await)?)
}

/// The user and their password hash, for a login attempt.
pub async fn credentials(db: &Db, email: &str) -> StoreResult<Option<(User, String)>> {
    let row = crate::on_db!(db, |e| sqlx::query(
        "SELECT id, email, role, created_at, password_hash FROM users WHERE email = $1"
    )
    .bind(email)
    .fetch_optional(e)
    .await
    .and_then(|row| row
        .map(|row| Ok((
            User::from_row(&row)?,
            row.try_get::<String, _>("password_hash")?
        )))
        .transpose()))?;
    Ok(row)
}

pub async fn list(db: &Db) -> StoreResult<Vec<User>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(
        "SELECT id, email, role, created_at FROM users ORDER BY email"
    )
    .fetch_all(e)
    .await)?)
}

/// An account as an admin sees it: whether it is disabled, and the credentials it holds.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Account {
    #[serde(flatten)]
    pub user: User,
    /// When the account was disabled; none while it may sign in.
    pub disabled_at: Option<i64>,
    /// Live login sessions.
    pub sessions: i64,
    pub tokens: i64,
}

crate::from_row!(Account, |row| {
    Ok(Account {
        user: User::from_row(row)?,
        disabled_at: row.try_get("disabled_at")?,
        sessions: row.try_get("sessions")?,
        tokens: row.try_get("tokens")?,
    })
});

const ACCOUNT: &str = "SELECT u.id, u.email, u.role, u.created_at, u.disabled_at,
     (SELECT count(*) FROM sessions s WHERE s.user_id = u.id AND s.expires_at >= $1) AS sessions,
     (SELECT count(*) FROM api_tokens t WHERE t.user_id = u.id) AS tokens
     FROM users u";

pub async fn accounts(db: &Db) -> StoreResult<Vec<Account>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("{ACCOUNT} ORDER BY u.email")
    ))
    .bind(now())
    .fetch_all(e)
    .await)?)
}

pub async fn account(db: &Db, id: UserId) -> StoreResult<Account> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("{ACCOUNT} WHERE u.id = $2")
    ))
    .bind(now())
    .bind(id)
    .fetch_one(e)
    .await)?)
}

/// Admins that may sign in, besides `except`.
pub async fn other_active_admins(db: &Db, except: UserId) -> StoreResult<i64> {
    Ok(crate::on_db!(db, |e| sqlx::query_scalar(
        "SELECT count(*) FROM users WHERE role = 'admin' AND disabled_at IS NULL AND id != $1",
    )
    .bind(except)
    .fetch_one(e)
    .await)?)
}

/// Disables the account (now) or enables it again.
pub async fn set_disabled(db: &Db, id: UserId, disabled: bool) -> StoreResult<()> {
    let done = crate::on_db!(db, |e| {
        sqlx::query(
        "UPDATE users SET disabled_at = CASE WHEN $1 THEN coalesce(disabled_at, $2) END WHERE id = $3",
    )
    .bind(disabled)
    .bind(now())
    .bind(id)
    .execute(e)
    .await.map(crate::store::Done::from)
    })?;
    found(done.rows_affected())
}

pub async fn set_role(db: &Db, id: UserId, role: Role) -> StoreResult<()> {
    let done = crate::on_db!(db, |e| sqlx::query(
        "UPDATE users SET role = $1 WHERE id = $2"
    )
    .bind(role.as_str())
    .bind(id)
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    found(done.rows_affected())
}

pub async fn set_password_hash(db: &Db, id: UserId, hash: &str) -> StoreResult<()> {
    let done = crate::on_db!(db, |e| sqlx::query(
        "UPDATE users SET password_hash = $1 WHERE id = $2"
    )
    .bind(hash)
    .bind(id)
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    found(done.rows_affected())
}

pub async fn is_disabled(db: &Db, id: UserId) -> StoreResult<bool> {
    let at: Option<Option<i64>> = crate::on_db!(db, |e| sqlx::query_scalar(
        "SELECT disabled_at FROM users WHERE id = $1"
    )
    .bind(id)
    .fetch_optional(e)
    .await)?;
    Ok(at.ok_or(super::StoreError::NotFound)?.is_some())
}

fn found(rows: u64) -> StoreResult<()> {
    if rows == 0 {
        Err(super::StoreError::NotFound)
    } else {
        Ok(())
    }
}
