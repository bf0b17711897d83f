//! How far two annotations of one video agree, frame by frame: per slot whether both drew
//! the box (presence, Cohen's κ), how well the boxes overlap (IoU) and how far apart their
//! centres are; per person the states (waving, pointing, speaking: κ) and the distance and
//! angle (mean absolute difference, ICC(2,1)) on the frames both mark the person present.
//! Pure.

use serde::Serialize;

use super::{REGIONS, Rect, Scene, Slot, features, regions};
use crate::stats::agreement::{cohen_kappa, fleiss_kappa, icc_2_1, krippendorff_interval};

/// One slot's agreement.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct SlotAgreement {
    pub slot: String,
    /// Frames where both annotations have the box, where only one has it, where neither.
    pub both: usize,
    pub either: usize,
    pub neither: usize,
    /// Cohen's κ of presence over every frame (none when it is undefined: one annotation
    /// never has the box or always has it, and so has the other).
    pub presence_kappa: Option<f64>,
    /// Over the frames where both have the box: intersection over union.
    pub iou_mean: Option<f64>,
    pub iou_median: Option<f64>,
    /// Shares of those frames with IoU of at least 0.5 and 0.75.
    pub iou_at_least_50: Option<f64>,
    pub iou_at_least_75: Option<f64>,
    /// Mean distance between the boxes' centres, video pixels and degrees of visual angle.
    pub centre_px_mean: Option<f64>,
    pub centre_deg_mean: Option<f64>,
    /// Where the two disagree, as stretches of frames in order: the disagreement timeline.
    pub disagreements: Vec<Stretch>,
}

/// How two annotations disagree about a slot on a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Disagreement {
    /// Only the first has the box.
    OnlyFirst,
    /// Only the second has the box.
    OnlySecond,
    /// Both have it, overlapping less than half (IoU < 0.5).
    LowOverlap,
}

/// Consecutive frames `from..to` (end excluded) of one kind of disagreement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
pub struct Stretch {
    pub from: usize,
    pub to: usize,
    pub kind: Disagreement,
}

/// IoU under which two boxes of a slot count as disagreeing on the timeline.
pub const LOW_OVERLAP: f64 = 0.5;

/// Runs of equal disagreement, frame by frame (`None`: they agree).
fn stretches(per_frame: &[Option<Disagreement>]) -> Vec<Stretch> {
    let mut out: Vec<Stretch> = Vec::new();
    for (k, d) in per_frame.iter().enumerate() {
        let Some(kind) = *d else { continue };
        match out.last_mut() {
            Some(last) if last.to == k && last.kind == kind => last.to = k + 1,
            _ => out.push(Stretch {
                from: k,
                to: k + 1,
                kind,
            }),
        }
    }
    out
}

/// One person's state agreement.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct PersonAgreement {
    pub person: u8,
    /// Frames both annotations mark the person present.
    pub frames: usize,
    pub waving_kappa: Option<f64>,
    pub pointing_kappa: Option<f64>,
    pub speaking_kappa: Option<f64>,
    pub distance_mean_abs_m: Option<f64>,
    pub distance_icc: Option<f64>,
    pub angle_mean_abs_deg: Option<f64>,
    pub angle_icc: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct SceneAgreement {
    pub frames: usize,
    pub slots: Vec<SlotAgreement>,
    pub persons: Vec<PersonAgreement>,
}

/// Agreement of three or more annotations: Fleiss' κ for presence and states, Krippendorff's
/// α for distance and angle (on the frames each annotation marks the person present; the
/// others count as missing).
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct ManyAgreement {
    pub annotations: usize,
    /// (slot, presence Fleiss' κ).
    pub presence: Vec<(String, Option<f64>)>,
    pub persons: Vec<PersonsAgreement>,
}

#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct PersonsAgreement {
    pub person: u8,
    pub waving_kappa: Option<f64>,
    pub pointing_kappa: Option<f64>,
    pub speaking_kappa: Option<f64>,
    pub distance_alpha: Option<f64>,
    pub angle_alpha: Option<f64>,
}

/// Per frame, how many of the annotations say yes and no.
fn yes_no(flags: impl Iterator<Item = Vec<bool>>) -> Vec<Vec<usize>> {
    flags
        .map(|f| {
            let yes = f.iter().filter(|x| **x).count();
            vec![f.len() - yes, yes]
        })
        .collect()
}

