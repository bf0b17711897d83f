//! Training speed and accuracy of the two models against TensorFlow/Keras, in the same run
//! and on the same `.npy` export of a paper-sized dataset (the synthetic study's children on
//! the animation: about 33,000 windows of 30 × 28).
//!
//! - Throughput: windows per second of one training epoch of one fold (the batches alone),
//!   batch 20 and batch 256, and the process's peak memory.
//! - Accuracy: 6-fold participant-grouped cross-validation under the same protocol (every
//!   10th window, at most 10 epochs, early stopping on held-out participants), top-1 of both.
//!
//! One thread on both sides. Keras runs `benches/keras_train.py` with the Python named by
//! `GAZELAB_KERAS_PYTHON` (default `/var/tmp/gazelab-keras/bin/python`, made by
//! `scripts/bench-keras-env.sh`); without it the Rust figures alone are printed.
//! `cargo bench --bench train` (add `-- quick` for a tenth of the windows in the throughput,
//! `-- throughput` to leave out the accuracy comparison, `-- threads` for one thread against
//! two on gazelab's side alone).

use std::path::{Path, PathBuf};
use std::process::Command;

use gazelab::gaze::labels::LabelSet;
use gazelab::learn::model::Architecture;
use gazelab::learn::train::{TrainConfig, cross_validate};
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

/// The Python with TensorFlow, if there is one.
fn keras_python() -> Option<PathBuf> {
    let python = std::env::var_os("GAZELAB_KERAS_PYTHON")
        .map_or_else(|| "/var/tmp/gazelab-keras/bin/python".into(), PathBuf::from);
    python.exists().then_some(python)
}

/// Runs the Keras side with `args` (words without spaces) and reads the JSON object it
/// prints last.
fn keras(python: &Path, args: &str) -> Option<Value> {
    let args: Vec<&str> = args.split_whitespace().collect();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/keras_train.py");
    let out = Command::new(python)
        .arg(script)
        .args(&args)
        .output()
        .expect("python starts");
    if !out.status.success() {
        eprintln!(
            "keras_train.py {args:?} failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        return None;
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(stdout.lines().last()?).ok()
}

/// Rust's training throughput: one epoch of the first fold, the batches' time alone.
fn rust_throughput(
    samples: &Samples,
    architecture: Architecture,
    batch: usize,
    step: usize,
) -> f64 {
    let config = TrainConfig {
        max_epochs: 1,
        batch,
        window_step: step,
        ..TrainConfig::paper(architecture)
    };
    let mut rate = 0.0;
    let _ = cross_validate(
        samples,
        LabelSet::L5.count(),
        &config,
        &Default::default(),
        &mut |p| {
            rate = p.windows_per_second;
            // One fold is enough to measure.
            false
        },
    );
    rate
}

fn main() {
    // One thread, as the Keras side: candle sizes its parallel loops from this.
    // SAFETY: no other thread exists yet.
    unsafe { std::env::set_var("RAYON_NUM_THREADS", "1") };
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
    let python = keras_python();
    println!(
        "{} windows (children, animation, L5 truth); Keras: {}",
        samples.len(),
        python.as_ref().map_or_else(
            || "not installed (scripts/bench-keras-env.sh)".to_owned(),
            |p| p.display().to_string()
        )
    );

    let step = if quick { 10 } else { 1 };
    if std::env::args().any(|a| a == "threads") {
        // A job alone on the machine: one core against two (the fused ops split the batch),
        // alternating, the best of three each (the machine is a shared VM).
        println!("\n| model | batch | 1 thread windows/s | 2 threads windows/s | 2 / 1 |");
        println!("|---|---:|---:|---:|---:|");
        for architecture in [Architecture::Lstm, Architecture::Transformer] {
            for batch in [20, 256] {
                let mut rates = [0f64; 2];
                for _ in 0..3 {
                    for (best, cores) in rates.iter_mut().zip([1, 2]) {
                        gazelab::learn::cpu::set_cores(cores);
                        *best = best.max(rust_throughput(&samples, architecture, batch, step));
                    }
                }
                println!(
                    "| {} | {batch} | {:.0} | {:.0} | {:.2}× |",
                    architecture.title(),
                    rates[0],
                    rates[1],
                    rates[1] / rates[0]
                );
            }
        }
        return;
    }
    // The comparison with Keras: one thread on both sides.
    gazelab::learn::cpu::set_cores(1);
    println!("\n| model | batch | gazelab windows/s | Keras windows/s | gazelab / Keras |");
    println!("|---|---:|---:|---:|---:|");
    let mut keras_memory: f64 = 0.0;
    for architecture in [Architecture::Lstm, Architecture::Transformer] {
        for batch in [20, 256] {
            let ours = rust_throughput(&samples, architecture, batch, step);
            let args = format!(
                "throughput {path} --labels 5 --model {} --batch {batch}",
                architecture.slug()
            );
            let theirs = python.as_ref().and_then(|py| keras(py, &args));
            let rate = theirs
                .as_ref()
                .and_then(|t| t["windows_per_second"].as_f64());
            if let Some(t) = &theirs {
                keras_memory = keras_memory.max(t["peak_memory_mb"].as_f64().unwrap_or(0.0));
            }
            println!(
                "| {} | {batch} | {ours:.0} | {} | {} |",
                architecture.title(),
                rate.map_or("–".into(), |r| format!("{r:.0}")),
                rate.map_or("–".into(), |r| format!("{:.2}×", ours / r)),
            );
        }
    }
    println!(
        "\npeak memory: gazelab {:.0} MB (the whole benchmark process, study included); Keras {:.0} MB (largest run)",
        peak_memory_mb(),
        keras_memory
    );

    if std::env::args().any(|a| a == "throughput") {
        return;
    }
    // Accuracy under one protocol: the quick preset's, six folds by participant.
    println!("\n| model | gazelab top-1 | Keras top-1 | difference | gazelab s | Keras s |");
    println!("|---|---:|---:|---:|---:|---:|");
    for architecture in [Architecture::Lstm, Architecture::Transformer] {
        let config = TrainConfig::preset("quick", architecture).expect("a preset");
        let started = std::time::Instant::now();
        let ours = cross_validate(
            &samples,
            LabelSet::L5.count(),
            &config,
            &Default::default(),
            &mut |_| true,
        )
        .expect("training runs");
        let seconds = started.elapsed().as_secs_f64();
        let top1 = ours.result.top_mean[0];
        let args = format!(
            "cv {path} --labels 5 --model {} --epochs {} --step {}",
            architecture.slug(),
            config.max_epochs,
            config.window_step
        );
        let theirs = python.as_ref().and_then(|py| keras(py, &args));
        let keras_top1 = theirs.as_ref().and_then(|t| t["top_mean"][0].as_f64());
        println!(
            "| {} | {:.1} % ± {:.1} | {} | {} | {seconds:.0} | {} |",
            architecture.title(),
            top1 * 100.0,
            ours.result.top_sd[0] * 100.0,
            keras_top1.map_or("–".into(), |k| format!("{:.1} %", k * 100.0)),
            keras_top1.map_or("–".into(), |k| format!("{:+.1}", (top1 - k) * 100.0)),
            theirs
                .as_ref()
                .and_then(|t| t["seconds"].as_f64())
                .map_or("–".into(), |s| format!("{s:.0}")),
        );
    }
}
