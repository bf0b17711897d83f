//! Accounts: the caller's own (`/api/v1/me`) and, for admins, everyone's: create, disable
//! or enable, change the role, reset the password, revoke sessions and tokens.

use askama::Template;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::Response;
use serde::{Deserialize, Serialize};
use utoipa_axum::{router::OpenApiRouter, routes};

use super::AppState;
use super::auth::{Admin, CurrentUser, SessionUser};
use super::error::{HttpError, HttpResult};
use super::extract::{Form, Json, Path};
use super::render::{PageCtx, redirect};
use crate::account::{Password, Role};
use crate::admin::{self, add_user};
use crate::ids::UserId;
use crate::store::users::{self, Account, User};
use crate::study::Invalid;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(me))
        .routes(routes!(list_api, create_api))
        .routes(routes!(change_api))
        .routes(routes!(password_api))
        .routes(routes!(revoke_api))
        .routes(routes!(list_page, create_page))
        .routes(routes!(change_page))
        .routes(routes!(password_page))
}

/// The account the request is made as.
#[utoipa::path(get, path = "/api/v1/me", tag = "users", responses((status = 200, body = User), (status = 401)))]
async fn me(CurrentUser(user): CurrentUser) -> Json<User> {
    Json(user)
}

#[utoipa::path(get, path = "/api/v1/users", tag = "users", responses((status = 200, body = [Account]), (status = 403)))]
async fn list_api(
    State(state): State<AppState>,
    Admin(_): Admin,
) -> HttpResult<Json<Vec<Account>>> {
    Ok(Json(users::accounts(&state.store.db).await?))
}

/// What an admin changes about an account; fields left out stay as they are.
#[derive(Deserialize, utoipa::ToSchema)]
struct AccountChange {
    role: Option<Role>,
    /// `true` stops the account from signing in and ends its sessions (its tokens stop
    /// working while it is disabled); `false` lets it in again.
    disabled: Option<bool>,
}

/// Applies a change to an account and tells open streams to check their credentials.
async fn change(state: &AppState, id: UserId, change: &AccountChange) -> HttpResult<Account> {
    if let Some(role) = change.role {
        admin::set_role(&state.store, id, role).await?;
    }
    match change.disabled {
        Some(true) => admin::disable(&state.store, id).await?,
        Some(false) => admin::enable(&state.store, id).await?,
        None => {}
    }
    state.revoked();
    Ok(users::account(&state.store.db, id).await?)
}

/// Changes an account's role or disables it. The last admin who can sign in cannot be
/// disabled or demoted (409).
#[utoipa::path(patch, path = "/api/v1/users/{user_id}", tag = "users", params(("user_id" = i64, Path)),
    request_body = AccountChange, responses((status = 200, body = Account), (status = 404), (status = 409)))]
async fn change_api(
    State(state): State<AppState>,
    Admin(_): Admin,
    Path(id): Path<i64>,
    Json(body): Json<AccountChange>,
) -> HttpResult<Json<Account>> {
    Ok(Json(change(&state, UserId(id), &body).await?))
}

#[derive(Serialize, utoipa::ToSchema)]
struct NewPassword {
    /// The account's new password, shown this once; its sessions have ended.
    password: String,
}

/// Gives the account a new generated password and ends its sessions. From a signed-in
/// admin's browser session only, like creating an account.
#[utoipa::path(post, path = "/api/v1/users/{user_id}/password", tag = "users", params(("user_id" = i64, Path)),
    responses((status = 200, body = NewPassword), (status = 403), (status = 404)))]
async fn password_api(
    State(state): State<AppState>,
    Admin(_): Admin,
    // A new password the caller learns is a way in: not for a token.
    SessionUser(_): SessionUser,
    Path(id): Path<i64>,
) -> HttpResult<Json<NewPassword>> {
    let password = admin::reset_password(&state.store, UserId(id)).await?;
    state.revoked();
    Ok(Json(NewPassword {
        password: password.expose().to_owned(),
    }))
}

#[derive(Serialize, utoipa::ToSchema)]
struct RevokedCredentials {
    sessions: u64,
    tokens: u64,
}

