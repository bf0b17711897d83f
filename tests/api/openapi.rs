//! The published OpenAPI document matches what the server routes.

use crate::helpers::{TestApp, spawn_app};

/// The document as the server serves it.
async fn document(app: &TestApp) -> serde_json::Value {
    reqwest::get(app.url("/api/openapi.json"))
        .await
        .unwrap()
        .json()
        .await
        .unwrap()
}

#[tokio::test]
async fn the_openapi_document_lists_every_api_route_and_no_page() {
    let app = spawn_app().await;
    let doc = document(&app).await;
    assert!(doc["openapi"].as_str().unwrap().starts_with("3."));
    assert_eq!(
        doc["components"]["securitySchemes"]["bearer"]["scheme"],
        "bearer"
    );
    let paths = doc["paths"].as_object().unwrap();
    let mut api_routes = 0;
    for (method, path) in gazelab::http::route_table() {
        let documented = paths
            .get(&path)
            .and_then(|item| item.get(method.as_str().to_lowercase()));
        if path.starts_with("/api/") || path == "/healthz" {
            api_routes += 1;
            let op = documented
                .unwrap_or_else(|| panic!("{method} {path} is routed but not documented"));
            assert!(
                op["responses"].as_object().is_some_and(|r| !r.is_empty()),
                "{method} {path} documents its responses"
            );
        } else {
            assert!(
                documented.is_none(),
                "the HTML page {path} is not part of the API document"
            );
        }
    }
    let documented: usize = paths
        .values()
        .map(|item| item.as_object().unwrap().len())
        .sum();
    assert_eq!(
        documented, api_routes,
        "nothing is documented that is not routed"
    );
    assert!(paths.contains_key("/api/v1/studies/{study_id}/videos"));
}

#[tokio::test]
async fn every_documented_route_is_answered_by_its_handler_not_the_fallback() {
    let app = spawn_app().await;
    let client = reqwest::Client::new();
    for (method, path) in gazelab::http::route_table() {
        let concrete = path
            .replace(['{', '}'], "")
            .replace("study_id", "1")
            .replace("participant_id", "1")
            .replace("video_id", "1")
            .replace("user_id", "1")
            .replace("token_id", "1");
        let response = client
            .request(method.clone(), app.url(&concrete))
            .send()
            .await
            .unwrap();
        assert_ne!(
            response.status(),
            reqwest::StatusCode::METHOD_NOT_ALLOWED,
            "{method} {path}"
        );
        if response.status() == reqwest::StatusCode::NOT_FOUND {
            let text = response.text().await.unwrap();
            assert!(
                !text.contains("page not found"),
                "{method} {path} fell through to the fallback"
            );
        }
    }
}

/// One handler as its source declares it: the `#[utoipa::path]` attribute and the
/// function's arguments and return type.
struct Handler {
    file: String,
    method: String,
    path: String,
    attribute: String,
    arguments: String,
    returns: String,
}

/// Every `#[utoipa::path(…)] async fn …` of `server/http/`.
fn handlers() -> Vec<Handler> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("server/http");
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let file = entry.file_name().to_string_lossy().into_owned();
        let source = std::fs::read_to_string(entry.path()).unwrap();
        let mut rest = source.as_str();
        while let Some(at) = rest.find("#[utoipa::path(") {
            rest = &rest[at..];
            let fn_at = rest
                .find("async fn ")
                .expect("a handler follows its attribute");
            let attribute = rest[..fn_at].to_owned();
            let signature = &rest[fn_at..];
            let open = signature.find('(').unwrap();
            let body = signature.find(" {\n").unwrap();
            let close = signature[..body].rfind(')').unwrap();
            let (arguments, returns) = match signature[..body].rfind(") ->") {
                Some(arrow) => (
                    signature[open + 1..arrow].to_owned(),
                    signature[arrow + 4..body].trim().to_owned(),
                ),
                None => (signature[open + 1..close].to_owned(), String::new()),
            };
            let head = &attribute["#[utoipa::path(".len()..];
            let method = head.split(',').next().unwrap().trim().to_owned();
            let path = head
                .split("path = \"")
                .nth(1)
                .and_then(|p| p.split('"').next())
                .unwrap()
                .to_owned();
            out.push(Handler {
                file: file.clone(),
                method,
                path,
                attribute,
                arguments,
                returns,
            });
            rest = &rest[fn_at..];
        }
    }
    out
}

