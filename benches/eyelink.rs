//! EyeLink parse throughput and import time, against pymovements on the same files in the
//! same run. `cargo bench --bench eyelink`; results go in benches/README.md.
//!
//! Single-threaded on both sides (pymovements with POLARS_MAX_THREADS=1). Times are the best
//! of several runs, so other load on the machine inflates them as little as possible.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use gazelab::eyelink;
use gazelab::eyelink::writer::{example_session, write_asc};

fn best_of(min_total: Duration, mut f: impl FnMut()) -> Duration {
    let (mut best, mut total, mut runs) = (Duration::MAX, Duration::ZERO, 0);
    while total < min_total || runs < 3 {
        let t = Instant::now();
        f();
        let dt = t.elapsed();
        best = best.min(dt);
        total += dt;
        runs += 1;
    }
    best
}

fn text_len(bytes: &[u8]) -> usize {
    if bytes.starts_with(&[0x1f, 0x8b]) {
        use std::io::Read;
        let mut out = Vec::new();
        flate2::read::MultiGzDecoder::new(bytes)
            .read_to_end(&mut out)
            .expect("gzip");
        out.len()
    } else {
        bytes.len()
    }
}

struct Py {
    seconds: Option<f64>,
    note: String,
}

fn pymovements(files: &[PathBuf]) -> Vec<Py> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/pymovements_asc.py");
    let out = Command::new("python3")
        .arg(script)
        .arg("3")
        .args(files)
        .output();
    let Some(out) = out.ok().filter(|o| o.status.success()) else {
        return files
            .iter()
            .map(|_| Py {
                seconds: None,
                note: "pymovements not installed (pip install pymovements)".into(),
            })
            .collect();
    };
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|line| {
            let v: serde_json::Value =
                serde_json::from_str(line).expect("one JSON object per line");
            match v["seconds"].as_f64() {
                Some(s) => Py {
                    seconds: Some(s),
                    note: format!("{} samples", v["samples"]),
                },
                None => Py {
                    seconds: None,
                    note: v["error"].as_str().unwrap_or("failed").to_owned(),
                },
            }
        })
        .collect()
}

fn main() {
    // The real files: the fixtures every clone has, and the corpus where one is named.
    let mut folders = vec![Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/eyelink")];
    folders.extend(std::env::var_os("GAZELAB_EYELINK_CORPUS").map(PathBuf::from));
    let mut files: Vec<PathBuf> = folders
        .iter()
        .flat_map(|dir| std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().contains(".asc"))
        .collect();
    files.sort();
    let dir = tempfile::tempdir().unwrap();
    let generated = dir.path().join("generated_2min_1000hz_binocular.asc");
    std::fs::write(&generated, write_asc(&example_session(120.0, 1000.0, 30.0))).unwrap();
    files.push(generated.clone());

    let py = pymovements(&files);
    println!("| file | ASC text | gazelab parse | MB/s | pymovements from_asc | speed-up |");
    println!("|---|---:|---:|---:|---:|---:|");
    for (path, py) in files.iter().zip(&py) {
        let bytes = std::fs::read(path).unwrap();
        let t = best_of(Duration::from_secs(1), || {
            std::hint::black_box(eyelink::parse(&bytes).expect("parses"));
        });
        let mb = text_len(&bytes) as f64 / 1e6;
        let ours = t.as_secs_f64();
        let (theirs, ratio) = match py.seconds {
            Some(s) => (format!("{:.1} ms", s * 1e3), format!("{:.0}×", s / ours)),
            None => (py.note.clone(), "–".into()),
        };
        let name = path.file_name().unwrap().to_string_lossy();
        println!(
            "| {name} | {mb:.2} MB | {:.2} ms | {:.0} | {theirs} | {ratio} |",
            ours * 1e3,
            mb / ours
        );
    }

    // End to end: parse, find the onset and make 3,600 frames, then store it all in SQLite.
    let bytes = std::fs::read(&generated).unwrap();
    let video = gazelab::store::videos::Video {
        id: gazelab::ids::VideoId(1),
        study_id: gazelab::ids::StudyId(1),
        title: "Animation".into(),
        kind: gazelab::study::VideoKind::Animation,
        sha256: String::new(),
        content_type: "video/mp4".into(),
        original_name: String::new(),
        size_bytes: 0,
        width: 1920,
        height: 1080,
        fps: 30.0,
        frame_count: 3600,
        duration_s: 120.0,
        created_at: 0,
    };
    let settings = gazelab::app::import::ImportSettings::default();
    let plan = best_of(Duration::from_secs(1), || {
        std::hint::black_box(
            gazelab::app::import::plan(
                &bytes,
                gazelab::ids::ParticipantId(1),
                std::slice::from_ref(&video),
                &settings,
                "g.asc",
            )
            .unwrap(),
        );
    });
    println!(
        "\nparse + onset + 3,600 frames of the generated file: {:.1} ms",
        plan.as_secs_f64() * 1e3
    );
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let full = rt.block_on(import_into_sqlite(&bytes));
    println!(
        "full import into a fresh SQLite study (copy to tmp/, parse, frames, store file and rows): {:.1} ms",
        full.as_secs_f64() * 1e3
    );
}

async fn import_into_sqlite(bytes: &[u8]) -> Duration {
    let dir = tempfile::tempdir().unwrap();
    let store = gazelab::store::Store::open(dir.path()).await.unwrap();
    let admin = gazelab::admin::add_user(
        &store,
        "bench@lab.example",
        gazelab::account::Role::Admin,
        None,
    )
    .await
    .unwrap()
    .0;
    let study = gazelab::store::studies::create(
        &store.db,
        &gazelab::study::StudyDraft {
            name: "bench".into(),
            description: String::new(),
        },
        &admin,
    )
    .await
    .unwrap();
    let p = gazelab::study::ParticipantDraft {
        code: "C01".into(),
        group: gazelab::study::Group::Child,
        age_years: None,
        sex: gazelab::study::Sex::Unknown,
        notes: String::new(),
    };
    let p = gazelab::store::participants::create(&store.db, study.id, &p)
        .await
        .unwrap();
    let video_file = store
        .persist(
            store
                .blobs
                .pending_from(b"not really a video")
                .await
                .unwrap(),
        )
        .await
        .unwrap();
    let draft = gazelab::study::VideoDraft {
        title: "Animation".into(),
        kind: gazelab::study::VideoKind::Animation,
        width: 1920,
        height: 1080,
        fps: 30.0,
        frame_count: 3600,
    };
    let video = gazelab::store::videos::create(
        &store.db,
        study.id,
        &draft,
        &video_file,
        "video/mp4",
        "a.mp4",
    )
    .await
    .unwrap();
    let t = Instant::now();
    let pending = store.blobs.pending_from(bytes).await.unwrap();
    gazelab::app::import::import(
        &store,
        study.id,
        p.id,
        vec![video],
        pending,
        "C01.asc",
        Default::default(),
    )
    .await
    .unwrap();
    t.elapsed()
}
