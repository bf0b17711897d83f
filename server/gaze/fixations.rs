//! Fixations of one eye's samples: the tracker's own (`EFIX` events of the file) or detected
//! from the samples by a velocity threshold (I-VT) or a dispersion threshold (I-DT), as
//! pymovements implements them (Salvucci & Goldberg, 2000), so that a lab gets the same
//! events from gazelab as from its Python pipeline. Positions are converted to degrees of
//! visual angle as pymovements' `pix2deg` does, velocities taken by its five-point rule.
//! Pure.

use serde::{Deserialize, Serialize};

use crate::eyelink::{Event, EyeTrack};
use crate::study::Invalid;

/// How fixations are found, with the parameters a result reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(tag = "method", rename_all = "lowercase")]
pub enum Detection {
    /// The file's `EFIX` events (the EyeLink parser's).
    File,
    /// Samples slower than `velocity_deg_s` (five-point velocity), in runs of at least
    /// `min_duration_ms`.
    Ivt {
        velocity_deg_s: f64,
        min_duration_ms: f64,
    },
    /// Windows of at least `min_duration_ms` whose dispersion (x range + y range) stays
    /// under `dispersion_deg`.
    Idt {
        dispersion_deg: f64,
        min_duration_ms: f64,
    },
}

impl Detection {
    /// 30 °/s (Tobii's I-VT filter; pymovements' default of 20 °/s cuts noisier
    /// recordings' fixations apart), 100 ms.
    pub const IVT: Detection = Detection::Ivt {
        velocity_deg_s: 30.0,
        min_duration_ms: 100.0,
    };
    /// pymovements' defaults: 1 °, 100 ms.
    pub const IDT: Detection = Detection::Idt {
        dispersion_deg: 1.0,
        min_duration_ms: 100.0,
    };

    /// The method's name, as in a request (`file`, `ivt`, `idt`).
    pub fn name(&self) -> &'static str {
        match self {
            Detection::File => "file",
            Detection::Ivt { .. } => "ivt",
            Detection::Idt { .. } => "idt",
        }
    }

    /// The method in words with its parameters, for a report's heading.
    pub fn describe(&self) -> String {
        match self {
            Detection::File => "the EyeLink parser's fixations in the file (EFIX)".into(),
            Detection::Ivt {
                velocity_deg_s,
                min_duration_ms,
            } => format!(
                "I-VT: samples slower than {velocity_deg_s}\u{a0}°/s (five-point velocity), at least {min_duration_ms}\u{a0}ms"
            ),
            Detection::Idt {
                dispersion_deg,
                min_duration_ms,
            } => format!(
                "I-DT: dispersion under {dispersion_deg}\u{a0}° (x range + y range), at least {min_duration_ms}\u{a0}ms"
            ),
        }
    }

    /// The method from a request's `method` and optional parameters (defaults where not
    /// given), checked.
    pub fn parse(
        method: &str,
        threshold: Option<f64>,
        min_duration_ms: Option<f64>,
    ) -> Result<Detection, Invalid> {
        let duration = min_duration_ms.unwrap_or(100.0);
        if !(duration.is_finite() && (2.0..=2000.0).contains(&duration)) {
            return Err(Invalid::new("min_duration_ms", "must be 2 to 2000 ms"));
        }
        match method {
            "file" => Ok(Detection::File),
            "ivt" => {
                let v = threshold.unwrap_or(30.0);
                if !(v.is_finite() && v > 0.0 && v <= 1000.0) {
                    return Err(Invalid::new(
                        "threshold",
                        "must be more than 0 and at most 1000 °/s",
                    ));
                }
                Ok(Detection::Ivt {
                    velocity_deg_s: v,
                    min_duration_ms: duration,
                })
            }
            "idt" => {
                let d = threshold.unwrap_or(1.0);
                if !(d.is_finite() && d > 0.0 && d <= 30.0) {
                    return Err(Invalid::new(
                        "threshold",
                        "must be more than 0 and at most 30°",
                    ));
                }
                Ok(Detection::Idt {
                    dispersion_deg: d,
                    min_duration_ms: duration,
                })
            }
            other => Err(Invalid::new(
                "method",
                format!("must be file, ivt or idt, not '{other}'"),
            )),
        }
    }
}

