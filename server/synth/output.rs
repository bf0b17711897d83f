//! Writes a generated study to a folder: the EyeLink files, the scene documents with their
//! dense regions and features, the truth, a participants table, a README that documents the
//! policy, and (with ffmpeg, at generation time only) the two videos.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use super::{ADULTS, CHILDREN, Params, Study, Truth, l5, l13, render};
use crate::eyelink::writer::write_asc;
use crate::gaze::metrics::metrics;
use crate::scene::{features, regions, table};
use crate::stats::Group;

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{0}: {1}")]
    Io(PathBuf, std::io::Error),
    #[error(
        "could not run ffmpeg ({0}); install it (Debian: apt-get install ffmpeg) or pass --no-video"
    )]
    NoFfmpeg(std::io::Error),
    #[error("ffmpeg failed encoding {0}")]
    Ffmpeg(PathBuf),
}

fn put(path: PathBuf, bytes: &[u8]) -> Result<(), OutputError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| OutputError::Io(dir.to_owned(), e))?;
    }
    std::fs::write(&path, bytes).map_err(|e| OutputError::Io(path, e))
}

/// The truth of one participant and video as CSV: `frame,l5,l13,valid`.
pub fn truth_csv(t: &Truth) -> Vec<u8> {
    let mut out = String::from("frame,l5,l13,valid\n");
    for (k, (slot, valid)) in t.slot.iter().zip(&t.valid).enumerate() {
        let (a, b) = slot.map_or(("none".to_owned(), "none".to_owned()), |s| (l5(s), l13(s)));
        out.push_str(&format!("{k},{a},{b},{}\n", u8::from(*valid)));
    }
    out.into_bytes()
}

/// The L5 truth sequence with missing and `none` frames as `None`, for metrics.
pub fn truth_l5(t: &Truth) -> Vec<Option<usize>> {
    let set = crate::gaze::labels::LabelSet::L5;
    t.slot
        .iter()
        .zip(&t.valid)
        .map(|(s, ok)| s.filter(|_| *ok).map(|s| set.index(s)))
        .collect()
}

/// Writes everything but the videos; `progress` hears each file written.
pub fn write(
    study: &Study,
    dir: &Path,
    mut progress: impl FnMut(&Path),
) -> Result<(), OutputError> {
    let frames = study.settings.frames();
    let mut done = |path: PathBuf, bytes: &[u8]| -> Result<(), OutputError> {
        put(path.clone(), bytes)?;
        progress(&path);
        Ok(())
    };
    for v in &study.videos {
        let name = v.style.name();
        let scene = serde_json::to_vec_pretty(&v.scene).expect("a scene serialises");
        done(dir.join(format!("scenes/{name}.scene.json")), &scene)?;
        done(
            dir.join(format!("scenes/{name}.regions.csv")),
            &table::regions_csv(&regions(&v.scene, frames)),
        )?;
        done(
            dir.join(format!("scenes/{name}.features.csv")),
            &table::features_csv(&features(&v.scene, frames)),
        )?;
    }
    let mut people = String::from("code,group,age_years,sex\n");
    for p in &study.participants {
        people.push_str(&format!(
            "{},{},{},{}\n",
            p.code,
            if p.child { "child" } else { "adult" },
            p.age_years,
            if p.female { "female" } else { "male" }
        ));
        done(
            dir.join(format!("asc/{}.asc", p.code)),
            &write_asc(&p.recording),
        )?;
        for (v, t) in study.videos.iter().zip(&p.truth) {
            done(
                dir.join(format!("truth/{}_{}.csv", p.code, v.style.name())),
                &truth_csv(t),
            )?;
        }
    }
    done(dir.join("participants.csv"), people.as_bytes())?;
    done(dir.join("README.md"), readme(study).as_bytes())?;
    Ok(())
}

