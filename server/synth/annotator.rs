//! A second annotator for the synthetic study: the generator's scene as another person
//! would draw it, so the demo's agreement page has real, known differences to show.
//! Every box keyframe lands a few pixels off (up to `JITTER_PX` each way, drawn from the
//! seed) and every track starts `LATE_FRAMES` frames late (a person is boxed once clearly
//! in view); every state change is marked `LATE_FRAMES` late too. Pure and deterministic.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::scene::Scene;

/// The most a box keyframe is off, in video pixels, each way.
pub const JITTER_PX: f32 = 6.0;
/// How many frames later than the generator the second annotator starts a track or marks
/// a state change.
pub const LATE_FRAMES: u32 = 4;

/// `scene` (of a `width` × `height` video) as a second annotator would draw it.
pub fn second_annotation(scene: &Scene, width: f32, height: f32, seed: u64) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = scene.clone();
    for track in &mut out.tracks {
        let next_frames: Vec<Option<u32>> = (0..track.keyframes.len())
            .map(|i| track.keyframes.get(i + 1).map(|k| k.frame))
            .collect();
        for (i, k) in track.keyframes.iter_mut().enumerate() {
            if i == 0 && next_frames[0].is_none_or(|n| n > k.frame + LATE_FRAMES) {
                k.frame += LATE_FRAMES;
            }
            if let Some(r) = &mut k.rect {
                let dx = rng.random_range(-JITTER_PX..=JITTER_PX);
                let dy = rng.random_range(-JITTER_PX..=JITTER_PX);
                r.x = (r.x + dx).clamp(0.0, (width - r.w).max(0.0));
                r.y = (r.y + dy).clamp(0.0, (height - r.h).max(0.0));
            }
        }
    }
    for person in &mut out.states {
        let frames: Vec<u32> = person.keyframes.iter().map(|k| k.frame).collect();
        for (i, k) in person.keyframes.iter_mut().enumerate() {
            let next = frames.get(i + 1).copied();
            if k.frame > 0 && next.is_none_or(|n| n > k.frame + LATE_FRAMES) {
                k.frame += LATE_FRAMES;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_second_annotation_is_close_to_the_first_but_not_the_same() {
        let synthetic = crate::synth::generate(&crate::synth::fixture_settings());
        let first = &synthetic.videos[0].scene;
        let (w, h) = (640.0, 360.0);
        let second = second_annotation(first, w, h, 7);
        assert_eq!(second, second_annotation(first, w, h, 7), "deterministic");
        assert_ne!(&second, first);
        let frames = 300;
        let r = crate::scene::agreement::compare(first, &second, frames, None);
        let body = &r.slots[0];
        assert!(body.centre_px_mean.unwrap() <= JITTER_PX as f64 * 2f64.sqrt());
        assert!(body.iou_mean.unwrap() > 0.8, "{:?}", body.iou_mean);
        // Person 1 is in view from the first frame: the second annotator boxes them late.
        assert_eq!(
            body.disagreements,
            [crate::scene::agreement::Stretch {
                from: 0,
                to: LATE_FRAMES as usize,
                kind: crate::scene::agreement::Disagreement::OnlyFirst
            }]
        );
        let n = synthetic.videos[0].poses.len() as u32;
        if let Err(e) = second.clone().validate(w, h, n) {
            panic!("{e:?}");
        }
    }
}
