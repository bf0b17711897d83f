//! Each study's labelling rule; the default until one is saved.

use super::Db;

use super::{StoreResult, now};
use crate::gaze::labels::LabelRule;
use crate::ids::StudyId;

pub async fn rule(db: &Db, study: StudyId) -> StoreResult<LabelRule> {
    let stored: Option<sqlx::types::Json<LabelRule>> = crate::on_db!(db, |e| sqlx::query_scalar(
        "SELECT rule FROM label_rules WHERE study_id = $1"
    )
    .bind(study)
    .fetch_optional(e)
    .await)?;
    Ok(stored.map_or_else(LabelRule::default, |j| j.0))
}

pub async fn set_rule(db: &Db, study: StudyId, rule: &LabelRule) -> StoreResult<()> {
    crate::on_db!(db, |e| {
        sqlx::query(
        "INSERT INTO label_rules (study_id, rule, updated_at) VALUES ($1, $2, $3)
         ON CONFLICT (study_id) DO UPDATE SET rule = excluded.rule, updated_at = excluded.updated_at",
    )
    .bind(study)
    .bind(sqlx::types::Json(rule))
    .bind(now())
    .execute(e)
    .await.map(crate::store::Done::from)
    })?;
    Ok(())
}