/// Encodes one video with ffmpeg (H.264, yuv420p, fast start: plays in browsers).
pub fn encode(
    study: &Study,
    video: usize,
    path: &Path,
    mut progress: impl FnMut(u32, u32),
) -> Result<(), OutputError> {
    let v = &study.videos[video];
    let (w, h) = (
        study.settings.width as usize,
        study.settings.height as usize,
    );
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| OutputError::Io(dir.to_owned(), e))?;
    }
    let mut child = Command::new("ffmpeg")
        .args([
            "-y",
            "-loglevel",
            "error",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
        ])
        .arg(format!("{w}x{h}"))
        .arg("-r")
        .arg(study.settings.fps.to_string())
        .args([
            "-i", "-", "-c:v", "libx264", "-preset", "medium", "-crf", "30", "-pix_fmt", "yuv420p",
        ])
        .args(["-movflags", "+faststart", "-g", "30", "-bf", "0"])
        .arg(path)
        .stdin(Stdio::piped())
        .spawn()
        .map_err(OutputError::NoFfmpeg)?;
    let mut stdin = child.stdin.take().expect("piped");
    let mut px = vec![0u8; w * h * 3];
    let frames = v.poses.len() as u32;
    for (k, poses) in v.poses.iter().enumerate() {
        render::frame(&mut px, w, h, v.style, poses, k as u32);
        if stdin.write_all(&px).is_err() {
            break;
        }
        progress(k as u32 + 1, frames);
    }
    drop(stdin);
    let status = child
        .wait()
        .map_err(|e| OutputError::Io(path.to_owned(), e))?;
    if !status.success() {
        return Err(OutputError::Ffmpeg(path.to_owned()));
    }
    Ok(())
}

