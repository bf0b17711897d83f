//! Each study's labelling rule; the default until one is saved.

use sqlx::SqlitePool;

use super::{StoreResult, now};
use crate::gaze::labels::LabelRule;
use crate::ids::StudyId;

pub async fn rule(db: &SqlitePool, study: StudyId) -> StoreResult<LabelRule> {
    let stored: Option<sqlx::types::Json<LabelRule>> =
        sqlx::query_scalar("SELECT rule FROM label_rules WHERE study_id = ?")
            .bind(study)
            .fetch_optional(db)
            .await?;
    Ok(stored.map_or_else(LabelRule::default, |j| j.0))
}

pub async fn set_rule(db: &SqlitePool, study: StudyId, rule: &LabelRule) -> StoreResult<()> {
    sqlx::query(
        "INSERT INTO label_rules (study_id, rule, updated_at) VALUES (?, ?, ?)
         ON CONFLICT (study_id) DO UPDATE SET rule = excluded.rule, updated_at = excluded.updated_at",
    )
    .bind(study)
    .bind(sqlx::types::Json(rule))
    .bind(now())
    .execute(db)
    .await?;
    Ok(())
}
