//! One place for starting the real server and acting as its users.

use std::path::Path;
use std::sync::Once;

use gazelab::account::{Password, Role};
use gazelab::config::Config;
use gazelab::startup::Application;
use gazelab::store::Store;
use gazelab::store::users::User;
use reqwest::header::HeaderMap;
use reqwest::{Client, Response, StatusCode};
use serde_json::Value;
use tempfile::TempDir;

pub const PASSWORD: &str = "a long test password";
pub const FIXTURE_VIDEO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/tiny.mp4");

/// A running server on a random port over a fresh data folder.
pub struct TestApp {
    pub base: String,
    pub store: Store,
    pub dir: TempDir,
    /// Its PostgreSQL database, when the suite runs on PostgreSQL.
    pub database_url: Option<String>,
}

fn init_logging() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        if std::env::var_os("TEST_LOG").is_some() {
            gazelab::init_tracing();
        }
    });
}

pub async fn spawn_app() -> TestApp {
    spawn_app_with(|_| {}).await
}

/// The database a test's server keeps its rows in: a new PostgreSQL database of its own on
/// the cluster `GAZELAB_TEST_POSTGRES` names (`scripts/test.sh` runs the suite once on
/// SQLite and once on a throw-away cluster), or `None`, SQLite in the data folder.
pub async fn test_database() -> Option<String> {
    let cluster = std::env::var("GAZELAB_TEST_POSTGRES").ok()?;
    Some(
        gazelab::store::db::create_database(&cluster, "test")
            .await
            .expect("a test database is created on the test cluster"),
    )
}

/// A bucket prefix of its own on the S3 server `GAZELAB_TEST_S3` names (`s3://bucket`; the
/// suite's PostgreSQL run starts one with `scripts/s3.sh`), or `None`.
pub fn test_bucket() -> Option<String> {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let bucket = std::env::var("GAZELAB_TEST_S3").ok()?;
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    Some(format!("{bucket}/test-{}-{n}", std::process::id()))
}

/// The PostgreSQL database of each data folder the suite's spawned processes share (its
/// `--database-url`), in the suite's PostgreSQL run.
static FOLDERS: std::sync::Mutex<std::collections::BTreeMap<std::path::PathBuf, String>> =
    std::sync::Mutex::new(std::collections::BTreeMap::new());

/// Gives the data folder `data` a database of its own in the PostgreSQL run: the processes
/// spawned on the folder ([`database_flags`]) and [`open_folder`] use it. `None` on SQLite.
pub async fn folder_database(data: &Path) -> Option<String> {
    let url = test_database().await?;
    FOLDERS.lock().unwrap().insert(data.to_owned(), url.clone());
    Some(url)
}

/// `--database-url URL` for a process on `data`, when the folder has a PostgreSQL database.
pub fn database_flags(data: &Path) -> Vec<String> {
    FOLDERS
        .lock()
        .unwrap()
        .get(data)
        .map(|url| vec!["--database-url".to_owned(), url.clone()])
        .unwrap_or_default()
}

/// The store of the data folder `data`, with its database.
pub async fn open_folder(data: &Path) -> Store {
    let url = FOLDERS.lock().unwrap().get(data).cloned();
    Store::open_with(data, url.as_deref())
        .await
        .expect("the folder's store opens")
}

pub async fn spawn_app_with(adjust: impl FnOnce(&mut Config)) -> TestApp {
    init_logging();
    let dir = tempfile::tempdir().expect("a temporary data folder");
    let mut config = Config::for_data_dir(dir.path().join("data"));
    config.bind = "127.0.0.1:0".parse().unwrap();
    config.database_url = test_database().await;
    adjust(&mut config);
    let database_url = config.database_url.clone();
    let app = Application::build(config).await.expect("the app starts");
    let base = format!("http://{}", app.addr());
    let store = app.store().clone();
    // The listener is bound before this returns, so requests queue until it serves.
    tokio::spawn(app.run());
    TestApp {
        base,
        store,
        dir,
        database_url,
    }
}

impl TestApp {
    /// The store as a restarted server opens it: the same data folder and database.
    pub async fn reopen(&self) -> Store {
        Store::open_with(&self.dir.path().join("data"), self.database_url.as_deref())
            .await
            .expect("the store opens again")
    }

    /// A second server of the same installation, as a proxy would put beside the first:
    /// the same data folder and database, its own process (limits, caches, workers) on
    /// another port. Answers its address.
    pub async fn second_server(&self) -> String {
        self.second_server_with(|_| {}).await
    }

    /// [`TestApp::second_server`] with its configuration changed as `configure` says (to
    /// give it the first one's limits).
    pub async fn second_server_with(&self, configure: impl FnOnce(&mut Config)) -> String {
        let mut config = Config::for_data_dir(self.dir.path().join("data"));
        config.bind = "127.0.0.1:0".parse().unwrap();
        config.database_url = self.database_url.clone();
        configure(&mut config);
        let app = Application::build(config)
            .await
            .expect("the second server starts");
        let base = format!("http://{}", app.addr());
        tokio::spawn(app.run());
        base
    }

