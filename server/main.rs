//! The `gazelab` command line. It only parses arguments; the work is in the library.

use std::io::{BufRead, IsTerminal};
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use gazelab::account::{Password, Role};
use gazelab::config::Config;
use gazelab::startup::Application;
use gazelab::store::Store;

#[derive(Parser)]
#[command(
    name = "gazelab",
    version,
    about = "Eye-tracking studies of social gaze"
)]
struct Cli {
    /// The database: `postgres://user:password@host/db` for a department's PostgreSQL,
    /// shared by several servers and workers; without it, SQLite in the data folder.
    #[arg(long, global = true, env = "GAZELAB_DATABASE_URL")]
    database_url: Option<String>,
    /// Where uploaded files and trained weights are kept: `s3://bucket/prefix` for an
    /// S3-compatible store shared by several servers and workers (endpoint and keys from
    /// `AWS_ENDPOINT`, `AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`, `AWS_REGION`); without
    /// it, `blobs/` in the data folder.
    #[arg(long, global = true, env = "GAZELAB_OBJECT_STORE")]
    object_store: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Serve the web app and API.
    Serve {
        /// Folder for the database and uploaded files.
        #[arg(long, env = "GAZELAB_DATA_DIR", default_value = "data")]
        data_dir: PathBuf,
        #[command(flatten)]
        config: Config,
    },
    /// Create (or reuse) a demo data folder with a demo study and an admin, and serve it.
    Demo {
        /// Folder for the demo's database and files.
        #[arg(long, env = "GAZELAB_DATA_DIR", default_value = "demo-data")]
        data_dir: PathBuf,
        #[command(flatten)]
        config: Config,
    },
    /// Summarise an EyeLink ASC file (or .asc.gz, or Data Viewer sample report).
    Inspect {
        file: PathBuf,
        /// Print the summary as JSON (a stable interface for scripts).
        #[arg(long)]
        json: bool,
    },
    /// Import EyeLink files (or folders of them) into a study, each for the participant its
    /// file name gives (`C07.asc` → participant C07).
    Import {
        #[arg(long, env = "GAZELAB_DATA_DIR", default_value = "data")]
        data_dir: PathBuf,
        /// The study's id.
        #[arg(long)]
        study: i64,
        /// The video ids, in the order the files' blocks recorded them (comma-separated).
        #[arg(long, value_delimiter = ',', required = true)]
        video: Vec<i64>,
        /// Which eye: best, left, right or average.
        #[arg(long, default_value = "best")]
        eye: String,
        /// A message that marks the video onset (repeatable; default: VIDEO_START, !V VFRAME 1, SYNCTIME, …).
        #[arg(long)]
        onset: Vec<String>,
        /// Without an onset message, take the block start plus this many ms.
        #[arg(long)]
        onset_offset_ms: Option<f64>,
        #[arg(required = true)]
        paths: Vec<PathBuf>,
    },
    /// Generate the synthetic study: two videos, their scenes, simulated children and
    /// adults and their EyeLink files, and the truth (deterministic for a seed).
    Synth {
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = gazelab::synth::DEFAULT_SEED)]
        seed: u64,
        /// Children and adults, as `12+12`.
        #[arg(long, default_value = "12+12")]
        participants: String,
        #[arg(long, default_value_t = 120.0)]
        seconds: f64,
        /// The videos' and scenes' size, as `1920x1080`.
        #[arg(long, default_value = "1920x1080")]
        size: String,
        /// Skip the videos (they need ffmpeg).
        #[arg(long)]
        no_video: bool,
    },
    /// Cross-validate a model on a study's dataset (6 folds by participant) and print the
    /// results as JSON; progress goes to stderr.
    Train {
        #[arg(long, env = "GAZELAB_DATA_DIR", default_value = "data")]
        data_dir: PathBuf,
        #[arg(long)]
        study: i64,
        /// The dataset's id (see the study's Datasets page).
        #[arg(long)]
        dataset: i64,
        /// lstm or transformer.
        #[arg(long, default_value = "lstm")]
        model: String,
        /// quick (every 10th window, at most 10 epochs) or paper (every window, up to 100).
        #[arg(long, default_value = "quick")]
        preset: String,
        #[arg(long, default_value_t = 6)]
        folds: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Monitor the test fold for early stopping, as the paper did (optimistic).
        #[arg(long)]
        paper_validation: bool,
    },
    /// Run background jobs (training) from the data folder's queue, beside or instead of
    /// the server's own workers.
    Worker {
        #[arg(long, env = "GAZELAB_DATA_DIR", default_value = "data")]
        data_dir: PathBuf,
        /// The cores this worker's training may use (0: every core). Give each of several
        /// workers on one machine its share, so they do not fight over the same cores.
        #[arg(long, env = "GAZELAB_WORKER_CORES", default_value_t = 0)]
        cores: usize,
    },
    /// Write a backup of the data folder (while the server runs): the database and every
    /// file it refers to, with their SHA-256 sums, into one archive.
    Backup {
        /// The archive to write (a zip).
        #[arg(long)]
        to: PathBuf,
        #[arg(long, env = "GAZELAB_DATA_DIR", default_value = "data")]
        data_dir: PathBuf,
    },
    /// Restore a backup into a new data folder, checking every file's SHA-256 first.
    Restore {
        /// The archive `gazelab backup` wrote.
        from: PathBuf,
        /// The folder to restore into; it must not exist or be empty.
        #[arg(long)]
        data_dir: PathBuf,
    },
    /// Move a data folder's SQLite database into PostgreSQL (stop its servers and workers
    /// first): every row, checked by row counts, in one transaction; the uploaded files stay
    /// in the folder, each checked against its SHA-256. Then run everything with
    /// `--database-url` set to the same URL.
    MigrateData {
        #[arg(long, env = "GAZELAB_DATA_DIR", default_value = "data")]
        data_dir: PathBuf,
        /// The PostgreSQL database to move into (`postgres://…`; empty, its schema is made).
        #[arg(long)]
        to: String,
        /// Also copy the stored files into this bucket (`s3://bucket/prefix`), each checked
        /// against its SHA-256 there; without it they stay in the data folder.
        #[arg(long)]
        to_bucket: Option<String>,
    },
    /// Manage accounts from the shell.
    User {
        #[command(subcommand)]
        command: UserCommand,
    },
}

