//! Dense scene views for a paper-sized video (3,600 frames, 4 persons with body and hand
//! tracks, the box, state changes every few seconds). `cargo bench --bench scene`.

use std::time::{Duration, Instant};

use gazelab::scene::{
    Keyframe, PersonStates, Rect, Scene, StateKeyframe, Track, features, regions,
};

fn scene() -> Scene {
    let mut tracks = Vec::new();
    for p in 1..=4u8 {
        for part in ["body", "right_hand", "left_hand"] {
            let keyframes = (0..3600)
                .step_by(45)
                .map(|f| Keyframe {
                    frame: f,
                    outside: f % 900 == 450,
                    rect: Some(Rect {
                        x: 100.0 * f32::from(p) + (f % 90) as f32,
                        y: 200.0,
                        w: 120.0,
                        h: 400.0,
                    }),
                })
                .map(|k| {
                    if k.outside {
                        Keyframe { rect: None, ..k }
                    } else {
                        k
                    }
                })
                .collect();
            tracks.push(Track {
                slot: format!("person{p}.{part}"),
                keyframes,
            });
        }
    }
    tracks.push(Track {
        slot: "box".into(),
        keyframes: vec![Keyframe {
            frame: 0,
            outside: false,
            rect: Some(Rect {
                x: 900.0,
                y: 700.0,
                w: 120.0,
                h: 120.0,
            }),
        }],
    });
    let states = (1..=4u8)
        .map(|p| PersonStates {
            person: p,
            keyframes: (0..3600)
                .step_by(150)
                .map(|f| StateKeyframe {
                    frame: f,
                    present: None,
                    distance_m: 2.0,
                    waving: f % 300 == 0,
                    pointing: false,
                    speaking: f % 450 == 0,
                    angle_deg: -60.0 + 30.0 * f32::from(p),
                    movement: 0,
                })
                .collect(),
        })
        .collect();
    Scene { tracks, states }
}

fn best(mut f: impl FnMut()) -> Duration {
    (0..50)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed()
        })
        .min()
        .unwrap()
}

fn main() {
    let s = scene();
    let r = best(|| {
        std::hint::black_box(regions(&s, 3600));
    });
    let f = best(|| {
        std::hint::black_box(features(&s, 3600));
    });
    println!(
        "3,600 frames: regions {:.2} ms, features {:.2} ms (best of 50)",
        r.as_secs_f64() * 1e3,
        f.as_secs_f64() * 1e3
    );
}
