//! Account administration shared by the shell (`gazelab user …`), the demo and the pages:
//! creating accounts, disabling them, changing roles, resetting passwords and revoking
//! credentials. An installation never loses its last admin this way.

use crate::account::{Password, Role, normalise_email};
use crate::ids::UserId;
use crate::store::users::{self, User};
use crate::store::{Store, StoreError, sessions, tokens};
use crate::study::Invalid;

#[derive(Debug, thiserror::Error)]
pub enum AdminError {
    #[error(transparent)]
    Invalid(#[from] Invalid),
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The change would leave the installation without a way in.
    #[error("{0}")]
    Refused(&'static str),
}

/// What the credentials of an account were when they were revoked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Revoked {
    pub sessions: u64,
    pub tokens: u64,
}

/// Refuses a change that would leave no admin able to sign in.
async fn keeps_an_admin(store: &Store, target: UserId) -> Result<(), AdminError> {
    let user = users::get(&store.db, target).await?;
    if user.role == Role::Admin && users::other_active_admins(&store.db, target).await? == 0 {
        return Err(AdminError::Refused(
            "this is the last admin who can sign in; make another admin first",
        ));
    }
    Ok(())
}

/// Stops an account from signing in and ends its sessions; its tokens stop working while
/// it is disabled.
pub async fn disable(store: &Store, target: UserId) -> Result<(), AdminError> {
    keeps_an_admin(store, target).await?;
    users::set_disabled(&store.db, target, true).await?;
    sessions::delete_all(&store.db, target).await?;
    Ok(())
}

pub async fn enable(store: &Store, target: UserId) -> Result<(), AdminError> {
    Ok(users::set_disabled(&store.db, target, false).await?)
}

pub async fn set_role(store: &Store, target: UserId, role: Role) -> Result<(), AdminError> {
    if role != Role::Admin {
        keeps_an_admin(store, target).await?;
    }
    Ok(users::set_role(&store.db, target, role).await?)
}

/// Gives the account a new generated password, to be shown once, and ends its sessions.
pub async fn reset_password(store: &Store, target: UserId) -> Result<Password, AdminError> {
    let password = Password::generate();
    let for_hash = password.clone();
    let hash = tokio::task::spawn_blocking(move || for_hash.hash())
        .await
        .map_err(|_| Invalid::new("password", "could not be hashed"))?;
    users::set_password_hash(&store.db, target, &hash).await?;
    sessions::delete_all(&store.db, target).await?;
    Ok(password)
}

/// The account holder's own new password, given the current one (a password handed over by
/// an admin is meant to be replaced). Every session of the account ends, this one too.
pub async fn change_password(
    store: &Store,
    user: &User,
    current: Password,
    new: Password,
) -> Result<(), AdminError> {
    new.validate()?;
    let (_, hash) = users::credentials(&store.db, &user.email)
        .await?
        .ok_or(StoreError::NotFound)?;
    let (matches, new_hash) =
        tokio::task::spawn_blocking(move || (current.verify(&hash), new.hash()))
            .await
            .map_err(|_| Invalid::new("password", "could not be hashed"))?;
    if !matches {
        return Err(Invalid::new("current", "is not your current password").into());
    }
    users::set_password_hash(&store.db, user.id, &new_hash).await?;
    sessions::delete_all(&store.db, user.id).await?;
    Ok(())
}

/// Ends every session and deletes every token of the account.
pub async fn revoke(store: &Store, target: UserId) -> Result<Revoked, AdminError> {
    users::get(&store.db, target).await?;
    Ok(Revoked {
        sessions: sessions::delete_all(&store.db, target).await?,
        tokens: tokens::delete_all(&store.db, target).await?,
    })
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
