//! API tokens for scripts and robots: shown once at creation, stored as a hash, with a
//! scope, the studies an inference token is for, and an optional expiry.

use super::Db;
use serde::Serialize;
use sqlx::{FromRow, Row};

use super::users::{User, decode};
use super::{StoreError, StoreResult, now};
use crate::account::{Scope, new_api_token, secret_hash};
use crate::ids::{StudyId, TokenId, UserId};

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct ApiToken {
    pub id: TokenId,
    pub name: String,
    /// The first characters of the token, so its owner can tell tokens apart.
    pub prefix: String,
    pub scope: Scope,
    /// The studies whose models an inference token may use (empty for a full token).
    pub studies: Vec<StudyId>,
    /// When the token stops working (Unix seconds); none: when it is revoked.
    pub expires_at: Option<i64>,
    pub created_at: i64,
    pub last_used_at: Option<i64>,
}

/// The columns of [`ApiToken`], over `api_tokens t`.
const COLUMNS: &str = "t.id, t.name, t.prefix, t.scope, t.expires_at, t.created_at, t.last_used_at,
     (SELECT string_agg(CAST(study_id AS TEXT), ',') FROM api_token_studies WHERE token_id = t.id) AS studies";

crate::from_row!(ApiToken, |row| {
    let studies: Option<String> = row.try_get("studies")?;
    let mut studies: Vec<StudyId> = studies
        .unwrap_or_default()
        .split(',')
        .filter(|s| !s.is_empty())
        .map(|s| decode(s.parse::<i64>()).map(StudyId))
        .collect::<Result<_, _>>()?;
    studies.sort();
    Ok(ApiToken {
        id: row.try_get("id")?,
        name: row.try_get("name")?,
        prefix: row.try_get("prefix")?,
        scope: decode(row.try_get::<String, _>("scope")?.parse())?,
        studies,
        expires_at: row.try_get("expires_at")?,
        created_at: row.try_get("created_at")?,
        last_used_at: row.try_get("last_used_at")?,
    })
});

/// What a new token is for; the studies are checked by the caller.
pub struct NewToken<'a> {
    pub name: &'a str,
    pub scope: Scope,
    pub studies: &'a [StudyId],
    pub expires_at: Option<i64>,
}

/// A full token without expiry and its one-time plain value (the shell's and tests' way).
pub async fn create(db: &Db, user: UserId, name: &str) -> StoreResult<(ApiToken, String)> {
    let new = NewToken {
        name,
        scope: Scope::Full,
        studies: &[],
        expires_at: None,
    };
    create_scoped(db, user, &new).await
}

/// Creates a token and returns it with its one-time plain value.
pub async fn create_scoped(
    db: &Db,
    user: UserId,
    new: &NewToken<'_>,
) -> StoreResult<(ApiToken, String)> {
    let secret = new_api_token();
    let mut tx = db.begin().await?;
    let (id,): (TokenId,) = crate::on_tx!(tx, |e| {
        sqlx::query_as(
        "INSERT INTO api_tokens (user_id, name, token_hash, prefix, scope, expires_at, created_at)
         VALUES ($1, $2, $3, $4, $5, $6, $7) RETURNING id",
    )
    .bind(user)
    .bind(new.name)
    .bind(secret_hash(&secret))
    .bind(&secret[..12])
    .bind(new.scope.as_str())
    .bind(new.expires_at)
    .bind(now())
    .fetch_one(e)
    .await
    })?;
    for study in new.studies {
        crate::on_tx!(tx, |e| {
            sqlx::query("INSERT INTO api_token_studies (token_id, study_id) VALUES ($1, $2) ON CONFLICT DO NOTHING")
            .bind(id)
            .bind(study)
            .execute(e)
            .await.map(crate::store::Done::from)
        })?;
    }
    let token = crate::on_tx!(tx, |e| sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {COLUMNS} FROM api_tokens t WHERE t.id = $1"
    )))
    .bind(id)
    .fetch_one(e)
    .await)?;
    tx.commit().await?;
    Ok((token, secret))
}