/// Three or more annotations of a `frames`-frame video compared.
pub fn compare_many(scenes: &[Scene], frames: u32) -> ManyAgreement {
    let dense: Vec<_> = scenes.iter().map(|s| regions(s, frames)).collect();
    let presence = (0..REGIONS)
        .map(|i| {
            let counts = yes_no(
                (0..frames as usize).map(|k| dense.iter().map(|d| d[k][i].is_some()).collect()),
            );
            (Slot::ALL[i].name(), fleiss_kappa(&counts))
        })
        .collect();
    let feats: Vec<_> = scenes.iter().map(|s| features(s, frames)).collect();
    let persons = (0..4)
        .map(|p| {
            let at = |f: &[f32; super::FEATURES], k: usize| f[p * 7 + k];
            let present = |a: usize, k: usize| at(&feats[a][k], 0) > 0.5;
            // States on the frames every annotation marks the person present.
            let all: Vec<usize> = (0..frames as usize)
                .filter(|&k| (0..feats.len()).all(|a| present(a, k)))
                .collect();
            let flag = |j: usize| {
                fleiss_kappa(&yes_no(
                    all.iter()
                        .map(|&k| feats.iter().map(|f| at(&f[k], j) > 0.5).collect()),
                ))
            };
            let values = |j: usize| -> Vec<Vec<Option<f64>>> {
                (0..feats.len())
                    .map(|a| {
                        (0..frames as usize)
                            .map(|k| present(a, k).then(|| f64::from(at(&feats[a][k], j))))
                            .collect()
                    })
                    .collect()
            };
            PersonsAgreement {
                person: p as u8 + 1,
                waving_kappa: flag(2),
                pointing_kappa: flag(3),
                speaking_kappa: flag(4),
                distance_alpha: krippendorff_interval(&values(1)),
                angle_alpha: krippendorff_interval(&values(5)),
            }
        })
        .collect();
    ManyAgreement {
        annotations: scenes.len(),
        presence,
        persons,
    }
}

fn iou(a: &Rect, b: &Rect) -> f64 {
    let w = ((a.x + a.w).min(b.x + b.w) - a.x.max(b.x)).max(0.0);
    let h = ((a.y + a.h).min(b.y + b.h) - a.y.max(b.y)).max(0.0);
    let inter = f64::from(w * h);
    let union = f64::from(a.w * a.h + b.w * b.h) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn median(v: &[f64]) -> Option<f64> {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(s[n / 2]),
        _ => Some((s[n / 2 - 1] + s[n / 2]) / 2.0),
    }
}

fn share(v: &[f64], at_least: f64) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().filter(|x| **x >= at_least).count() as f64 / v.len() as f64)
}

/// Scenes `a` and `b` of a `frames`-frame video compared; `deg_per_px` converts video
/// pixels to degrees of visual angle (none: no degrees).
pub fn compare(a: &Scene, b: &Scene, frames: u32, deg_per_px: Option<f64>) -> SceneAgreement {
    let (ra, rb) = (regions(a, frames), regions(b, frames));
    let slots = (0..REGIONS)
        .map(|i| slot_agreement(Slot::ALL[i], &ra, &rb, i, deg_per_px))
        .collect();
    let (fa, fb) = (features(a, frames), features(b, frames));
    let persons = (0..4)
        .map(|p| {
            let at = |f: &[f32; super::FEATURES], k: usize| f[p * 7 + k];
            let both: Vec<usize> = (0..fa.len())
                .filter(|&k| at(&fa[k], 0) > 0.5 && at(&fb[k], 0) > 0.5)
                .collect();
            let flag = |k: usize| {
                let x: Vec<usize> = both
                    .iter()
                    .map(|&f| usize::from(at(&fa[f], k) > 0.5))
                    .collect();
                let y: Vec<usize> = both
                    .iter()
                    .map(|&f| usize::from(at(&fb[f], k) > 0.5))
                    .collect();
                cohen_kappa(&x, &y)
            };
            let pairs = |k: usize| -> Vec<Vec<f64>> {
                both.iter()
                    .map(|&f| vec![f64::from(at(&fa[f], k)), f64::from(at(&fb[f], k))])
                    .collect()
            };
            let abs = |rows: &[Vec<f64>]| {
                mean(&rows.iter().map(|r| (r[0] - r[1]).abs()).collect::<Vec<_>>())
            };
            let (distance, angle) = (pairs(1), pairs(5));
            PersonAgreement {
                person: p as u8 + 1,
                frames: both.len(),
                waving_kappa: flag(2),
                pointing_kappa: flag(3),
                speaking_kappa: flag(4),
                distance_mean_abs_m: abs(&distance),
                distance_icc: icc_2_1(&distance),
                angle_mean_abs_deg: abs(&angle),
                angle_icc: icc_2_1(&angle),
            }
        })
        .collect();
    SceneAgreement {
        frames: frames as usize,
        slots,
        persons,
    }
}

