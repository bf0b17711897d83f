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

/// The token's owner, noting the use.
pub async fn resolve(db: &SqlitePool, secret: &str) -> StoreResult<Option<User>> {
    let user_id: Option<UserId> = sqlx::query_scalar(
        "UPDATE api_tokens SET last_used_at = ? WHERE token_hash = ? RETURNING user_id",
    )
    .bind(now())
    .bind(secret_hash(secret))
    .fetch_optional(db)
    .await?;
    match user_id {
        Some(id) => Ok(Some(super::users::get(db, id).await?)),
        None => Ok(None),
    }
}