/// Ends every session and deletes every token of the account; its open streams end.
#[utoipa::path(post, path = "/api/v1/users/{user_id}/revoke", tag = "users", params(("user_id" = i64, Path)),
    responses((status = 200, body = RevokedCredentials), (status = 404)))]
async fn revoke_api(
    State(state): State<AppState>,
    Admin(_): Admin,
    Path(id): Path<i64>,
) -> HttpResult<Json<RevokedCredentials>> {
    let r = admin::revoke(&state.store, UserId(id)).await?;
    state.revoked();
    Ok(Json(RevokedCredentials {
        sessions: r.sessions,
        tokens: r.tokens,
    }))
}

#[derive(Deserialize, utoipa::ToSchema)]
struct NewUser {
    email: String,
    role: Role,
    /// At least 10 characters; omit it to have one generated.
    #[schema(value_type = Option<String>)]
    password: Option<Password>,
}

#[derive(Serialize, utoipa::ToSchema)]
struct CreatedUser {
    user: User,
    /// The generated password, present only when none was given. Shown this once.
    generated_password: Option<String>,
}

/// Creates an account. From a signed-in admin's browser session only: an account whose
/// password the caller knows would let a token make more credentials.
#[utoipa::path(post, path = "/api/v1/users", tag = "users", request_body = NewUser,
    responses((status = 201, body = CreatedUser), (status = 403), (status = 409), (status = 422)))]
async fn create_api(
    State(state): State<AppState>,
    Admin(_): Admin,
    // An account with a password the caller knows is a way in: not for a token.
    SessionUser(_): SessionUser,
    Json(new): Json<NewUser>,
) -> HttpResult<(StatusCode, Json<CreatedUser>)> {
    let (user, generated) = add_user(&state.store, &new.email, new.role, new.password).await?;
    let generated_password = generated.map(|p| p.expose().to_owned());
    Ok((
        StatusCode::CREATED,
        Json(CreatedUser {
            user,
            generated_password,
        }),
    ))
}

#[derive(Template)]
#[template(path = "users.html")]
struct UsersPage {
    ctx: PageCtx,
    users: Vec<Account>,
    roles: [Role; 3],
    email: String,
    role: String,
    error: Option<Invalid>,
    /// An account and the password it was just given (made or reset), shown once.
    created: Option<(String, String)>,
    /// When the last `gazelab backup` finished, where to, and how much; none before one.
    last_backup: Option<String>,
}

impl UsersPage {
    async fn new(state: &AppState, ctx: &PageCtx) -> HttpResult<UsersPage> {
        Ok(UsersPage {
            ctx: ctx.clone(),
            users: users::accounts(&state.store.db).await?,
            roles: Role::ALL,
            email: String::new(),
            role: "experimenter".into(),
            error: None,
            created: None,
            last_backup: crate::backup::last(&state.store).await?.map(|b| {
                format!(
                    "{}, {} files ({:.1} MB) to {}",
                    super::render::utc_minute(b.finished_at),
                    b.files,
                    b.bytes as f64 / 1e6,
                    b.path
                )
            }),
        })
    }
}

#[utoipa::path(get, path = "/users", tag = "pages", responses((status = 200)))]
async fn list_page(
    State(state): State<AppState>,
    Admin(_): Admin,
    ctx: PageCtx,
) -> HttpResult<Response> {
    Ok(ctx.ok(&UsersPage::new(&state, &ctx).await?))
}

#[derive(Deserialize)]
struct UserForm {
    #[serde(default)]
    email: String,
    #[serde(default)]
    role: String,
}

