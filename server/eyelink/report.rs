//! Data Viewer Sample Reports: tab-separated text with a header row, one sample per row,
//! `.` (or nothing) for missing values. A new `TRIAL_INDEX` starts a new block.

use super::num::{float, trim};
use super::{Block, Event, Eye, EyeTrack, Format, Message, ParseError, Recording, text_of};

pub fn looks_like(text: &[u8]) -> bool {
    let first = text.split(|b| *b == b'\n').next().unwrap_or_default();
    first.contains(&b'\t')
        && first
            .split(|b| *b == b'\t')
            .any(|c| trim(c) == b"TIMESTAMP")
}

struct Columns {
    time: usize,
    trial: Option<usize>,
    message: Option<usize>,
    eyes: Vec<EyeColumns>,
}

/// Column indices of one eye's values.
#[derive(Clone, Copy)]
struct EyeColumns {
    eye: Eye,
    x: usize,
    y: usize,
    pupil: Option<usize>,
    blink: Option<usize>,
}

fn columns(header: &[u8]) -> Result<Columns, ParseError> {
    let names: Vec<&[u8]> = header.split(|b| *b == b'\t').map(trim).collect();
    let find = |name: &str| names.iter().position(|n| *n == name.as_bytes());
    let time =
        find("TIMESTAMP").ok_or_else(|| ParseError::at(1, "the header has no TIMESTAMP column"))?;
    let mut eyes = Vec::new();
    for (eye, side) in [(Eye::Left, "LEFT"), (Eye::Right, "RIGHT")] {
        if let (Some(x), Some(y)) = (
            find(&format!("{side}_GAZE_X")),
            find(&format!("{side}_GAZE_Y")),
        ) {
            eyes.push(EyeColumns {
                eye,
                x,
                y,
                pupil: find(&format!("{side}_PUPIL_SIZE")),
                blink: find(&format!("{side}_IN_BLINK")),
            });
        }
    }
    if eyes.is_empty() {
        return Err(ParseError::at(
            1,
            "the header has no LEFT_GAZE_X/Y or RIGHT_GAZE_X/Y columns",
        ));
    }
    Ok(Columns {
        time,
        trial: find("TRIAL_INDEX"),
        message: find("SAMPLE_MESSAGE"),
        eyes,
    })
}

/// A number, or missing for `.` and empty cells.
fn cell(row: &[&[u8]], i: usize, line: usize, what: &str) -> Result<f64, ParseError> {
    let raw = trim(row.get(i).copied().unwrap_or_default());
    if raw.is_empty() || raw == b"." {
        return Ok(f64::NAN);
    }
    float(raw)
        .ok_or_else(|| ParseError::at(line, format!("{what} is not a number: '{}'", text_of(raw))))
}

