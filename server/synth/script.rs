//! The synthetic videos' script: 24 scenarios of about 5 s that run into each other, each
//! saying who is there, who is near, and who speaks, waves or points at the box; and the
//! scene document (tracks and states) that script gives, drawn in 1920×1080 reference
//! pixels and scaled to the video's size.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::scene::{Keyframe, PersonStates, Rect, Scene, Slot, StateKeyframe, Track};

/// The reference frame the geometry below is laid out in.
pub const REF_W: f32 = 1920.0;
pub const REF_H: f32 = 1080.0;
/// The persons' standing angles (docs/ARCHITECTURE.md); the box stands at 0°.
pub const ANGLES: [f32; 4] = [-60.0, -30.0, 30.0, 60.0];
pub const NEAR_M: f32 = 1.5;
pub const FAR_M: f32 = 3.0;
/// Frames a person takes to walk in or out, and to step nearer or back.
pub const WALK_FRAMES: u32 = 36;
const STEP_FRAMES: u32 = 20;
/// Waving moves the hand side to side with this period.
const WAVE_PERIOD: u32 = 20;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Act {
    Speak,
    Wave,
    Point,
}

/// One person's part in one scenario; `acts` hold frames relative to the scenario start.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Part {
    pub present: bool,
    pub near: bool,
    pub speak: Option<(u32, u32)>,
    pub wave: Option<(u32, u32)>,
    pub point: Option<(u32, u32)>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub start: u32,
    pub len: u32,
    pub parts: [Part; 4],
}

/// What a person is doing at one frame: the dense state the renderer, the scene document
/// and the gaze policy all read, so the three cannot disagree.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Pose {
    pub present: bool,
    pub angle_deg: f32,
    pub distance_m: f32,
    pub speaking: bool,
    pub waving: bool,
    pub pointing: bool,
    /// 0 standing, 1 entering, 2 leaving.
    pub movement: u8,
    /// Frames since waving started (the hand's swing).
    pub wave_phase: u32,
}

/// Draws a script of `frames / 150` scenarios (at least one).
pub fn draw(rng: &mut ChaCha8Rng, frames: u32) -> Vec<Scenario> {
    let count = (frames / 150).max(1);
    let len = frames / count;
    let mut present = [true, true, false, false];
    let mut near = [false; 4];
    let mut out = Vec::new();
    for s in 0..count {
        let start = s * len;
        let this_len = if s + 1 == count { frames - start } else { len };
        if s > 0 {
            // Carry most of the last scenario over: one or two people come or go.
            for _ in 0..rng.random_range(1..=2) {
                let p = rng.random_range(0..4);
                present[p] = !present[p];
            }
            while present.iter().filter(|x| **x).count() < 2 {
                present[rng.random_range(0..4)] = true;
            }
            for n in near.iter_mut() {
                if rng.random_bool(0.3) {
                    *n = !*n;
                }
            }
        }
        let mut parts: [Part; 4] = Default::default();
        for p in 0..4 {
            parts[p].present = present[p];
            parts[p].near = near[p];
        }
        // One, two or three things at once.
        let acts = match rng.random::<f64>() {
            x if x < 0.45 => 1,
            x if x < 0.8 => 2,
            _ => 3,
        };
        let who: Vec<usize> = (0..4).filter(|p| present[*p]).collect();
        for _ in 0..acts {
            let p = who[rng.random_range(0..who.len())];
            // Someone walking in acts once there.
            let earliest = WALK_FRAMES + 4;
            let from = rng.random_range(earliest.min(this_len / 3)..(this_len / 2).max(earliest));
            let to = (this_len - rng.random_range(0..25))
                .max(from + 20)
                .min(this_len);
            let span = Some((from, to));
            match rng.random_range(0..3) {
                0 => parts[p].speak = span,
                1 => parts[p].wave = span,
                _ => parts[p].point = span,
            }
        }
        out.push(Scenario {
            start,
            len: this_len,
            parts,
        });
    }
    out
}

fn within(span: Option<(u32, u32)>, t: u32) -> bool {
    span.is_some_and(|(a, b)| t >= a && t < b)
}