/// Creates an account with a generated password, shown once on the answer page.
#[utoipa::path(post, path = "/users", tag = "pages", responses((status = 200), (status = 409), (status = 422)))]
async fn create_page(
    State(state): State<AppState>,
    Admin(_): Admin,
    SessionUser(_): SessionUser,
    ctx: PageCtx,
    Form(form): Form<UserForm>,
) -> HttpResult<Response> {
    let result = match form.role.parse::<Role>() {
        Ok(role) => add_user(&state.store, &form.email, role, None)
            .await
            .map_err(HttpError::from),
        Err(invalid) => Err(invalid.into()),
    };
    let (status, error, created) = match result {
        Ok((user, password)) => (
            StatusCode::OK,
            None,
            Some((
                user.email,
                password.map(|p| p.expose().to_owned()).unwrap_or_default(),
            )),
        ),
        Err(HttpError::Invalid(invalid)) => (StatusCode::UNPROCESSABLE_ENTITY, Some(invalid), None),
        Err(HttpError::Conflict(message)) => (
            StatusCode::CONFLICT,
            Some(Invalid::new("email", message)),
            None,
        ),
        Err(other) => return Err(other),
    };
    let page = UsersPage::new(&state, &ctx).await?;
    let page = if created.is_some() {
        UsersPage { created, ..page }
    } else {
        UsersPage {
            email: form.email,
            role: form.role,
            error,
            ..page
        }
    };
    Ok(ctx.render(status, &page))
}

#[derive(Deserialize)]
struct ChangeForm {
    /// `role`, `disable`, `enable` or `revoke`.
    #[serde(default)]
    action: String,
    #[serde(default)]
    role: String,
}

/// One change to an account from its row on the accounts page.
#[utoipa::path(post, path = "/users/{user_id}", tag = "pages", params(("user_id" = i64, Path)),
    responses((status = 303), (status = 409), (status = 422)))]
async fn change_page(
    State(state): State<AppState>,
    Admin(_): Admin,
    ctx: PageCtx,
    Path(id): Path<i64>,
    Form(form): Form<ChangeForm>,
) -> HttpResult<Response> {
    let done = apply(&state, UserId(id), &form).await;
    match done {
        Ok(flash) => Ok(redirect("/users", Some(&flash))),
        Err(HttpError::Conflict(why)) => {
            let page = UsersPage::new(&state, &ctx).await?;
            let error = Some(Invalid::new("account", why));
            Ok(ctx.render(StatusCode::CONFLICT, &UsersPage { error, ..page }))
        }
        Err(other) => Err(other),
    }
}

/// Does what the account page's form asks (a role, disable or enable, revoke every
/// credential) and says what was done.
async fn apply(state: &AppState, id: UserId, form: &ChangeForm) -> HttpResult<String> {
    let email = users::get(&state.store.db, id).await?.email;
    match form.action.as_str() {
        "role" => {
            let role: Role = form.role.parse()?;
            let body = AccountChange {
                role: Some(role),
                disabled: None,
            };
            change(state, id, &body)
                .await
                .map(|_| format!("{email} is now {role}."))
        }
        "disable" | "enable" => {
            let disabled = form.action == "disable";
            let body = AccountChange {
                role: None,
                disabled: Some(disabled),
            };
            change(state, id, &body).await.map(|_| {
                if disabled {
                    format!("{email} is disabled: signed out everywhere, tokens stopped.")
                } else {
                    format!("{email} may sign in again.")
                }
            })
        }
        "revoke" => admin::revoke(&state.store, id)
            .await
            .map_err(HttpError::from)
            .map(|r| {
                state.revoked();
                format!(
                    "{email}: {} session(s) ended, {} token(s) deleted.",
                    r.sessions, r.tokens
                )
            }),
        _ => Err(Invalid::new("action", "must be role, disable, enable or revoke").into()),
    }
}

/// Resets an account's password; the new one is shown on the answer page only.
#[utoipa::path(post, path = "/users/{user_id}/password", tag = "pages", params(("user_id" = i64, Path)),
    responses((status = 200), (status = 404)))]
async fn password_page(
    State(state): State<AppState>,
    Admin(_): Admin,
    SessionUser(_): SessionUser,
    ctx: PageCtx,
    Path(id): Path<i64>,
) -> HttpResult<Response> {
    let id = UserId(id);
    let email = users::get(&state.store.db, id).await?.email;
    let password = admin::reset_password(&state.store, id).await?;
    state.revoked();
    let page = UsersPage::new(&state, &ctx).await?;
    let created = Some((email, password.expose().to_owned()));
    Ok(ctx.ok(&UsersPage { created, ..page }))
}
