//! Stored files in an S3-compatible bucket (`--object-store s3://…`), against the real
//! S3 server the test script starts (s3s-fs, `scripts/s3.sh`, which sets `GAZELAB_TEST_S3`
//! and the `AWS_*` settings for the suite's PostgreSQL run).

use reqwest::StatusCode;

use crate::helpers::{fixture_video, spawn_app_with, test_bucket};

/// Every file of the data folder's `blobs/` (none when it is not there).
fn files_in(folder: &std::path::Path) -> usize {
    let Ok(shards) = std::fs::read_dir(folder) else {
        return 0;
    };
    shards
        .flatten()
        .filter_map(|shard| std::fs::read_dir(shard.path()).ok())
        .map(|files| files.count())
        .sum()
}

#[tokio::test]
async fn videos_kept_in_the_bucket_play_by_range_and_go_when_nothing_refers_to_them() {
    let Some(bucket) = test_bucket() else {
        eprintln!("no GAZELAB_TEST_S3: the bucket tests run in the suite's PostgreSQL run");
        return;
    };
    let app = spawn_app_with(|c| c.object_store = Some(bucket)).await;
    let (api, study) = app.experimenter_study().await;
    let video = fixture_video();
    // The same file twice at once: one object, two videos.
    let (a, b) = tokio::join!(
        api.upload(study, video.clone(), &[("title", "A")]),
        api.upload(study, video.clone(), &[("title", "B")])
    );
    assert_eq!((a.0, b.0), (StatusCode::CREATED, StatusCode::CREATED));
    let sha = a.1["sha256"].as_str().unwrap().to_owned();
    assert_eq!(b.1["sha256"], sha.as_str());
    let objects = app.store.blobs.bucket().expect("a bucket");
    assert!(objects.exists(&sha).await.unwrap());
    assert!(objects.is_intact(&sha).await.unwrap());
    assert_eq!(
        files_in(&app.dir.path().join("data/blobs")),
        0,
        "nothing in the folder"
    );

    let id = a.1["id"].as_i64().unwrap();
    let file = format!("/api/v1/videos/{id}/file");
    let ranged = |range: &'static str| {
        api.request(reqwest::Method::GET, &file)
            .header("range", range)
            .send()
    };
    let len = video.len();
    let first = ranged("bytes=0-99").await.unwrap();
    assert_eq!(first.status(), StatusCode::PARTIAL_CONTENT);
    assert_eq!(
        first.headers()["content-range"],
        format!("bytes 0-99/{len}").as_str()
    );
    assert_eq!(first.bytes().await.unwrap(), &video[..100]);
    let tail = ranged("bytes=-10").await.unwrap();
    assert_eq!(tail.status(), StatusCode::PARTIAL_CONTENT);
    assert_eq!(tail.bytes().await.unwrap(), &video[len - 10..]);
    let rest = ranged("bytes=100-").await.unwrap();
    assert_eq!(rest.bytes().await.unwrap(), &video[100..]);
    let past = api
        .request(reqwest::Method::GET, &file)
        .header("range", format!("bytes={len}-"))
        .send()
        .await
        .unwrap();
    assert_eq!(past.status(), StatusCode::RANGE_NOT_SATISFIABLE);
    let whole = api
        .request(reqwest::Method::GET, &file)
        .send()
        .await
        .unwrap();
    assert_eq!(whole.status(), StatusCode::OK);
    assert_eq!(whole.headers()["accept-ranges"], "bytes");
    assert_eq!(whole.bytes().await.unwrap(), video);

    // The object stays while a video refers to it, and goes with the last one.
    assert_eq!(
        api.delete(&format!("/api/v1/videos/{id}")).await,
        StatusCode::NO_CONTENT
    );
    assert!(objects.exists(&sha).await.unwrap(), "B still plays it");
    let other = b.1["id"].as_i64().unwrap();
    assert_eq!(
        api.delete(&format!("/api/v1/videos/{other}")).await,
        StatusCode::NO_CONTENT
    );
    assert!(
        !objects.exists(&sha).await.unwrap(),
        "removed with the last"
    );
}

/// A file larger than one part goes up as a multipart upload and reads back whole; the
/// upload's local copy in `tmp/` is gone once it is stored.
#[tokio::test]
async fn a_large_file_goes_up_in_parts_and_reads_back_whole() {
    let Some(bucket) = test_bucket() else {
        return;
    };
    let app = spawn_app_with(|c| c.object_store = Some(bucket)).await;
    let store = &app.store;
    let mut writer = store.blobs.writer().await.unwrap();
    let mut bytes = Vec::with_capacity(40 << 20);
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    while bytes.len() < 40 << 20 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        bytes.extend_from_slice(&x.to_le_bytes());
    }
    writer.write(&bytes).await.unwrap();
    let stored = store.persist(writer.finish().await.unwrap()).await.unwrap();
    assert!(stored.is_new);
    let objects = store.blobs.bucket().unwrap();
    assert!(objects.is_intact(&stored.sha256).await.unwrap());
    assert_eq!(store.blobs.read(&stored.sha256).await.unwrap(), bytes);
    let tmp = std::fs::read_dir(app.dir.path().join("data/tmp"))
        .unwrap()
        .count();
    assert_eq!(tmp, 0, "the upload's local copy is gone");
    store.release(&stored).await;
    assert!(
        !objects.exists(&stored.sha256).await.unwrap(),
        "an upload whose rows never came is removed"
    );
}

