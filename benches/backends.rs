//! What the database costs and what more workers give, on this machine:
//! - the demo's seed (its 48 recordings imported from 24 gzipped ASC files, with the
//!   videos, scenes and questionnaire around them) into SQLite and into PostgreSQL;
//! - one grid of the demo study (L5 × LSTM: the paper's eight datasets; the quick preset
//!   cut to 2 epochs and 3 folds so that one run takes seconds) trained by real
//!   `gazelab worker` processes: one on SQLite, one on PostgreSQL, then on PostgreSQL one
//!   worker and two workers given one core each (`--cores 1`).
//!
//! `GAZELAB_BENCH_POSTGRES=$(scripts/postgres.sh) cargo bench --bench backends`; results go
//! in benches/README.md. Without a cluster it measures SQLite only. With `GAZELAB_BENCH_S3`
//! (`s3://bucket`, and the `AWS_*` settings `scripts/s3.sh` prints) the PostgreSQL side keeps
//! its files in that bucket, as a department's installation does.

use std::path::Path;
use std::time::{Duration, Instant};

use gazelab::app::training::{NewGrid, Protocol};
use gazelab::gaze::labels::LabelSet;
use gazelab::ids::StudyId;
use gazelab::learn::model::Architecture;
use gazelab::learn::train::TrainConfig;
use gazelab::store::Store;
use gazelab::store::jobs::{self, JobStatus};

#[tokio::main]
async fn main() {
    let cluster = std::env::var("GAZELAB_BENCH_POSTGRES").ok();
    if cluster.is_none() {
        eprintln!("GAZELAB_BENCH_POSTGRES is not set: SQLite only");
    }
    let sqlite = Setup::new(None).await;
    let bucket = std::env::var("GAZELAB_BENCH_S3")
        .ok()
        .map(|b| format!("{b}/bench-{}", std::process::id()));
    let postgres = match &cluster {
        Some(cluster) => Some(Setup::new(Some((cluster, bucket.as_deref()))).await),
        None => None,
    };
    if let Some(bucket) = &bucket {
        println!("PostgreSQL's files in {bucket}");
    }
    println!("\n## The demo's seed (48 recordings imported)");
    println!("SQLite: {:.2} s", sqlite.seeded.as_secs_f64());
    if let Some(pg) = &postgres {
        println!(
            "PostgreSQL: {:.2} s ({:.2}× SQLite's time)",
            pg.seeded.as_secs_f64(),
            pg.seeded.as_secs_f64() / sqlite.seeded.as_secs_f64()
        );
    }

    println!("\n## A grid of 8 runs by gazelab worker processes");
    let on_sqlite = sqlite.grid(&[0]).await;
    println!("SQLite, 1 worker (every core): {:.1} s", on_sqlite);
    let Some(pg) = postgres else {
        return;
    };
    let on_pg = pg.grid(&[0]).await;
    let one = pg.grid(&[1]).await;
    let two = pg.grid(&[1, 1]).await;
    println!("PostgreSQL, 1 worker (every core): {on_pg:.1} s");
    println!("PostgreSQL, 1 worker --cores 1: {one:.1} s");
    println!("PostgreSQL, 2 workers --cores 1 each: {two:.1} s");
    println!(
        "\nPostgreSQL vs SQLite, 1 worker: {:+.1} %",
        (on_pg / on_sqlite - 1.0) * 100.0
    );
    println!(
        "2 workers vs 1 (a core each): {:.2}×; vs 1 worker with every core: {:.2}×",
        one / two,
        on_pg / two
    );
}

/// A data folder (and database) with the demo seeded, its study's grid runs ready.
struct Setup {
    _dir: tempfile::TempDir,
    data: std::path::PathBuf,
    url: Option<String>,
    bucket: Option<String>,
    store: Store,
    study: StudyId,
    seeded: Duration,
}

impl Setup {
    /// On SQLite, or on the PostgreSQL cluster given, with the files in the bucket given.
    async fn new(postgres: Option<(&str, Option<&str>)>) -> Setup {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data");
        let (url, bucket) = match postgres {
            Some((cluster, bucket)) => (
                Some(
                    gazelab::store::db::create_database(cluster, "bench")
                        .await
                        .unwrap(),
                ),
                bucket.map(str::to_owned),
            ),
            None => (None, None),
        };
        let store = Store::open_at(&data, url.as_deref(), bucket.as_deref())
            .await
            .unwrap();
        let started = Instant::now();
        let study = gazelab::demo::seed(&store).await.unwrap();
        let seeded = started.elapsed();
        Setup {
            _dir: dir,
            data,
            url,
            bucket,
            store,
            study,
            seeded,
        }
    }

    /// Queues the grid for workers started with `cores` (one worker per entry) and answers
    /// the seconds from queueing to its end.
    async fn grid(&self, cores: &[usize]) -> f64 {
        let mut workers: Vec<_> = cores.iter().map(|&c| self.worker(c)).collect();
        // Started and idle before the job is queued, as a deployment's workers are.
        tokio::time::sleep(Duration::from_secs(2)).await;
        let protocol = Protocol::Custom(TrainConfig {
            max_epochs: 2,
            folds: 3,
            ..TrainConfig::quick(Architecture::Lstm)
        });
        let grid = NewGrid {
            architectures: vec![Architecture::Lstm],
            sets: vec![LabelSet::L5],
            protocol,
        };
        let started = Instant::now();
        let job = gazelab::app::training::queue_grid(&self.store, self.study, None, grid)
            .await
            .unwrap();
        let done = loop {
            let now = jobs::get(&self.store.db, job.id).await.unwrap();
            if !now.status.is_live() {
                break now;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        };
        let seconds = started.elapsed().as_secs_f64();
        assert_eq!(done.status, JobStatus::Succeeded, "{:?}", done.error);
        for w in &mut workers {
            w.start_kill().unwrap();
            w.wait().await.unwrap();
        }
        seconds
    }

    fn worker(&self, cores: usize) -> tokio::process::Child {
        let mut command = tokio::process::Command::new(env!("CARGO_BIN_EXE_gazelab"));
        command
            .args(["worker", "--cores", &cores.to_string(), "--data-dir"])
            .arg(Path::new(&self.data));
        if let Some(url) = &self.url {
            command.args(["--database-url", url]);
        }
        if let Some(bucket) = &self.bucket {
            command.args(["--object-store", bucket]);
        }
        command
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .kill_on_drop(true)
            .spawn()
            .unwrap()
    }
}