    /// Runs one statement on the server's database, as a test's way to move time or state
    /// where no request can.
    pub async fn execute(&self, sql: &'static str) {
        gazelab::on_db!(&self.store.db, |e| sqlx::query(sql)
            .execute(e)
            .await
            .map(gazelab::store::Done::from))
        .unwrap();
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    pub async fn add_user(&self, email: &str, role: Role) -> User {
        gazelab::admin::add_user(&self.store, email, role, Some(Password::new(PASSWORD)))
            .await
            .expect("the user is created")
            .0
    }

    /// The experimenter ada@lab.example with an API client and a study of hers.
    pub async fn experimenter_study(&self) -> (Api, i64) {
        let ada = self.add_user("ada@lab.example", Role::Experimenter).await;
        let api = self.api_as(&ada).await;
        let (status, study) = api
            .post("/api/v1/studies", serde_json::json!({"name": "Gaze"}))
            .await;
        assert_eq!(status, StatusCode::CREATED);
        (api, study["id"].as_i64().unwrap())
    }

    /// A new account of `role` made a member of `study` by `owner`, with its API client.
    pub async fn member(&self, owner: &Api, study: i64, email: &str, role: Role) -> (User, Api) {
        let user = self.add_user(email, role).await;
        let (status, body) = owner
            .post(
                &format!("/api/v1/studies/{study}/members"),
                serde_json::json!({"email": email}),
            )
            .await;
        assert_eq!(status, StatusCode::CREATED, "{body}");
        let api = self.api_as(&user).await;
        (user, api)
    }

    /// Logs in through the login form, as a browser would.
    pub async fn login(&self, email: &str) -> Browser {
        self.try_login(email, PASSWORD)
            .await
            .expect("the login succeeds")
    }

    pub async fn try_login(&self, email: &str, password: &str) -> Result<Browser, Response> {
        login_at(&self.base, email, password).await
    }

    /// Seeds the demo (the synthetic study) and answers it with an API client of its admin.
    pub async fn demo(&self) -> (gazelab::ids::StudyId, Api) {
        let study = gazelab::demo::seed(&self.store).await.unwrap();
        let admin = gazelab::store::users::find_by_email(&self.store.db, gazelab::demo::DEMO_EMAIL)
            .await
            .unwrap()
            .unwrap();
        (study, self.api_as(&admin).await)
    }

    /// A client that authenticates with a fresh API token of `user`.
    pub async fn api_as(&self, user: &User) -> Api {
        let (_, secret) = gazelab::store::tokens::create(&self.store.db, user.id, "test")
            .await
            .unwrap();
        Api::with_token(&self.base, &secret)
    }

    pub async fn count(&self, table: &str) -> i64 {
        gazelab::on_db!(&self.store.db, |e| sqlx::query_scalar(sqlx::AssertSqlSafe(
            format!("SELECT COUNT(*) FROM {table}")
        ))
        .fetch_one(e)
        .await)
        .unwrap()
    }

    /// Every file under the data folder's `blobs/` and `tmp/`.
    pub fn stored_files(&self) -> Vec<String> {
        let root = self.store.blobs.root().parent().unwrap().to_owned();
        let mut found = Vec::new();
        for sub in ["blobs", "tmp"] {
            walk(&root.join(sub), &mut found);
        }
        found
    }
}

fn walk(dir: &Path, found: &mut Vec<String>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            walk(&path, found);
        } else {
            found.push(path.display().to_string());
        }
    }
}

