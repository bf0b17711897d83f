//! Training speed and accuracy of the two models against PyTorch and TensorFlow/Keras, in
//! the same run and on the same `.npy` export of a paper-sized dataset (the synthetic study's
//! children on the animation: about 33,000 windows of 30 × 28).
//!
//! - Throughput: windows per second of one training epoch of one fold (the batches alone),
//!   batch 20 and batch 256, one thread and two, and the processes' peak memory; gazelab's
//!   time by phase of a step (batch, forward, backward, optimiser, report). Each figure is
//!   the median of three rounds that run the three libraries one after another, and every
//!   round's figures are printed below the table.
//! - Accuracy: 6-fold participant-grouped cross-validation under the same protocol (every
//!   10th window, at most 10 epochs, early stopping on held-out participants), top-1 of all
//!   three, and gazelab's again on two threads (its batches cut in two).
//!
//! PyTorch runs `benches/torch_train.py` with the Python named by `GAZELAB_TORCH_PYTHON`
//! (default `/var/tmp/gazelab-torch/bin/python`, made by `scripts/bench-env.sh torch`), Keras
//! `benches/keras_train.py` with `GAZELAB_KERAS_PYTHON` (default
//! `/var/tmp/gazelab-keras/bin/python`, made by `scripts/bench-env.sh keras`); without them
//! their columns are empty. `cargo bench --bench train` (add `-- quick` for a tenth of the
//! windows in gazelab's throughput, `-- throughput` to leave out the accuracy comparison,
//! `-- one` or `-- two` for one or two threads only, `-- lstm` or `-- transformer` for one
//! model, `-- once` for one round instead of three).

use std::path::{Path, PathBuf};
use std::process::Command;

use gazelab::gaze::labels::LabelSet;
use gazelab::learn::model::Architecture;
use gazelab::learn::train::{StepTimes, TrainConfig, cross_validate};
use gazelab::learn::{Samples, export};
use gazelab::synth;
use serde_json::Value;

fn peak_memory_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// A library the benchmark compares with: its script and the Python that has it.
struct Alternative {
    name: &'static str,
    script: &'static str,
    python: Option<PathBuf>,
    /// Its largest process's peak memory so far.
    memory_mb: f64,
}

impl Alternative {
    fn new(name: &'static str, script: &'static str, variable: &str, default: &str) -> Self {
        let python = std::env::var_os(variable).map_or_else(|| default.into(), PathBuf::from);
        Alternative {
            name,
            script,
            python: python.exists().then_some(python),
            memory_mb: 0.0,
        }
    }

    fn describe(&self) -> String {
        self.python
            .as_ref()
            .map_or_else(|| "not installed".to_owned(), |p| p.display().to_string())
    }

    /// Runs the script with `args` (words without spaces) and reads the JSON object it
    /// prints last.
    fn run(&mut self, args: &str) -> Option<Value> {
        let python = self.python.as_ref()?;
        let args: Vec<&str> = args.split_whitespace().collect();
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join(self.script);
        let out = Command::new(python)
            .arg(script)
            .args(&args)
            .output()
            .expect("python starts");
        if !out.status.success() {
            eprintln!(
                "{} {args:?} failed: {}",
                self.script,
                String::from_utf8_lossy(&out.stderr)
            );
            return None;
        }
        let stdout = String::from_utf8_lossy(&out.stdout);
        let report: Value = serde_json::from_str(stdout.lines().last()?).ok()?;
        if let Some(mb) = report["peak_memory_mb"].as_f64() {
            self.memory_mb = self.memory_mb.max(mb);
        }
        Some(report)
    }
}

fn rate(report: &Option<Value>) -> Option<f64> {
    report.as_ref()?["windows_per_second"].as_f64()
}

fn cell(value: Option<f64>, show: impl Fn(f64) -> String) -> String {
    value.map_or_else(|| "–".into(), show)
}

/// One round of a throughput measurement: gazelab's windows/s and step phases, then
/// PyTorch's and Keras's windows/s (none where it is not installed or failed).
struct Round {
    ours: f64,
    steps: StepTimes,
    theirs: [Option<f64>; 2],
}

/// The median of the values that are there (the lower middle of an even count); none when
/// none is.
fn median(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let mut values: Vec<f64> = values.flatten().collect();
    values.sort_by(f64::total_cmp);
    values.get(values.len().saturating_sub(1) / 2).copied()
}