fn slot_agreement(
    slot: Slot,
    ra: &[[Option<Rect>; REGIONS]],
    rb: &[[Option<Rect>; REGIONS]],
    i: usize,
    deg_per_px: Option<f64>,
) -> SlotAgreement {
    let (mut both, mut either, mut neither) = (0, 0, 0);
    let (mut ious, mut centres) = (Vec::new(), Vec::new());
    let (mut pa, mut pb) = (Vec::new(), Vec::new());
    let mut per_frame = Vec::with_capacity(ra.len());
    for (x, y) in ra.iter().zip(rb) {
        per_frame.push(match (&x[i], &y[i]) {
            (Some(a), Some(b)) => (iou(a, b) < LOW_OVERLAP).then_some(Disagreement::LowOverlap),
            (Some(_), None) => Some(Disagreement::OnlyFirst),
            (None, Some(_)) => Some(Disagreement::OnlySecond),
            (None, None) => None,
        });
        match (&x[i], &y[i]) {
            (Some(a), Some(b)) => {
                both += 1;
                ious.push(iou(a, b));
                let dx = f64::from((a.x + a.w / 2.0) - (b.x + b.w / 2.0));
                let dy = f64::from((a.y + a.h / 2.0) - (b.y + b.h / 2.0));
                centres.push(dx.hypot(dy));
            }
            (None, None) => neither += 1,
            _ => either += 1,
        }
        pa.push(usize::from(x[i].is_some()));
        pb.push(usize::from(y[i].is_some()));
    }
    let centre_px_mean = mean(&centres);
    SlotAgreement {
        slot: slot.name(),
        both,
        either,
        neither,
        presence_kappa: cohen_kappa(&pa, &pb),
        iou_mean: mean(&ious),
        iou_median: median(&ious),
        iou_at_least_50: share(&ious, 0.5),
        iou_at_least_75: share(&ious, 0.75),
        centre_px_mean,
        centre_deg_mean: centre_px_mean.zip(deg_per_px).map(|(px, d)| px * d),
        disagreements: stretches(&per_frame),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Keyframe, Track};

    fn boxed(x: f32, from: u32, outside: Option<u32>) -> Track {
        let mut keyframes = vec![Keyframe {
            frame: from,
            outside: false,
            rect: Some(Rect {
                x,
                y: 100.0,
                w: 100.0,
                h: 200.0,
            }),
        }];
        if let Some(f) = outside {
            keyframes.push(Keyframe {
                frame: f,
                outside: true,
                rect: None,
            });
        }
        Track {
            slot: "person1.body".into(),
            keyframes,
        }
    }

    #[test]
    fn a_shifted_box_gives_its_overlap_and_a_late_start_its_presence_kappa() {
        let a = Scene {
            tracks: vec![boxed(100.0, 0, Some(60))],
            states: vec![],
        };
        // 20 px to the right, from frame 10 instead of 0.
        let b = Scene {
            tracks: vec![boxed(120.0, 10, Some(60))],
            states: vec![],
        };
        let r = compare(&a, &b, 100, Some(0.05));
        let body = &r.slots[0];
        assert_eq!((body.both, body.either, body.neither), (50, 10, 40));
        // Overlap 80 × 200 of a union 120 × 200.
        assert!((body.iou_mean.unwrap() - 80.0 / 120.0).abs() < 1e-6);
        assert_eq!(body.iou_at_least_50, Some(1.0));
        assert_eq!(body.iou_at_least_75, Some(0.0));
        assert!((body.centre_px_mean.unwrap() - 20.0).abs() < 1e-6);
        assert!((body.centre_deg_mean.unwrap() - 1.0).abs() < 1e-6);
        // po = 0.9; chance = 0.6 · 0.5 + 0.4 · 0.5 = 0.5; κ = 0.8.
        assert!((body.presence_kappa.unwrap() - 0.8).abs() < 1e-9);
        assert_eq!(
            body.disagreements,
            [Stretch {
                from: 0,
                to: 10,
                kind: Disagreement::OnlyFirst
            }],
            "the late start is the one disagreement; the shifted box still overlaps by 2/3"
        );
        assert_eq!(
            r.slots[1].presence_kappa, None,
            "no hand in either: undefined"
        );
        let many = compare_many(&[a.clone(), b.clone(), a.clone()], 100);
        let (slot, kappa) = &many.presence[0];
        assert_eq!(slot, "person1.body");
        // Frames 0–9: two of three say present; 10–59 all; 60–99 none.
        let counts: Vec<Vec<usize>> = (0..100)
            .map(|k| {
                if k < 10 {
                    vec![1, 2]
                } else if k < 60 {
                    vec![0, 3]
                } else {
                    vec![3, 0]
                }
            })
            .collect();
        assert_eq!(*kappa, crate::stats::agreement::fleiss_kappa(&counts));
        assert!(kappa.unwrap() > 0.8 && kappa.unwrap() < 1.0);
        let same = compare(&a, &a, 100, None);
        assert_eq!(same.slots[0].iou_mean, Some(1.0));
        assert_eq!(same.slots[0].presence_kappa, Some(1.0));
    }
}
