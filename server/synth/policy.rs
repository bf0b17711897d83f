//! The simulated viewers' social-attention policy: where a participant attends, frame by
//! frame, given who is there and what they do. A dwell/shift process: each look lasts a
//! log-normally distributed number of frames around the participant's own mean; at its end
//! gaze moves to another present target chosen in proportion to its salience; an action's
//! onset (speaking, waving, pointing, walking in) captures gaze with a group-specific
//! probability after a reaction latency; pointing sends gaze to the box. Within a target,
//! gaze lands on the upper body, or on a hand that acts, and refixates every few hundred
//! milliseconds. The parameters below are the documented ones (`README.md` of `synth`).

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, LogNormal, Normal};

use super::script::{Pose, region};
use crate::scene::Slot;

/// One group's parameters. Frames are video frames (30 fps).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Params {
    /// Group mean of the participants' mean look duration, in frames.
    pub dwell_frames: f64,
    /// SD of the log of a participant's mean look duration (individual spread).
    pub dwell_spread: f64,
    /// SD of the log of one look's duration.
    pub dwell_sigma: f64,
    /// Probability that an action's onset elsewhere captures gaze.
    pub capture: f64,
    /// Reaction latency to an onset, in frames (uniform between the two).
    pub latency: (u32, u32),
    /// Probability of looking at a hand that waves or points, rather than the body.
    pub hand_share: f64,
    /// Probability that a shift goes to the background (a `none` look).
    pub none_share: f64,
    /// Refixations within a target, every this many frames (uniform between the two).
    pub refixation: (u32, u32),
    pub blinks_per_min: f64,
    /// Median blink duration in ms.
    pub blink_ms: f64,
    pub losses_per_min: f64,
    /// Median tracking-loss duration in ms.
    pub loss_ms: f64,
    /// Largest slow drift over a session, in screen pixels.
    pub drift_px: f64,
}

/// Tuned (see the module's tests) so that the truth labels give about the paper's Table 3:
/// children 108 label shifts and 26-frame runs per video, adults 79 and 45.
pub const CHILDREN: Params = Params {
    dwell_frames: 38.0,
    dwell_spread: 0.28,
    dwell_sigma: 1.2,
    capture: 0.5,
    latency: (5, 10),
    hand_share: 0.45,
    none_share: 0.15,
    refixation: (8, 16),
    blinks_per_min: 17.0,
    blink_ms: 220.0,
    losses_per_min: 6.0,
    loss_ms: 1200.0,
    drift_px: 10.0,
};

pub const ADULTS: Params = Params {
    dwell_frames: 66.0,
    dwell_spread: 0.35,
    dwell_sigma: 1.1,
    capture: 0.35,
    latency: (6, 12),
    hand_share: 0.35,
    none_share: 0.02,
    refixation: (10, 20),
    blinks_per_min: 14.0,
    blink_ms: 140.0,
    losses_per_min: 0.4,
    loss_ms: 300.0,
    drift_px: 8.0,
};

/// What gaze rests on: a region (at a relative point inside it) or a background point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Aim {
    Region { slot: Slot, u: f32, v: f32 },
    Background { x: f32, y: f32 },
}

/// A look, from `frame` until the next one starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Look {
    pub frame: u32,
    pub aim: Aim,
}

impl Aim {
    /// Where this aim puts gaze at a pose; `None` once its region is gone.
    pub fn point(&self, poses: &[Pose; 4]) -> Option<(f32, f32)> {
        match *self {
            Aim::Region { slot, u, v } => {
                region(slot, poses).map(|r| (r.x + u * r.w, r.y + v * r.h))
            }
            Aim::Background { x, y } => Some((x, y)),
        }
    }

    pub fn slot(&self) -> Option<Slot> {
        match self {
            Aim::Region { slot, .. } => Some(*slot),
            Aim::Background { .. } => None,
        }
    }
}

/// L5 targets: persons 0–3 and the box (4); `None` is the background.
fn entity(slot: Option<Slot>) -> Option<usize> {
    match slot? {
        Slot::Body(p) | Slot::RightHand(p) | Slot::LeftHand(p) => Some(usize::from(p) - 1),
        Slot::Box => Some(4),
    }
}

fn salience(e: usize, poses: &[Pose; 4]) -> f64 {
    if e == 4 {
        return 0.6 + 3.0 * poses.iter().filter(|p| p.pointing).count() as f64;
    }
    let p = &poses[e];
    if !p.present {
        return 0.0;
    }
    let on = |b: bool| if b { 1.0 } else { 0.0 };
    1.0 + 2.5 * on(p.speaking)
        + 2.0 * on(p.waving)
        + 1.0 * on(p.pointing)
        + 1.5 * on(p.movement != 0)
        + 0.5 * on(p.distance_m < 2.0)
}

/// A participant's own mean look duration, drawn once around the group's.
pub fn individual_dwell(rng: &mut ChaCha8Rng, params: &Params) -> f64 {
    let spread = Normal::new(0.0, params.dwell_spread).expect("finite SD");
    params.dwell_frames * (spread.sample(rng) - params.dwell_spread.powi(2) / 2.0).exp()
}

struct Viewer<'a> {
    rng: &'a mut ChaCha8Rng,
    params: &'a Params,
    dwell: LogNormal<f64>,
}

