//! API tokens for scripts and robots: shown once at creation, stored as a hash.

use serde::Serialize;
use sqlx::SqlitePool;

use super::users::User;
use super::{StoreError, StoreResult, now};
use crate::account::{new_api_token, secret_hash};
use crate::ids::{TokenId, UserId};

#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct ApiToken {
    pub id: TokenId,
    pub name: String,
    /// The first characters of the token, so its owner can tell tokens apart.
    pub prefix: String,
    pub created_at: i64,
    pub last_used_at: Option<i64>,
}

/// Creates a token and returns it with its one-time plain value.
pub async fn create(db: &SqlitePool, user: UserId, name: &str) -> StoreResult<(ApiToken, String)> {
    let secret = new_api_token();
    let token = sqlx::query_as(
        "INSERT INTO api_tokens (user_id, name, token_hash, prefix, created_at) VALUES (?, ?, ?, ?, ?)
         RETURNING id, name, prefix, created_at, last_used_at",
    )
    .bind(user)
    .bind(name)
    .bind(secret_hash(&secret))
    .bind(&secret[..12])
    .bind(now())
    .fetch_one(db)
    .await?;
    Ok((token, secret))
}

pub async fn list(db: &SqlitePool, user: UserId) -> StoreResult<Vec<ApiToken>> {
    Ok(sqlx::query_as(
        "SELECT id, name, prefix, created_at, last_used_at FROM api_tokens WHERE user_id = ? ORDER BY id",
    )
    .bind(user)
    .fetch_all(db)
    .await?)
}

/// Deletes one of the user's own tokens; another user's token is "not found".
pub async fn delete(db: &SqlitePool, user: UserId, id: TokenId) -> StoreResult<()> {
    let done = sqlx::query("DELETE FROM api_tokens WHERE id = ? AND user_id = ?")
        .bind(id)
        .bind(user)
        .execute(db)
        .await?;
    if done.rows_affected() == 0 {
        return Err(StoreError::NotFound);
    }
    Ok(())
}

/// The token's owner. The last use is noted at most once a minute: a robot asking 30 times
/// a second must not turn every request into a database write.
pub async fn resolve(db: &SqlitePool, secret: &str) -> StoreResult<Option<User>> {
    let hash = secret_hash(secret);
    let found: Option<(UserId, Option<i64>)> =
        sqlx::query_as("SELECT user_id, last_used_at FROM api_tokens WHERE token_hash = ?")
            .bind(&hash)
            .fetch_optional(db)
            .await?;
    let t = now();
    if let Some((_, last)) = found {
        if last.is_none_or(|last| t - last >= 60) {
            sqlx::query("UPDATE api_tokens SET last_used_at = ? WHERE token_hash = ?")
                .bind(t)
                .bind(&hash)
                .execute(db)
                .await?;
        }
    }
    let user_id = found.map(|(id, _)| id);
    match user_id {
        Some(id) => Ok(Some(super::users::get(db, id).await?)),
        None => Ok(None),
    }
}