/// A lab moves up: its SQLite rows into PostgreSQL and its files into a bucket, each file
/// checked there; a server on the database and the bucket then plays its videos and reads
/// its recordings and models, with nothing taken from the folder.
#[tokio::test]
async fn a_labs_files_move_into_a_bucket_with_its_rows() {
    let (Some(bucket), Some(url)) = (test_bucket(), crate::helpers::test_database().await) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let lab = gazelab::store::Store::open(&data).await.unwrap();
    let study = gazelab::demo::seed(&lab).await.unwrap();
    let shas: Vec<String> = gazelab::on_db!(&lab.db, |e| sqlx::query_scalar(
        "SELECT sha256 FROM blobs ORDER BY sha256"
    )
    .fetch_all(e)
    .await)
    .unwrap();
    lab.db.close().await;
    let moved = gazelab::store::transfer::move_to_postgres(&data, &url, Some(&bucket))
        .await
        .unwrap();
    assert_eq!(moved.files, shas.len());
    // The folder's files are moved aside: whatever reads them now reads the bucket.
    std::fs::rename(data.join("blobs"), dir.path().join("old-blobs")).unwrap();
    let app = spawn_app_with(|c| {
        c.data_dir = data.clone();
        c.database_url = Some(url.clone());
        c.object_store = Some(bucket.clone());
    })
    .await;
    for sha in &shas {
        assert!(
            app.store.blobs.is_intact(sha).await.unwrap(),
            "{sha} whole in the bucket"
        );
    }
    let (_, api) = app.demo().await;
    let (_, videos) = api
        .get(&format!("/api/v1/studies/{}/videos", study.0))
        .await;
    let video = &videos.as_array().unwrap()[0];
    let played = api
        .request(
            reqwest::Method::GET,
            &format!("/api/v1/videos/{}/file", video["id"]),
        )
        .header("range", "bytes=0-999")
        .send()
        .await
        .unwrap();
    assert_eq!(played.status(), StatusCode::PARTIAL_CONTENT);
    assert_eq!(played.bytes().await.unwrap().len(), 1000);
    // The interest-area report reads each recording's file back, from the bucket.
    let (status, report) = api
        .get(&format!(
            "/api/v1/studies/{}/interest-areas?video={}",
            study.0, video["id"]
        ))
        .await;
    assert_eq!(status, StatusCode::OK, "{report}");
    assert!(
        report["rows"].as_array().is_some_and(|r| !r.is_empty()),
        "{report}"
    );
}

/// A CVAT file read on one server (the form's step 2) is imported through another
/// (step 3), as a proxy without sticky sessions sends them: the kept upload waits in the
/// bucket, and is gone from it once imported.
#[tokio::test]
async fn a_cvat_file_read_on_one_server_imports_through_another() {
    let Some(bucket) = test_bucket() else {
        return;
    };
    let app = spawn_app_with(|c| c.object_store = Some(bucket.clone())).await;
    // The other server on another machine: a data folder of its own.
    let elsewhere = tempfile::tempdir().unwrap();
    let second = app
        .second_server_with(|c| {
            c.object_store = Some(bucket.clone());
            c.data_dir = elsewhere.path().join("data");
        })
        .await;
    let (api, _study, _participant, video) = crate::recordings::paper_setup(&app).await;
    let browser = app.login("ada@lab.example").await;
    let xml = String::from_utf8(crate::fixtures::fixture(
        "cvat/generated/head_tracks_elementtree.xml",
    ))
    .unwrap();
    let page = crate::scenes::cvat_mapping_page(&browser, video, xml.clone()).await;
    let upload = crate::helpers::between(&page, r#"name="upload" value=""#, "\"").to_owned();
    let tracks = gazelab::scene::cvat::parse(&xml).unwrap();
    let (a, b) = (
        format!("map.{}", tracks[0].id),
        format!("map.{}", tracks[1].id),
    );
    let import = format!("/videos/{video}/cvat/import");
    let fields = [
        ("version", "0"),
        ("upload", upload.as_str()),
        (a.as_str(), "person1.body"),
        (b.as_str(), "skip"),
    ];
    let done = browser.at(&second).submit(&import, &fields).await;
    assert_eq!(done.status(), StatusCode::SEE_OTHER);
    assert_eq!(
        crate::helpers::scene_slots(&api, video).await,
        ["person1.body"]
    );
    // Used once: neither server finds it again.
    for server in [&app.base, &second] {
        let again = browser
            .at(server)
            .submit(&import, &[("version", "1"), ("upload", &upload)])
            .await;
        assert_eq!(again.status(), StatusCode::UNPROCESSABLE_ENTITY, "{server}");
    }
}
