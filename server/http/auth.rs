//! Who is asking, and may they. A middleware resolves the caller once per request (API
//! token or session cookie) and enforces CSRF on cookie-authenticated writes; extractors
//! then demand what a handler needs, before any body is read.

use std::marker::PhantomData;
use std::net::{IpAddr, SocketAddr};
use std::time::Duration;

use axum::body::{Body, Bytes};
use axum::extract::{ConnectInfo, FromRequestParts, RawPathParams, Request, State};
use axum::http::Method;
use axum::http::header::{AUTHORIZATION, CONTENT_TYPE, COOKIE};
use axum::http::request::Parts;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum_extra::extract::cookie::Cookie;

use super::AppState;
use super::error::HttpError;
use crate::account::{Role, Scope, secret_hash};
use crate::ids::{ParticipantId, QuestionnaireId, RecordingId, StudyId, TokenId, VideoId};
use crate::store::studies::Study;
use crate::store::tokens::Resolved;
use crate::store::users::User;
use crate::store::{Db, StoreResult, attempts};
use crate::store::{members, sessions, studies, tokens};

pub const SESSION_COOKIE: &str = "gazelab_session";
pub const CSRF_HEADER: &str = "x-csrf-token";
pub const CSRF_FIELD: &str = "_csrf";

/// The caller, as resolved by [`identify`].
#[derive(Debug, Clone)]
pub struct Identity {
    pub user: User,
    /// The session's CSRF token; `None` for API-token callers, who are not browsers.
    pub csrf: Option<String>,
    /// What the credential allows: a session's and a full token's is the user's.
    pub scope: Scope,
    /// The studies an inference token is for.
    pub studies: Vec<StudyId>,
    pub credential: Credential,
}

/// The credential a request came with, to tell later whether it still works (streams
/// outlive the request that opened them).
#[derive(Debug, Clone)]
pub enum Credential {
    /// A login session, by the hash of its cookie.
    Session(String),
    Token(TokenId),
}

impl Credential {
    /// Whether the credential still works: not revoked, not expired, its user not disabled.
    pub async fn is_live(&self, state: &AppState) -> bool {
        let db = &state.store.db;
        match self {
            Credential::Session(hash) => sessions::is_live(db, hash).await,
            Credential::Token(id) => tokens::is_live(db, *id).await,
        }
        // A database that cannot answer is no reason to cut a robot off.
        .unwrap_or(true)
    }

    /// Resolves once the credential has stopped working: checked whenever this process
    /// revokes anything, and every [`RECHECK`] for revocations made elsewhere (the shell,
    /// another server over the same database).
    pub async fn revoked(self, state: AppState) {
        let mut changes = state.revocations.subscribe();
        // Checked once at the start too: a revocation may come between the request and the
        // stream's first poll.
        while self.is_live(&state).await {
            tokio::select! {
                _ = changes.changed() => {}
                _ = tokio::time::sleep(RECHECK) => {}
            }
        }
    }
}

/// How often an open stream checks its credential without being told of a revocation.
pub const RECHECK: Duration = Duration::from_secs(30);

/// The credential of the request, for a stream to end when it is revoked.
impl<S: Send + Sync> FromRequestParts<S> for Credential {
    type Rejection = HttpError;
    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, HttpError> {
        parts
            .extensions
            .get::<Identity>()
            .map(|id| id.credential.clone())
            .ok_or(HttpError::Unauthenticated)
    }
}

/// Resolves the caller and guards cookie-authenticated writes against CSRF.
pub async fn identify(State(state): State<AppState>, request: Request, next: Next) -> Response {
    match resolve(&state, request).await {
        Ok(request) => next.run(request).await,
        Err(err) => err.into_response(),
    }
}