/// The screen's geometry for degrees of visual angle (square pixels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    pub width_px: f64,
    pub height_px: f64,
    pub width_mm: f64,
    pub distance_mm: f64,
}

impl Geometry {
    /// A screen position in degrees from the screen's centre, as pymovements' `pix2deg`
    /// (origin upper left): `atan2(p − (size − 1)/2, distance in pixels)`.
    pub fn degrees(&self, x: f32, y: f32) -> (f64, f64) {
        let distance_px = self.distance_mm * self.width_px / self.width_mm;
        let cx = f64::from(x) - (self.width_px - 1.0) / 2.0;
        let cy = f64::from(y) - (self.height_px - 1.0) / 2.0;
        (
            cx.atan2(distance_px).to_degrees(),
            cy.atan2(distance_px).to_degrees(),
        )
    }
}

/// One fixation: its first and last sample (indices into the block, inclusive), their times
/// on the tracker's clock and the mean position of its valid samples (screen pixels).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Fixation {
    pub first: usize,
    pub last: usize,
    pub onset_ms: f64,
    pub offset_ms: f64,
    pub x: f32,
    pub y: f32,
}

impl Fixation {
    /// From the first to the last sample, as EyeLink and pymovements state a duration
    /// (one sample period short of the time covered).
    pub fn duration_ms(&self) -> f64 {
        self.offset_ms - self.onset_ms
    }
}

/// The fixations of `eye` (sample times `time`) by `detection`; `events` are the file's
/// fixations of that eye for [`Detection::File`].
pub fn fixations(
    detection: Detection,
    time: &[f64],
    eye: &EyeTrack,
    events: &[Event],
    geometry: &Geometry,
    rate_hz: f64,
) -> Vec<Fixation> {
    let spans = match detection {
        Detection::File => file_spans(time, events),
        // Each evenly spaced stretch on its own: a velocity or a window across dropped
        // samples would join what the tracker never saw together.
        _ => {
            let degrees = in_degrees(eye, geometry);
            stretches(time)
                .into_iter()
                .flat_map(|(a, b)| {
                    let (t, p) = (&time[a..=b], &degrees[a..=b]);
                    let found = match detection {
                        Detection::Ivt {
                            velocity_deg_s,
                            min_duration_ms,
                        } => ivt(t, &velocities(p, rate_hz), velocity_deg_s, min_duration_ms),
                        Detection::Idt {
                            dispersion_deg,
                            min_duration_ms,
                        } => idt(t, p, dispersion_deg, min_duration_ms),
                        Detection::File => Vec::new(),
                    };
                    found.into_iter().map(move |(f, l)| (f + a, l + a))
                })
                .collect()
        }
    };
    spans
        .into_iter()
        .map(|(first, last)| {
            let (mut sx, mut sy, mut n) = (0.0f64, 0.0f64, 0usize);
            for i in first..=last {
                if eye.valid(i) {
                    sx += f64::from(eye.x[i]);
                    sy += f64::from(eye.y[i]);
                    n += 1;
                }
            }
            let n = n.max(1) as f64;
            Fixation {
                first,
                last,
                onset_ms: time[first],
                offset_ms: time[last],
                x: (sx / n) as f32,
                y: (sy / n) as f32,
            }
        })
        .collect()
}

/// Each sample in degrees, `NaN` where the eye has no position.
fn in_degrees(eye: &EyeTrack, geometry: &Geometry) -> Vec<(f64, f64)> {
    (0..eye.x.len())
        .map(|i| {
            if eye.valid(i) {
                geometry.degrees(eye.x[i], eye.y[i])
            } else {
                (f64::NAN, f64::NAN)
            }
        })
        .collect()
}

/// The sample spans of the file's fixation events: from the first sample at or after the
/// event's start to the last at or before its end.
fn file_spans(time: &[f64], events: &[Event]) -> Vec<(usize, usize)> {
    events
        .iter()
        .filter_map(|e| {
            let first = time.partition_point(|t| *t < e.start);
            let last = time.partition_point(|t| *t <= e.end).checked_sub(1)?;
            (first <= last).then_some((first, last))
        })
        .collect()
}

