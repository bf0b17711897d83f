//! Accounts.

use serde::Serialize;
use sqlx::sqlite::SqliteRow;
use sqlx::{FromRow, Row, SqlitePool};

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

impl FromRow<'_, SqliteRow> for User {
    fn from_row(row: &SqliteRow) -> Result<Self, sqlx::Error> {
        Ok(User {
            id: row.try_get("id")?,
            email: row.try_get("email")?,
            role: decode(row.try_get::<String, _>("role")?.parse())?,
            created_at: row.try_get("created_at")?,
        })
    }
}

/// Maps a domain parse error of a stored value to sqlx's decode error.
pub(crate) fn decode<T, E: std::error::Error + Send + Sync + 'static>(
    parsed: Result<T, E>,
) -> Result<T, sqlx::Error> {
    parsed.map_err(|e| sqlx::Error::Decode(Box::new(e)))
}

pub async fn create(
    db: &SqlitePool,
    email: &str,
    role: Role,
    password_hash: &str,
) -> StoreResult<User> {
    Ok(sqlx::query_as(
        "INSERT INTO users (email, role, password_hash, created_at) VALUES (?, ?, ?, ?)
         RETURNING id, email, role, created_at",
    )
    .bind(email)
    .bind(role.as_str())
    .bind(password_hash)
    .bind(now())
    .fetch_one(db)
    .await?)
}

pub async fn get(db: &SqlitePool, id: UserId) -> StoreResult<User> {
    Ok(
        sqlx::query_as("SELECT id, email, role, created_at FROM users WHERE id = ?")
            .bind(id)
            .fetch_one(db)
            .await?,
    )
}

pub async fn find_by_email(db: &SqlitePool, email: &str) -> StoreResult<Option<User>> {
    Ok(
        sqlx::query_as("SELECT id, email, role, created_at FROM users WHERE email = ?")
            .bind(email)
            .fetch_optional(db)
            .await?,
    )
}

/// The user and their password hash, for a login attempt.
pub async fn credentials(db: &SqlitePool, email: &str) -> StoreResult<Option<(User, String)>> {
    let row =
        sqlx::query("SELECT id, email, role, created_at, password_hash FROM users WHERE email = ?")
            .bind(email)
            .fetch_optional(db)
            .await?;
    row.map(|row| Ok((User::from_row(&row)?, row.try_get("password_hash")?)))
        .transpose()
}

pub async fn list(db: &SqlitePool) -> StoreResult<Vec<User>> {
    Ok(
        sqlx::query_as("SELECT id, email, role, created_at FROM users ORDER BY email")
            .fetch_all(db)
            .await?,
    )
}