/// What a client generated from the document sends is what the handler reads: every query
/// struct a handler extracts is declared, as query parameters; every JSON body and JSON
/// answer has its schema; every `{param}` of a path is declared once, as a path parameter.
#[tokio::test]
async fn the_document_declares_what_each_handler_extracts() {
    let app = spawn_app().await;
    let doc = document(&app).await;
    let sources: String =
        std::fs::read_dir(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("server/http"))
            .unwrap()
            .flatten()
            .map(|e| std::fs::read_to_string(e.path()).unwrap())
            .collect();
    let mut problems = Vec::new();
    let handlers = handlers();
    assert!(handlers.len() > 100, "{} handlers found", handlers.len());
    for h in handlers.iter().filter(|h| h.path.starts_with("/api/")) {
        let name = format!("{} {} ({})", h.method, h.path, h.file);
        let op = &doc["paths"][&h.path][&h.method];
        assert!(op.is_object(), "{name} is documented");
        let params = op["parameters"].as_array().cloned().unwrap_or_default();
        // Path parameters: each placeholder once, nothing else in the path.
        let placeholders: Vec<&str> = h
            .path
            .split('{')
            .skip(1)
            .map(|p| p.split('}').next().unwrap())
            .collect();
        let in_path: Vec<&str> = params
            .iter()
            .filter(|p| p["in"] == "path")
            .map(|p| p["name"].as_str().unwrap())
            .collect();
        let mut sorted = in_path.clone();
        sorted.sort();
        let mut expected = placeholders.clone();
        expected.sort();
        if sorted != expected {
            problems.push(format!(
                "{name}: path parameters {in_path:?}, path has {placeholders:?}"
            ));
        }
        // Query parameters: the handler's `Query<T>` is declared, and only then (a scene
        // route's `SceneAccess` reads `?annotation=`, its `Target`).
        let query_type = h
            .arguments
            .split("Query<")
            .nth(1)
            .map(|t| t.split('>').next().unwrap().trim().to_owned())
            .or_else(|| {
                h.arguments
                    .contains("SceneAccess<")
                    .then(|| "Target".to_owned())
            });
        let in_query = params.iter().any(|p| p["in"] == "query");
        match &query_type {
            Some(t) => {
                let listed = h.attribute.contains(&format!(", {t})"))
                    || h.attribute.contains(&format!(", {t},"))
                    || h.attribute.contains(&format!("({t}"));
                if !listed || !in_query {
                    problems.push(format!(
                        "{name}: extracts Query<{t}> but does not declare it as query parameters"
                    ));
                }
                let declaration = sources.split(&format!("struct {t} {{")).next().unwrap();
                let attrs = &declaration[declaration.len().saturating_sub(200)..];
                if !attrs.contains("parameter_in = Query") {
                    problems.push(format!(
                        "{name}: {t} is not declared `parameter_in = Query`"
                    ));
                }
            }
            None if in_query => problems.push(format!(
                "{name}: declares query parameters it does not read"
            )),
            None => {}
        }
        // Bodies and answers in JSON have schemas.
        if h.arguments.contains("Json(") || h.arguments.contains("Json<") {
            let schema = &op["requestBody"]["content"]["application/json"]["schema"];
            if schema.is_null() {
                problems.push(format!(
                    "{name}: reads a JSON body without a request schema"
                ));
            }
        }
        if h.returns.contains("Json<") {
            let answered = op["responses"]
                .as_object()
                .unwrap()
                .iter()
                .filter(|(code, _)| code.starts_with('2'))
                .any(|(_, r)| !r["content"]["application/json"]["schema"].is_null());
            if !answered {
                problems.push(format!("{name}: answers JSON without a response schema"));
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The Python tools of `scripts/openapi-tools.sh` (the test script installs them).
fn openapi_tools() -> std::path::PathBuf {
    let dir = std::env::var_os("GAZELAB_OPENAPI_TOOLS")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(".openapi-tools/bin")
        });
    assert!(
        dir.join("python").exists(),
        "{} has no OpenAPI tools: run scripts/openapi-tools.sh (scripts/test.sh does)",
        dir.display()
    );
    dir
}

/// The served document in a file of the app's folder, for the Python tools.
async fn served_document(app: &TestApp) -> std::path::PathBuf {
    let path = app.dir.path().join("openapi.json");
    std::fs::write(&path, serde_json::to_vec(&document(app).await).unwrap()).unwrap();
    path
}

#[tokio::test]
async fn the_document_passes_an_openapi_3_1_validator() {
    let app = spawn_app().await;
    let path = served_document(&app).await;
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    assert!(doc["openapi"].as_str().unwrap().starts_with("3.1"));
    let out = std::process::Command::new(openapi_tools().join("python"))
        .args(["-m", "openapi_spec_validator"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "openapi-spec-validator: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A client generated from the document by openapi-python-client imports a CVAT export with
/// `version` and `mapping`, as a lab's script would.
#[tokio::test]
async fn a_generated_client_imports_cvat_with_version_and_mapping() {
    let app = spawn_app().await;
    let (api, _study, _participant, video) = crate::recordings::paper_setup(&app).await;
    let doc = served_document(&app).await;
    let out_dir = app.dir.path().join("gazelab_api_client");
    // XML and CSV bodies are sent as the file's bytes.
    let config = app.dir.path().join("generator.yaml");
    std::fs::write(
        &config,
        "content_type_overrides:\n  application/xml: application/octet-stream\n  text/csv: application/octet-stream\n",
    )
    .unwrap();
    let tools = openapi_tools();
    let generated = std::process::Command::new(tools.join("openapi-python-client"))
        .args(["generate", "--meta", "none", "--path"])
        .arg(&doc)
        .arg("--output-path")
        .arg(&out_dir)
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&generated.stdout).into_owned()
        + &String::from_utf8_lossy(&generated.stderr);
    assert!(generated.status.success(), "{log}");
    assert!(
        !log.contains("/scene/cvat"),
        "the generator takes the CVAT routes as they are: {log}"
    );
    let xml = app.dir.path().join("annotations.xml");
    std::fs::write(&xml, crate::fixtures::cvat_head_tracks()).unwrap();
    // Run beside the server, which serves on this test's runtime.
    let ran = tokio::process::Command::new(tools.join("python"))
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/api/openapi_client.py"
        ))
        .arg(&app.base)
        .arg(api.token())
        .arg(video.to_string())
        .arg(&xml)
        .arg(r#"{"0": "person1.body", "1": "person2.body"}"#)
        .env("PYTHONPATH", app.dir.path())
        .output()
        .await
        .unwrap();
    assert!(
        ran.status.success(),
        "{}{}",
        String::from_utf8_lossy(&ran.stdout),
        String::from_utf8_lossy(&ran.stderr)
    );
    let answer: serde_json::Value = serde_json::from_slice(&ran.stdout).unwrap();
    assert_eq!(
        answer,
        serde_json::json!({"status": 200, "version": 1, "imported_tracks": 2})
    );
    let slots = crate::helpers::scene_slots(&api, video).await;
    assert_eq!(
        slots,
        ["person1.body", "person2.body"],
        "the mapping was sent"
    );
}