/// Logs in to the server at `base` through the login form, as a browser would.
pub async fn login_at(base: &str, email: &str, password: &str) -> Result<Browser, Response> {
    let client = browser_client();
    let response = client
        .post(format!("{base}/login"))
        .form(&[("email", email), ("password", password)])
        .send()
        .await
        .unwrap();
    if response.status() != StatusCode::SEE_OTHER {
        return Err(response);
    }
    let home = client
        .get(format!("{base}/"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let csrf = between(&home, r#"<meta name="csrf-token" content=""#, "\"").to_owned();
    assert_eq!(csrf.len(), 64, "the page carries the session's CSRF token");
    Ok(Browser {
        client,
        csrf,
        base: base.to_owned(),
    })
}

/// A client that keeps cookies and does not follow redirects, as the tests read them.
pub fn browser_client() -> Client {
    Client::builder()
        .cookie_store(true)
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap()
}

/// The text between `start` and the next `end`.
pub fn between<'a>(text: &'a str, start: &str, end: &str) -> &'a str {
    let from = text
        .find(start)
        .unwrap_or_else(|| panic!("{start:?} not in page"))
        + start.len();
    let len = text[from..].find(end).expect("the end marker follows");
    &text[from..from + len]
}

/// A logged-in browser session: cookies, and the CSRF token forms carry.
pub struct Browser {
    pub client: Client,
    pub csrf: String,
    base: String,
}

impl Browser {
    /// The same session (cookies, CSRF token) talking to another server of the
    /// installation, as a proxy may send the next request.
    pub fn at(&self, base: &str) -> Browser {
        Browser {
            client: self.client.clone(),
            csrf: self.csrf.clone(),
            base: base.to_owned(),
        }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    pub async fn get(&self, path: &str) -> Response {
        self.client
            .get(format!("{}{}", self.base, path))
            .send()
            .await
            .unwrap()
    }

    /// Submits a form the way the page does, with the CSRF field.
    pub async fn submit(&self, path: &str, fields: &[(&str, &str)]) -> Response {
        let mut fields = fields.to_vec();
        fields.push(("_csrf", &self.csrf));
        self.client
            .post(format!("{}{}", self.base, path))
            .form(&fields)
            .send()
            .await
            .unwrap()
    }
}

/// A script calling the JSON API with a bearer token.
#[derive(Clone)]
pub struct Api {
    client: Client,
    base: String,
    token: String,
}

impl Api {
    pub fn with_token(base: &str, token: &str) -> Api {
        let mut headers = HeaderMap::new();
        headers.insert("authorization", format!("Bearer {token}").parse().unwrap());
        let client = Client::builder()
            .default_headers(headers)
            .redirect(reqwest::redirect::Policy::none())
            .build()
            .unwrap();
        Api {
            client,
            base: base.to_owned(),
            token: token.to_owned(),
        }
    }

    /// The API token, for clients other than reqwest (a WebSocket).
    pub fn token(&self) -> &str {
        &self.token
    }

    pub fn request(&self, method: reqwest::Method, path: &str) -> reqwest::RequestBuilder {
        self.client
            .request(method, format!("{}{}", self.base, path))
    }

    pub async fn get(&self, path: &str) -> (StatusCode, Value) {
        json(
            self.request(reqwest::Method::GET, path)
                .send()
                .await
                .unwrap(),
        )
        .await
    }

    /// The body of a GET as text: CSV downloads and pages.
    pub async fn text(&self, path: &str) -> String {
        self.request(reqwest::Method::GET, path)
            .send()
            .await
            .unwrap()
            .text()
            .await
            .unwrap()
    }

    pub async fn post(&self, path: &str, body: Value) -> (StatusCode, Value) {
        json(
            self.request(reqwest::Method::POST, path)
                .json(&body)
                .send()
                .await
                .unwrap(),
        )
        .await
    }

    pub async fn put(&self, path: &str, body: Value) -> (StatusCode, Value) {
        json(
            self.request(reqwest::Method::PUT, path)
                .json(&body)
                .send()
                .await
                .unwrap(),
        )
        .await
    }

    pub async fn delete(&self, path: &str) -> StatusCode {
        self.request(reqwest::Method::DELETE, path)
            .send()
            .await
            .unwrap()
            .status()
    }

    /// Uploads `bytes` as a video file with the given form fields.
    /// Uploads the fixture video into `study`; its id.
    pub async fn fixture_video_in(&self, study: i64) -> i64 {
        let (status, video) = self.upload(study, fixture_video(), &[]).await;
        assert_eq!(status, StatusCode::CREATED, "{video}");
        video["id"].as_i64().unwrap()
    }

    pub async fn upload(
        &self,
        study: i64,
        bytes: Vec<u8>,
        fields: &[(&str, &str)],
    ) -> (StatusCode, Value) {
        let mut form = reqwest::multipart::Form::new();
        for (k, v) in fields {
            form = form.text(k.to_string(), v.to_string());
        }
        let part = reqwest::multipart::Part::bytes(bytes)
            .file_name("clip.mp4")
            .mime_str("video/mp4")
            .unwrap();
        form = form.part("file", part);
        let response = self
            .request(
                reqwest::Method::POST,
                &format!("/api/v1/studies/{study}/videos"),
            )
            .multipart(form)
            .send()
            .await
            .unwrap();
        json(response).await
    }
}

pub async fn json(response: Response) -> (StatusCode, Value) {
    let status = response.status();
    let text = response.text().await.unwrap();
    (
        status,
        serde_json::from_str(&text).unwrap_or(Value::String(text)),
    )
}

/// The `message` of an API error body.
/// The slots of a video's saved scene tracks, in order.
pub async fn scene_slots(api: &Api, video: i64) -> Vec<String> {
    let (_, saved) = api.get(&format!("/api/v1/videos/{video}/scene")).await;
    saved["scene"]["tracks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["slot"].as_str().unwrap().to_owned())
        .collect()
}

pub fn message(body: &Value) -> &str {
    body["error"]["message"]
        .as_str()
        .unwrap_or_else(|| panic!("not an error body: {body}"))
}

pub fn fixture_video() -> Vec<u8> {
    std::fs::read(FIXTURE_VIDEO).unwrap()
}