#[derive(Subcommand)]
enum UserCommand {
    /// Create an account. The password is read from standard input when it is piped in,
    /// otherwise generated and printed.
    Add {
        #[arg(long)]
        email: String,
        /// admin, experimenter or annotator
        #[arg(long)]
        role: String,
        #[arg(long, env = "GAZELAB_DATA_DIR", default_value = "data")]
        data_dir: PathBuf,
    },
    /// Stop an account from signing in: its sessions end, its tokens stop working.
    Disable(Account),
    /// Let a disabled account sign in again.
    Enable(Account),
    /// Change an account's role.
    Role {
        #[command(flatten)]
        account: Account,
        /// admin, experimenter or annotator
        #[arg(long)]
        role: String,
    },
    /// Give an account a new generated password (printed) and end its sessions.
    ResetPassword(Account),
    /// End every session and delete every API token of an account.
    Revoke(Account),
}

/// The account a `user` command changes.
#[derive(clap::Args)]
struct Account {
    #[arg(long)]
    email: String,
    #[arg(long, env = "GAZELAB_DATA_DIR", default_value = "data")]
    data_dir: PathBuf,
}

impl Account {
    /// The store and the account's id; its e-mail address as stored.
    async fn open(&mut self) -> Result<(Store, gazelab::ids::UserId), String> {
        let store = open_store(&self.data_dir).await?;
        let email = gazelab::account::normalise_email(&self.email).map_err(|e| e.to_string())?;
        let user = gazelab::store::users::find_by_email(&store.db, &email)
            .await
            .map_err(|e| e.to_string())?
            .ok_or_else(|| format!("no account {email}"))?;
        self.email = user.email;
        Ok((store, user.id))
    }
}