/// Rust's training throughput: one epoch of the first fold, the batches' time alone, and
/// where that time went.
fn rust_throughput(
    samples: &Samples,
    architecture: Architecture,
    batch: usize,
    step: usize,
) -> (f64, StepTimes) {
    let config = TrainConfig {
        max_epochs: 1,
        batch,
        window_step: step,
        ..TrainConfig::paper(architecture)
    };
    let mut measured = (0.0, StepTimes::default());
    let _ = cross_validate(
        samples,
        LabelSet::L5.count(),
        &config,
        &Default::default(),
        &mut |p| {
            measured = (p.windows_per_second, p.steps);
            // One fold is enough to measure.
            false
        },
    );
    measured
}

fn main() {
    // candle's own ops on one thread (it sizes its parallel loops from this); the fused ops
    // split their batch over `learn::cpu::set_cores` threads.
    // SAFETY: no other thread exists yet.
    unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
    // As the binary does: steps reuse the memory they free.
    gazelab::learn::cpu::keep_freed_memory();
    let quick = std::env::args().any(|a| a == "quick");
    let study = synth::generate(&synth::fixture_settings());
    let video = &study.videos[0];
    let frames = video.poses.len() as u32;
    let features = gazelab::scene::features(&video.scene, frames);
    let mut samples = Samples::default();
    for p in study.participants.iter().filter(|p| p.child) {
        let labels = synth::output::truth_l5(&p.truth[0]);
        samples.push_recording(
            &features,
            &labels,
            1,
            (&p.code, gazelab::study::Group::Child),
            gazelab::ids::VideoId(1),
        );
    }
    let dir = tempfile::tempdir().expect("a temporary folder");
    for (name, bytes) in [
        ("X.npy", export::x_npy(&samples)),
        ("y.npy", export::y_npy(&samples)),
        ("groups.npy", export::groups_npy(&samples)),
        ("start.npy", export::start_npy(&samples)),
    ] {
        std::fs::write(dir.path().join(name), bytes).expect("export written");
    }
    let path = dir.path().to_str().expect("a UTF-8 path");
    let mut torch = Alternative::new(
        "PyTorch",
        "benches/torch_train.py",
        "GAZELAB_TORCH_PYTHON",
        "/var/tmp/gazelab-torch/bin/python",
    );
    let mut keras = Alternative::new(
        "Keras",
        "benches/keras_train.py",
        "GAZELAB_KERAS_PYTHON",
        "/var/tmp/gazelab-keras/bin/python",
    );
    println!(
        "{} windows (children, animation, L5 truth); PyTorch: {}; Keras: {}",
        samples.len(),
        torch.describe(),
        keras.describe()
    );

    let step = if quick { 10 } else { 1 };
    let threads: &[usize] = if std::env::args().any(|a| a == "one") {
        &[1]
    } else if std::env::args().any(|a| a == "two") {
        &[2]
    } else {
        &[1, 2]
    };
    println!(
        "\n| model | batch | threads | gazelab windows/s | PyTorch windows/s | Keras windows/s | gazelab / PyTorch | gazelab / Keras |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    let mut breakdown = Vec::new();
    let models: Vec<Architecture> = [Architecture::Lstm, Architecture::Transformer]
        .into_iter()
        .filter(|a| {
            let only = ["lstm", "transformer"];
            !std::env::args().any(|w| only.contains(&w.as_str()))
                || std::env::args().any(|w| w == a.slug())
        })
        .collect();
    // Each figure is the median of `rounds` rounds, each of which runs gazelab, PyTorch and
    // Keras one after another, so a disturbance of the machine that hits one library's run
    // moves one round's figure, not the comparison; the ratios are the medians of the rounds'
    // ratios (each round's libraries ran within a minute of each other).
    let rounds = if std::env::args().any(|a| a == "once") {
        1
    } else {
        3
    };
    let mut spread = Vec::new();
    for &cores in threads {
        gazelab::learn::cpu::set_cores(cores);
        for &architecture in &models {
            for batch in [20, 256] {
                let args = format!(
                    "throughput {path} --labels 5 --model {} --batch {batch} --threads {cores}",
                    architecture.slug()
                );
                let measured: Vec<Round> = (0..rounds)
                    .map(|_| {
                        let (ours, steps) = rust_throughput(&samples, architecture, batch, step);
                        Round {
                            ours,
                            steps,
                            theirs: [rate(&torch.run(&args)), rate(&keras.run(&args))],
                        }
                    })
                    .collect();
                let ours = median(measured.iter().map(|r| Some(r.ours))).unwrap_or(f64::NAN);
                let typical = measured
                    .iter()
                    .min_by(|a, b| (a.ours - ours).abs().total_cmp(&(b.ours - ours).abs()))
                    .expect("at least one round");
                breakdown.push((architecture, batch, cores, typical.ours, typical.steps));
                let theirs = |k: usize| median(measured.iter().map(|r| r.theirs[k]));
                let ratio = |k: usize| median(measured.iter().map(|r| Some(r.ours / r.theirs[k]?)));
                println!(
                    "| {} | {batch} | {cores} | {ours:.0} | {} | {} | {} | {} |",
                    architecture.title(),
                    cell(theirs(0), |r| format!("{r:.0}")),
                    cell(theirs(1), |r| format!("{r:.0}")),
                    cell(ratio(0), |r| format!("{r:.2}×")),
                    cell(ratio(1), |r| format!("{r:.2}×")),
                );
                spread.push((architecture, batch, cores, measured));
            }
        }
    }
    if rounds > 1 {
        println!(
            "\nevery round (windows/s: gazelab, PyTorch, Keras; the table shows their medians):\n"
        );
        for (architecture, batch, cores, measured) in spread {
            let each: Vec<String> = measured
                .iter()
                .map(|r| {
                    let theirs = r.theirs.map(|t| cell(t, |v| format!("{v:.0}")));
                    format!("{:.0} / {} / {}", r.ours, theirs[0], theirs[1])
                })
                .collect();
            println!(
                "- {} batch {batch}, {cores} thread{}: {}",
                architecture.title(),
                if cores == 1 { "" } else { "s" },
                each.join("; ")
            );
        }
    }
    println!(
        "\npeak memory: gazelab {:.0} MB (the whole benchmark process, study included); {} {:.0} MB, {} {:.0} MB (largest run each)",
        peak_memory_mb(),
        torch.name,
        torch.memory_mb,
        keras.name,
        keras.memory_mb
    );
    // Where gazelab's step time goes, so the next gap is visible: µs per window by phase.
    println!(
        "\n| model | batch | threads | µs per window | batch | forward | backward | optimiser | report |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (architecture, batch, cores, rate, steps) in breakdown {
        let total = steps.total().max(1e-12);
        let share = |phase: f64| format!("{:.1}", phase / total * 1e6 / rate);
        println!(
            "| {} | {batch} | {cores} | {:.0} | {} | {} | {} | {} | {} |",
            architecture.title(),
            1e6 / rate,
            share(steps.batch),
            share(steps.forward),
            share(steps.backward),
            share(steps.optimiser),
            share(steps.report),
        );
    }

    if std::env::args().any(|a| a == "throughput") {
        return;
    }
    // Accuracy under one protocol: the quick preset's, six folds by participant, one
    // thread each; gazelab's also on two threads, whose batches are cut in two.
    println!(
        "\n| model | gazelab top-1 | gazelab top-1, 2 threads | PyTorch top-1 | Keras top-1 | gazelab − PyTorch | gazelab − Keras | gazelab s | PyTorch s | Keras s |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for &architecture in &models {
        let config = TrainConfig::preset("quick", architecture).expect("a preset");
        let validate = |cores: usize| {
            gazelab::learn::cpu::set_cores(cores);
            let started = std::time::Instant::now();
            let trained = cross_validate(
                &samples,
                LabelSet::L5.count(),
                &config,
                &Default::default(),
                &mut |_| true,
            )
            .expect("training runs");
            (trained.result, started.elapsed().as_secs_f64())
        };
        let (two, _) = validate(2);
        let (ours, seconds) = validate(1);
        let top1 = ours.top_mean[0];
        let args = format!(
            "cv {path} --labels 5 --model {} --epochs {} --step {}",
            architecture.slug(),
            config.max_epochs,
            config.window_step
        );
        let theirs = [torch.run(&args), keras.run(&args)];
        let top = |t: &Option<Value>| t.as_ref().and_then(|t| t["top_mean"][0].as_f64());
        let time = |t: &Option<Value>| t.as_ref().and_then(|t| t["seconds"].as_f64());
        println!(
            "| {} | {:.1} % ± {:.1} | {:.1} % ± {:.1} | {} | {} | {} | {} | {seconds:.0} | {} | {} |",
            architecture.title(),
            top1 * 100.0,
            ours.top_sd[0] * 100.0,
            two.top_mean[0] * 100.0,
            two.top_sd[0] * 100.0,
            cell(top(&theirs[0]), |k| format!("{:.1} %", k * 100.0)),
            cell(top(&theirs[1]), |k| format!("{:.1} %", k * 100.0)),
            cell(top(&theirs[0]), |k| format!("{:+.1}", (top1 - k) * 100.0)),
            cell(top(&theirs[1]), |k| format!("{:+.1}", (top1 - k) * 100.0)),
            cell(time(&theirs[0]), |s| format!("{s:.0}")),
            cell(time(&theirs[1]), |s| format!("{s:.0}")),
        );
    }
}
