//! Account administration shared by the shell (`gazelab user add`), the demo and the pages.

use crate::account::{Password, Role, normalise_email};
use crate::store::users::{self, User};
use crate::store::{Store, StoreError};
use crate::study::Invalid;

#[derive(Debug, thiserror::Error)]
pub enum AdminError {
    #[error(transparent)]
    Invalid(#[from] Invalid),
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// Creates an account. Without a password one is generated and returned, to be shown once.
pub async fn add_user(
    store: &Store,
    email: &str,
    role: Role,
    password: Option<Password>,
) -> Result<(User, Option<Password>), AdminError> {
    let email = normalise_email(email)?;
    let generated = password.is_none();
    let password = password.unwrap_or_else(Password::generate);
    password.validate()?;
    let for_hash = password.clone();
    let hash = tokio::task::spawn_blocking(move || for_hash.hash())
        .await
        .map_err(|_| Invalid::new("password", "could not be hashed"))?;
    let user = users::create(&store.db, &email, role, &hash).await?;
    Ok((user, generated.then_some(password)))
}