/// Every person's pose at every frame.
pub fn poses(script: &[Scenario], frames: u32) -> Vec<[Pose; 4]> {
    let mut out = vec![[Pose::default(); 4]; frames as usize];
    for (si, s) in script.iter().enumerate() {
        let prev = si.checked_sub(1).map(|i| &script[i]);
        for t in 0..s.len {
            let k = s.start + t;
            if k >= frames {
                break;
            }
            for p in 0..4 {
                let part = &s.parts[p];
                let before = prev.map(|q| &q.parts[p]);
                let was = before.is_some_and(|b| b.present);
                let home = ANGLES[p];
                // Walking in and out happens at the start of a scenario, from and to the
                // nearest side of the picture.
                let off = home.signum() * 88.0;
                let walk = (t as f32 / WALK_FRAMES as f32).min(1.0);
                let (present, angle, movement) = match (was || si == 0, part.present) {
                    (_, true) if !was && si > 0 && t < WALK_FRAMES => {
                        (true, off + (home - off) * walk, 1)
                    }
                    (true, false) if si > 0 && t < WALK_FRAMES => {
                        (true, home + (off - home) * walk, 2)
                    }
                    (_, true) => (true, home, 0),
                    _ => (false, 0.0, 0),
                };
                if !present {
                    continue;
                }
                let near_now = if part.present {
                    part.near
                } else {
                    before.is_some_and(|b| b.near)
                };
                let near_before = before.map_or(near_now, |b| b.near);
                let d_now = if near_now { NEAR_M } else { FAR_M };
                let d_before = if near_before { NEAR_M } else { FAR_M };
                let step = (t as f32 / STEP_FRAMES as f32).min(1.0);
                // The apparent size changes linearly, so the boxes interpolate exactly.
                let distance = if movement == 0 && was {
                    let (a, b) = (layout::scale(d_before), layout::scale(d_now));
                    NEAR_M / (a + (b - a) * step)
                } else {
                    d_now
                };
                let acting = movement == 0;
                out[k as usize][p] = Pose {
                    present: true,
                    angle_deg: angle,
                    distance_m: distance,
                    speaking: acting && within(part.speak, t),
                    waving: acting && within(part.wave, t),
                    pointing: acting && within(part.point, t),
                    movement,
                    wave_phase: part.wave.map_or(0, |(a, _)| t.saturating_sub(a)),
                };
            }
        }
    }
    out
}

/// The region of `slot` at a pose, in screen (reference) pixels.
pub fn region(slot: Slot, poses: &[Pose; 4]) -> Option<Rect> {
    let pose = |p: u8| &poses[usize::from(p) - 1];
    match slot {
        Slot::Body(p) => pose(p).present.then(|| layout::body(pose(p))),
        Slot::RightHand(p) => pose(p).pointing.then(|| layout::right_hand(pose(p))),
        Slot::LeftHand(p) => pose(p).waving.then(|| layout::left_hand(pose(p))),
        Slot::Box => Some(layout::BOX),
    }
}

/// Where things are drawn, in reference pixels.
pub mod layout {
    use super::*;

    pub fn scale(distance_m: f32) -> f32 {
        NEAR_M / distance_m.max(0.5)
    }

    pub fn center_x(angle_deg: f32) -> f32 {
        REF_W / 2.0 + angle_deg / 60.0 * 720.0
    }

    pub fn body(p: &Pose) -> Rect {
        let s = scale(p.distance_m);
        let (w, h) = (240.0 * s, 620.0 * s);
        let foot = 560.0 + 440.0 * s;
        Rect {
            x: center_x(p.angle_deg) - w / 2.0,
            y: foot - h,
            w,
            h,
        }
    }

    /// The side of the body that faces the box (+1: the box is to the right).
    fn towards_box(p: &Pose) -> f32 {
        if p.angle_deg < 0.0 { 1.0 } else { -1.0 }
    }

    /// The pointing (right) hand, held out towards the box at shoulder height.
    pub fn right_hand(p: &Pose) -> Rect {
        let b = body(p);
        let s = scale(p.distance_m);
        let size = 70.0 * s;
        let dir = towards_box(p);
        let cx = b.x + b.w / 2.0 + dir * (b.w / 2.0 + 70.0 * s);
        Rect {
            x: cx - size / 2.0,
            y: b.y + 0.32 * b.h - size / 2.0,
            w: size,
            h: size,
        }
    }

    /// The waving (left) hand, raised on the far side and swinging.
    pub fn left_hand(p: &Pose) -> Rect {
        let b = body(p);
        let s = scale(p.distance_m);
        let size = 70.0 * s;
        let dir = -towards_box(p);
        let phase = (p.wave_phase % WAVE_PERIOD) as f32 / WAVE_PERIOD as f32;
        let swing = (phase * std::f32::consts::TAU).sin() * 25.0 * s;
        let cx = b.x + b.w / 2.0 + dir * (b.w / 2.0 + 45.0 * s) + swing;
        Rect {
            x: cx - size / 2.0,
            y: b.y + 0.02 * b.h,
            w: size,
            h: size,
        }
    }

    pub const BOX: Rect = Rect {
        x: 880.0,
        y: 800.0,
        w: 160.0,
        h: 130.0,
    };
}

fn scaled(r: Rect, sx: f32, sy: f32, width: f32, height: f32) -> Option<Rect> {
    let (x0, y0) = ((r.x * sx).max(0.0), (r.y * sy).max(0.0));
    let (x1, y1) = (
        ((r.x + r.w) * sx).min(width),
        ((r.y + r.h) * sy).min(height),
    );
    // Rounded to a tenth of a pixel: the document stays small and reads back exactly.
    let round = |v: f32| (v * 10.0).round() / 10.0;
    (x1 - x0 >= 1.0 && y1 - y0 >= 1.0).then(|| Rect {
        x: round(x0),
        y: round(y0),
        w: round(x1 - x0),
        h: round(y1 - y0),
    })
}