impl Viewer<'_> {
    fn landing(&mut self, e: usize, poses: &[Pose; 4]) -> Aim {
        if e == 4 {
            let (u, v) = (
                self.rng.random_range(0.25..0.75),
                self.rng.random_range(0.25..0.75),
            );
            return Aim::Region {
                slot: Slot::Box,
                u,
                v,
            };
        }
        let p = &poses[e];
        let person = e as u8 + 1;
        let hand = match (p.waving, p.pointing) {
            (true, true) if self.rng.random_bool(0.5) => Some(Slot::LeftHand(person)),
            (true, _) => Some(Slot::LeftHand(person)),
            (_, true) => Some(Slot::RightHand(person)),
            _ => None,
        };
        match hand {
            Some(slot) if self.rng.random_bool(self.params.hand_share) => {
                let (u, v) = (
                    self.rng.random_range(0.3..0.7),
                    self.rng.random_range(0.3..0.7),
                );
                Aim::Region { slot, u, v }
            }
            // Faces and upper bodies draw the eye.
            _ => {
                let (u, v) = (
                    self.rng.random_range(0.3..0.7),
                    self.rng.random_range(0.06..0.45),
                );
                Aim::Region {
                    slot: Slot::Body(person),
                    u,
                    v,
                }
            }
        }
    }

    fn background(&mut self, poses: &[Pose; 4]) -> Aim {
        let clear = |x: f32, y: f32| {
            crate::scene::Slot::ALL.iter().all(|s| {
                region(*s, poses).is_none_or(|r| {
                    x < r.x - 80.0 || x > r.x + r.w + 80.0 || y < r.y - 80.0 || y > r.y + r.h + 80.0
                })
            })
        };
        for _ in 0..40 {
            let (x, y) = (
                self.rng.random_range(150.0..1770.0),
                self.rng.random_range(120.0..700.0),
            );
            if clear(x, y) {
                return Aim::Background { x, y };
            }
        }
        Aim::Background { x: 960.0, y: 150.0 }
    }

    /// The next target after `current`: another present one by salience, or the background.
    fn choose(&mut self, current: Option<usize>, poses: &[Pose; 4]) -> Aim {
        if current.is_some() && self.rng.random_bool(self.params.none_share) {
            return self.background(poses);
        }
        let weights: Vec<(usize, f64)> = (0..5)
            .filter(|e| Some(*e) != current)
            .map(|e| (e, salience(e, poses)))
            .filter(|(_, w)| *w > 0.0)
            .collect();
        let total: f64 = weights.iter().map(|(_, w)| w).sum();
        let mut pick = self.rng.random::<f64>() * total;
        for (e, w) in &weights {
            if pick < *w {
                return self.landing(*e, poses);
            }
            pick -= w;
        }
        self.landing(4, poses)
    }

    fn dwell(&mut self) -> u32 {
        (self.dwell.sample(self.rng).round() as u32).max(4)
    }
}

/// The looks of one participant over one video.
pub fn looks(
    rng: &mut ChaCha8Rng,
    params: &Params,
    mean_dwell: f64,
    poses: &[[Pose; 4]],
) -> Vec<Look> {
    let sigma = params.dwell_sigma;
    let dwell = LogNormal::new(mean_dwell.ln() - sigma * sigma / 2.0, sigma).expect("finite");
    let mut viewer = Viewer { rng, params, dwell };
    let first = poses.first().copied().unwrap_or_default();
    let mut aim = viewer.choose(None, &first);
    let mut out = vec![Look { frame: 0, aim }];
    let mut left = viewer.dwell();
    let mut refix = viewer
        .rng
        .random_range(params.refixation.0..=params.refixation.1);
    let mut capture: Option<(u32, usize)> = None;
    for k in 1..poses.len() as u32 {
        let (now, before) = (&poses[k as usize], &poses[k as usize - 1]);
        let current = entity(aim.slot());
        for p in 0..4 {
            let onset = (now[p].speaking && !before[p].speaking)
                || (now[p].waving && !before[p].waving)
                || (now[p].pointing && !before[p].pointing)
                || (now[p].present && !before[p].present);
            if !onset {
                continue;
            }
            let target = if now[p].pointing && !before[p].pointing && viewer.rng.random_bool(0.5) {
                4
            } else {
                p
            };
            if Some(target) != current
                && capture.is_none()
                && viewer.rng.random_bool(params.capture)
            {
                let due = k + viewer.rng.random_range(params.latency.0..=params.latency.1);
                capture = Some((due, target));
            }
        }
        left = left.saturating_sub(1);
        refix = refix.saturating_sub(1);
        let gone = aim.point(now).is_none();
        let next = match capture {
            Some((due, e)) if due <= k => {
                capture = None;
                (salience(e, now) > 0.0 && Some(e) != current).then(|| viewer.landing(e, now))
            }
            _ => None,
        };
        let next = next.or_else(|| {
            if gone && current.is_some_and(|e| e < 4 && !now[e].present) || left == 0 {
                Some(viewer.choose(current, now))
            } else if gone {
                // The hand it rested on stopped acting: back to that person's body.
                Some(viewer.landing(current.unwrap_or(4), now))
            } else if let (0, Some(e)) = (refix, current) {
                Some(viewer.landing(e, now))
            } else {
                None
            }
        });
        if let Some(a) = next {
            if entity(a.slot()) != current || left == 0 {
                left = viewer.dwell();
                if a.slot().is_none() {
                    // A look at nothing is brief.
                    left = viewer.rng.random_range(8..25);
                }
            }
            refix = viewer
                .rng
                .random_range(params.refixation.0..=params.refixation.1);
            aim = a;
            out.push(Look { frame: k, aim });
        }
    }
    out
}

/// The slot (or background) attended at every frame.
pub fn per_frame(looks: &[Look], frames: usize) -> Vec<Option<Slot>> {
    let mut out = Vec::with_capacity(frames);
    let mut i = 0;
    for k in 0..frames as u32 {
        while i + 1 < looks.len() && looks[i + 1].frame <= k {
            i += 1;
        }
        out.push(looks[i].aim.slot());
    }
    out
}