pub async fn list(db: &Db, user: UserId) -> StoreResult<Vec<ApiToken>> {
    Ok(crate::on_db!(db, |e| sqlx::query_as(sqlx::AssertSqlSafe(
        format!("SELECT {COLUMNS} FROM api_tokens t WHERE t.user_id = $1 ORDER BY t.id")
    ))
    .bind(user)
    .fetch_all(e)
    .await)?)
}

/// Deletes one of the user's own tokens; another user's token is "not found".
pub async fn delete(db: &Db, user: UserId, id: TokenId) -> StoreResult<()> {
    let done = crate::on_db!(db, |e| sqlx::query(
        "DELETE FROM api_tokens WHERE id = $1 AND user_id = $2"
    )
    .bind(id)
    .bind(user)
    .execute(e)
    .await
    .map(crate::store::Done::from))?;
    if done.rows_affected() == 0 {
        return Err(StoreError::NotFound);
    }
    Ok(())
}

/// Deletes every token of the user; how many there were.
pub async fn delete_all(db: &Db, user: UserId) -> StoreResult<u64> {
    Ok(crate::on_db!(db, |e| sqlx::query(
        "DELETE FROM api_tokens WHERE user_id = $1"
    )
    .bind(user)
    .execute(e)
    .await
    .map(crate::store::Done::from))?
    .rows_affected())
}

/// What a presented token grants.
#[derive(Debug, Clone)]
pub struct Grant {
    pub user: User,
    pub token: TokenId,
    pub scope: Scope,
    pub studies: Vec<StudyId>,
}

/// A presented token: what it grants, or why it grants nothing.
pub enum Resolved {
    Valid(Grant),
    Unknown,
    Expired,
    Disabled,
}

/// The token's grant. The last use is noted at most once a minute: a robot asking 30 times
/// a second must not turn every request into a database write.
pub async fn resolve(db: &Db, secret: &str) -> StoreResult<Resolved> {
    let hash = secret_hash(secret);
    let Some(row) = crate::on_db!(db, |e| {
        sqlx::query(sqlx::AssertSqlSafe(format!(
        "SELECT {COLUMNS}, t.user_id, u.disabled_at FROM api_tokens t JOIN users u ON u.id = t.user_id
         WHERE t.token_hash = $1"
    )))
    .bind(&hash)
    .fetch_optional(e)
    .await
    .and_then(|row| row
        .map(|row| Ok((ApiToken::from_row(&row)?, row.try_get::<Option<i64>, _>("disabled_at")?, row.try_get::<UserId, _>("user_id")?)))
        .transpose())
    })?
    else {
        return Ok(Resolved::Unknown);
    };
    let (token, disabled_at, user_id) = row;
    let t = now();
    if token.expires_at.is_some_and(|at| at <= t) {
        return Ok(Resolved::Expired);
    }
    if disabled_at.is_some() {
        return Ok(Resolved::Disabled);
    }
    if token.last_used_at.is_none_or(|last| t - last >= 60) {
        crate::on_db!(db, |e| sqlx::query(
            "UPDATE api_tokens SET last_used_at = $1 WHERE id = $2"
        )
        .bind(t)
        .bind(token.id)
        .execute(e)
        .await
        .map(crate::store::Done::from))?;
    }
    let user = super::users::get(db, user_id).await?;
    Ok(Resolved::Valid(Grant {
        user,
        token: token.id,
        scope: token.scope,
        studies: token.studies,
    }))
}

/// Whether the token still works (not revoked, not expired, its owner not disabled), for
/// streams that outlive the request that opened them.
pub async fn is_live(db: &Db, id: TokenId) -> StoreResult<bool> {
    Ok(crate::on_db!(db, |e| sqlx::query(
        "SELECT CAST(1 AS BIGINT) FROM api_tokens t JOIN users u ON u.id = t.user_id
         WHERE t.id = $1 AND (t.expires_at IS NULL OR t.expires_at > $2) AND u.disabled_at IS NULL",
    )
    .bind(id)
    .bind(now())
    .fetch_optional(e)
    .await
    .map(|row| row.is_some()))?)
}
