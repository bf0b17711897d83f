//! Dense per-frame views of a scene: the regions of all 13 slots, and the 28 features
//! (7 per person, person-major, docs/ARCHITECTURE.md's order).

use super::{Rect, Scene, Slot};

pub const REGIONS: usize = 13;
pub const FEATURES: usize = 28;

/// Per frame, each slot's box (L13 order), `None` where it is not visible.
pub fn regions(scene: &Scene, frame_count: u32) -> Vec<[Option<Rect>; REGIONS]> {
    region_rows(scene, frame_count).collect()
}

/// [`regions`] one frame at a time, for tables too large to hold.
pub fn region_rows(
    scene: &Scene,
    frame_count: u32,
) -> impl Iterator<Item = [Option<Rect>; REGIONS]> + '_ {
    let tracks: Vec<Option<&super::Track>> = Slot::ALL.iter().map(|s| scene.track(*s)).collect();
    (0..frame_count).map(move |k| {
        let mut row = [None; REGIONS];
        for (i, t) in tracks.iter().enumerate() {
            row[i] = t.and_then(|t| t.at(k));
        }
        row
    })
}

/// Per frame, `[p1.present, p1.distance_m, p1.waving, p1.pointing, p1.speaking,
/// p1.angle_deg, p1.movement, p2.present, …]`; an absent person's features are 0.
pub fn features(scene: &Scene, frame_count: u32) -> Vec<[f32; FEATURES]> {
    feature_rows(scene, frame_count).collect()
}

/// [`features`] one frame at a time, for tables too large to hold.
pub fn feature_rows(scene: &Scene, frame_count: u32) -> impl Iterator<Item = [f32; FEATURES]> + '_ {
    let people: Vec<(Option<&super::PersonStates>, Option<&super::Track>)> = (1..=4u8)
        .map(|p| {
            (
                scene.states.iter().find(|s| s.person == p),
                scene.track(Slot::Body(p)),
            )
        })
        .collect();
    (0..frame_count).map(move |k| {
        let mut row = [0.0; FEATURES];
        for (p, (states, body)) in people.iter().enumerate() {
            let state = states.and_then(|s| s.at(k));
            let visible = body.is_some_and(|b| b.at(k).is_some());
            let present = state.and_then(|s| s.present).unwrap_or(visible);
            if !present {
                continue;
            }
            let f = &mut row[p * 7..p * 7 + 7];
            f[0] = 1.0;
            if let Some(s) = state {
                f[1] = s.distance_m;
                f[2] = f32::from(u8::from(s.waving));
                f[3] = f32::from(u8::from(s.pointing));
                f[4] = f32::from(u8::from(s.speaking));
                f[5] = s.angle_deg;
                f[6] = f32::from(s.movement);
            }
        }
        row
    })
}

#[cfg(test)]
mod tests {
    use super::super::{Keyframe, PersonStates, StateKeyframe, Track};
    use super::*;

    fn scene() -> Scene {
        let body = Track {
            slot: "person2.body".into(),
            keyframes: vec![
                Keyframe {
                    frame: 10,
                    outside: false,
                    rect: Some(Rect {
                        x: 100.0,
                        y: 100.0,
                        w: 50.0,
                        h: 200.0,
                    }),
                },
                Keyframe {
                    frame: 50,
                    outside: true,
                    rect: None,
                },
            ],
        };
        let state = StateKeyframe {
            frame: 0,
            present: None,
            distance_m: 2.5,
            waving: true,
            pointing: false,
            speaking: true,
            angle_deg: -30.0,
            movement: 1,
        };
        let forced = StateKeyframe {
            frame: 40,
            present: Some(false),
            ..state
        };
        Scene {
            tracks: vec![body],
            states: vec![PersonStates {
                person: 2,
                keyframes: vec![state, forced],
            }],
        }
    }

    #[test]
    fn features_follow_presence_from_the_body_track_unless_overridden() {
        let f = features(&scene(), 60);
        assert_eq!(
            f[5][7..14],
            [0.0; 7],
            "frame 5: the body is not visible yet"
        );
        assert_eq!(
            f[20][7..14],
            [1.0, 2.5, 1.0, 0.0, 1.0, -30.0, 1.0],
            "person 2 is the second block of 7"
        );
        assert_eq!(f[45][7], 0.0, "present overridden to false");
        assert!(
            f[20][..7].iter().chain(&f[20][14..]).all(|v| *v == 0.0),
            "absent people are zeros"
        );
    }

    #[test]
    fn regions_are_in_l13_order() {
        let r = regions(&scene(), 60);
        assert_eq!(r.len(), 60);
        assert!(r[20][Slot::Body(2).index()].is_some());
        assert!(r[20].iter().enumerate().all(|(i, b)| b.is_none() || i == 3));
        assert!(r[55][3].is_none(), "outside from frame 50");
    }
}