async fn resolve(state: &AppState, mut request: Request) -> Result<Request, HttpError> {
    let headers = request.headers();
    if let Some(value) = headers.get(AUTHORIZATION) {
        let secret = value
            .to_str()
            .ok()
            .and_then(|v| v.strip_prefix("Bearer "))
            .ok_or_else(|| {
                HttpError::BadRequest("the Authorization header must be 'Bearer <token>'".into())
            })?;
        let grant = match tokens::resolve(&state.store.db, secret.trim()).await? {
            Resolved::Valid(grant) => grant,
            Resolved::Unknown => {
                return Err(HttpError::BadToken(
                    "the API token is not valid (revoked or mistyped)",
                ));
            }
            Resolved::Expired => {
                return Err(HttpError::BadToken(
                    "the API token has expired; make a new one on the tokens page",
                ));
            }
            Resolved::Disabled => {
                return Err(HttpError::BadToken(
                    "the account this API token belongs to is disabled",
                ));
            }
        };
        request.extensions_mut().insert(Identity {
            user: grant.user,
            csrf: None,
            scope: grant.scope,
            studies: grant.studies,
            credential: Credential::Token(grant.token),
        });
        return Ok(request);
    }
    let safe = matches!(
        *request.method(),
        Method::GET | Method::HEAD | Method::OPTIONS
    );
    // Without a session there is no token to check, but a browser still says where a
    // write comes from: a foreign page must not sign a user into an account of its choosing
    // (login CSRF) nor post a respondent's answers.
    if !safe && cross_site(headers) {
        return Err(HttpError::Forbidden(
            "this form was sent from another site; open gazelab's own page and send it from there",
        ));
    }
    let Some(cookie) = session_cookie(headers) else {
        return Ok(request);
    };
    let idle_s = state.config.session_idle_minutes * 60;
    let Some((user, csrf)) = sessions::resolve(&state.store.db, &cookie, idle_s).await? else {
        return Ok(request);
    };
    let request = if safe {
        request
    } else {
        check_csrf(request, &csrf).await?
    };
    let mut request = request;
    request.extensions_mut().insert(Identity {
        user,
        csrf: Some(csrf),
        scope: Scope::Full,
        studies: Vec::new(),
        credential: Credential::Session(secret_hash(&cookie)),
    });
    Ok(request)
}

pub fn session_cookie(headers: &axum::http::HeaderMap) -> Option<String> {
    headers
        .get_all(COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| Cookie::split_parse(v.to_owned()))
        .filter_map(Result::ok)
        .find(|c| c.name() == SESSION_COOKIE)
        .map(|c| c.value().to_owned())
}