fn main() -> ExitCode {
    // Before any other thread: training steps reuse the memory they free.
    gazelab::learn::cpu::keep_freed_memory();
    // One core per training job unless asked otherwise: candle sizes its parallel loops from
    // RAYON_NUM_THREADS, and on a small machine its spinning pool slows the web and the
    // other workers more than it speeds the one job (benches/README.md).
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        // SAFETY: no other thread exists yet; the runtime starts below.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
    }
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .expect("the async runtime starts")
        .block_on(start())
}

async fn start() -> ExitCode {
    gazelab::init_tracing();
    let cli = Cli::parse();
    DATABASE_URL
        .set(cli.database_url)
        .expect("the database is chosen once");
    OBJECT_STORE
        .set(cli.object_store)
        .expect("the object store is chosen once");
    match run(cli.command).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

/// The `--database-url` of this run, for every command that opens the store.
static DATABASE_URL: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();

/// The `--object-store` of this run.
static OBJECT_STORE: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();

/// Opens the data folder with the database and object store this run names.
async fn open_store(data_dir: &std::path::Path) -> Result<Store, String> {
    let url = DATABASE_URL.get().and_then(Option::as_deref);
    let objects = OBJECT_STORE.get().and_then(Option::as_deref);
    Store::open_at(data_dir, url, objects)
        .await
        .map_err(|e| e.to_string())
}

async fn run(command: Command) -> Result<(), String> {
    match command {
        Command::Serve { data_dir, config } => serve(config.in_dir(data_dir), None).await,
        Command::Demo { data_dir, config } => {
            let config = config.in_dir(data_dir);
            let store = open_store(&config.data_dir).await?;
            let study = gazelab::demo::seed(&store)
                .await
                .map_err(|e| e.to_string())?;
            gazelab::demo::queue_first_model(&store, study)
                .await
                .map_err(|e| e.to_string())?;
            let login = format!(
                "log in as {} with password {} (an annotator: {}, same password)",
                gazelab::demo::DEMO_EMAIL,
                gazelab::demo::DEMO_PASSWORD,
                gazelab::demo::DEMO_ANNOTATOR
            );
            serve(config, Some(login)).await
        }
        Command::Import {
            data_dir,
            study,
            video,
            eye,
            onset,
            onset_offset_ms,
            paths,
        } => import(data_dir, study, video, eye, onset, onset_offset_ms, paths).await,
        Command::Synth {
            out,
            seed,
            participants,
            seconds,
            size,
            no_video,
        } => synth(out, seed, &participants, seconds, &size, no_video),
        Command::Train {
            data_dir,
            study,
            dataset,
            model,
            preset,
            folds,
            seed,
            paper_validation,
        } => {
            train(
                data_dir,
                study,
                dataset,
                &model,
                &preset,
                folds,
                seed,
                paper_validation,
            )
            .await
        }
        Command::Worker { data_dir, cores } => {
            gazelab::learn::cpu::set_cores(cores);
            let store = open_store(&data_dir).await?;
            let stop = tokio_util::sync::CancellationToken::new();
            let name = gazelab::jobs::worker_name("worker", 0);
            eprintln!("{name} is taking jobs from {}", data_dir.display());
            // Ctrl-C stops an idle worker at once and a busy one after its job; a second
            // Ctrl-C stops it now (the job's lease runs out for another worker).
            let on_signal = stop.clone();
            tokio::spawn(async move {
                let _ = tokio::signal::ctrl_c().await;
                eprintln!("stopping after the job in hand; Ctrl-C again to stop now");
                on_signal.cancel();
                let _ = tokio::signal::ctrl_c().await;
                std::process::exit(130);
            });
            gazelab::jobs::work(store, name, stop).await;
            Ok(())
        }
        Command::Inspect { file, json } => {
            let bytes = std::fs::read(&file).map_err(|e| format!("{}: {e}", file.display()))?;
            let recording =
                gazelab::eyelink::parse(&bytes).map_err(|e| format!("{}: {e}", file.display()))?;
            let summary = recording.summary();
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())?
                );
            } else {
                print!("{}", summary.to_text());
            }
            Ok(())
        }
        Command::User {
            command:
                UserCommand::Add {
                    email,
                    role,
                    data_dir,
                },
        } => {
            let role: Role = role
                .parse()
                .map_err(|e: gazelab::study::Invalid| e.to_string())?;
            let stdin = std::io::stdin();
            let password = if stdin.is_terminal() {
                None
            } else {
                let mut line = String::new();
                stdin
                    .lock()
                    .read_line(&mut line)
                    .map_err(|e| e.to_string())?;
                let line = line.trim_end_matches(['\r', '\n']);
                (!line.is_empty()).then(|| Password::new(line))
            };
            let store = open_store(&data_dir).await?;
            let (user, generated) = gazelab::admin::add_user(&store, &email, role, password)
                .await
                .map_err(|e| e.to_string())?;
            println!(
                "created {} account {} (id {})",
                user.role, user.email, user.id
            );
            if let Some(password) = generated {
                println!("password: {}", password.expose());
            }
            Ok(())
        }
        Command::Backup { to, data_dir } => {
            let store = open_store(&data_dir).await?;
            let done = gazelab::backup::backup(&store, &data_dir, &to)
                .await
                .map_err(|e| e.to_string())?;
            println!(
                "backed up {} files ({} bytes) to {}",
                done.files,
                done.bytes,
                to.display()
            );
            Ok(())
        }
        Command::MigrateData {
            data_dir,
            to,
            to_bucket,
        } => {
            let moved =
                gazelab::store::transfer::move_to_postgres(&data_dir, &to, to_bucket.as_deref())
                    .await
                    .map_err(|e| e.to_string())?;
            for (table, rows) in &moved.counts {
                println!("{table}: {rows} rows");
            }
            println!(
                "moved {} tables ({} rows) into PostgreSQL, every count checked; {} stored files checked {}",
                moved.counts.len(),
                moved.counts.iter().map(|(_, n)| n).sum::<i64>(),
                moved.files,
                match &to_bucket {
                    Some(bucket) => format!("and copied to {bucket}"),
                    None => format!("in {}", data_dir.display()),
                }
            );
            Ok(())
        }
        Command::Restore { from, data_dir } => {
            let done = gazelab::backup::restore(&from, &data_dir).map_err(|e| e.to_string())?;
            // The restored database (SQLite, whatever --database-url says) opens, migrates
            // forward if it is older, and is whole.
            let store = Store::open(&data_dir).await.map_err(|e| e.to_string())?;
            let restored = store
                .db
                .sqlite()
                .expect("a restore makes a SQLite data folder");
            let check: String = sqlx::query_scalar("PRAGMA integrity_check")
                .fetch_one(restored)
                .await
                .map_err(|e| e.to_string())?;
            if check != "ok" {
                return Err(format!("the restored database is damaged: {check}"));
            }
            println!(
                "restored {} files ({} bytes) into {}, every SHA-256 checked",
                done.files,
                done.bytes,
                data_dir.display()
            );
            Ok(())
        }
        Command::User { command } => account_command(command).await,
    }
}

