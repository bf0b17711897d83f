//! The test files in `fixtures/` (`fixtures/PROVENANCE.md`), the opt-in corpus of real
//! files that may not be redistributed, and the writers of the generated fixtures.
//!
//! Generated fixtures are committed so that a reader can open them, and checked here to be
//! exactly what the project's writers write today; `GAZELAB_WRITE_FIXTURES=1 cargo test
//! fixtures` writes them again after a deliberate change of a writer.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use gazelab::eyelink::writer::{example_session, write_asc};
use gazelab::eyelink::{Message, Recording};

pub fn fixture_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

/// A file of `fixtures/`, which every clone has.
pub fn fixture(name: &str) -> Vec<u8> {
    let path = fixture_path(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Where the opt-in corpus of real files lives: EyeLink files in the folder that
/// `GAZELAB_EYELINK_CORPUS` names, CVAT exports in `GAZELAB_CVAT_CORPUS`.
#[derive(Clone, Copy)]
pub enum Corpus {
    EyeLink,
    Cvat,
}

impl Corpus {
    fn variable(self) -> &'static str {
        match self {
            Corpus::EyeLink => "GAZELAB_EYELINK_CORPUS",
            Corpus::Cvat => "GAZELAB_CVAT_CORPUS",
        }
    }

    /// The corpus folder, or `None` (said on stderr) when the variable is not set: the
    /// corpus tests then check only what the fixtures can show.
    pub fn folder(self, test: &str) -> Option<PathBuf> {
        match std::env::var_os(self.variable()) {
            Some(dir) => Some(PathBuf::from(dir)),
            None => {
                eprintln!(
                    "{test}: {} is not set, the real-file corpus is not read",
                    self.variable()
                );
                None
            }
        }
    }

    /// A file of the corpus; a set variable whose folder lacks it fails the test.
    pub fn file(self, test: &str, name: &str) -> Option<Vec<u8>> {
        let path = self.folder(test)?.join(name);
        Some(std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())))
    }
}

/// A right-eye 500 Hz session of two blocks (3 s and 2 s), each with its own
/// `VIDEO_START` and blinks: the shape of a lab's monocular export.
pub fn two_block_session() -> Recording {
    let mut rec = example_session(2.0, 500.0, 30.0);
    let mut first = rec.blocks.remove(0);
    first.left = None;
    let mut second = first.clone();
    let shift = 60_000.0;
    second.start += shift;
    second.end = second.end.map(|t| t + shift);
    for t in &mut second.time {
        *t += shift;
    }
    for e in &mut second.blinks {
        e.start += shift;
        e.end += shift;
    }
    // The second block stops after 2 s, so the two blocks differ.
    let keep = 1000;
    let track = second.right.as_mut().unwrap();
    for v in [&mut track.x, &mut track.y, &mut track.pupil] {
        v.truncate(keep);
    }
    second.time.truncate(keep);
    let last = second.time[keep - 1];
    second.end = Some(last);
    second.blinks.retain(|e| e.end <= last);
    first
        .blinks
        .retain(|e| e.eye == gazelab::eyelink::Eye::Right);
    second
        .blinks
        .retain(|e| e.eye == gazelab::eyelink::Eye::Right);
    let onset = rec
        .messages
        .iter()
        .find(|m| m.text.starts_with("VIDEO_START"))
        .unwrap()
        .time;
    rec.messages.retain(|m| !m.text.contains("LEFT"));
    for m in &mut rec.messages {
        if m.text.starts_with("VIDEO_START") {
            m.text = "VIDEO_START animation".into();
        }
    }
    rec.messages.push(Message {
        time: onset + shift,
        text: "VIDEO_START live_action".into(),
    });
    rec.blocks = vec![first, second];
    rec
}

/// [`example_session`] of 6 s at 1000 Hz whose sample lines from 2.0 s to 2.5 s into the
/// video are gone, as when a tracker drops samples: the time stamps jump by 500 ms.
pub fn dropped_samples_session() -> Recording {
    let mut rec = example_session(6.0, 1000.0, 30.0);
    let block = &mut rec.blocks[0];
    // The video starts 500 ms (500 samples) into the block.
    let hole = 500 + 2000..500 + 2500;
    let keep = |i: &usize| !hole.contains(i);
    let cut = |v: &mut Vec<f32>| {
        *v = v
            .iter()
            .enumerate()
            .filter(|(i, _)| keep(i))
            .map(|(_, x)| *x)
            .collect();
    };
    for track in [block.left.as_mut(), block.right.as_mut()]
        .into_iter()
        .flatten()
    {
        cut(&mut track.x);
        cut(&mut track.y);
        cut(&mut track.pupil);
    }
    block.time = block
        .time
        .iter()
        .enumerate()
        .filter(|(i, _)| keep(i))
        .map(|(_, t)| *t)
        .collect();
    rec
}