/// A row of the parameters table: its name and how to print it for one group.
type Row = (&'static str, fn(&Params) -> String);

fn params_table() -> String {
    let rows: [Row; 13] = [
        ("mean look duration, group mean (frames)", |p| {
            format!("{}", p.dwell_frames)
        }),
        ("individual spread (SD of log mean)", |p| {
            format!("{}", p.dwell_spread)
        }),
        ("look duration spread (SD of log)", |p| {
            format!("{}", p.dwell_sigma)
        }),
        ("onset captures gaze (probability)", |p| {
            format!("{}", p.capture)
        }),
        ("reaction latency (frames)", |p| {
            format!("{}–{}", p.latency.0, p.latency.1)
        }),
        ("looks at an acting hand (probability)", |p| {
            format!("{}", p.hand_share)
        }),
        ("shift to the background (probability)", |p| {
            format!("{}", p.none_share)
        }),
        ("refixation within a target (frames)", |p| {
            format!("{}–{}", p.refixation.0, p.refixation.1)
        }),
        ("blinks per minute", |p| format!("{}", p.blinks_per_min)),
        ("median blink (ms)", |p| format!("{}", p.blink_ms)),
        ("tracking losses per minute", |p| {
            format!("{}", p.losses_per_min)
        }),
        ("median tracking loss (ms)", |p| format!("{}", p.loss_ms)),
        ("largest drift over a session (px)", |p| {
            format!("{}", p.drift_px)
        }),
    ];
    let mut out = String::from("| parameter | children | adults |\n|---|---|---|\n");
    for (name, f) in rows {
        out.push_str(&format!("| {name} | {} | {} |\n", f(&CHILDREN), f(&ADULTS)));
    }
    out
}

/// What the truth gives per group and video, as the paper's Table 3 reports it.
fn truth_table(study: &Study) -> String {
    let mut out = String::from(
        "| video | group | Total Label Shifts | Mean Label Frame | Max Label Frame |\n|---|---|---|---|---|\n",
    );
    for (v, video) in study.videos.iter().enumerate() {
        for child in [true, false] {
            let m: Vec<_> = study
                .participants
                .iter()
                .filter(|p| p.child == child)
                .map(|p| metrics(&truth_l5(&p.truth[v]), 5, None))
                .collect();
            if m.len() < 2 {
                continue;
            }
            let g = |f: &dyn Fn(&crate::gaze::metrics::Metrics) -> f64| {
                let g = Group::of(&m.iter().map(f).collect::<Vec<_>>());
                format!("{:.1} ({:.1})", g.mean, g.sd)
            };
            out.push_str(&format!(
                "| {} | {} | {} | {} | {} |\n",
                video.style.name(),
                if child { "children" } else { "adults" },
                g(&|m| m.total_label_shifts as f64),
                g(&|m| m.mean_label_frame),
                g(&|m| m.max_label_frame as f64),
            ));
        }
    }
    out
}

pub fn readme(study: &Study) -> String {
    let s = &study.settings;
    format!(
        r#"# Synthetic study (gazelab synth)

Generated by `gazelab synth --seed {seed} --participants {c}+{a} --seconds {secs} --size {w}x{h}`.
The same seed gives the same files, byte for byte.

## What is here
- `videos/animation.mp4`, `videos/live_action.mp4`: {secs} s at {fps} fps, {w}×{h}, H.264. The
  animation shows four identical figures, the live action four distinct ones; a frame counter
  sits in the top-left corner.
- `scenes/<video>.scene.json`: the scene document (gazelab's annotation format: tracks of
  keyframed boxes for each person's body, right hand (shown while pointing) and left hand
  (shown while waving), the box, and each person's social states); `<video>.regions.csv` and
  `<video>.features.csv` are its dense per-frame regions and 28 features.
- `asc/<code>.asc`: one EyeLink 1000 Plus session per participant (edf2asc layout, 1000 Hz,
  right eye, `DISPLAY_COORDS 0 0 1919 1079`, the video shown full screen). Two blocks, the
  animation first, each with `VIDEO_START <video>` at the first frame's onset and
  `VIDEO_END <video>` after the last. Import them with
  `gazelab import --study S --video <animation id>,<live action id> asc/`.
- `truth/<code>_<video>.csv`: the generator's truth per frame: the attended L5 and L13 label
  (`none` for the background) and whether the frame has at least half its samples.
- `participants.csv`: code, group, age and sex.

## The scenes
{scenarios} scenarios of about 5 s run into each other. Persons 1–4 stand at −60°, −30°, 30°,
60° and the box at 0°; two to four are there at a time. Between scenarios one or two people
walk in or out (1.2 s, movement 1 or 2, their boxes moving) and some step nearer (1.5 m) or
back (3 m), their boxes growing or shrinking. In each scenario one, two or three things
happen: someone speaks, waves (left hand) or points at the box (right hand).

## The viewers' policy
Each participant attends to one target at a time (a person or the box). A look lasts a
log-normally distributed number of frames around the participant's own mean, itself drawn
around the group's mean. When it ends, gaze moves to another target present, chosen in
proportion to its salience: 1 for a present person, +2.5 speaking, +2 waving, +1 pointing,
+1.5 walking, +0.5 near; the box 0.6, +3 for each person pointing at it. The onset of an
action elsewhere (speaking, waving, pointing, walking in) captures gaze with the group's
probability after a reaction latency; half the captures by pointing go to the box. Within a
person, gaze lands on the upper body, or (with the group's probability) on the hand that
waves or points, and refixates every few hundred milliseconds; a target that leaves forces a
shift. Now and then a look goes to the background (`none`).

The eye: fixational tremor (an AR(1) process, about 2.6 px SD), saccades on the main
sequence (21 ms + 2.2 ms per degree, 40 px per degree) centred on the frame where the look
begins, blinks and tracking losses as Poisson processes with log-normal durations, and a
slow linear drift over the session. Fixation, saccade and blink events mark the trace as
the tracker's parser would.

{params}
## What the truth gives (L5, missing and `none` frames dropped)
The paper's Table 3, for comparison: animation, children 108.2 (22.2) shifts, adults
79.0 (31.6); Max Label Frame 203.3 (79.6) and 286.0 (119.0); children's runs about 26
frames, adults' about 45.

{truth}"#,
        seed = s.seed,
        c = s.children,
        a = s.adults,
        secs = s.seconds,
        fps = s.fps,
        w = s.width,
        h = s.height,
        scenarios = (s.frames() / 150).max(1),
        params = params_table(),
        truth = truth_table(study),
    )
}