/// The token may come as a header (JavaScript), or as a form field: in a plain form's small
/// body, read here and handed on unchanged, or as the first part of a multipart form (the
/// pages put the hidden field first), read here with the rest of the body left streaming.
/// Never in the URL, where logs and the `Referer` header would keep it.
async fn check_csrf(request: Request, expected: &str) -> Result<Request, HttpError> {
    let matches = |given: &str| constant_time_eq(given.as_bytes(), expected.as_bytes());
    if let Some(given) = request
        .headers()
        .get(CSRF_HEADER)
        .and_then(|v| v.to_str().ok())
    {
        return if matches(given) {
            Ok(request)
        } else {
            Err(csrf_refused())
        };
    }
    let content_type = request
        .headers()
        .get(CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_owned();
    if let Some(boundary) = multipart_boundary(&content_type) {
        let (parts, body) = request.into_parts();
        let (given, body) = first_part(body, &boundary).await?;
        return match given {
            Some(given) if matches(&given) => Ok(Request::from_parts(parts, body)),
            _ => Err(csrf_refused()),
        };
    }
    if !content_type.starts_with("application/x-www-form-urlencoded") {
        return Err(csrf_refused());
    }
    let (parts, body) = request.into_parts();
    let bytes: Bytes = axum::body::to_bytes(body, 1 << 20)
        .await
        .map_err(|_| HttpError::TooLarge("a form may be at most 1 MiB".into()))?;
    let given = form_urlencoded::parse(&bytes)
        .find(|(k, _)| k == CSRF_FIELD)
        .map(|(_, v)| v.into_owned());
    match given {
        Some(given) if matches(&given) => Ok(Request::from_parts(parts, Body::from(bytes))),
        _ => Err(csrf_refused()),
    }
}

/// The boundary of a `multipart/form-data` content type.
fn multipart_boundary(content_type: &str) -> Option<String> {
    let (kind, params) = content_type.split_once(';')?;
    if !kind.trim().eq_ignore_ascii_case("multipart/form-data") {
        return None;
    }
    params.split(';').find_map(|p| {
        let (k, v) = p.split_once('=')?;
        k.trim()
            .eq_ignore_ascii_case("boundary")
            .then(|| v.trim().trim_matches('"').to_owned())
    })
}

/// How far into a multipart body the CSRF field must have ended.
const CSRF_PART_WITHIN: usize = 8 << 10;

/// The value of the body's first part when that part is the `_csrf` field, and the body
/// again, whole: what was read to find it, then the rest as it arrives.
async fn first_part(body: Body, boundary: &str) -> Result<(Option<String>, Body), HttpError> {
    use futures_util::StreamExt as _;
    let mut stream = body.into_data_stream();
    let mut read = Vec::new();
    let value = loop {
        if let Some(value) = csrf_part(&read, boundary) {
            break value;
        }
        if read.len() > CSRF_PART_WITHIN {
            break None;
        }
        match stream.next().await {
            Some(Ok(chunk)) => read.extend_from_slice(&chunk),
            Some(Err(_)) => return Err(HttpError::BadRequest("the form was cut off".into())),
            None => break None,
        }
    };
    let head = futures_util::stream::once(async move { Ok::<_, axum::Error>(Bytes::from(read)) });
    Ok((value, Body::from_stream(head.chain(stream))))
}

/// `Some(Some(value))` once `read` holds a whole first part named `_csrf`, `Some(None)` once
/// it is clear the first part is another, `None` while more must be read.
fn csrf_part(read: &[u8], boundary: &str) -> Option<Option<String>> {
    let opening = format!("--{boundary}\r\n");
    if read.len() < opening.len() {
        return None;
    }
    if !read.starts_with(opening.as_bytes()) {
        return Some(None);
    }
    let rest = &read[opening.len()..];
    let headers_end = find(rest, b"\r\n\r\n")?;
    let headers = String::from_utf8_lossy(&rest[..headers_end]).to_ascii_lowercase();
    let named = headers.lines().any(|line| {
        line.starts_with("content-disposition:")
            && line
                .split(';')
                .any(|p| p.trim() == format!("name=\"{CSRF_FIELD}\""))
    });
    if !named {
        return Some(None);
    }
    let value = &rest[headers_end + 4..];
    let end = find(value, format!("\r\n--{boundary}").as_bytes())?;
    Some(std::str::from_utf8(&value[..end]).ok().map(str::to_owned))
}

fn find(haystack: &[u8], needle: &[u8]) -> Option<usize> {
    haystack.windows(needle.len()).position(|w| w == needle)
}

/// Whether the browser says the request comes from another site: `Sec-Fetch-Site` where it
/// is sent (every current browser), else an `Origin` whose host is not the one asked.
/// Clients that are not browsers send neither and are not affected.
fn cross_site(headers: &axum::http::HeaderMap) -> bool {
    let header = |name: &str| headers.get(name).and_then(|v| v.to_str().ok());
    if let Some(site) = header("sec-fetch-site") {
        return matches!(site, "cross-site" | "same-site");
    }
    match (header("origin"), header("host")) {
        (Some("null"), _) => true,
        (Some(origin), Some(host)) => origin
            .split_once("://")
            .is_none_or(|(_, authority)| !authority.eq_ignore_ascii_case(host)),
        _ => false,
    }
}

fn csrf_refused() -> HttpError {
    HttpError::Forbidden(
        "the form's security token is missing or out of date; reload the page and try again",
    )
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// The caller's identity, whatever its scope.
fn identity(parts: &Parts) -> Result<&Identity, HttpError> {
    parts
        .extensions
        .get::<Identity>()
        .ok_or(HttpError::Unauthenticated)
}

const INFERENCE_ONLY: &str = "this API token is for inference: it may download, predict with and stream the models of its studies, nothing else";

/// Any logged-in user with a credential of full scope. Every route but the inference ones
/// asks for this (or for more), so a robot's inference token reaches nothing else.
#[derive(Debug, Clone)]
pub struct CurrentUser(pub User);

impl<S: Send + Sync> FromRequestParts<S> for CurrentUser {
    type Rejection = HttpError;
    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, HttpError> {
        let id = identity(parts)?;
        match id.scope {
            Scope::Full => Ok(CurrentUser(id.user.clone())),
            Scope::Inference => Err(HttpError::Forbidden(INFERENCE_ONLY)),
        }
    }
}

/// A user signed in with a browser session, not a token: tokens are made this way only, so
/// a leaked token cannot mint more.
pub struct SessionUser(pub User);

impl<S: Send + Sync> FromRequestParts<S> for SessionUser {
    type Rejection = HttpError;
    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, HttpError> {
        let id = identity(parts)?;
        match id.credential {
            Credential::Session(_) => Ok(SessionUser(id.user.clone())),
            Credential::Token(_) => Err(HttpError::Forbidden(
                "this is done in a signed-in browser, not with an API token: a token must not make more credentials",
            )),
        }
    }
}

/// An experimenter or admin: may create studies.
pub struct Staff(pub User);

impl<S: Send + Sync> FromRequestParts<S> for Staff {
    type Rejection = HttpError;
    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, HttpError> {
        let CurrentUser(user) = CurrentUser::from_request_parts(parts, state).await?;
        if user.role.runs_studies() {
            Ok(Staff(user))
        } else {
            Err(HttpError::Forbidden(
                "only experimenters and admins may do this",
            ))
        }
    }
}

/// An admin: manages accounts.
pub struct Admin(pub User);

impl<S: Send + Sync> FromRequestParts<S> for Admin {
    type Rejection = HttpError;
    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, HttpError> {
        let CurrentUser(user) = CurrentUser::from_request_parts(parts, state).await?;
        if user.role == Role::Admin {
            Ok(Admin(user))
        } else {
            Err(HttpError::Forbidden("only admins may do this"))
        }
    }
}

/// What a study member must be allowed to do for a route.
pub trait Permission: Send + Sync {
    fn allows(role: Role) -> bool;
    /// Whether an inference token may be used for it (for the studies it names).
    const INFERENCE: bool = false;
}

/// Use a study's models: download one, predict, stream. What an experimenter may, and what
/// an inference token is for.
pub struct Infer;

impl Permission for Infer {
    fn allows(role: Role) -> bool {
        role.runs_studies()
    }
    const INFERENCE: bool = true;
}

/// See the study and its videos (and, later, annotate them): every member.
pub struct View;
/// Change the study, its participants, videos and members, and see participants.
pub struct Manage;
/// Edit a video's annotation: every member, annotators above all.
pub struct Annotate;

impl Permission for Annotate {
    fn allows(_: Role) -> bool {
        true
    }
}

impl Permission for View {
    fn allows(_: Role) -> bool {
        true
    }
}

impl Permission for Manage {
    fn allows(role: Role) -> bool {
        role.runs_studies()
    }
}

/// The study a route is about — named by `{study_id}`, `{participant_id}`, `{video_id}` or
/// `{recording_id}`
/// in its path — checked against the caller. Non-members get "not found": they should not
/// learn that a study exists.
pub struct StudyAccess<P> {
    pub user: User,
    pub study: Study,
    /// The id in the path that named the study (the study's, participant's or video's).
    pub target: i64,
    _permission: PhantomData<P>,
}

impl<P: Permission> FromRequestParts<AppState> for StudyAccess<P> {
    type Rejection = HttpError;
    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, HttpError> {
        let id = identity(parts)?;
        let (user, scope, granted) = (id.user.clone(), id.scope, id.studies.clone());
        if scope == Scope::Inference && !P::INFERENCE {
            return Err(HttpError::Forbidden(INFERENCE_ONLY));
        }
        let params = RawPathParams::from_request_parts(parts, state)
            .await
            .map_err(|_| HttpError::internal("a study route without path parameters"))?;
        let db = &state.store.db;
        let (name, value) = params
            .iter()
            .find(|(name, _)| {
                matches!(
                    *name,
                    "study_id"
                        | "participant_id"
                        | "video_id"
                        | "recording_id"
                        | "questionnaire_id"
                        | "job_id"
                        | "model_id"
                )
            })
            .ok_or_else(|| HttpError::internal("a study route without a study in its path"))?;
        let what = noun(name);
        let target: i64 = value.parse().map_err(|_| HttpError::NotFound(what))?;
        let study_id = match name {
            "participant_id" => members::study_of_participant(db, ParticipantId(target)).await,
            "video_id" => members::study_of_video(db, VideoId(target)).await,
            "recording_id" => members::study_of_recording(db, RecordingId(target)).await,
            "questionnaire_id" => {
                members::study_of_questionnaire(db, QuestionnaireId(target)).await
            }
            "job_id" => members::study_of_job(db, crate::ids::JobId(target)).await,
            "model_id" => members::study_of_model(db, crate::ids::ModelId(target)).await,
            _ => Ok(StudyId(target)),
        }
        .map_err(HttpError::not_found(what))?;
        // An inference token knows nothing of the studies it does not name.
        if scope == Scope::Inference && !granted.contains(&study_id) {
            return Err(HttpError::NotFound(what));
        }
        StudyAccess::check(state, user, study_id, target, what).await
    }
}

impl<P: Permission> StudyAccess<P> {
    /// `user`'s access to the study, for a route that names it outside its path (a form
    /// field); `what` is the noun a refusal speaks of.
    pub async fn check(
        state: &AppState,
        user: User,
        study_id: StudyId,
        target: i64,
        what: &'static str,
    ) -> Result<Self, HttpError> {
        let study = studies::get(&state.store.db, study_id)
            .await
            .map_err(HttpError::not_found(what))?;
        if !may_see(state, &user, study_id).await? {
            return Err(HttpError::NotFound(what));
        }
        if !P::allows(user.role) {
            return Err(HttpError::Forbidden(
                "annotators may only view videos and annotations",
            ));
        }
        Ok(StudyAccess {
            user,
            study,
            target,
            _permission: PhantomData,
        })
    }
}

/// Whether `user` may see the study at all: admins see every study, others their own.
pub async fn may_see(state: &AppState, user: &User, study: StudyId) -> Result<bool, HttpError> {
    Ok(user.role == Role::Admin || members::is_member(&state.store.db, study, user.id).await?)
}

fn noun(param: &str) -> &'static str {
    match param {
        "participant_id" => "participant",
        "video_id" => "video",
        "recording_id" => "recording",
        "questionnaire_id" => "questionnaire",
        "job_id" => "job",
        "model_id" => "model",
        _ => "study",
    }
}

/// The client's address: the peer's, or, when the peer is one of the configured trusted
/// proxies, the nearest address in its `X-Forwarded-For` (or `Forwarded`) header that is not
/// a trusted proxy itself. `None` when the app runs without a socket (router tests).
pub struct ClientIp(pub Option<IpAddr>);

impl FromRequestParts<AppState> for ClientIp {
    type Rejection = std::convert::Infallible;
    async fn from_request_parts(
        parts: &mut Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        let peer = parts
            .extensions
            .get::<ConnectInfo<SocketAddr>>()
            .map(|ci| ci.0.ip());
        Ok(ClientIp(peer.map(|peer| {
            client_address(
                peer,
                &parts.headers,
                &state.config.trusted_proxies,
                state.config.proxy_header,
            )
        })))
    }
}

/// The client behind a chain of proxies: the hops are read from the right, the one nearest
/// the server first, and the first hop that is not a trusted proxy is the client. A header
/// from an untrusted peer is ignored whole.
fn client_address(
    peer: IpAddr,
    headers: &axum::http::HeaderMap,
    trusted: &[crate::config::Cidr],
    header: crate::config::ProxyHeader,
) -> IpAddr {
    use crate::config::ProxyHeader;
    let is_trusted = |ip: IpAddr| trusted.iter().any(|c| c.contains(ip));
    if !is_trusted(peer) {
        return peer;
    }
    let values = |name: &str| -> Vec<String> {
        headers
            .get_all(name)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(','))
            .map(|hop| hop.trim().to_owned())
            .collect()
    };
    // RFC 7239: `Forwarded: for=192.0.2.1;proto=https, for="[2001:db8::1]:443"`.
    let forwarded = || -> Vec<String> {
        values("forwarded")
            .iter()
            .filter_map(|element| {
                element.split(';').find_map(|pair| {
                    let (k, v) = pair.split_once('=')?;
                    k.trim().eq_ignore_ascii_case("for").then(|| {
                        let v = v.trim().trim_matches('"');
                        let v = v
                            .strip_prefix('[')
                            .map_or(v, |v| v.split(']').next().unwrap_or(v));
                        v.to_owned()
                    })
                })
            })
            .collect()
    };
    // Only the header the proxy sets: the other may be the client's own.
    let hops = match header {
        ProxyHeader::Forwarded => forwarded(),
        ProxyHeader::XForwardedFor => values("x-forwarded-for"),
        ProxyHeader::Auto if headers.contains_key("forwarded") => forwarded(),
        ProxyHeader::Auto => values("x-forwarded-for"),
    };
    let mut client = peer;
    for hop in hops.iter().rev() {
        // An address with a port (`192.0.2.1:1234`) is read without it.
        let Some(ip) = hop
            .parse::<IpAddr>()
            .ok()
            .or_else(|| hop.parse::<SocketAddr>().ok().map(|s| s.ip()))
        else {
            // Not an address (`unknown`, a typo): nothing further left can be believed.
            break;
        };
        client = ip;
        if !is_trusted(ip) {
            break;
        }
    }
    client
}

