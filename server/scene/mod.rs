//! The annotation of a video: tracks of boxes for each person's body, right hand and left
//! hand and for the box, with keyframes between which boxes move linearly, and each person's
//! social state over time. From it come the dense per-frame regions and the 28 scene
//! features per frame (docs/ARCHITECTURE.md, "Scene features"). Pure.

pub mod agreement;
pub mod cvat;
mod dense;
pub mod table;
mod xml_guard;

pub use dense::{FEATURES, REGIONS, feature_rows, features, region_rows, regions};

use serde::{Deserialize, Serialize};

/// A box in video pixels: left, top, width, height.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Rect {
    pub x: f32,
    pub y: f32,
    pub w: f32,
    pub h: f32,
}

impl Rect {
    fn lerp(a: Rect, b: Rect, t: f32) -> Rect {
        let mix = |p: f32, q: f32| p + (q - p) * t;
        Rect {
            x: mix(a.x, b.x),
            y: mix(a.y, b.y),
            w: mix(a.w, b.w),
            h: mix(a.h, b.h),
        }
    }
}

/// What a track follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Slot {
    Body(u8),
    RightHand(u8),
    LeftHand(u8),
    Box,
}

impl Slot {
    /// The slots in L13 order: person1 body, right hand, left hand, …, person4 left hand, box.
    pub const ALL: [Slot; 13] = [
        Slot::Body(1),
        Slot::RightHand(1),
        Slot::LeftHand(1),
        Slot::Body(2),
        Slot::RightHand(2),
        Slot::LeftHand(2),
        Slot::Body(3),
        Slot::RightHand(3),
        Slot::LeftHand(3),
        Slot::Body(4),
        Slot::RightHand(4),
        Slot::LeftHand(4),
        Slot::Box,
    ];

    pub fn name(self) -> String {
        match self {
            Slot::Body(p) => format!("person{p}.body"),
            Slot::RightHand(p) => format!("person{p}.right_hand"),
            Slot::LeftHand(p) => format!("person{p}.left_hand"),
            Slot::Box => "box".into(),
        }
    }

    pub fn parse(name: &str) -> Option<Slot> {
        Slot::ALL.into_iter().find(|s| s.name() == name)
    }

    /// The slot as people read it ("person 1, right hand"); `name` is the code files and
    /// the API use.
    pub fn title(self) -> String {
        match self {
            Slot::Body(p) => format!("person {p}, body"),
            Slot::RightHand(p) => format!("person {p}, right hand"),
            Slot::LeftHand(p) => format!("person {p}, left hand"),
            Slot::Box => "the box".into(),
        }
    }

    /// The person whose body or hand this is (none for the box).
    pub fn person(self) -> Option<u8> {
        match self {
            Slot::Body(p) | Slot::RightHand(p) | Slot::LeftHand(p) => Some(p),
            Slot::Box => None,
        }
    }

    pub fn index(self) -> usize {
        Slot::ALL
            .iter()
            .position(|s| *s == self)
            .expect("every slot is listed")
    }
}

/// A keyframe: the box from this frame on, or `outside` (not visible from this frame on).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Keyframe {
    pub frame: u32,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub outside: bool,
    #[serde(default, skip_serializing_if = "Option::is_none", flatten)]
    pub rect: Option<Rect>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Track {
    /// `person1.body` … `person4.left_hand`, or `box`.
    pub slot: String,
    pub keyframes: Vec<Keyframe>,
}

impl Track {
    /// The box at `frame`: linear between two visible keyframes, held after the last one,
    /// none before the first or from an `outside` keyframe until the next keyframe.
    pub fn at(&self, frame: u32) -> Option<Rect> {
        let i = self.keyframes.partition_point(|k| k.frame <= frame);
        let current = self.keyframes.get(i.checked_sub(1)?)?;
        if current.outside {
            return None;
        }
        let here = current.rect?;
        match self.keyframes.get(i) {
            Some(next) if !next.outside => {
                let there = next.rect?;
                let t = (frame - current.frame) as f32 / (next.frame - current.frame) as f32;
                Some(Rect::lerp(here, there, t))
            }
            _ => Some(here),
        }
    }
}

/// The 7 state values of a person, in the features' order (docs/ARCHITECTURE.md).
pub const STATE_NAMES: [&str; 7] = [
    "present",
    "distance_m",
    "waving",
    "pointing",
    "speaking",
    "angle_deg",
    "movement",
];

