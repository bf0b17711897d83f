//! The interest-area report for the whole demo study: 48 recordings (24 participants × 2
//! videos of 120 s at 1000 Hz), each file read again from the store, its fixations taken
//! from the file (EFIX) or found by I-VT or I-DT, and tested against the scene's regions.
//! `cargo bench --bench areas`; best of three, one request at a time.

use std::time::{Duration, Instant};

use gazelab::app::areas::{Ask, study_report};
use gazelab::gaze::areas::PeriodRule;
use gazelab::gaze::fixations::Detection;
use gazelab::store::Store;

fn main() {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .expect("a runtime");
    runtime.block_on(async {
        let dir = tempfile::tempdir().expect("a temporary folder");
        let store = Store::open(dir.path()).await.expect("the store opens");
        let study = gazelab::demo::seed(&store).await.expect("the demo seeds");
        println!("| fixations | recordings | rows | best of 3 | per recording |");
        println!("|---|---|---|---|---|");
        for (name, detection) in [
            ("the files' (EFIX)", Some(Detection::File)),
            ("I-VT 30 °/s", Some(Detection::IVT)),
            ("I-DT 1°", Some(Detection::IDT)),
        ] {
            let ask = Ask {
                detection,
                period: PeriodRule::Whole,
            };
            let mut best = Duration::MAX;
            let mut shape = (0, 0);
            for _ in 0..3 {
                let t = Instant::now();
                let report = study_report(&store, study, None, ask)
                    .await
                    .expect("the report");
                best = best.min(t.elapsed());
                shape = (
                    report.recordings.len(),
                    report
                        .recordings
                        .iter()
                        .map(|r| r.rows.len())
                        .sum::<usize>(),
                );
            }
            println!(
                "| {name} | {} | {} | {:.2} s | {:.0} ms |",
                shape.0,
                shape.1,
                best.as_secs_f64(),
                best.as_secs_f64() * 1000.0 / shape.0 as f64
            );
        }
    });
}