/// Login attempts per account and per address in a sliding window, and the Argon2
/// verifications running at once. Keyed by account as well as address so that neither
/// guessing one password from many addresses nor many accounts from one address goes
/// unchecked. An attempt is counted before its password is verified, in one step with the
/// check, so parallel guesses cannot all pass; the attempts are counted in the database
/// (`store::attempts`), so several servers of one installation share the limit. Since each
/// verification costs 19 MiB and a core's time, no more run at once than there are cores.
pub struct LoginLimiter {
    per_account: u32,
    verifications: tokio::sync::Semaphore,
}

/// How long a login waits for a free verifier before it is told the server is busy.
const VERIFY_WAIT: Duration = Duration::from_secs(2);

/// The window the attempts are counted in.
const LOGIN_WINDOW: Duration = Duration::from_secs(15 * 60);

impl LoginLimiter {
    pub fn new(per_account: u32) -> Self {
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        LoginLimiter {
            per_account,
            verifications: tokio::sync::Semaphore::new(cores),
        }
    }

    /// The keys an attempt counts under, hashed: a key's row stays small whatever was typed
    /// into the e-mail field, and the table names no address or account.
    fn keys(email: &str, ip: Option<IpAddr>) -> (String, String) {
        (
            crate::account::secret_hash(&format!("account:{email}")),
            crate::account::secret_hash(&format!("ip:{}", super::limit::client(ip))),
        )
    }