/// Our CVAT export of a scene with a body track and its person's states.
pub fn cvat_scene() -> gazelab::scene::Scene {
    serde_json::from_value(serde_json::json!({
        "tracks": [
            {"slot": "person1.body", "keyframes": [
                {"frame": 0, "x": 10, "y": 20, "w": 40, "h": 100},
                {"frame": 30, "x": 70, "y": 20, "w": 40, "h": 100},
                {"frame": 45, "outside": true}]},
            {"slot": "box", "keyframes": [{"frame": 5, "x": 200, "y": 100, "w": 30, "h": 30}]}],
        "states": [{"person": 1, "keyframes": [
            {"frame": 0, "distance_m": 3.0, "angle_deg": -60.0, "speaking": true},
            {"frame": 30, "distance_m": 1.5, "angle_deg": -60.0, "waving": true, "movement": 2}]}]
    }))
    .unwrap()
}

/// A CVAT task export as a Python tool re-serialises it with ElementTree: single-quoted
/// declaration, attributes in alphabetical order, self-closing boxes, no `z_order`, dense
/// `keyframe="0"` boxes between keyframes, repeated `outside` keyframes; two tracks with
/// the free label `head`, which names no slot.
pub fn cvat_head_tracks() -> String {
    let mut out = String::from(
        "<?xml version='1.0' encoding='utf-8'?>\n<annotations><version>1.1</version><meta><task><size>100</size><mode>interpolation</mode><start_frame>0</start_frame><stop_frame>99</stop_frame><labels><label><name>head</name><attributes /></label></labels></task></meta>",
    );
    for (id, x0) in [(0, 100.0f32), (1, 500.0)] {
        out.push_str(&format!("<track id='{id}' label='head'>"));
        for frame in 8..=80u32 {
            let outside = matches!(frame, 74 | 75 | 80) && id == 0;
            if id == 0 && (76..80).contains(&frame) {
                continue;
            }
            let keyframe = frame % 10 == 8 || outside;
            let x = x0 + frame as f32 * 1.5;
            out.push_str(&format!(
                "<box frame='{frame}' keyframe='{}' occluded='0' outside='{}' xbr='{:.1}' xtl='{:.1}' ybr='240.0' ytl='180.2' />",
                keyframe as u8,
                outside as u8,
                x + 60.0,
                x
            ));
        }
        out.push_str("</track>");
    }
    out.push_str("</annotations>");
    out
}

/// A "CVAT for images 1.1" export, which the video importer explains instead of reading.
pub fn cvat_for_images() -> String {
    "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<annotations>\n  <version>1.1</version>\n  <meta><task><size>2</size><mode>annotation</mode></task></meta>\n  <image id=\"0\" name=\"cat.jpg\" width=\"640\" height=\"480\">\n    <box label=\"cat\" occluded=\"0\" source=\"manual\" xtl=\"10.00\" ytl=\"20.00\" xbr=\"200.00\" ybr=\"220.00\" z_order=\"0\"></box>\n  </image>\n  <image id=\"1\" name=\"dog.jpg\" width=\"640\" height=\"480\">\n    <polyline label=\"dog\" occluded=\"0\" source=\"manual\" points=\"1.0,2.0;30.0,40.0\" z_order=\"0\"></polyline>\n  </image>\n</annotations>\n".to_owned()
}

