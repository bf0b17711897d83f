//! CVAT "for video 1.1" XML, so labs can bring annotation done in CVAT and take ours back.
//! Import keeps each box track's `keyframe="1"` boxes (CVAT's own importer does the same and
//! re-interpolates), honours `outside`, maps CVAT's free label names to our slots, and
//! reports what it skipped. Notes on the format: `../shared/cvat-samples/FORMAT.md`.

use std::collections::BTreeMap;

use quick_xml::Reader;
use quick_xml::events::{BytesStart, Event};

use super::{Keyframe, Rect, Scene, Slot, Track};

/// A track as CVAT wrote it.
#[derive(Debug, Clone, PartialEq)]
pub struct CvatTrack {
    pub id: String,
    pub label: String,
    /// (frame, outside, xtl, ytl, xbr, ybr) of the keyframe boxes.
    pub keyframes: Vec<(u32, bool, [f32; 4])>,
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
    let mut reader = Reader::from_str(xml);
    let mut tracks = Vec::new();
    let mut depth_in_track = 0usize;
    let mut saw_annotations = false;
    loop {
        let event = reader.read_event().map_err(|e| {
            CvatError::NotCvat(format!("at byte {}: {e}", reader.buffer_position()))
        })?;
        let (e, empty) = match &event {
            Event::Start(e) => (e, false),
            Event::Empty(e) => (e, true),
            Event::End(_) => {
                depth_in_track = depth_in_track.saturating_sub(1);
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
                    track.keyframes.push((
                        frame,
                        flag("outside"),
                        [num("xtl"), num("ytl"), num("xbr"), num("ybr")],
                    ));
                }
            }
            _ if depth_in_track == 1 => {
                if let Some(t) = tracks.last_mut() {
                    if name != "attribute" {
                        t.other_shapes += 1;
                    }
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

/// What an import did not take.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, utoipa::ToSchema)]
pub struct ImportReport {
    pub imported_tracks: usize,
    /// One line per track or shape left out, with the reason.
    pub skipped: Vec<String>,
}

/// Builds the tracks of a scene from CVAT tracks, mapped by track id or label (the id wins),
/// falling back to [`guess_slot`] on the label. States are not in CVAT and stay as they were.
pub fn to_tracks(
    cvat: &[CvatTrack],
    mapping: &BTreeMap<String, String>,
) -> (Vec<Track>, ImportReport) {
    let mut report = ImportReport::default();
    let mut by_slot: BTreeMap<Slot, Track> = BTreeMap::new();
    for t in cvat {
        let chosen = mapping
            .get(&t.id)
            .or_else(|| mapping.get(&t.label))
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
            .map(|&(frame, outside, [xtl, ytl, xbr, ybr])| Keyframe {
                frame,
                outside,
                rect: (!outside).then_some(Rect {
                    x: xtl,
                    y: ytl,
                    w: xbr - xtl,
                    h: ybr - ytl,
                }),
            })
            .collect();
        by_slot.insert(
            slot,
            Track {
                slot: slot.name(),
                keyframes,
            },
        );
        report.imported_tracks += 1;
    }
    (by_slot.into_values().collect(), report)
}

/// The scene's tracks as CVAT for video 1.1: every keyframe as a `keyframe="1"` box.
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
    for t in &scene.tracks {
        let _ = writeln!(
            out,
            "        <label><name>{}</name><attributes></attributes></label>",
            t.slot
        );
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
        let mut last = None;
        for k in &t.keyframes {
            let r = k.rect.or(last).unwrap_or(Rect {
                x: 0.0,
                y: 0.0,
                w: 1.0,
                h: 1.0,
            });
            let _ = writeln!(
                out,
                "    <box frame=\"{}\" keyframe=\"1\" outside=\"{}\" occluded=\"0\" xtl=\"{:.2}\" ytl=\"{:.2}\" xbr=\"{:.2}\" ybr=\"{:.2}\" z_order=\"0\"></box>",
                k.frame,
                u8::from(k.outside),
                r.x,
                r.y,
                r.x + r.w,
                r.y + r.h
            );
            last = k.rect.or(last);
        }
        out.push_str("  </track>\n");
    }
    out.push_str("</annotations>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(name: &str) -> String {
        std::fs::read_to_string(format!(
            "{}/../shared/cvat-samples/{name}",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap()
    }

    #[test]
    fn real_exports_read_their_keyframes_and_outside() {
        let tracks = parse(&sample("mmaaz60-cvat_id_switch_solution__annotations.xml")).unwrap();
        assert_eq!(tracks.len(), 2);
        assert!(
            tracks
                .iter()
                .all(|t| t.label == "head" && !t.keyframes.is_empty())
        );
        assert!(
            tracks.iter().any(|t| t.keyframes.iter().any(|k| k.1)),
            "an outside keyframe"
        );
        let datumaro = parse(&sample(
            "openvinotoolkit-datumaro__for_video__annotations.xml",
        ))
        .unwrap();
        assert!(!datumaro.is_empty());
        assert_eq!(
            parse(&sample("AmnyamNyam-CVAT_Visualisation__annotations.xml")).unwrap_err(),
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
        let tracks = parse(&sample("mmaaz60-cvat_id_switch_solution__annotations.xml")).unwrap();
        let (none, report) = to_tracks(&tracks, &BTreeMap::new());
        assert!(none.is_empty() && report.skipped.len() == 2, "{report:?}");
        let mapping = BTreeMap::from([
            (tracks[0].id.clone(), "person1.body".to_owned()),
            (tracks[1].id.clone(), "person2.body".to_owned()),
        ]);
        let (ours, report) = to_tracks(&tracks, &mapping);
        assert_eq!((ours.len(), report.imported_tracks), (2, 2));
    }

    #[test]
    fn our_export_reads_back_to_the_same_tracks() {
        let scene = Scene {
            tracks: vec![Track {
                slot: "person1.body".into(),
                keyframes: vec![
                    Keyframe {
                        frame: 0,
                        outside: false,
                        rect: Some(Rect {
                            x: 10.0,
                            y: 20.0,
                            w: 30.0,
                            h: 40.0,
                        }),
                    },
                    Keyframe {
                        frame: 30,
                        outside: false,
                        rect: Some(Rect {
                            x: 50.0,
                            y: 20.0,
                            w: 30.0,
                            h: 40.0,
                        }),
                    },
                    Keyframe {
                        frame: 40,
                        outside: true,
                        rect: None,
                    },
                ],
            }],
            states: vec![],
        };
        let xml = export(&scene, 320, 180, 60);
        let (back, report) = to_tracks(&parse(&xml).unwrap(), &BTreeMap::new());
        assert_eq!(report.imported_tracks, 1);
        assert_eq!(back, scene.tracks);
    }
}
