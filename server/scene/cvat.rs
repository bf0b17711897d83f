//! CVAT "for video 1.1" XML, so labs can bring annotation done in CVAT and take ours back.
//! Import keeps each box track's `keyframe="1"` boxes (CVAT's own importer does the same and
//! re-interpolates), honours `outside`, maps CVAT's free label names to our slots, and
//! reports what it skipped. Notes on the format: `docs/formats/cvat-video.md`.

use std::collections::BTreeMap;

use quick_xml::Reader;
use quick_xml::events::{BytesStart, Event};

use super::{Keyframe, PersonStates, Rect, STATE_NAMES, Scene, Slot, StateKeyframe, Track};

/// A keyframe box as CVAT wrote it.
#[derive(Debug, Clone, PartialEq)]
pub struct CvatBox {
    pub frame: u32,
    pub outside: bool,
    /// xtl, ytl, xbr, ybr.
    pub corners: [f32; 4],
    /// The box's `<attribute name="…">value</attribute>` children.
    pub attributes: Vec<(String, String)>,
}

/// A track as CVAT wrote it.
#[derive(Debug, Clone, PartialEq)]
pub struct CvatTrack {
    pub id: String,
    pub label: String,
    pub keyframes: Vec<CvatBox>,
    /// Non-box shapes (polygons, points, skeletons …) in the track.
    pub other_shapes: usize,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CvatError {
    #[error("this is a \"CVAT for images\" export; in CVAT choose Export → \"CVAT for video 1.1\"")]
    ForImages,
    #[error("this is not a CVAT XML export: {0}")]
    NotCvat(String),
}

fn attr(e: &BytesStart, name: &str) -> Option<String> {
    e.attributes()
        .flatten()
        .find(|a| a.key.as_ref() == name)
        .and_then(|a| {
            a.normalized_value(quick_xml::XmlVersion::Implicit1_0)
                .ok()
                .map(|v| v.into_owned())
        })
}

/// Reads the tracks of a CVAT for video export.
pub fn parse(xml: &str) -> Result<Vec<CvatTrack>, CvatError> {
    parse_reader(xml.as_bytes())
}

/// Reads the tracks of a CVAT for video export as a stream: only the tracks read so far are
/// held, never the document (exports of long videos run to hundreds of megabytes), and no
/// one piece of it (a text, a comment) beyond [`super::xml_guard::MAX_PIECE_BYTES`].
pub fn parse_reader(input: impl std::io::BufRead) -> Result<Vec<CvatTrack>, CvatError> {
    let guarded = super::xml_guard::Guarded::new(input, super::xml_guard::MAX_PIECE_BYTES);
    let mut reader = Reader::from_reader(std::io::BufReader::new(guarded));
    let mut buf = Vec::new();
    let mut tracks: Vec<CvatTrack> = Vec::new();
    let mut depth_in_track = 0usize;
    let mut saw_annotations = false;
    // The name of a keyframe box's attribute whose text comes next.
    let mut attribute: Option<String> = None;
    let mut in_keyframe = false;
    loop {
        buf.clear();
        let event = reader.read_event_into(&mut buf).map_err(|e| {
            CvatError::NotCvat(format!("at byte {}: {e}", reader.buffer_position()))
        })?;
        let (e, empty) = match &event {
            Event::Start(e) => (e, false),
            Event::Empty(e) => (e, true),
            Event::End(_) => {
                depth_in_track = depth_in_track.saturating_sub(1);
                continue;
            }
            Event::Text(t) => {
                if let (Some(name), Some(track)) = (attribute.take(), tracks.last_mut()) {
                    let value = t.xml10_content().trim().to_owned();
                    if let Some(b) = track.keyframes.last_mut() {
                        b.attributes.push((name, value));
                    }
                }
                continue;
            }
            Event::Eof => break,
            _ => continue,
        };
        let name = e.local_name();
        let name: &str = name.as_ref();
        match name {
            "annotations" => saw_annotations = true,
            "image" if depth_in_track == 0 => return Err(CvatError::ForImages),
            // Only top-level tracks: nested ones are a skeleton's elements.
            "track" if depth_in_track == 0 => tracks.push(CvatTrack {
                id: attr(e, "id").unwrap_or_default(),
                label: attr(e, "label").unwrap_or_default(),
                keyframes: Vec::new(),
                other_shapes: 0,
            }),
            "box" if depth_in_track == 1 => {
                let track = tracks.last_mut().expect("a box inside a track");
                let flag = |n: &str| attr(e, n).is_some_and(|v| v == "1");
                if flag("keyframe") {
                    let num = |n: &str| {
                        attr(e, n)
                            .and_then(|v| v.parse::<f32>().ok())
                            .unwrap_or(0.0)
                    };
                    let frame = attr(e, "frame")
                        .and_then(|v| v.parse().ok())
                        .ok_or_else(|| CvatError::NotCvat("a box without a frame".into()))?;
                    track.keyframes.push(CvatBox {
                        frame,
                        outside: flag("outside"),
                        corners: [num("xtl"), num("ytl"), num("xbr"), num("ybr")],
                        attributes: Vec::new(),
                    });
                    in_keyframe = !empty;
                } else {
                    in_keyframe = false;
                }
            }
            "attribute" if depth_in_track == 2 && in_keyframe => {
                attribute = attr(e, "name");
            }
            _ if depth_in_track == 1 => {
                if let Some(t) = tracks.last_mut()
                    && name != "attribute"
                {
                    t.other_shapes += 1;
                }
            }
            _ => {}
        }
        if !empty && (depth_in_track > 0 || name == "track") {
            depth_in_track += 1;
        }
    }
    if !saw_annotations {
        return Err(CvatError::NotCvat("no <annotations> element".into()));
    }
    Ok(tracks)
}

/// Our slot for a CVAT label or track name, when the name says it: "person 2 right hand",
/// "p3_left_hand", "Person1-body", "box".
pub fn guess_slot(name: &str) -> Option<Slot> {
    let n = name.to_lowercase().replace(['_', '-', '.'], " ");
    if n.split_whitespace().any(|w| w == "box") {
        return Some(Slot::Box);
    }
    let person = n
        .chars()
        .filter(|c| c.is_ascii_digit())
        .collect::<String>()
        .parse::<u8>()
        .ok()
        .filter(|p| (1..=4).contains(p))?;
    let words: Vec<&str> = n.split_whitespace().collect();
    let has = |w: &str| words.iter().any(|x| x.contains(w));
    Some(match (has("right"), has("left"), has("hand")) {
        (true, _, _) => Slot::RightHand(person),
        (_, true, _) => Slot::LeftHand(person),
        (_, _, true) => return None,
        _ => Slot::Body(person),
    })
}

/// The mapping value that leaves a track out (instead of guessing its slot).
pub const SKIP: &str = "skip";

/// What an import did not take.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, utoipa::ToSchema)]
pub struct ImportReport {
    pub imported_tracks: usize,
    /// One line per track or shape left out, with the reason.
    pub skipped: Vec<String>,
}

fn truth(v: &str) -> Option<bool> {
    match v.to_lowercase().as_str() {
        "true" | "1" | "yes" => Some(true),
        "false" | "0" | "no" | "" => Some(false),
        _ => None,
    }
}

/// A person's states from the attributes of their body track's keyframe boxes, named as
/// [`STATE_NAMES`] (CVAT's names are free, so `distance` and `angle` are taken too). An
/// attribute a box leaves out keeps its last value (CVAT users complain that theirs do not).
fn states_of(person: u8, boxes: &[CvatBox]) -> Option<PersonStates> {
    let mut keyframes: Vec<StateKeyframe> = Vec::new();
    let mut current = StateKeyframe {
        frame: 0,
        present: None,
        distance_m: 0.0,
        waving: false,
        pointing: false,
        speaking: false,
        angle_deg: 0.0,
        movement: 0,
    };
    for b in boxes {
        let mut any = false;
        for (name, value) in &b.attributes {
            let name = match name.to_lowercase().as_str() {
                "distance" => "distance_m".to_owned(),
                "angle" => "angle_deg".to_owned(),
                other => other.to_owned(),
            };
            let num = value.parse::<f32>().ok();
            let known = match name.as_str() {
                "present" => truth(value).map(|v| current.present = Some(v)),
                "distance_m" => num.map(|v| current.distance_m = v),
                "waving" => truth(value).map(|v| current.waving = v),
                "pointing" => truth(value).map(|v| current.pointing = v),
                "speaking" => truth(value).map(|v| current.speaking = v),
                "angle_deg" => num.map(|v| current.angle_deg = v),
                "movement" => match value.to_lowercase().as_str() {
                    "0" | "standing" => Some(0),
                    "1" | "entering" => Some(1),
                    "2" | "leaving" => Some(2),
                    _ => None,
                }
                .map(|v| current.movement = v),
                _ => None,
            };
            any |= known.is_some();
        }
        let same = keyframes.last().is_some_and(|last| {
            StateKeyframe {
                frame: b.frame,
                ..*last
            } == StateKeyframe {
                frame: b.frame,
                ..current
            }
        });
        if any && !same {
            keyframes.push(StateKeyframe {
                frame: b.frame,
                ..current
            });
        }
    }
    (!keyframes.is_empty()).then_some(PersonStates { person, keyframes })
}

/// What an import makes of a CVAT file: tracks, and the states of the persons whose body
/// track carries state attributes.
pub struct Imported {
    pub tracks: Vec<Track>,
    pub states: Vec<PersonStates>,
    pub report: ImportReport,
    /// The labels of the file's tracks that no slot was found for, each once.
    pub unmatched: Vec<String>,
}

/// An import that would take no track: it would empty the scene, so it is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", nothing_imported(.unmatched))]
pub struct NothingImported {
    pub unmatched: Vec<String>,
}

fn nothing_imported(unmatched: &[String]) -> String {
    if unmatched.is_empty() {
        "the file has no box track to import; the scene is left as it was".to_owned()
    } else {
        format!(
            "no track of the file matched a slot (labels {}): map them to slots; the scene \
             is left as it was",
            unmatched.join(", ")
        )
    }
}

impl Imported {
    /// The scene with these tracks, and these persons' states in place of theirs; refused
    /// when no track was taken (the scene would be emptied).
    pub fn into_scene(self, mut scene: Scene) -> Result<(Scene, ImportReport), NothingImported> {
        if self.report.imported_tracks == 0 {
            return Err(NothingImported {
                unmatched: self.unmatched,
            });
        }
        scene.tracks = self.tracks;
        for s in self.states {
            scene.states.retain(|x| x.person != s.person);
            scene.states.push(s);
        }
        scene.states.sort_by_key(|s| s.person);
        Ok((scene, self.report))
    }
}

/// Builds the tracks of a scene from CVAT tracks, mapped by track id or label (the id wins),
/// falling back to [`guess_slot`] on the label; body tracks' state attributes become the
/// person's states.
pub fn import(cvat: &[CvatTrack], mapping: &BTreeMap<String, String>) -> Imported {
    let mut report = ImportReport::default();
    let mut states = Vec::new();
    let mut unmatched: Vec<String> = Vec::new();
    let mut by_slot: BTreeMap<Slot, Track> = BTreeMap::new();
    for t in cvat {
        let named = mapping.get(&t.id).or_else(|| mapping.get(&t.label));
        if named.is_some_and(|s| s == SKIP) {
            report
                .skipped
                .push(format!("track {} ({}): left out by choice", t.id, t.label));
            continue;
        }
        let chosen = named
            .and_then(|s| Slot::parse(s))
            .or_else(|| guess_slot(&t.label));
        if t.other_shapes > 0 {
            report.skipped.push(format!(
                "track {} ({}): {} shape(s) that are not boxes",
                t.id, t.label, t.other_shapes
            ));
        }
        let Some(slot) = chosen else {
            report.skipped.push(format!(
                "track {} ({}): no slot for this label; map it to one",
                t.id, t.label
            ));
            if !unmatched.contains(&t.label) {
                unmatched.push(t.label.clone());
            }
            continue;
        };
        if t.keyframes.is_empty() {
            continue;
        }
        if by_slot.contains_key(&slot) {
            report.skipped.push(format!(
                "track {} ({}): {} already has a track",
                t.id,
                t.label,
                slot.name()
            ));
            continue;
        }
        let keyframes = t
            .keyframes
            .iter()
            .map(|b| {
                let [xtl, ytl, xbr, ybr] = b.corners;
                Keyframe {
                    frame: b.frame,
                    outside: b.outside,
                    rect: (!b.outside).then_some(Rect {
                        x: xtl,
                        y: ytl,
                        w: xbr - xtl,
                        h: ybr - ytl,
                    }),
                }
            })
            .collect();
        if let Slot::Body(person) = slot
            && let Some(s) = states_of(person, &t.keyframes)
        {
            states.push(s);
        }
        by_slot.insert(
            slot,
            Track {
                slot: slot.name(),
                keyframes,
            },
        );
        report.imported_tracks += 1;
    }
    Imported {
        tracks: by_slot.into_values().collect(),
        states,
        report,
        unmatched,
    }
}

/// The scene's tracks as CVAT for video 1.1: every keyframe as a `keyframe="1"` box; a
/// person's states as attributes of their body's boxes, with a box added (on the
/// interpolated path, so nothing moves) wherever a state changes between keyframes.
pub fn export(scene: &Scene, width: u32, height: u32, frame_count: u32) -> String {
    use std::fmt::Write as _;
    let mut out = String::from(
        "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<annotations>\n  <version>1.1</version>\n  <meta>\n    <task>\n",
    );
    let _ = writeln!(
        out,
        "      <size>{frame_count}</size>\n      <mode>interpolation</mode>\n      <start_frame>0</start_frame>\n      <stop_frame>{}</stop_frame>\n      <labels>",
        frame_count.saturating_sub(1)
    );
    let states_of = |t: &Track| match Slot::parse(&t.slot) {
        Some(Slot::Body(p)) => scene.states.iter().find(|s| s.person == p),
        _ => None,
    };
    for t in &scene.tracks {
        let _ = write!(out, "        <label><name>{}</name><attributes>", t.slot);
        if states_of(t).is_some() {
            for name in STATE_NAMES {
                let _ = write!(
                    out,
                    "<attribute><name>{name}</name><mutable>True</mutable><input_type>text</input_type></attribute>"
                );
            }
        }
        out.push_str("</attributes></label>\n");
    }
    let _ = writeln!(
        out,
        "      </labels>\n      <original_size><width>{width}</width><height>{height}</height></original_size>\n    </task>\n  </meta>"
    );
    for (i, t) in scene.tracks.iter().enumerate() {
        let _ = writeln!(
            out,
            "  <track id=\"{i}\" label=\"{}\" source=\"manual\">",
            t.slot
        );
        let states = states_of(t);
        let mut frames: Vec<u32> = t.keyframes.iter().map(|k| k.frame).collect();
        if let Some(s) = states {
            frames.extend(s.keyframes.iter().map(|k| k.frame));
        }
        frames.sort_unstable();
        frames.dedup();
        let mut last = None;
        for frame in frames {
            // Keyframes are sorted by frame (Scene::validate): a search, not a scan, or a
            // track of 30,000 keyframes costs 30,000² steps.
            let key = t
                .keyframes
                .binary_search_by_key(&frame, |k| k.frame)
                .ok()
                .map(|i| &t.keyframes[i]);
            let rect = key.map_or_else(|| t.at(frame), |k| k.rect);
            let outside = rect.is_none();
            // CVAT wants coordinates even on an outside box: the last ones seen.
            let r = rect.or(last).unwrap_or(Rect {
                x: 0.0,
                y: 0.0,
                w: 1.0,
                h: 1.0,
            });
            let _ = write!(
                out,
                "    <box frame=\"{frame}\" keyframe=\"1\" outside=\"{}\" occluded=\"0\" xtl=\"{:.2}\" ytl=\"{:.2}\" xbr=\"{:.2}\" ybr=\"{:.2}\" z_order=\"0\">",
                u8::from(outside),
                r.x,
                r.y,
                r.x + r.w,
                r.y + r.h
            );
            if let Some(k) = states.and_then(|s| s.at(frame)) {
                let present = k.present.map_or(String::new(), |p| p.to_string());
                let values = [
                    present,
                    k.distance_m.to_string(),
                    k.waving.to_string(),
                    k.pointing.to_string(),
                    k.speaking.to_string(),
                    k.angle_deg.to_string(),
                    k.movement.to_string(),
                ];
                for (name, v) in STATE_NAMES.iter().zip(values) {
                    if !v.is_empty() {
                        let _ = write!(out, "<attribute name=\"{name}\">{v}</attribute>");
                    }
                }
            }
            out.push_str("</box>\n");
            last = rect.or(last);
        }
        out.push_str("  </track>\n");
    }
    out.push_str("</annotations>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A generated fixture (`fixtures/PROVENANCE.md`).
    fn sample(name: &str) -> String {
        std::fs::read_to_string(format!(
            "{}/fixtures/cvat/generated/{name}",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap()
    }

    #[test]
    fn an_import_that_matches_no_slot_is_refused_naming_the_labels() {
        let xml = r#"<annotations><track id="0" label="dog"><box frame="0" keyframe="1" outside="0" xtl="1" ytl="1" xbr="9" ybr="9"/></track><track id="1" label="cat"><box frame="0" keyframe="1" outside="0" xtl="1" ytl="1" xbr="9" ybr="9"/></track><track id="2" label="dog"><box frame="0" keyframe="1" outside="0" xtl="1" ytl="1" xbr="9" ybr="9"/></track></annotations>"#;
        let before = Scene {
            tracks: vec![Track {
                slot: "person1.body".into(),
                keyframes: vec![],
            }],
            states: vec![],
        };
        let refused = import(&parse(xml).unwrap(), &BTreeMap::new())
            .into_scene(before.clone())
            .unwrap_err();
        assert_eq!(refused.unmatched, ["dog", "cat"]);
        assert!(refused.to_string().contains("dog, cat"), "{refused}");
        // Mapped, the same file imports.
        let mapping = BTreeMap::from([("dog".to_owned(), "person1.right_hand".to_owned())]);
        let (scene, report) = import(&parse(xml).unwrap(), &mapping)
            .into_scene(before)
            .unwrap();
        assert_eq!(report.imported_tracks, 1);
        assert_eq!(scene.tracks[0].slot, "person1.right_hand");
    }

    #[test]
    fn real_exports_read_their_keyframes_and_outside() {
        let tracks = parse(&sample("head_tracks_elementtree.xml")).unwrap();
        assert_eq!(tracks.len(), 2);
        assert!(
            tracks
                .iter()
                .all(|t| t.label == "head" && !t.keyframes.is_empty())
        );
        assert!(
            tracks.iter().any(|t| t.keyframes.iter().any(|k| k.outside)),
            "an outside keyframe"
        );
        assert_eq!(
            tracks[0]
                .keyframes
                .iter()
                .map(|k| k.frame)
                .collect::<Vec<_>>(),
            [8, 18, 28, 38, 48, 58, 68, 74, 75, 80],
            "keyframe=\"0\" boxes are CVAT's interpolation, not read"
        );
        let ours = parse(&sample("scene_with_states.xml")).unwrap();
        assert_eq!(ours.len(), 2);
        assert_eq!(
            parse(&sample("for_images.xml")).unwrap_err(),
            CvatError::ForImages
        );
        assert!(matches!(
            parse("<html>no</html>").unwrap_err(),
            CvatError::NotCvat(_)
        ));
    }

    #[test]
    fn slots_are_guessed_from_names_and_mapped_explicitly() {
        assert_eq!(guess_slot("Person 2 right hand"), Some(Slot::RightHand(2)));
        assert_eq!(guess_slot("p3_left_hand"), Some(Slot::LeftHand(3)));
        assert_eq!(guess_slot("person1-body"), Some(Slot::Body(1)));
        assert_eq!(guess_slot("Box"), Some(Slot::Box));
        assert_eq!(guess_slot("head"), None);
        let tracks = parse(&sample("head_tracks_elementtree.xml")).unwrap();
        let none = import(&tracks, &BTreeMap::new());
        assert!(
            none.tracks.is_empty() && none.report.skipped.len() == 2,
            "{:?}",
            none.report
        );
        let mapping = BTreeMap::from([
            (tracks[0].id.clone(), "person1.body".to_owned()),
            (tracks[1].id.clone(), "person2.body".to_owned()),
        ]);
        let ours = import(&tracks, &mapping);
        assert_eq!((ours.tracks.len(), ours.report.imported_tracks), (2, 2));
    }

    #[test]
    fn our_export_reads_back_to_the_same_tracks_and_states() {
        let rect = |x: f32| {
            Some(Rect {
                x,
                y: 20.0,
                w: 30.0,
                h: 40.0,
            })
        };
        let key = |frame, outside, rect| Keyframe {
            frame,
            outside,
            rect,
        };
        let state = |frame, waving, distance_m| StateKeyframe {
            frame,
            present: None,
            distance_m,
            waving,
            pointing: false,
            speaking: true,
            angle_deg: -60.0,
            movement: 0,
        };
        let scene = Scene {
            tracks: vec![Track {
                slot: "person1.body".into(),
                keyframes: vec![
                    key(0, false, rect(10.0)),
                    key(30, false, rect(50.0)),
                    key(40, true, None),
                ],
            }],
            // A state change at frame 15, between two box keyframes.
            states: vec![PersonStates {
                person: 1,
                keyframes: vec![state(0, false, 3.0), state(15, true, 1.5)],
            }],
        };
        let xml = export(&scene, 320, 180, 60);
        let back = import(&parse(&xml).unwrap(), &BTreeMap::new());
        assert_eq!(back.report.imported_tracks, 1);
        let (scene_back, _) = back.into_scene(Scene::default()).unwrap();
        assert_eq!(scene_back.states, scene.states);
        // The added box at frame 15 lies on the interpolated path: the boxes do not move.
        let (a, b) = (&scene.tracks[0], &scene_back.tracks[0]);
        for k in 0..60 {
            match (a.at(k), b.at(k)) {
                (None, None) => {}
                (Some(p), Some(q)) => assert!((p.x - q.x).abs() < 0.01 && p.w == q.w, "frame {k}"),
                other => panic!("frame {k}: {other:?}"),
            }
        }
    }

    #[test]
    fn missing_attributes_carry_forward() {
        let xml = r#"<annotations><track id="0" label="Person 2 body">
            <box frame="0" keyframe="1" outside="0" xtl="1" ytl="1" xbr="9" ybr="9"><attribute name="speaking">true</attribute><attribute name="distance">2.5</attribute></box>
            <box frame="5" keyframe="0" outside="0" xtl="1" ytl="1" xbr="9" ybr="9"><attribute name="speaking">false</attribute></box>
            <box frame="10" keyframe="1" outside="0" xtl="2" ytl="1" xbr="10" ybr="9"><attribute name="waving">true</attribute></box>
        </track></annotations>"#;
        let got = import(&parse(xml).unwrap(), &BTreeMap::new());
        let s = &got.states[0];
        assert_eq!(s.person, 2);
        assert_eq!(s.keyframes.len(), 2, "the non-keyframe box is not read");
        let at10 = s.keyframes[1];
        assert!(
            at10.speaking && at10.waving && at10.distance_m == 2.5,
            "{at10:?}"
        );
    }
}
