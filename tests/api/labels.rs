//! Gaze labels, metrics and comparisons on the demo's synthetic study, whose truth is known.

use gazelab::analysis;
use gazelab::gaze::labels::{Label, LabelSet};
use gazelab::synth;

use crate::helpers::spawn_app;

/// The labels of every recording agree with the generator's truth on at least 95 % of the
/// frames where both have a target (L5 and L13).
#[tokio::test]
async fn labels_recover_the_synthetic_truth() {
    let app = spawn_app().await;
    let study = gazelab::demo::seed(&app.store).await.unwrap();
    let truth = synth::generate(&synth::fixture_settings());
    let recordings = gazelab::store::recordings::list(&app.store.db, study)
        .await
        .unwrap();
    assert_eq!(recordings.len(), 48);
    let (mut agree5, mut agree13, mut total) = (0usize, 0usize, 0usize);
    for r in &recordings {
        let labelled = analysis::recording_labels(&app.store, r.id).await.unwrap();
        let p = truth
            .participants
            .iter()
            .find(|p| p.code == r.participant_code)
            .unwrap();
        let v = usize::from(labelled.video.title.starts_with("Live"));
        let t = &p.truth[v];
        let (mut a5, mut a13, mut n) = (0, 0, 0);
        for (k, label) in labelled.labels.iter().enumerate() {
            let (Label::Slot(got), Some(want), true) = (label, t.slot[k], t.valid[k]) else {
                continue;
            };
            n += 1;
            a5 += usize::from(LabelSet::L5.index(*got) == LabelSet::L5.index(want));
            a13 += usize::from(*got == want);
        }
        assert!(
            n > 2000,
            "{} has only {n} comparable frames",
            r.participant_code
        );
        assert!(
            a5 as f64 / n as f64 >= 0.95,
            "{} on video {}: {a5} of {n}",
            r.participant_code,
            r.video_title
        );
        (agree5, agree13, total) = (agree5 + a5, agree13 + a13, total + n);
    }
    let (s5, s13) = (agree5 as f64 / total as f64, agree13 as f64 / total as f64);
    eprintln!("agreement with the truth: L5 {s5:.4}, L13 {s13:.4} over {total} frames");
    assert!(s5 >= 0.95 && s13 >= 0.95, "L5 {s5}, L13 {s13}");
}