/// Five-point velocities, pymovements' `pos2vel(method='fivepoint')`: the mean of the next
/// two samples less the mean of the previous two, over 1.5 sample periods; `NaN` for the
/// first and last two samples and wherever a position is missing.
pub fn velocities(p: &[(f64, f64)], rate_hz: f64) -> Vec<(f64, f64)> {
    let n = p.len();
    (0..n)
        .map(|i| {
            if i < 2 || i + 2 >= n {
                return (f64::NAN, f64::NAN);
            }
            let d = |c: fn(&(f64, f64)) -> f64| {
                (c(&p[i + 2]) + c(&p[i + 1]) - c(&p[i - 1]) - c(&p[i - 2])) * rate_hz / 6.0
            };
            (d(|q| q.0), d(|q| q.1))
        })
        .collect()
}

/// Runs of consecutive indices in an ascending list.
fn runs(indices: &[usize]) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    for &i in indices {
        match out.last_mut() {
            Some((_, end)) if *end + 1 == i => *end = i,
            _ => out.push((i, i)),
        }
    }
    out
}

/// I-VT as pymovements' `ivt`: samples whose velocity's norm is below `threshold` (a
/// missing velocity is not), grouped into runs of consecutive samples, kept when the time
/// from the first to the last sample is at least `min_duration_ms`.
pub fn ivt(
    time: &[f64],
    velocity: &[(f64, f64)],
    threshold: f64,
    min_duration_ms: f64,
) -> Vec<(usize, usize)> {
    let slow: Vec<usize> = velocity
        .iter()
        .enumerate()
        .filter(|(_, v)| v.0.hypot(v.1) < threshold)
        .map(|(i, _)| i)
        .collect();
    runs(&slow)
        .into_iter()
        .filter(|&(a, b)| time[b] - time[a] >= min_duration_ms)
        .collect()
}

/// The x and y ranges of positions, missing ones left out, grown one sample at a time.
#[derive(Clone, Copy)]
struct Bounds {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

impl Bounds {
    fn of(p: &[(f64, f64)]) -> Bounds {
        let mut b = Bounds {
            x0: f64::NAN,
            x1: f64::NAN,
            y0: f64::NAN,
            y1: f64::NAN,
        };
        for &q in p {
            b.add(q);
        }
        b
    }

    fn add(&mut self, (x, y): (f64, f64)) {
        if x.is_nan() || y.is_nan() {
            return;
        }
        // `f64::min` of NaN and a number is the number: the first valid sample starts them.
        self.x0 = self.x0.min(x);
        self.x1 = self.x1.max(x);
        self.y0 = self.y0.min(y);
        self.y1 = self.y1.max(y);
    }

