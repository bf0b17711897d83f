//! Accounts: the caller's own (`/api/v1/me`) and, for admins, everyone's.

use askama::Template;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::Response;
use serde::{Deserialize, Serialize};
use utoipa_axum::{router::OpenApiRouter, routes};

use super::AppState;
use super::auth::{Admin, CurrentUser};
use super::error::{HttpError, HttpResult};
use super::extract::{Form, Json};
use super::render::PageCtx;
use crate::account::{Password, Role};
use crate::admin::{AdminError, add_user};
use crate::store::users::{self, User};
use crate::study::Invalid;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(me))
        .routes(routes!(list_api, create_api))
        .routes(routes!(list_page, create_page))
}

impl From<AdminError> for HttpError {
    fn from(err: AdminError) -> Self {
        match err {
            AdminError::Invalid(invalid) => HttpError::Invalid(invalid),
            AdminError::Store(store) => store.into(),
        }
    }
}

/// The account the request is made as.
#[utoipa::path(get, path = "/api/v1/me", tag = "users", responses((status = 200, body = User), (status = 401)))]
async fn me(CurrentUser(user): CurrentUser) -> Json<User> {
    Json(user)
}

#[utoipa::path(get, path = "/api/v1/users", tag = "users", responses((status = 200, body = [User]), (status = 403)))]
async fn list_api(State(state): State<AppState>, Admin(_): Admin) -> HttpResult<Json<Vec<User>>> {
    Ok(Json(users::list(&state.store.db).await?))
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

#[utoipa::path(post, path = "/api/v1/users", tag = "users", request_body = NewUser,
    responses((status = 201, body = CreatedUser), (status = 409), (status = 422)))]
async fn create_api(
    State(state): State<AppState>,
    Admin(_): Admin,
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
    users: Vec<User>,
    roles: [Role; 3],
    email: String,
    role: String,
    error: Option<Invalid>,
    created: Option<(String, String)>,
}

#[utoipa::path(get, path = "/users", tag = "pages", responses((status = 200)))]
async fn list_page(
    State(state): State<AppState>,
    Admin(_): Admin,
    ctx: PageCtx,
) -> HttpResult<Response> {
    let users = users::list(&state.store.db).await?;
    let page = UsersPage {
        ctx: ctx.clone(),
        users,
        roles: Role::ALL,
        email: String::new(),
        role: "experimenter".into(),
        error: None,
        created: None,
    };
    Ok(ctx.ok(&page))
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
    let users = users::list(&state.store.db).await?;
    let (email, role) = if created.is_some() {
        (String::new(), "experimenter".into())
    } else {
        (form.email, form.role)
    };
    Ok(ctx.render(
        status,
        &UsersPage {
            ctx: ctx.clone(),
            users,
            roles: Role::ALL,
            email,
            role,
            error,
            created,
        },
    ))
}
