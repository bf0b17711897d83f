//! Training throughput of the two models on a paper-sized dataset (the synthetic study's
//! children on the animation: about 30,000 windows of 30 × 28), in windows per second for
//! one epoch at batch 20 and batch 256, with the process's peak memory. One thread, as
//! DESIGN.md's figures. `cargo bench --bench train` (add `-- quick` for a tenth of the
//! windows). The Keras comparison of issue 8 is not in this run yet: see README.md.

use std::time::Instant;

use gazelab::gaze::labels::LabelSet;
use gazelab::learn::Samples;
use gazelab::learn::model::Architecture;
use gazelab::learn::train::{TrainConfig, cross_validate};
use gazelab::synth;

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

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    let study = synth::generate(&synth::fixture_settings());
    let video = &study.videos[0];
    let frames = video.poses.len() as u32;
    let features = gazelab::scene::features(&video.scene, frames);
    let mut samples = Samples::default();
    for p in study.participants.iter().filter(|p| p.child) {
        let labels = synth::output::truth_l5(&p.truth[0]);
        samples.push_recording(&features, &labels, 1, &p.code, gazelab::ids::VideoId(1));
    }
    println!(
        "{} windows (children, animation, L5 truth); {} threads",
        samples.len(),
        std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "default".into())
    );
    for architecture in [Architecture::Lstm, Architecture::Transformer] {
        for batch in [20, 256] {
            // One epoch of one fold: five sixths of the windows pass through training.
            let config = TrainConfig {
                max_epochs: 1,
                batch,
                window_step: if quick { 10 } else { 1 },
                ..TrainConfig::paper(architecture)
            };
            let mut rate = 0.0;
            let started = Instant::now();
            let mut folds = 0;
            let _ = cross_validate(
                &samples,
                LabelSet::L5.count(),
                &config,
                &Default::default(),
                &mut |p| {
                    rate = p.windows_per_second;
                    folds += 1;
                    // One fold is enough to measure.
                    folds < 1
                },
            );
            println!(
                "{architecture:?} batch {batch}: {rate:.0} windows/s ({:.1} s), peak memory {:.0} MB",
                started.elapsed().as_secs_f64(),
                peak_memory_mb()
            );
        }
    }
}