/// The `user` commands that change an existing account. A server running on the same data
/// folder notices within half a minute: its open streams check their credentials.
async fn account_command(command: UserCommand) -> Result<(), String> {
    use gazelab::admin;
    let said = |e: admin::AdminError| e.to_string();
    match command {
        UserCommand::Add { .. } => unreachable!("handled with the other commands"),
        UserCommand::Disable(mut account) => {
            let (store, id) = account.open().await?;
            admin::disable(&store, id).await.map_err(said)?;
            println!(
                "disabled {}: its sessions ended, its tokens stopped",
                account.email
            );
        }
        UserCommand::Enable(mut account) => {
            let (store, id) = account.open().await?;
            admin::enable(&store, id).await.map_err(said)?;
            println!("enabled {}", account.email);
        }
        UserCommand::Role { mut account, role } => {
            let role: Role = role
                .parse()
                .map_err(|e: gazelab::study::Invalid| e.to_string())?;
            let (store, id) = account.open().await?;
            admin::set_role(&store, id, role).await.map_err(said)?;
            println!("{} is now {role}", account.email);
        }
        UserCommand::ResetPassword(mut account) => {
            let (store, id) = account.open().await?;
            let password = admin::reset_password(&store, id).await.map_err(said)?;
            println!("new password of {}, its sessions ended", account.email);
            println!("password: {}", password.expose());
        }
        UserCommand::Revoke(mut account) => {
            let (store, id) = account.open().await?;
            let r = admin::revoke(&store, id).await.map_err(said)?;
            println!(
                "{}: {} session(s) ended, {} token(s) deleted",
                account.email, r.sessions, r.tokens
            );
        }
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
async fn train(
    data_dir: PathBuf,
    study: i64,
    dataset: i64,
    model: &str,
    preset: &str,
    folds: usize,
    seed: u64,
    paper_validation: bool,
) -> Result<(), String> {
    use gazelab::ids::{DatasetId, StudyId};
    use gazelab::jobs;
    use gazelab::learn::model::Architecture;
    use gazelab::learn::train::{TrainConfig, Validation};
    let architecture = Architecture::parse(model).map_err(|e| format!("--model {e}"))?;
    let mut config =
        TrainConfig::preset(preset, architecture).map_err(|e| format!("--preset {e}"))?;
    config.folds = folds;
    config.seed = seed;
    if paper_validation {
        config = config.validated_on(Validation::Paper);
    }
    let store = open_store(&data_dir).await?;
    let d = gazelab::store::datasets::get(&store.db, StudyId(study), DatasetId(dataset))
        .await
        .map_err(|_| format!("no dataset {dataset} in study {study}"))?;
    // Through the job queue, so the run is on the study's jobs page and its model in the
    // registry, exactly as one started from the web.
    let run = jobs::Run {
        dataset_id: d.id,
        config,
    };
    let job = gazelab::app::training::queue(&store, d.study_id, None, vec![run])
        .await
        .map_err(|e| e.to_string())?;
    let queued: jobs::TrainParams =
        serde_json::from_value(job.params.0.clone()).map_err(|e| e.to_string())?;
    if let Some(e) = queued.estimate {
        eprintln!(
            "{}: {} windows, at most about {:.0} s; {:?}",
            d.name, e.windows, e.seconds, queued.config
        );
    }
    eprintln!("job {} queued; training here", job.id);
    // Progress lines while this process trains it.
    let printer = {
        let (db, id) = (store.db.clone(), job.id);
        tokio::spawn(async move {
            let mut last = None;
            loop {
                tokio::time::sleep(std::time::Duration::from_secs(2)).await;
                if let Ok(now) = gazelab::store::jobs::get(&db, id).await
                    && let Some(p) = now.progress
                    && last.as_ref() != Some(&p.0)
                {
                    eprintln!("{}", p.0);
                    last = Some(p.0);
                }
            }
        })
    };
    let worker = format!("train-{}", std::process::id());
    // Older queued jobs are trained first, as a worker would.
    let job = loop {
        jobs::run_next(&store, &worker)
            .await
            .map_err(|e| e.to_string())?;
        let now = gazelab::store::jobs::get(&store.db, job.id)
            .await
            .map_err(|e| e.to_string())?;
        if !now.status.is_live() {
            break now;
        }
        // Held by another worker: wait for it (or for its lease to run out).
        tokio::time::sleep(std::time::Duration::from_secs(1)).await;
    };
    printer.abort();
    match (job.status, &job.result) {
        (gazelab::store::jobs::JobStatus::Succeeded, Some(result)) => {
            println!(
                "{}",
                serde_json::to_string_pretty(&result.0).map_err(|e| e.to_string())?
            );
            Ok(())
        }
        (status, _) => Err(format!(
            "job {} {status}: {}",
            job.id,
            job.error.unwrap_or_default()
        )),
    }
}

/// `a+b` or `WxH` as two numbers.
fn pair(text: &str, sep: char, what: &str) -> Result<(u32, u32), String> {
    let bad = || format!("{what} must look like 12{sep}12, not '{text}'");
    let (a, b) = text.split_once(sep).ok_or_else(bad)?;
    Ok((
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    ))
}

fn synth(
    out: PathBuf,
    seed: u64,
    participants: &str,
    seconds: f64,
    size: &str,
    no_video: bool,
) -> Result<(), String> {
    use gazelab::synth::{self, output};
    let (children, adults) = pair(participants, '+', "--participants")?;
    let (width, height) = pair(size, 'x', "--size")?;
    if !(seconds > 0.0 && seconds <= 3600.0) {
        return Err("--seconds must be more than 0 and at most 3600".into());
    }
    if width < 64 || height < 36 || width % 2 == 1 || height % 2 == 1 {
        return Err("--size must be even and at least 64x36".into());
    }
    let settings = synth::Settings {
        seed,
        children: children as usize,
        adults: adults as usize,
        seconds,
        width,
        height,
        ..synth::Settings::default()
    };
    eprintln!("generating {children} children and {adults} adults, seed {seed}");
    let study = synth::generate(&settings);
    output::write(&study, &out, |path| eprintln!("wrote {}", path.display()))
        .map_err(|e| e.to_string())?;
    if !no_video {
        for (i, v) in study.videos.iter().enumerate() {
            let path = out.join(format!("videos/{}.mp4", v.style.name()));
            let mut shown = 0;
            output::encode(&study, i, &path, |k, n| {
                let tenth = k * 10 / n;
                if tenth > shown {
                    shown = tenth;
                    eprintln!("{}: {}0 %", v.style.name(), tenth);
                }
            })
            .map_err(|e| e.to_string())?;
            eprintln!("wrote {}", path.display());
        }
    }
    Ok(())
}

async fn import(
    data_dir: PathBuf,
    study: i64,
    video_ids: Vec<i64>,
    eye: String,
    onset: Vec<String>,
    onset_offset_ms: Option<f64>,
    paths: Vec<PathBuf>,
) -> Result<(), String> {
    use gazelab::ids::{StudyId, VideoId};
    let store = open_store(&data_dir).await?;
    let study = gazelab::store::studies::get(&store.db, StudyId(study))
        .await
        .map_err(|_| format!("no study {study}"))?;
    let ids: Vec<VideoId> = video_ids.into_iter().map(VideoId).collect();
    let videos = gazelab::app::import::study_videos(&store, study.id, &ids)
        .await
        .map_err(|e| {
            format!(
                "{e}: --video {ids:?} must all be videos of study {}",
                study.id
            )
        })?;
    let eye = gazelab::gaze::EyeChoice::parse(&eye)
        .map_err(|_| "--eye must be best, left, right or average".to_owned())?;
    let mut settings = gazelab::app::import::ImportSettings {
        eye,
        ..Default::default()
    };
    if !onset.is_empty() {
        settings.onset.patterns = onset;
    }
    settings.onset.fallback_offset_ms = onset_offset_ms;
    let outcomes = gazelab::app::import::import_paths(
        &store,
        study.id,
        &videos,
        &settings,
        &paths,
        |i, n, o| match &o.result {
            Ok((p, imported)) => println!(
                "[{i}/{n}] {} → {}: recording {}",
                o.path.display(),
                p.code,
                imported
                    .recordings
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            Err(e) => println!("[{i}/{n}] {} failed: {e}", o.path.display()),
        },
    )
    .await
    .map_err(|e| e.to_string())?;
    let failed = outcomes.iter().filter(|o| o.result.is_err()).count();
    println!("{} imported, {failed} failed", outcomes.len() - failed);
    if failed > 0 {
        Err(format!("{failed} file(s) could not be imported"))
    } else {
        Ok(())
    }
}

async fn serve(mut config: Config, login: Option<String>) -> Result<(), String> {
    config.database_url = DATABASE_URL.get().cloned().flatten();
    config.object_store = OBJECT_STORE.get().cloned().flatten();
    let data_dir = config.data_dir.clone();
    let app = Application::build(config)
        .await
        .map_err(|e| e.to_string())?;
    println!(
        "gazelab is serving {} at http://{}/",
        data_dir.display(),
        app.addr()
    );
    if let Some(login) = login {
        println!("{login}");
    }
    app.run().await.map_err(|e| e.to_string())
}
