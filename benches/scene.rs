//! Dense scene views for a paper-sized video (3,600 frames, 4 persons with body and hand
//! tracks, the box, state changes every few seconds), and the reports that were quadratic
//! before issue 36, each beside the previous implementation in the same run: Krippendorff's
//! α of 20 annotations (every pair of values compared before), the CVAT export of 13
//! tracks × 30,000 keyframes (a keyframe found by a scan inside the frame loop before), and
//! the regions of 100,000 and 1,000,000 frames as JSON (a `serde_json::Value` of the whole
//! table before, streamed now). `cargo bench --bench scene`.

use std::time::{Duration, Instant};

use gazelab::scene::{
    Keyframe, PersonStates, Rect, Scene, Slot, StateKeyframe, Track, cvat, features, region_rows,
    regions,
};
use gazelab::stats::agreement::krippendorff_interval;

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

/// Krippendorff's α as gazelab computed it before issue 36: every pair of a unit's values,
/// and every pair of all values for the expectation.
fn previous_alpha(values: &[Vec<Option<f64>>]) -> Option<f64> {
    let units = values.iter().map(Vec::len).max()?;
    let pairable: Vec<Vec<f64>> = (0..units)
        .map(|u| values.iter().filter_map(|r| r[u]).collect::<Vec<_>>())
        .filter(|v| v.len() >= 2)
        .collect();
    let n: usize = pairable.iter().map(Vec::len).sum();
    let squares = |v: &[f64]| -> f64 {
        let mut s = 0.0;
        for (i, a) in v.iter().enumerate() {
            for b in &v[i + 1..] {
                s += 2.0 * (a - b).powi(2);
            }
        }
        s
    };
    let observed: f64 = pairable
        .iter()
        .map(|v| squares(v) / (v.len() - 1) as f64)
        .sum::<f64>()
        / n as f64;
    let expected = squares(&pairable.concat()) / (n * (n - 1)) as f64;
    (expected > 0.0).then(|| 1.0 - observed / expected)
}

/// 13 tracks with a keyframe on each of `frames` frames.
fn long_scene(frames: u32) -> Scene {
    let tracks = Slot::ALL
        .iter()
        .enumerate()
        .map(|(i, slot)| Track {
            slot: slot.name(),
            keyframes: (0..frames)
                .map(|f| Keyframe {
                    frame: f,
                    outside: false,
                    rect: Some(Rect {
                        x: 10.0 + (f % 500) as f32 + i as f32,
                        y: 100.0,
                        w: 100.0,
                        h: 200.0,
                    }),
                })
                .collect(),
        })
        .collect();
    Scene {
        tracks,
        states: Vec::new(),
    }
}

/// The export's frame loop as it was: each keyframe found by a scan of the track.
fn previous_export_lookups(scene: &Scene) -> usize {
    let mut found = 0;
    for t in &scene.tracks {
        for k in &t.keyframes {
            found += usize::from(t.keyframes.iter().any(|x| x.frame == k.frame));
        }
    }
    found
}

fn once(f: impl FnOnce()) -> Duration {
    let t = Instant::now();
    f();
    t.elapsed()
}

/// The regions as the JSON answer was built before: one `serde_json::Value` of the table.
fn previous_regions_json(scene: &Scene, frames: u32) -> usize {
    let rows = regions(scene, frames);
    let slots: Vec<String> = Slot::ALL.iter().map(|s| s.name()).collect();
    let value = serde_json::json!({"frame_count": frames, "slots": slots, "frames": rows});
    serde_json::to_vec(&value).unwrap().len()
}

/// As now: row by row into a writer (here one that only counts), nothing held.
fn streamed_regions_json(scene: &Scene, frames: u32) -> usize {
    let mut out = Counting(0);
    for row in region_rows(scene, frames) {
        serde_json::to_writer(&mut out, &row).unwrap();
    }
    out.0
}

struct Counting(usize);

impl std::io::Write for Counting {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0 += buf.len();
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn reports() {
    // Krippendorff's α: 20 annotations of a 3,600-frame video, 4 persons present throughout
    // (the shape `agreement/many` gives it per person and measure).
    let values: Vec<Vec<Option<f64>>> = (0..20)
        .map(|a| {
            (0..3600)
                .map(|k| Some(1.0 + (k % 5) as f64 * 0.5 + a as f64 * 0.01))
                .collect()
        })
        .collect();
    let mut alpha = (None, None);
    let now = once(|| alpha.0 = krippendorff_interval(&values));
    let before = once(|| alpha.1 = previous_alpha(&values));
    let (a, b) = (alpha.0.unwrap(), alpha.1.unwrap());
    assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    println!(
        "Krippendorff's α, 20 annotations × 3,600 frames: {:.2} ms now, {:.0} ms before ({:.0}×)",
        now.as_secs_f64() * 1e3,
        before.as_secs_f64() * 1e3,
        before.as_secs_f64() / now.as_secs_f64()
    );
    let many: Vec<Scene> = (0..20).map(|_| scene()).collect();
    let whole = once(|| {
        std::hint::black_box(gazelab::scene::agreement::compare_many(&many, 3600));
    });
    println!(
        "agreement of 20 annotations (presence, states, α of distance and angle for 4 persons): {:.0} ms",
        whole.as_secs_f64() * 1e3
    );

    let long = long_scene(30_000);
    let export = once(|| {
        std::hint::black_box(cvat::export(&long, 1920, 1080, 30_000));
    });
    let scans = once(|| {
        std::hint::black_box(previous_export_lookups(&long));
    });
    println!(
        "CVAT export, 13 tracks × 30,000 keyframes: {:.0} ms now; the previous keyframe scans alone {:.0} ms",
        export.as_secs_f64() * 1e3,
        scans.as_secs_f64() * 1e3
    );

    // Every slot visible on every frame: the largest answer a video of that length gives.
    let moving = long_scene(2);
    let streamed = once(|| {
        std::hint::black_box(streamed_regions_json(&moving, 100_000));
    });
    let whole = once(|| {
        std::hint::black_box(previous_regions_json(&moving, 100_000));
    });
    println!(
        "regions JSON, 100,000 frames: streamed {:.0} ms, as one Value before {:.0} ms",
        streamed.as_secs_f64() * 1e3,
        whole.as_secs_f64() * 1e3
    );
    let million = once(|| {
        std::hint::black_box(streamed_regions_json(&moving, 1_000_000));
    });
    println!(
        "regions JSON, 1,000,000 frames: streamed {:.0} ms",
        million.as_secs_f64() * 1e3
    );
}

fn main() {
    reports();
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
