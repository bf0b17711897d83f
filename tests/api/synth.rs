//! `gazelab synth` and the committed synthetic fixture the demo and tests rely on.

use std::path::Path;
use std::process::Command;

use gazelab::synth;
use sha2::{Digest, Sha256};

const BIN: &str = env!("CARGO_BIN_EXE_gazelab");

fn files_under(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let name = path.strip_prefix(dir).unwrap().display().to_string();
                out.push((name, std::fs::read(&path).unwrap()));
            }
        }
    }
    out.sort();
    out
}

fn synth_cli(out: &Path, extra: &[&str]) -> std::process::Output {
    Command::new(BIN)
        .args(["synth", "--out"])
        .arg(out)
        .args([
            "--seconds",
            "4",
            "--participants",
            "1+1",
            "--size",
            "320x180",
        ])
        .args(extra)
        .output()
        .unwrap()
}

/// Same seed, same bytes; every ASC file reads back with the blocks, samples and events
/// the generator made; the video has the stated size, rate and length.
#[test]
fn synth_writes_the_same_study_for_a_seed_and_its_files_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let run = synth_cli(&a, &[]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(synth_cli(&b, &[]).status.success());
    let (fa, fb) = (files_under(&a), files_under(&b));
    let names: Vec<&str> = fa.iter().map(|(n, _)| n.as_str()).collect();
    for expected in [
        "README.md",
        "participants.csv",
        "asc/C01.asc",
        "asc/A01.asc",
        "scenes/animation.scene.json",
        "scenes/live_action.features.csv",
        "truth/C01_animation.csv",
        "videos/animation.mp4",
        "videos/live_action.mp4",
    ] {
        assert!(
            names.contains(&expected),
            "{expected} missing from {names:?}"
        );
    }
    // The encoder is not bit-reproducible across ffmpeg builds; everything else is.
    let same = |f: &[(String, Vec<u8>)]| -> Vec<(String, Vec<u8>)> {
        f.iter()
            .filter(|(n, _)| !n.ends_with(".mp4"))
            .cloned()
            .collect()
    };
    assert!(same(&fa) == same(&fb), "two runs with one seed differ");
    let other = dir.path().join("c");
    assert!(
        synth_cli(&other, &["--seed", "7", "--no-video"])
            .status
            .success()
    );
    assert_ne!(
        std::fs::read(other.join("asc/C01.asc")).unwrap(),
        std::fs::read(a.join("asc/C01.asc")).unwrap()
    );

    let settings = synth::Settings {
        seconds: 4.0,
        children: 1,
        adults: 1,
        width: 320,
        height: 180,
        ..synth::Settings::default()
    };
    let study = synth::generate(&settings);
    for p in &study.participants {
        let inspect = Command::new(BIN)
            .args(["inspect", "--json"])
            .arg(a.join(format!("asc/{}.asc", p.code)))
            .output()
            .unwrap();
        assert!(inspect.status.success());
        let summary: serde_json::Value = serde_json::from_slice(&inspect.stdout).unwrap();
        let blocks = summary["blocks"].as_array().unwrap();
        assert_eq!(blocks.len(), 2, "one block per video");
        for (block, made) in blocks.iter().zip(&p.recording.blocks) {
            // 4 s of video with half a second before and after, at 1000 Hz, right eye.
            assert_eq!(block["samples"], 5000);
            assert_eq!(block["rate_hz"], 1000.0);
            assert_eq!(block["eyes"], "R");
            assert_eq!(block["fixations"], made.fixations.len());
            assert_eq!(block["saccades"], made.saccades.len());
            assert_eq!(block["blinks"], made.blinks.len());
            assert_eq!(block["missing"], made.missing());
        }
        assert_eq!(
            summary["display_coords"],
            serde_json::json!([0.0, 0.0, 1919.0, 1079.0])
        );
    }
    let video = std::fs::read(a.join("videos/live_action.mp4")).unwrap();
    let probe = gazelab::media::probe(std::io::Cursor::new(&video), video.len() as u64).unwrap();
    assert_eq!(
        (probe.width, probe.height, probe.fps, probe.frame_count),
        (320, 180, 30.0, 120)
    );

    let wrong = Command::new(BIN)
        .args(["synth", "--out"])
        .arg(dir.path().join("d"))
        .args(["--participants", "12"])
        .output()
        .unwrap();
    assert!(!wrong.status.success());
    assert!(String::from_utf8_lossy(&wrong.stderr).contains("--participants must look like 12+12"));
}

/// The committed 640×360 videos were rendered from the generator's current scenes: their
/// scene documents' digests are written in `fixtures/synth/README.md`, and a change to the
/// generator that moves anything shows here until the fixture is rendered again.
#[test]
fn the_committed_fixture_videos_show_the_generators_scenes() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/synth");
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    for video in synth::videos(&synth::fixture_settings()) {
        let name = video.style.name();
        let digest = Sha256::digest(serde_json::to_vec(&video.scene).unwrap());
        let digest: String = digest.iter().map(|b| format!("{b:02x}")).collect();
        assert!(
            readme.contains(&format!("`{name}.mp4`: scene sha256 {digest}")),
            "fixtures/synth/{name}.mp4 is out of date (scene sha256 {digest}); render it again as the README says"
        );
        let bytes = std::fs::read(root.join(format!("{name}.mp4"))).unwrap();
        let probe =
            gazelab::media::probe(std::io::Cursor::new(&bytes), bytes.len() as u64).unwrap();
        assert_eq!(
            (probe.width, probe.height, probe.fps, probe.frame_count),
            (640, 360, 30.0, 3600)
        );
    }
}