/// A densely annotated CVAT for video export of `tracks` tracks × `frames` frames, every
/// box written (a keyframe every tenth frame) and carrying an attribute, as CVAT writes a
/// long video's annotation. The first four tracks are persons' bodies.
pub fn cvat_dense(tracks: usize, frames: u32) -> String {
    let mut out = String::with_capacity(tracks * frames as usize * 190 + 1024);
    out.push_str(
        "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<annotations>\n  <version>1.1</version>\n",
    );
    for t in 0..tracks {
        let label = if t < 4 {
            format!("person{}.body", t + 1)
        } else {
            format!("object {t}")
        };
        out.push_str(&format!(
            "  <track id=\"{t}\" label=\"{label}\" source=\"manual\">\n"
        ));
        for frame in 0..frames {
            let x = (t % 20) as f32 * 30.0 + (frame % 100) as f32;
            let _ = writeln!(
                out,
                "    <box frame=\"{frame}\" keyframe=\"{}\" outside=\"0\" occluded=\"0\" xtl=\"{x:.2}\" ytl=\"40.00\" xbr=\"{:.2}\" ybr=\"140.00\" z_order=\"0\"><attribute name=\"speaking\">{}</attribute></box>",
                (frame % 10 == 0) as u8,
                x + 25.0,
                frame % 90 < 30
            );
        }
        out.push_str("  </track>\n");
    }
    out.push_str("</annotations>\n");
    out
}

fn crlf(bytes: Vec<u8>) -> Vec<u8> {
    String::from_utf8(bytes)
        .unwrap()
        .replace('\n', "\r\n")
        .into_bytes()
}

/// The `which`th participant (a child, then an adult) of the synthetic study with one of
/// each, 12 s per video: `gazelab synth --participants 1+1 --seconds 12`, a realistic eye
/// (tremor, saccades, blinks) with the tracker's own fixation events.
fn synthetic_session(which: usize) -> Vec<u8> {
    let study = gazelab::synth::generate(&gazelab::synth::Settings {
        children: 1,
        adults: 1,
        seconds: 12.0,
        ..gazelab::synth::Settings::default()
    });
    write_asc(&study.participants[which].recording)
}

/// Every generated fixture: its path under `fixtures/` and what the writers write now.
pub fn generated() -> Vec<(&'static str, Vec<u8>)> {
    let binocular = write_asc(&example_session(2.0, 1000.0, 30.0));
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    std::io::Write::write_all(&mut gz, &binocular).unwrap();
    vec![
        ("eyelink/generated/binocular_1000hz.asc", binocular),
        (
            "eyelink/generated/binocular_1000hz.asc.gz",
            gz.finish().unwrap(),
        ),
        (
            "eyelink/generated/right_500hz_two_blocks_crlf.asc",
            crlf(write_asc(&two_block_session())),
        ),
        (
            "eyelink/generated/binocular_1000hz_500ms_dropped.asc",
            write_asc(&dropped_samples_session()),
        ),
        (
            "eyelink/generated/synthetic_C01_12s.asc",
            synthetic_session(0),
        ),
        (
            "eyelink/generated/synthetic_A01_12s.asc",
            synthetic_session(1),
        ),
        (
            "cvat/generated/scene_with_states.xml",
            gazelab::scene::cvat::export(&cvat_scene(), 640, 360, 60).into_bytes(),
        ),
        (
            "cvat/generated/head_tracks_elementtree.xml",
            cvat_head_tracks().into_bytes(),
        ),
        (
            "cvat/generated/for_images.xml",
            cvat_for_images().into_bytes(),
        ),
    ]
}

pub fn gunzip(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    std::io::Read::read_to_end(&mut flate2::read::GzDecoder::new(bytes), &mut out).unwrap();
    out
}

#[test]
fn generated_fixtures_are_what_the_writers_write_today() {
    let write = std::env::var_os("GAZELAB_WRITE_FIXTURES").is_some();
    for (name, bytes) in generated() {
        let path = fixture_path(name);
        if write {
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, &bytes).unwrap();
            continue;
        }
        let committed = fixture(name);
        // A gzip's bytes depend on the compressor's version; its content must not.
        let same = if name.ends_with(".gz") {
            gunzip(&committed) == gunzip(&bytes)
        } else {
            committed == bytes
        };
        assert!(
            same,
            "fixtures/{name} is not what its writer writes now: if the writer changed on \
             purpose, run GAZELAB_WRITE_FIXTURES=1 cargo test fixtures and commit the files"
        );
    }
}

#[test]
fn every_fixture_is_listed_in_the_provenance_file() {
    let provenance = String::from_utf8(fixture("PROVENANCE.md")).unwrap();
    let mut missing = Vec::new();
    let mut stack = vec![fixture_path("")];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap().flatten() {
            let path = entry.path();
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            let listed =
                name.ends_with(".md") || name.starts_with("LICENSE") || provenance.contains(&name);
            if !listed {
                missing.push(path.display().to_string());
            }
        }
    }
    assert!(
        missing.is_empty(),
        "fixtures/PROVENANCE.md names where these come from: {missing:?}"
    );
}