    /// Counts an attempt unless a limit is reached (`Err(wait)`); a successful one is taken
    /// back with [`LoginLimiter::succeeded`].
    pub async fn reserve(
        &self,
        db: &Db,
        email: &str,
        ip: Option<IpAddr>,
    ) -> StoreResult<Result<(), Duration>> {
        let (account, address) = Self::keys(email, ip);
        attempts::hit_all(
            db,
            &[
                (&account, self.per_account),
                (&address, self.per_account * 5),
            ],
            LOGIN_WINDOW,
        )
        .await
    }

    /// A turn to verify a password, or `None` when all verifiers stayed busy for a while;
    /// the attempt reserved for it is then taken back.
    pub async fn verifier(
        &self,
        db: &Db,
        email: &str,
        ip: Option<IpAddr>,
    ) -> StoreResult<Option<tokio::sync::SemaphorePermit<'_>>> {
        match tokio::time::timeout(VERIFY_WAIT, self.verifications.acquire()).await {
            Ok(Ok(permit)) => Ok(Some(permit)),
            _ => {
                let (account, address) = Self::keys(email, ip);
                attempts::forget_latest(db, &account).await?;
                attempts::forget_latest(db, &address).await?;
                Ok(None)
            }
        }
    }

    /// The password was right: the account's failures are forgiven, and this attempt does
    /// not count against the address.
    pub async fn succeeded(&self, db: &Db, email: &str, ip: Option<IpAddr>) -> StoreResult<()> {
        let (account, address) = Self::keys(email, ip);
        attempts::clear(db, &account).await?;
        attempts::forget_latest(db, &address).await
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn an_account_is_locked_after_the_allowed_failures_and_unlocked_by_success() {
        let dir = tempfile::tempdir().unwrap();
        let url = crate::store::test_database().await;
        let store = crate::store::Store::open_with(dir.path(), url.as_deref())
            .await
            .unwrap();
        let db = &store.db;
        let limiter = LoginLimiter::new(3);
        let ip = Some(IpAddr::from([127, 0, 0, 1]));
        for _ in 0..3 {
            assert!(limiter.reserve(db, "a@x.org", ip).await.unwrap().is_ok());
        }
        let wait = limiter
            .reserve(db, "a@x.org", ip)
            .await
            .unwrap()
            .unwrap_err();
        assert!(wait > Duration::from_secs(14 * 60));
        assert!(
            limiter.reserve(db, "b@x.org", ip).await.unwrap().is_ok(),
            "another account from the same address"
        );
        limiter.succeeded(db, "a@x.org", ip).await.unwrap();
        assert!(limiter.reserve(db, "a@x.org", ip).await.unwrap().is_ok());
    }

    #[tokio::test]
    async fn one_address_cannot_try_many_accounts_without_limit() {
        let dir = tempfile::tempdir().unwrap();
        let url = crate::store::test_database().await;
        let store = crate::store::Store::open_with(dir.path(), url.as_deref())
            .await
            .unwrap();
        let db = &store.db;
        let limiter = LoginLimiter::new(2);
        let ip = Some(IpAddr::from([10, 0, 0, 9]));
        for i in 0..10 {
            let email = format!("u{i}@x.org");
            assert!(limiter.reserve(db, &email, ip).await.unwrap().is_ok());
        }
        assert!(
            limiter
                .reserve(db, "fresh@x.org", ip)
                .await
                .unwrap()
                .is_err()
        );
        let elsewhere = Some(IpAddr::from([10, 0, 0, 10]));
        assert!(
            limiter
                .reserve(db, "fresh@x.org", elsewhere)
                .await
                .unwrap()
                .is_ok()
        );
    }

    #[test]
    fn the_client_is_the_first_untrusted_hop_from_the_right() {
        let trusted: Vec<crate::config::Cidr> =
            vec!["10.0.0.0/8".parse().unwrap(), "127.0.0.1".parse().unwrap()];
        let peer = IpAddr::from([127, 0, 0, 1]);
        let with = |name: &str, value: &str| {
            let mut h = axum::http::HeaderMap::new();
            h.insert(
                axum::http::HeaderName::from_bytes(name.as_bytes()).unwrap(),
                value.parse().unwrap(),
            );
            h
        };
        let ip = |s: &str| s.parse::<IpAddr>().unwrap();
        use crate::config::ProxyHeader::{Auto, Forwarded, XForwardedFor};
        // The client may send its own X-Forwarded-For; only the hops our proxies added count.
        let chain = with("x-forwarded-for", "6.6.6.6, 203.0.113.7, 10.1.2.3");
        assert_eq!(
            client_address(peer, &chain, &trusted, Auto),
            ip("203.0.113.7")
        );
        let forwarded = with(
            "forwarded",
            "for=192.0.2.60;proto=https, for=\"[2001:db8::1]:443\"",
        );
        assert_eq!(
            client_address(peer, &forwarded, &trusted, Auto),
            ip("2001:db8::1")
        );
        let stranger = IpAddr::from([198, 51, 100, 1]);
        assert_eq!(
            client_address(stranger, &chain, &trusted, Auto),
            stranger,
            "an untrusted peer's header is ignored"
        );
        assert_eq!(
            client_address(peer, &with("x-forwarded-for", "unknown"), &trusted, Auto),
            peer
        );
        assert_eq!(
            client_address(peer, &axum::http::HeaderMap::new(), &trusted, Auto),
            peer
        );
        // A proxy that sets only Forwarded and passes the client's X-Forwarded-For on:
        // the client's own header is not read, whichever way the server is told.
        let mut both = with("forwarded", "for=203.0.113.9");
        both.insert("x-forwarded-for", "6.6.6.6".parse().unwrap());
        for header in [Auto, Forwarded] {
            assert_eq!(
                client_address(peer, &both, &trusted, header),
                ip("203.0.113.9")
            );
        }
        // And a proxy that sets X-Forwarded-For, told so, ignores a client's Forwarded.
        assert_eq!(
            client_address(peer, &both, &trusted, XForwardedFor),
            ip("6.6.6.6")
        );
        assert_eq!(
            client_address(
                peer,
                &with("x-forwarded-for", "6.6.6.6"),
                &trusted,
                Forwarded
            ),
            peer,
            "a header other than the proxy's is not read"
        );
    }

    #[test]
    fn csrf_tokens_compare_exactly() {
        assert!(constant_time_eq(b"abc", b"abc"));
        assert!(!constant_time_eq(b"abc", b"abd"));
        assert!(!constant_time_eq(b"abc", b"abcd"));
    }
}