/// The scene document: a keyframe wherever a box stops moving linearly (every frame while
/// walking or waving would be exact but bloated, so every third), states at every change.
pub fn scene(poses: &[[Pose; 4]], width: f32, height: f32) -> Scene {
    let (sx, sy) = (width / REF_W, height / REF_H);
    let frames = poses.len() as u32;
    let mut tracks = Vec::new();
    let mut states = Vec::new();
    for p in 0..4usize {
        let person = p as u8 + 1;
        for slot in [
            Slot::Body(person),
            Slot::RightHand(person),
            Slot::LeftHand(person),
        ] {
            let keyframes = keyframes(frames, width, |k| {
                let pose = poses.get(k as usize)?;
                region(slot, pose).and_then(|r| scaled(r, sx, sy, width, height))
            });
            if !keyframes.is_empty() {
                tracks.push(Track {
                    slot: slot.name(),
                    keyframes,
                });
            }
        }
        let mut keyframes: Vec<StateKeyframe> = Vec::new();
        for k in 0..frames {
            let q = &poses[k as usize][p];
            let state = StateKeyframe {
                frame: k,
                present: Some(q.present),
                distance_m: if q.present {
                    (q.distance_m * 100.0).round() / 100.0
                } else {
                    0.0
                },
                waving: q.waving,
                pointing: q.pointing,
                speaking: q.speaking,
                angle_deg: if q.present { q.angle_deg.round() } else { 0.0 },
                movement: q.movement,
            };
            let same = keyframes
                .last()
                .is_some_and(|last| StateKeyframe { frame: k, ..*last } == state);
            if !same {
                keyframes.push(state);
            }
        }
        states.push(PersonStates { person, keyframes });
    }
    tracks.push(Track {
        slot: "box".into(),
        keyframes: vec![Keyframe {
            frame: 0,
            outside: false,
            rect: scaled(layout::BOX, sx, sy, width, height),
        }],
    });
    Scene { tracks, states }
}

/// Keyframes for a box that `at` gives per frame: one where it appears or its motion
/// changes, every third frame while it moves, `outside` where it disappears.
fn keyframes(frames: u32, width: f32, at: impl Fn(u32) -> Option<Rect>) -> Vec<Keyframe> {
    let key = |frame, rect| Keyframe {
        frame,
        outside: false,
        rect: Some(rect),
    };
    let mut out: Vec<Keyframe> = Vec::new();
    let mut last: Option<Rect> = None;
    let mut was_moving = false;
    for k in 0..frames {
        let here = at(k);
        match (last, here) {
            (None, Some(r)) => {
                out.push(key(k, r));
                was_moving = false;
            }
            (Some(_), None) => out.push(Keyframe {
                frame: k,
                outside: true,
                rect: None,
            }),
            (Some(prev), Some(r)) => {
                let moved = prev != r;
                // A box that starts to move after resting needs its last resting frame, or
                // interpolation would drift it across the whole rest.
                if moved && !was_moving && out.last().is_some_and(|kf| kf.frame + 1 < k) {
                    out.push(key(k - 1, prev));
                }
                let since = out.last().map_or(0, |kf| k - kf.frame);
                // Clipped at the picture's edge, a box no longer moves linearly.
                let touches = |b: Rect| b.x <= 0.0 || b.x + b.w >= width - 0.05;
                let clipped = touches(r) || touches(prev) || at(k + 1).is_some_and(touches);
                let every = if clipped { 1 } else { 3 };
                if moved && (since >= every || at(k + 1) == Some(r) || k + 1 == frames) {
                    out.push(key(k, r));
                }
                was_moving = moved;
            }
            (None, None) => {}
        }
        last = here;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_script_keeps_two_to_four_people_and_its_scene_validates() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let script = draw(&mut rng, 3600);
        assert_eq!(script.len(), 24);
        for s in &script {
            let n = s.parts.iter().filter(|p| p.present).count();
            assert!((2..=4).contains(&n), "{n} people in a scenario");
        }
        let poses = poses(&script, 3600);
        let scene = scene(&poses, 640.0, 360.0)
            .validate(640.0, 360.0, 3600)
            .unwrap();
        // Interpolating the keyframes gives back the drawn boxes to within a pixel.
        let regions = crate::scene::regions(&scene, 3600);
        for (k, row) in regions.iter().enumerate() {
            for p in 0..4 {
                let drawn = poses[k][p].present.then(|| layout::body(&poses[k][p]));
                let drawn = drawn.and_then(|r| scaled(r, 1.0 / 3.0, 1.0 / 3.0, 640.0, 360.0));
                match (drawn, row[p * 3]) {
                    (None, None) => {}
                    (Some(a), Some(b)) => assert!(
                        (a.x - b.x).abs() < 1.0 && (a.w - b.w).abs() < 1.0,
                        "frame {k} person {}: {a:?} vs {b:?}",
                        p + 1
                    ),
                    (a, b) => panic!("frame {k} person {}: {a:?} vs {b:?}", p + 1),
                }
            }
        }
        let features = crate::scene::features(&scene, 3600);
        let walking = features
            .iter()
            .filter(|f| f[6] == 1.0 || f[13] == 1.0)
            .count();
        assert!(walking > 0, "nobody ever walks in");
    }
}
