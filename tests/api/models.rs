//! The model registry: each finished run's networks with its parameter count, results and
//! weights, and the comparison of two models' decisions over all their fold pairs.

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::jobs::{demo, small, wait_for};

/// Trains `config` on `dataset` and returns the registered model's id.
pub async fn trained(api: &crate::helpers::Api, study: i64, dataset: i64, config: Value) -> i64 {
    let (status, job) = api
        .post(
            &format!("/api/v1/studies/{study}/jobs"),
            json!({"dataset_id": dataset, "config": config}),
        )
        .await;
    assert_eq!(status, StatusCode::CREATED, "{job}");
    let done = wait_for(api, job["id"].as_i64().unwrap(), |j| {
        j["status"] == "succeeded" || j["status"] == "failed"
    })
    .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    done["result"]["model_id"].as_i64().unwrap()
}

#[tokio::test]
async fn trained_models_are_registered_downloadable_and_comparable() {
    let (app, api, study, children) = demo(1).await;
    let lstm = trained(&api, study, children, small(1, 40)).await;
    let mut config = small(1, 40);
    config["architecture"] = json!("transformer");
    let transformer = trained(&api, study, children, config).await;

    let (_, list) = api.get(&format!("/api/v1/studies/{study}/models")).await;
    assert_eq!(list.as_array().unwrap().len(), 2, "{list}");
    let (status, model) = api.get(&format!("/api/v1/models/{lstm}")).await;
    assert_eq!(status, StatusCode::OK, "{model}");
    assert_eq!(
        (&model["architecture"], &model["label_set"], &model["folds"]),
        (&json!("lstm"), &json!("L5"), &json!(2))
    );
    // The paper's parameter counts, for the L5 models.
    assert_eq!(model["parameters"], 57_157);
    assert_eq!(
        api.get(&format!("/api/v1/models/{transformer}")).await.1["parameters"],
        65_961
    );
    assert_eq!(model["result"]["cv"]["folds"].as_array().unwrap().len(), 2);

    // The weights: two fold networks and the one trained on everybody, each standardised.
    let weights = api
        .request(
            reqwest::Method::GET,
            &format!("/api/v1/models/{lstm}/weights"),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(weights.status(), StatusCode::OK);
    let bytes = weights.bytes().await.unwrap();
    let networks = gazelab::learn::network::load(
        &bytes,
        gazelab::learn::model::Architecture::Lstm,
        5,
        &gazelab::learn::network::names(2),
    )
    .unwrap();
    assert_eq!(networks.len(), 3);
    assert!(networks.iter().all(|n| n.sd.iter().all(|sd| *sd > 0.0)));

    // A model agrees with itself on every window of every fold pair; with another, less.
    let (status, same) = api
        .get(&format!(
            "/api/v1/models/{lstm}/similarity?other={lstm}&step=20"
        ))
        .await;
    assert_eq!(status, StatusCode::OK, "{same}");
    let pairs = same["similarity"]["pairs"].as_array().unwrap();
    assert_eq!(pairs.len(), 2);
    assert_eq!(pairs[0][0], 1.0);
    assert_eq!(pairs[1][1], 1.0);
    assert!(
        same["similarity"]["windows"].as_u64().unwrap() > 100,
        "{same}"
    );
    let (_, other) = api
        .get(&format!(
            "/api/v1/models/{lstm}/similarity?other={transformer}&step=20"
        ))
        .await;
    let mean = other["similarity"]["mean"].as_f64().unwrap();
    assert!((0.0..1.0).contains(&mean), "{other}");
    // By default on the paper's inputs: the datasets' windows with a valid target, one per
    // child who watched; on request every window of the video, once.
    assert_eq!(other["inputs"], "test");
    let (status, video) = api
        .get(&format!(
            "/api/v1/models/{lstm}/similarity?other={transformer}&step=20&inputs=video"
        ))
        .await;
    assert_eq!(status, StatusCode::OK, "{video}");
    assert_eq!(video["inputs"], "video");
    let (per_child, once) = (
        other["similarity"]["windows"].as_u64().unwrap(),
        video["similarity"]["windows"].as_u64().unwrap(),
    );
    assert!(
        per_child > 6 * once && per_child <= 12 * once,
        "12 children's test windows {per_child} against the video's {once}"
    );
    let (status, body) = api
        .get(&format!(
            "/api/v1/models/{lstm}/similarity?other={transformer}&inputs=all"
        ))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(body["error"]["field"], "inputs");
    assert_eq!(other["similarity"]["pairs"][0].as_array().unwrap().len(), 2);

    // A model of another label set decides between other labels: refused, named.
    let l13 = api
        .post(
            &format!("/api/v1/studies/{study}/datasets/paper?set=L13"),
            json!({}),
        )
        .await
        .1[0]["id"]
        .as_i64()
        .unwrap();
    let wide = trained(&api, study, l13, small(1, 60)).await;
    assert_eq!(
        api.get(&format!("/api/v1/models/{wide}")).await.1["parameters"],
        57_677
    );
    let (status, body) = api
        .get(&format!("/api/v1/models/{lstm}/similarity?other={wide}"))
        .await;
    assert_eq!(status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    assert_eq!(body["error"]["field"], "other");
    let (status, body) = api
        .get(&format!("/api/v1/models/{lstm}/similarity?other=9999"))
        .await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{body}");

    // The pages: the registry, a model with its parameter count and confusion, a comparison.
    let page = api.text(&format!("/studies/{study}/models")).await;
    assert_eq!(page.matches(r#"<a href="/models/"#).count(), 3, "{page}");
    assert!(page.contains(r#"id="compare-form""#));
    // Figure 6 per dataset: the L5 children's with both models, the L13 one with its LSTM.
    assert_eq!(
        page.matches(r#"class="boxplot attempts""#).count(),
        2,
        "{page}"
    );
    assert_eq!(
        page.matches(r#"<path d=""#).count(),
        3,
        "one line per model"
    );
    let page = api.text(&format!("/models/{lstm}")).await;
    assert!(
        page.contains(r#"<strong id="parameters">57157</strong>"#),
        "{page}"
    );
    assert!(page.contains(r#"class="boxplot attempts""#) && page.contains(r#"class="matrix""#));
    let page = api
        .text(&format!(
            "/studies/{study}/models/compare?model={lstm}&other={transformer}&step=20"
        ))
        .await;
    assert_eq!(
        page.matches("<td class=\"shade-").count(),
        4,
        "2 × 2 fold pairs: {page}"
    );
    assert!(page.contains(r#"id="similarity""#));
    assert!(
        page.contains("On the paper&#39;s inputs") || page.contains("On the paper's inputs"),
        "{page}"
    );

    // Deleting a model removes it and its file; the job's results stay.
    let files = app.stored_files().len();
    assert_eq!(
        api.delete(&format!("/api/v1/models/{transformer}")).await,
        StatusCode::NO_CONTENT
    );
    assert_eq!(
        api.get(&format!("/api/v1/models/{transformer}")).await.0,
        StatusCode::NOT_FOUND
    );
    assert_eq!(app.stored_files().len(), files - 1);
}
