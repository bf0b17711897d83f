//! The published OpenAPI document matches what the server routes.

use crate::helpers::spawn_app;

#[tokio::test]
async fn the_openapi_document_lists_every_api_route_and_no_page() {
    let app = spawn_app().await;
    let doc: serde_json::Value = reqwest::get(app.url("/api/openapi.json"))
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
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