/// A person's social state from `frame` until the next state keyframe (docs/ARCHITECTURE.md's 7
/// features). `present` left out means "the body track is visible".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct StateKeyframe {
    pub frame: u32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub present: Option<bool>,
    #[serde(default)]
    pub distance_m: f32,
    #[serde(default)]
    pub waving: bool,
    #[serde(default)]
    pub pointing: bool,
    #[serde(default)]
    pub speaking: bool,
    #[serde(default)]
    pub angle_deg: f32,
    /// 0 standing, 1 entering, 2 leaving.
    #[serde(default)]
    pub movement: u8,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct PersonStates {
    /// 1 to 4.
    pub person: u8,
    pub keyframes: Vec<StateKeyframe>,
}

impl PersonStates {
    pub fn at(&self, frame: u32) -> Option<&StateKeyframe> {
        let i = self.keyframes.partition_point(|k| k.frame <= frame);
        self.keyframes.get(i.checked_sub(1)?)
    }
}

/// The scene document of one video.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Scene {
    #[serde(default)]
    pub tracks: Vec<Track>,
    #[serde(default)]
    pub states: Vec<PersonStates>,
}

/// A small change for autosave: one keyframe or state keyframe set (added or replaced at
/// its frame) or deleted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(tag = "op", rename_all = "snake_case")]
pub enum Edit {
    SetKeyframe { slot: String, keyframe: Keyframe },
    DeleteKeyframe { slot: String, frame: u32 },
    SetState { person: u8, keyframe: StateKeyframe },
    DeleteState { person: u8, frame: u32 },
}