    /// x range + y range (`NaN` when no sample was valid).
    fn dispersion(&self) -> f64 {
        (self.x1 - self.x0) + (self.y1 - self.y0)
    }
}

/// The evenly spaced stretches of a block's sample times (first, last index, inclusive):
/// split where the step between two samples differs from the one before (dropped samples).
pub fn stretches(time: &[f64]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    while start < time.len() {
        let mut end = start;
        if start + 1 < time.len() {
            let step = time[start + 1] - time[start];
            end = start + 1;
            while end + 1 < time.len() && (time[end + 1] - time[end] - step).abs() < 1e-9 {
                end += 1;
            }
        }
        out.push((start, end));
        start = end + 1;
    }
    out
}

/// I-DT as pymovements' `idt`, step for step, on evenly spaced samples: a window of the
/// minimum duration slides on until its dispersion is at most `threshold`, then grows while
/// the dispersion stays below it; the grown window (the sample that ended its growth
/// included, as pymovements records it) is a fixation, or, where it holds missing samples,
/// its valid runs of at least the minimum duration are.
pub fn idt(
    time: &[f64],
    p: &[(f64, f64)],
    threshold: f64,
    min_duration_ms: f64,
) -> Vec<(usize, usize)> {
    let step = match time {
        [a, b, ..] if b > a => b - a,
        _ => return Vec::new(),
    };
    let min_samples = (min_duration_ms / step).floor() as usize;
    if min_samples < 2 {
        return Vec::new();
    }
    idt_even(p, min_samples, threshold)
}

fn idt_even(p: &[(f64, f64)], min_samples: usize, threshold: f64) -> Vec<(usize, usize)> {
    let n = p.len();
    let missing = |i: usize| p[i].0.is_nan() || p[i].1.is_nan();
    let mut out = Vec::new();
    let (mut start, mut end) = (0, min_samples);
    while start < n && end <= n {
        end = end.max(start + min_samples).min(n);
        if end - start < min_samples {
            break;
        }
        let mut bounds = Bounds::of(&p[start..end]);
        if bounds.dispersion() <= threshold {
            // Growing only adds samples at the end: the ranges grow with them, so a long
            // fixation costs one pass, not one per sample added.
            while bounds.dispersion() < threshold && end < n {
                bounds.add(p[end]);
                end += 1;
            }
            if (start..end - 1).any(missing) {
                // The window's valid runs, without its last sample, as pymovements does.
                let valid: Vec<usize> = (start..end - 1).filter(|&i| !missing(i)).collect();
                out.extend(
                    runs(&valid)
                        .into_iter()
                        .filter(|&(a, b)| b + 1 - a >= min_samples),
                );
            } else {
                out.push((start, end - 1));
            }
            start = end;
        } else {
            start += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every file of `fixtures/eyelink/pymovements_events.json`: gazelab's I-VT and I-DT
    /// find the fixations pymovements found (`scripts/pymovements_events.py`), the same
    /// number, each onset and offset within one sample; and on the synthetic sessions, I-VT
    /// finds most of the tracker's own fixations.
    #[test]
    fn detection_matches_pymovements_on_the_sample_files() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let reference: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(root.join("fixtures/eyelink/pymovements_events.json"))
                .unwrap(),
        )
        .unwrap();
        let screen = &reference["screen"];
        let geometry = Geometry {
            width_px: screen["screen_width_px"].as_f64().unwrap(),
            height_px: screen["screen_height_px"].as_f64().unwrap(),
            width_mm: screen["screen_width_cm"].as_f64().unwrap() * 10.0,
            distance_mm: screen["distance_cm"].as_f64().unwrap() * 10.0,
        };
        let ivt = Detection::Ivt {
            velocity_deg_s: reference["ivt"]["velocity_threshold"].as_f64().unwrap(),
            min_duration_ms: reference["ivt"]["minimum_duration"].as_f64().unwrap(),
        };
        let idt = Detection::Idt {
            dispersion_deg: reference["idt"]["dispersion_threshold"].as_f64().unwrap(),
            min_duration_ms: reference["idt"]["minimum_duration"].as_f64().unwrap(),
        };
        let mut compared = 0;
        for file in reference["files"].as_array().unwrap() {
            let name = file["file"].as_str().unwrap();
            let rec = crate::eyelink::parse(&std::fs::read(root.join(name)).unwrap()).unwrap();
            let period = 1000.0 / file["rate_hz"].as_f64().unwrap();
            for (detection, key) in [(ivt, "ivt"), (idt, "idt")] {
                if file.get(format!("{key}_error")).is_some() {
                    continue;
                }
                let mut found = Vec::new();
                for block in &rec.blocks {
                    let eye = block.right.as_ref().or(block.left.as_ref()).unwrap();
                    found.extend(
                        fixations(detection, &block.time, eye, &[], &geometry, block.rate_hz)
                            .into_iter()
                            .map(|f| (f.onset_ms, f.offset_ms)),
                    );
                }
                let want: Vec<(f64, f64)> = file[key]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|s| (s[0].as_f64().unwrap(), s[1].as_f64().unwrap()))
                    .collect();
                assert_eq!(
                    found.len(),
                    want.len(),
                    "{name} {key}: {found:?} vs {want:?}"
                );
                for (got, want) in found.iter().zip(&want) {
                    assert!(
                        (got.0 - want.0).abs() <= period && (got.1 - want.1).abs() <= period,
                        "{name} {key}: {got:?} vs pymovements {want:?}"
                    );
                }
                compared += want.len();
            }
            if name.contains("synthetic") {
                // Against the tracker's own events: the share of EFIX fixation time that
                // I-VT also calls fixation time.
                let (mut covered, mut total) = (0.0, 0.0);
                for block in &rec.blocks {
                    let eye = block.right.as_ref().unwrap();
                    let detected = fixations(ivt, &block.time, eye, &[], &geometry, block.rate_hz);
                    for e in &block.fixations {
                        total += e.end - e.start;
                        covered += detected
                            .iter()
                            .map(|f| (f.offset_ms.min(e.end) - f.onset_ms.max(e.start)).max(0.0))
                            .sum::<f64>();
                    }
                }
                assert!(
                    covered >= 0.9 * total,
                    "{name}: I-VT covers {covered} of the {total} ms EFIX fixation time"
                );
            }
        }
        assert!(compared > 200, "{compared} fixations compared");
    }

