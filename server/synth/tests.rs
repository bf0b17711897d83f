use super::*;
use crate::gaze::metrics::metrics;
use crate::stats::{Group, welch_t};

#[test]
fn the_truth_of_the_default_study_shows_the_papers_group_differences() {
    let study = generate(&Settings::default());
    for (v, video) in study.videos.iter().enumerate() {
        let of = |child: bool| -> Vec<crate::gaze::metrics::Metrics> {
            study
                .participants
                .iter()
                .filter(|p| p.child == child)
                .map(|p| metrics(&output::truth_l5(&p.truth[v]), 5, None))
                .collect()
        };
        let (children, adults) = (of(true), of(false));
        let column = |m: &[crate::gaze::metrics::Metrics],
                      f: fn(&crate::gaze::metrics::Metrics) -> f64| {
            m.iter().map(f).collect::<Vec<f64>>()
        };
        let shifts = |m: &crate::gaze::metrics::Metrics| m.total_label_shifts as f64;
        let mean_run = |m: &crate::gaze::metrics::Metrics| m.mean_label_frame;
        let longest = |m: &crate::gaze::metrics::Metrics| m.max_label_frame as f64;
        let (cs, as_) = (column(&children, shifts), column(&adults, shifts));
        let (cm, am) = (column(&children, mean_run), column(&adults, mean_run));
        let (cl, al) = (column(&children, longest), column(&adults, longest));
        eprintln!(
            "{}: shifts {:?} vs {:?}; mean run {:?} vs {:?}; longest {:?} vs {:?}",
            video.style.name(),
            Group::of(&cs),
            Group::of(&as_),
            Group::of(&cm),
            Group::of(&am),
            Group::of(&cl),
            Group::of(&al)
        );
        let (gs, gm) = (Group::of(&cs), Group::of(&cm));
        let (ga, gam) = (Group::of(&as_), Group::of(&am));
        assert!(
            (95.0..=121.0).contains(&gs.mean),
            "children shift {} times",
            gs.mean
        );
        assert!(
            (68.0..=90.0).contains(&ga.mean),
            "adults shift {} times",
            ga.mean
        );
        assert!(
            (22.0..=31.0).contains(&gm.mean),
            "children's runs {} frames",
            gm.mean
        );
        assert!(
            (38.0..=52.0).contains(&gam.mean),
            "adults' runs {} frames",
            gam.mean
        );
        assert!(welch_t(&cs, &as_).unwrap().p < 0.05);
        assert!(welch_t(&cm, &am).unwrap().p < 0.05);
    }
}

#[test]
fn the_same_seed_gives_the_same_files() {
    let settings = Settings {
        seconds: 10.0,
        children: 1,
        adults: 1,
        ..Settings::default()
    };
    let (a, b) = (generate(&settings), generate(&settings));
    for (p, q) in a.participants.iter().zip(&b.participants) {
        assert!(
            crate::eyelink::writer::write_asc(&p.recording)
                == crate::eyelink::writer::write_asc(&q.recording)
        );
    }
    assert_eq!(a.videos[0].scene, b.videos[0].scene);
    let other = generate(&Settings {
        seed: 1,
        ..settings
    });
    assert_ne!(a.videos[0].scene, other.videos[0].scene);
}