impl Scene {
    /// Applies one edit; [`Scene::validate`] checks the result.
    pub fn apply(&mut self, edit: Edit) -> Result<(), SceneError> {
        match edit {
            Edit::SetKeyframe { slot, keyframe } => {
                let track = match self.tracks.iter_mut().position(|t| t.slot == slot) {
                    Some(i) => &mut self.tracks[i],
                    None => {
                        self.tracks.push(Track {
                            slot,
                            keyframes: Vec::new(),
                        });
                        self.tracks.last_mut().expect("just pushed")
                    }
                };
                track.keyframes.retain(|k| k.frame != keyframe.frame);
                track.keyframes.push(keyframe);
                track.keyframes.sort_by_key(|k| k.frame);
            }
            Edit::DeleteKeyframe { slot, frame } => {
                let track = self
                    .tracks
                    .iter_mut()
                    .find(|t| t.slot == slot)
                    .ok_or_else(|| problem(&slot, "no such track"))?;
                let before = track.keyframes.len();
                track.keyframes.retain(|k| k.frame != frame);
                if track.keyframes.len() == before {
                    return Err(problem(slot, format!("no keyframe at frame {frame}")));
                }
            }
            Edit::SetState { person, keyframe } => {
                let states = match self.states.iter_mut().position(|s| s.person == person) {
                    Some(i) => &mut self.states[i],
                    None => {
                        self.states.push(PersonStates {
                            person,
                            keyframes: Vec::new(),
                        });
                        self.states.last_mut().expect("just pushed")
                    }
                };
                states.keyframes.retain(|k| k.frame != keyframe.frame);
                states.keyframes.push(keyframe);
                states.keyframes.sort_by_key(|k| k.frame);
            }
            Edit::DeleteState { person, frame } => {
                let at = format!("person {person}");
                let states = self
                    .states
                    .iter_mut()
                    .find(|s| s.person == person)
                    .ok_or_else(|| problem(&at, "has no states"))?;
                let before = states.keyframes.len();
                states.keyframes.retain(|k| k.frame != frame);
                if states.keyframes.len() == before {
                    return Err(problem(
                        at,
                        format!("has no state keyframe at frame {frame}"),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The first problem of a refused document, with where it is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{at}: {message}")]
pub struct SceneError {
    pub at: String,
    pub message: String,
}

fn problem(at: impl Into<String>, message: impl Into<String>) -> SceneError {
    SceneError {
        at: at.into(),
        message: message.into(),
    }
}

impl Scene {
    /// Checks the document against its video and sorts keyframes by frame. A bad document
    /// is refused whole, naming the first problem.
    pub fn validate(
        mut self,
        width: f32,
        height: f32,
        frame_count: u32,
    ) -> Result<Scene, SceneError> {
        let mut seen = std::collections::HashSet::new();
        for (ti, track) in self.tracks.iter_mut().enumerate() {
            let at = format!("tracks[{ti}]");
            let slot = Slot::parse(&track.slot)
                .ok_or_else(|| problem(&at, format!("unknown slot '{}'", track.slot)))?;
            if !seen.insert(slot) {
                return Err(problem(&at, format!("a second track for {}", track.slot)));
            }
            track.keyframes.sort_by_key(|k| k.frame);
            for (ki, k) in track.keyframes.iter().enumerate() {
                let at = format!("{at}.keyframes[{ki}] (frame {})", k.frame);
                if k.frame >= frame_count {
                    return Err(problem(
                        at,
                        format!("the video has frames 0 to {}", frame_count - 1),
                    ));
                }
                if ki > 0 && track.keyframes[ki - 1].frame == k.frame {
                    return Err(problem(at, "two keyframes on one frame"));
                }
                match (k.outside, k.rect) {
                    (true, _) => {}
                    (false, None) => {
                        return Err(problem(
                            at,
                            "a keyframe needs a box (x, y, w, h) or outside",
                        ));
                    }
                    (false, Some(r)) => {
                        let finite = [r.x, r.y, r.w, r.h].iter().all(|v| v.is_finite());
                        if !finite
                            || r.w <= 0.0
                            || r.h <= 0.0
                            || r.x < 0.0
                            || r.y < 0.0
                            || r.x + r.w > width + 0.5
                            || r.y + r.h > height + 0.5
                        {
                            return Err(problem(
                                at,
                                format!("the box must lie inside the {width}×{height} frame"),
                            ));
                        }
                    }
                }
            }
        }
        let mut people = std::collections::HashSet::new();
        for (pi, person) in self.states.iter_mut().enumerate() {
            let at = format!("states[{pi}]");
            if !(1..=4).contains(&person.person) || !people.insert(person.person) {
                return Err(problem(&at, "person must be 1 to 4, each once"));
            }
            person.keyframes.sort_by_key(|k| k.frame);
            for (ki, k) in person.keyframes.iter().enumerate() {
                let at = format!("{at}.keyframes[{ki}] (frame {})", k.frame);
                if k.frame >= frame_count {
                    return Err(problem(
                        at,
                        format!("the video has frames 0 to {}", frame_count - 1),
                    ));
                }
                if !(k.distance_m.is_finite() && k.distance_m >= 0.0) {
                    return Err(problem(at, "distance_m must be 0 or more"));
                }
                if !(-180.0..=180.0).contains(&k.angle_deg) {
                    return Err(problem(at, "angle_deg must be between -180 and 180"));
                }
                if k.movement > 2 {
                    return Err(problem(
                        at,
                        "movement must be 0 (standing), 1 (entering) or 2 (leaving)",
                    ));
                }
            }
        }
        Ok(self)
    }

    pub fn track(&self, slot: Slot) -> Option<&Track> {
        let name = slot.name();
        self.tracks.iter().find(|t| t.slot == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kf(frame: u32, x: f32) -> Keyframe {
        Keyframe {
            frame,
            outside: false,
            rect: Some(Rect {
                x,
                y: 10.0,
                w: 100.0,
                h: 200.0,
            }),
        }
    }

    #[test]
    fn boxes_move_linearly_between_keyframes_and_hold_after_the_last() {
        let t = Track {
            slot: "person1.body".into(),
            keyframes: vec![kf(0, 0.0), kf(30, 300.0)],
        };
        assert_eq!(t.at(15).unwrap().x, 150.0, "halfway at frame 15");
        assert_eq!(t.at(30).unwrap().x, 300.0);
        assert_eq!(t.at(3000).unwrap().x, 300.0, "held after the last keyframe");
    }

    #[test]
    fn outside_ends_a_track_until_its_next_keyframe() {
        let out = Keyframe {
            frame: 10,
            outside: true,
            rect: None,
        };
        let t = Track {
            slot: "box".into(),
            keyframes: vec![kf(5, 0.0), out, kf(20, 50.0)],
        };
        assert_eq!(t.at(4), None, "nothing before the first keyframe");
        assert_eq!(
            t.at(9).unwrap().x,
            0.0,
            "an outside keyframe next: hold, no interpolation"
        );
        assert_eq!(t.at(10), None);
        assert_eq!(t.at(19), None);
        assert_eq!(t.at(20).unwrap().x, 50.0);
    }

    #[test]
    fn a_bad_document_is_refused_with_the_first_problem_named() {
        let ok = Scene {
            tracks: vec![Track {
                slot: "person2.left_hand".into(),
                keyframes: vec![kf(30, 0.0), kf(0, 10.0)],
            }],
            states: vec![],
        };
        let sorted = ok.validate(1920.0, 1080.0, 3600).unwrap();
        assert_eq!(
            sorted.tracks[0].keyframes[0].frame, 0,
            "keyframes are sorted"
        );
        let cases = [
            (
                Scene {
                    tracks: vec![Track {
                        slot: "person5.body".into(),
                        keyframes: vec![],
                    }],
                    states: vec![],
                },
                "tracks[0]: unknown slot 'person5.body'",
            ),
            (
                Scene {
                    tracks: vec![Track {
                        slot: "box".into(),
                        keyframes: vec![kf(3600, 0.0)],
                    }],
                    states: vec![],
                },
                "tracks[0].keyframes[0] (frame 3600): the video has frames 0 to 3599",
            ),
            (
                Scene {
                    tracks: vec![Track {
                        slot: "box".into(),
                        keyframes: vec![kf(0, 1900.0)],
                    }],
                    states: vec![],
                },
                "tracks[0].keyframes[0] (frame 0): the box must lie inside the 1920×1080 frame",
            ),
        ];
        for (scene, message) in cases {
            assert_eq!(
                scene
                    .validate(1920.0, 1080.0, 3600)
                    .unwrap_err()
                    .to_string(),
                message
            );
        }
        let state = |angle: f32, movement: u8| StateKeyframe {
            frame: 0,
            present: None,
            distance_m: 1.0,
            waving: false,
            pointing: false,
            speaking: false,
            angle_deg: angle,
            movement,
        };
        let bad_angle = Scene {
            tracks: vec![],
            states: vec![PersonStates {
                person: 1,
                keyframes: vec![state(190.0, 0)],
            }],
        };
        assert!(
            bad_angle
                .validate(1920.0, 1080.0, 3600)
                .unwrap_err()
                .message
                .contains("angle_deg")
        );
        let bad_movement = Scene {
            tracks: vec![],
            states: vec![PersonStates {
                person: 1,
                keyframes: vec![state(0.0, 3)],
            }],
        };
        assert!(
            bad_movement
                .validate(1920.0, 1080.0, 3600)
                .unwrap_err()
                .message
                .contains("movement")
        );
    }

    #[test]
    fn keyframes_read_and_write_as_flat_json() {
        let k: Keyframe =
            serde_json::from_str(r#"{"frame": 3, "x": 1, "y": 2, "w": 3, "h": 4}"#).unwrap();
        assert_eq!(
            k.rect,
            Some(Rect {
                x: 1.0,
                y: 2.0,
                w: 3.0,
                h: 4.0
            })
        );
        let out: Keyframe = serde_json::from_str(r#"{"frame": 9, "outside": true}"#).unwrap();
        assert!(out.outside && out.rect.is_none());
        assert_eq!(
            serde_json::to_string(&out).unwrap(),
            r#"{"frame":9,"outside":true}"#
        );
    }

    #[test]
    fn edits_set_replace_and_delete_keyframes() {
        let mut scene = Scene::default();
        scene
            .apply(Edit::SetKeyframe {
                slot: "box".into(),
                keyframe: kf(30, 5.0),
            })
            .unwrap();
        scene
            .apply(Edit::SetKeyframe {
                slot: "box".into(),
                keyframe: kf(0, 1.0),
            })
            .unwrap();
        scene
            .apply(Edit::SetKeyframe {
                slot: "box".into(),
                keyframe: kf(30, 9.0),
            })
            .unwrap();
        assert_eq!(
            scene.tracks[0]
                .keyframes
                .iter()
                .map(|k| (k.frame, k.rect.unwrap().x))
                .collect::<Vec<_>>(),
            [(0, 1.0), (30, 9.0)]
        );
        scene
            .apply(Edit::DeleteKeyframe {
                slot: "box".into(),
                frame: 0,
            })
            .unwrap();
        assert_eq!(
            scene
                .apply(Edit::DeleteKeyframe {
                    slot: "box".into(),
                    frame: 0
                })
                .unwrap_err()
                .message,
            "no keyframe at frame 0"
        );
        let edit: Edit =
            serde_json::from_str(r#"{"op": "delete_state", "person": 2, "frame": 4}"#).unwrap();
        assert_eq!(
            scene.apply(edit).unwrap_err().to_string(),
            "person 2: has no states"
        );
    }

    #[test]
    fn slots_come_in_l13_order() {
        assert_eq!(
            Slot::ALL.iter().map(|s| s.name()).collect::<Vec<_>>()[..4],
            [
                "person1.body",
                "person1.right_hand",
                "person1.left_hand",
                "person2.body"
            ]
        );
        assert_eq!(Slot::parse("box"), Some(Slot::Box));
        assert_eq!(Slot::Box.index(), 12);
    }
}