    fn steady(n: usize) -> Vec<f64> {
        (0..n).map(|i| i as f64).collect()
    }

    #[test]
    fn five_point_velocity_is_pymovements_rule() {
        let p: Vec<(f64, f64)> = (0..6).map(|i| (i as f64 * 0.1, 0.0)).collect();
        let v = velocities(&p, 1000.0);
        assert!(v[0].0.is_nan() && v[1].0.is_nan() && v[4].0.is_nan() && v[5].0.is_nan());
        // (0.4 + 0.3 − 0.1 − 0.0) · 1000 / 6 = 100 °/s: a steady 0.1° per ms.
        assert!((v[2].0 - 100.0).abs() < 1e-9 && (v[3].0 - 100.0).abs() < 1e-9);
    }

    #[test]
    fn ivt_keeps_slow_runs_of_the_minimum_duration() {
        let time = steady(300);
        let mut v = vec![(1.0, 1.0); 300];
        for s in &mut v[100..110] {
            *s = (50.0, 0.0);
        }
        v[250] = (f64::NAN, f64::NAN);
        // 0–99 (99 ms from first to last: too short), 110–249 (139 ms), 251–299 (48 ms).
        assert_eq!(ivt(&time, &v, 20.0, 99.0), vec![(0, 99), (110, 249)]);
        assert_eq!(ivt(&time, &v, 20.0, 100.0), vec![(110, 249)]);
    }

    #[test]
    fn idt_grows_windows_and_keeps_the_sample_that_ended_them() {
        let time = steady(400);
        let mut p = vec![(0.0, 0.0); 400];
        for s in &mut p[150..] {
            *s = (5.0, 5.0);
        }
        // The first window grows to include sample 150 (dispersion 10 ends it); the next
        // starts at 151.
        assert_eq!(idt(&time, &p, 1.0, 100.0), vec![(0, 150), (151, 399)]);
        // Missing samples inside a window split it into its valid runs.
        for s in &mut p[200..210] {
            *s = (f64::NAN, f64::NAN);
        }
        assert_eq!(
            idt(&time, &p, 1.0, 100.0),
            vec![(0, 150), (210, 398)],
            "151–199 is too short; the window's last sample is dropped"
        );
    }

    #[test]
    fn degrees_follow_pix2deg() {
        let g = Geometry {
            width_px: 1920.0,
            height_px: 1080.0,
            width_mm: 531.0,
            distance_mm: 600.0,
        };
        let (x, y) = g.degrees(959.5, 539.5);
        assert!(x.abs() < 1e-12 && y.abs() < 1e-12, "the centre is 0°");
        let (x, _) = g.degrees(1919.0, 539.5);
        // atan(265.5 mm − half a pixel, 600 mm)
        let half = (959.5 * 531.0 / 1920.0f64).atan2(600.0).to_degrees();
        assert!((x - half).abs() < 1e-9, "{x} vs {half}");
    }

    #[test]
    fn the_files_events_become_sample_spans() {
        let time = steady(100);
        let e = |s: f64, t: f64| Event {
            eye: crate::eyelink::Eye::Right,
            start: s,
            end: t,
            x: 0.0,
            y: 0.0,
        };
        assert_eq!(
            file_spans(&time, &[e(10.0, 40.0), e(95.5, 200.0), e(300.0, 400.0)]),
            vec![(10, 40), (96, 99)]
        );
    }
}