pub fn parse(text: &[u8]) -> Result<Recording, ParseError> {
    let mut lines = text
        .split(|b| *b == b'\n')
        .map(|l| l.strip_suffix(b"\r").unwrap_or(l));
    let cols = columns(lines.next().unwrap_or_default())?;
    let mut rec = Recording {
        converter: Some("Data Viewer sample report".into()),
        ..Recording::empty(Format::SampleReport)
    };
    let mut current: Option<(Vec<u8>, Block)> = None;
    let mut in_blink = [false; 2];
    for (n, line) in lines.enumerate() {
        let lineno = n + 2;
        if trim(line).is_empty() {
            continue;
        }
        let row: Vec<&[u8]> = line.split(|b| *b == b'\t').collect();
        let time = cell(&row, cols.time, lineno, "TIMESTAMP")?;
        if time.is_nan() {
            return Err(ParseError::at(lineno, "a row without a TIMESTAMP"));
        }
        let trial = cols
            .trial
            .map(|i| trim(row.get(i).copied().unwrap_or_default()).to_vec())
            .unwrap_or_default();
        if current.as_ref().is_none_or(|(t, _)| *t != trial) {
            if let Some((_, block)) = current.take() {
                rec.blocks.push(finish(block));
            }
            let mut block = Block {
                start: time,
                ..Block::default()
            };
            for c in &cols.eyes {
                match c.eye {
                    Eye::Left => block.left = Some(EyeTrack::default()),
                    Eye::Right => block.right = Some(EyeTrack::default()),
                }
            }
            current = Some((trial, block));
            in_blink = [false; 2];
        }
        let (_, block) = current.as_mut().expect("a block was just opened");
        block.time.push(time);
        for &EyeColumns {
            eye,
            x,
            y,
            pupil,
            blink,
        } in &cols.eyes
        {
            let track = match eye {
                Eye::Left => block.left.as_mut(),
                Eye::Right => block.right.as_mut(),
            }
            .expect("each eye column has a track");
            track.x.push(cell(&row, x, lineno, "gaze x")? as f32);
            track.y.push(cell(&row, y, lineno, "gaze y")? as f32);
            let p = match pupil {
                Some(i) => cell(&row, i, lineno, "pupil size")?,
                None => 1.0,
            };
            track.pupil.push(if p.is_nan() { 0.0 } else { p as f32 });
            let blinking =
                blink.is_some_and(|i| cell(&row, i, lineno, "blink").is_ok_and(|v| v == 1.0));
            let slot = usize::from(eye == Eye::Right);
            if blinking && !in_blink[slot] {
                block.blinks.push(Event {
                    eye,
                    start: time,
                    end: time,
                    x: f32::NAN,
                    y: f32::NAN,
                });
            } else if blinking && let Some(b) = block.blinks.iter_mut().rev().find(|b| b.eye == eye)
            {
                b.end = time;
            }
            in_blink[slot] = blinking;
        }
        if let Some(i) = cols.message {
            let m = trim(row.get(i).copied().unwrap_or_default());
            if !m.is_empty() && m != b"." {
                rec.messages.push(Message {
                    time,
                    text: text_of(m),
                });
            }
        }
    }
    if let Some((_, block)) = current.take() {
        rec.blocks.push(finish(block));
    }
    if rec.blocks.is_empty() {
        return Err(ParseError::NoData);
    }
    Ok(rec)
}

/// The report has no rate or end line: the end is the last sample, the rate the median
/// spacing of the timestamps.
fn finish(mut block: Block) -> Block {
    block.end = block.time.last().copied();
    let mut steps: Vec<f64> = block
        .time
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    steps.sort_by(f64::total_cmp);
    block.rate_hz = steps
        .get(steps.len() / 2)
        .map_or(0.0, |d| (1000.0 / d * 100.0).round() / 100.0);
    block
}

#[cfg(test)]
mod tests {
    use super::super::parse;

    const REPORT: &str = "RECORDING_SESSION_LABEL\tTRIAL_INDEX\tTIMESTAMP\tLEFT_GAZE_X\tLEFT_GAZE_Y\tLEFT_PUPIL_SIZE\tLEFT_IN_BLINK\tSAMPLE_MESSAGE\n\
        s17\t1\t1000\t960.5\t540.0\t900.0\t0\tVIDEO_START\n\
        s17\t1\t1001\t.\t.\t.\t1\t.\n\
        s17\t1\t1002\t.\t.\t.\t1\t.\n\
        s17\t1\t1003\t961.0\t541.0\t905.0\t0\t\n\
        s17\t2\t5000\t100.0\t100.0\t800.0\t0\tVIDEO_START\n\
        s17\t2\t5001\t101.0\t101.0\t800.0\t0\t.\n";

    #[test]
    fn a_sample_report_becomes_blocks_per_trial() {
        let rec = parse(REPORT.as_bytes()).unwrap();
        assert_eq!(rec.blocks.len(), 2);
        let b = &rec.blocks[0];
        assert_eq!(
            (b.samples(), b.missing(), b.blinks.len(), b.eyes()),
            (4, 2, 1, "L")
        );
        assert_eq!(b.rate_hz, 1000.0);
        assert_eq!((b.blinks[0].start, b.blinks[0].end), (1001.0, 1002.0));
        assert_eq!(rec.messages.len(), 2);
        assert_eq!(rec.messages[1].time, 5000.0);
    }

    #[test]
    fn a_bad_cell_names_its_line() {
        let bad = REPORT.replace("961.0", "96l.0");
        assert_eq!(
            parse(bad.as_bytes()).unwrap_err().to_string(),
            "line 5: gaze x is not a number: '96l.0'"
        );
    }
}
