//! Writes a [`Recording`] as edf2asc would: header, messages, blocks with their sample and
//! event lines interleaved by time. The synthetic study and the benchmarks write their
//! EyeLink files with it; reading them back must give the same recording.

use std::fmt::Write as _;

use super::{Block, Event, Eye, EyeTrack, Message, Recording};

/// Tracker times as edf2asc prints them: integers, or one decimal at half milliseconds.
fn time(out: &mut String, t: f64) {
    if t.fract() == 0.0 {
        let _ = write!(out, "{}", t as i64);
    } else {
        let _ = write!(out, "{t:.1}");
    }
}

fn value(out: &mut String, v: f32) {
    if v.is_nan() {
        out.push_str("   .");
    } else {
        let _ = write!(out, "{v:7.1}");
    }
}

fn eyes_of(block: &Block) -> &'static str {
    match (block.left.is_some(), block.right.is_some()) {
        (true, true) => "LEFT\tRIGHT",
        (true, false) => "LEFT",
        _ => "RIGHT",
    }
}

fn message(out: &mut String, m: &Message) {
    out.push_str("MSG\t");
    time(out, m.time);
    out.push(' ');
    out.push_str(&m.text);
    out.push('\n');
}

fn eye_letter(e: Eye) -> char {
    match e {
        Eye::Left => 'L',
        Eye::Right => 'R',
    }
}

/// What happens at a moment of a block, in the order edf2asc writes things at one time.
enum Item<'a> {
    Start(&'static str, &'a Event),
    Sample(usize),
    Message(&'a Message),
    End(&'static str, &'a Event),
}

pub fn write_asc(rec: &Recording) -> Vec<u8> {
    let mut out =
        String::with_capacity(rec.blocks.iter().map(|b| b.samples() * 64).sum::<usize>() + 4096);
    out.push_str("** CONVERTED FROM synthetic.edf using gazelab ASC writer\n");
    if let Some(date) = &rec.recorded {
        let _ = writeln!(out, "** DATE: {date}");
    }
    out.push_str("** TYPE: EDF_FILE BINARY EVENT SAMPLE TAGGED\n** VERSION: EYELINK II 1\n** SOURCE: EYELINK CL\n");
    let _ = writeln!(
        out,
        "** {}",
        rec.tracker
            .as_deref()
            .unwrap_or("EYELINK II CL v5.50 (EyeLink 1000 Plus)")
    );
    out.push_str("**\n\n");
    let first_start = rec.blocks.first().map_or(f64::INFINITY, |b| b.start);
    for m in rec.messages.iter().filter(|m| m.time < first_start) {
        message(&mut out, m);
    }
    for (i, block) in rec.blocks.iter().enumerate() {
        let until = rec.blocks.get(i + 1).map_or(f64::INFINITY, |b| b.start);
        write_block(&mut out, block, &rec.messages, until);
    }
    out.into_bytes()
}

fn write_block(out: &mut String, b: &Block, messages: &[Message], until: f64) {
    let eyes = eyes_of(b);
    let period = 1000.0 / b.rate_hz;
    out.push_str("START\t");
    time(out, b.start);
    let _ = writeln!(out, " \t{eyes}\tSAMPLES\tEVENTS");
    out.push_str("PRESCALER\t1\nVPRESCALER\t1\nPUPIL\tAREA\n");
    for kind in ["EVENTS", "SAMPLES"] {
        let _ = writeln!(
            out,
            "{kind}\tGAZE\t{eyes}\tRATE\t{:7.2}\tTRACKING\tCR\tFILTER\t2",
            b.rate_hz
        );
    }
    let end = b.end_or_last();
    let mut items: Vec<(f64, u8, Item)> = Vec::with_capacity(b.samples() + 64);
    for (i, t) in b.time.iter().enumerate() {
        items.push((*t, 1, Item::Sample(i)));
    }
    for (events, start, stop) in [
        (&b.fixations, "SFIX", "EFIX"),
        (&b.saccades, "SSACC", "ESACC"),
        (&b.blinks, "SBLINK", "EBLINK"),
    ] {
        for e in events {
            items.push((e.start, 0, Item::Start(start, e)));
            items.push((e.end, 2, Item::End(stop, e)));
        }
    }
    for m in messages
        .iter()
        .filter(|m| m.time >= b.start && m.time < until)
    {
        items.push((m.time, 3, Item::Message(m)));
    }
    // Stable: samples sharing a time (2 kHz with integer times) keep their order.
    items.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let flags = if b.left.is_some() && b.right.is_some() {
        "....."
    } else {
        "..."
    };
    for (_, _, item) in &items {
        match item {
            Item::Sample(i) => {
                time(out, b.time[*i]);
                for track in [b.left.as_ref(), b.right.as_ref()].into_iter().flatten() {
                    sample_values(out, track, *i);
                }
                out.push('\t');
                out.push_str(flags);
                out.push('\n');
            }
            Item::Start(kind, e) => {
                let _ = write!(out, "{kind} {} ", eye_letter(e.eye));
                time(out, e.start);
                out.push('\n');
            }
            Item::End(kind, e) => {
                let _ = write!(out, "{kind} {} ", eye_letter(e.eye));
                time(out, e.start);
                out.push('\t');
                time(out, e.end);
                let _ = write!(out, "\t{}", (e.end - e.start + period).round() as i64);
                match *kind {
                    "EFIX" => {
                        for v in [e.x, e.y] {
                            out.push('\t');
                            value(out, v);
                        }
                        out.push_str("\t    800");
                    }
                    "ESACC" => saccade_values(out, b, e),
                    _ => {}
                }
                out.push('\n');
            }
            Item::Message(m) => message(out, m),
        }
    }
    if b.end.is_some() {
        out.push_str("END\t");
        time(out, end);
        out.push_str(" \tSAMPLES\tEVENTS\tRES\t  38.00\t  38.00\n");
    }
}

/// A saccade's start and end positions, amplitude (degrees, at the `RES` of 38 pixels per
/// degree the END line states) and peak velocity, from the block's own samples.
fn saccade_values(out: &mut String, b: &Block, e: &Event) {
    let period = 1000.0 / b.rate_hz;
    let index = |t: f64| {
        (((t - b.start) / period).round().max(0.0) as usize).min(b.samples().saturating_sub(1))
    };
    let track = b
        .right
        .as_ref()
        .or(b.left.as_ref())
        .filter(|_| b.samples() > 0);
    let (from, to) = (index(e.start), index(e.end));
    let at = |i: usize| track.map_or((e.x, e.y), |t| (t.x[i], t.y[i]));
    let ((x0, y0), (x1, y1)) = (at(from), at(to));
    for v in [x0, y0, x1, y1] {
        out.push('\t');
        value(out, v);
    }
    let mut peak = 0f32;
    if let Some(t) = track {
        for i in from + 1..=to {
            let step = (t.x[i] - t.x[i - 1]).hypot(t.y[i] - t.y[i - 1]);
            if step.is_finite() {
                peak = peak.max(step / 38.0 * 1000.0 / period as f32);
            }
        }
    }
    let amplitude = (x1 - x0).hypot(y1 - y0) / 38.0;
    let amplitude = if amplitude.is_finite() {
        amplitude
    } else {
        0.0
    };
    let _ = write!(out, "\t{amplitude:7.2}\t{:7.0}", peak);
}

fn sample_values(out: &mut String, t: &EyeTrack, i: usize) {
    for v in [t.x[i], t.y[i]] {
        out.push('\t');
        value(out, v);
    }
    out.push('\t');
    value(out, if t.pupil[i].is_nan() { 0.0 } else { t.pupil[i] });
}

/// A binocular session of one block whose gaze follows a known path: `seconds` of video
/// after a `VIDEO_START` message 500 ms into the block, 500 ms after it, a 150 ms blink
/// every 4 s. During video frame k (on the sample clock) both eyes look at
/// [`example_gaze`]`(k)`. For tests and benchmarks of the import path.
pub fn example_session(seconds: f64, rate_hz: f64, fps: f64) -> Recording {
    let start = 1_000_000.0;
    let period = 1000.0 / rate_hz;
    let lead = (0.5 * rate_hz) as usize;
    let n = lead * 2 + (seconds * rate_hz) as usize;
    // The frame of each sample, by the same boundaries the import uses.
    let clock = crate::gaze::clock::Clock::new(rate_hz, fps);
    let frame_of: Vec<usize> = (0..n)
        .map(|i| {
            if i < lead {
                0
            } else {
                clock.frame_of(i - lead)
            }
        })
        .collect();
    let mut left = EyeTrack {
        x: Vec::with_capacity(n),
        y: Vec::with_capacity(n),
        pupil: Vec::with_capacity(n),
    };
    let mut blinks = Vec::new();
    let blink_len = (0.15 * rate_hz) as usize;
    for (i, frame) in frame_of.iter().enumerate() {
        let in_blink =
            i >= lead && (i - lead) % (4 * rate_hz as usize) >= 4 * rate_hz as usize - blink_len;
        if in_blink {
            left.x.push(f32::NAN);
            left.y.push(f32::NAN);
            left.pupil.push(0.0);
            continue;
        }
        let (x, y) = example_gaze(*frame);
        left.x.push(x);
        left.y.push(y);
        left.pupil.push(850.0);
    }
    let mut t = 0;
    while t < n {
        if !left.x[t].is_nan() {
            t += 1;
            continue;
        }
        let from = t;
        while t < n && left.x[t].is_nan() {
            t += 1;
        }
        for eye in [Eye::Left, Eye::Right] {
            let (s, e) = (
                start + from as f64 * period,
                start + (t - 1) as f64 * period,
            );
            blinks.push(Event {
                eye,
                start: s,
                end: e,
                x: f32::NAN,
                y: f32::NAN,
            });
        }
    }
    let block = Block {
        start,
        end: Some(start + (n - 1) as f64 * period),
        rate_hz,
        href: false,
        time: (0..n).map(|i| start + i as f64 * period).collect(),
        right: Some(left.clone()),
        left: Some(left),
        fixations: Vec::new(),
        saccades: Vec::new(),
        blinks,
    };
    Recording {
        format: super::Format::Asc,
        tracker: Some("EYELINK II CL v5.50 (EyeLink 1000 Plus)".into()),
        recorded: Some("Mon Dec  7 10:00:00 2026".into()),
        converter: Some("gazelab ASC writer".into()),
        messages: vec![
            Message { time: start - 5000.0, text: "DISPLAY_COORDS 0 0 1919 1079".into() },
            Message { time: start - 4000.0, text: "!CAL VALIDATION HV9 LR LEFT  GOOD ERROR 0.41 avg. 0.80 max  OFFSET 0.20 deg. 5.0,3.0 pix.".into() },
            Message { time: start - 4000.0, text: "!CAL VALIDATION HV9 LR RIGHT GOOD ERROR 0.32 avg. 0.61 max  OFFSET 0.10 deg. 2.0,1.0 pix.".into() },
            Message { time: start + lead as f64 * period, text: "VIDEO_START example".into() },
        ],
        inputs: Vec::new(),
        display_coords: Some([0.0, 0.0, 1919.0, 1079.0]),
        gaze_coords: None,
        validations: Vec::new(),
        blocks: vec![block],
    }
}

/// Where [`example_session`] looks during video frame `k`, in screen pixels.
pub fn example_gaze(k: usize) -> (f32, f32) {
    (100.0 + (k * 7 % 1700) as f32, 100.0 + (k * 3 % 880) as f32)
}

#[cfg(test)]
mod tests {
    use super::super::{Block, Event, Eye, EyeTrack, Message, Recording, parse};
    use super::*;

    #[test]
    fn a_written_recording_reads_back_the_same() {
        let n = 200;
        let track = |dx: f32| EyeTrack {
            x: (0..n)
                .map(|i| {
                    if (50..60).contains(&i) {
                        f32::NAN
                    } else {
                        100.0 + i as f32 + dx
                    }
                })
                .collect(),
            y: vec![500.5; n],
            pupil: (0..n)
                .map(|i| if (50..60).contains(&i) { 0.0 } else { 900.0 })
                .collect(),
        };
        let blink = Event {
            eye: Eye::Left,
            start: 1050.0,
            end: 1059.0,
            x: f32::NAN,
            y: f32::NAN,
        };
        let fix = Event {
            eye: Eye::Right,
            start: 1000.0,
            end: 1049.0,
            x: 125.0,
            y: 500.5,
        };
        let block = Block {
            start: 1000.0,
            end: Some(1199.0),
            rate_hz: 1000.0,
            href: false,
            time: (0..n).map(|i| 1000.0 + i as f64).collect(),
            left: Some(track(0.0)),
            right: Some(track(2.0)),
            fixations: vec![fix],
            saccades: vec![],
            blinks: vec![blink],
        };
        let rec = Recording {
            format: super::super::Format::Asc,
            tracker: Some("EYELINK II CL v5.50 (EyeLink 1000 Plus)".into()),
            recorded: Some("Mon Dec  7 10:00:00 2026".into()),
            converter: Some("gazelab ASC writer".into()),
            blocks: vec![block],
            messages: vec![
                Message {
                    time: 900.0,
                    text: "DISPLAY_COORDS 0 0 1919 1079".into(),
                },
                Message {
                    time: 1010.0,
                    text: "VIDEO_START animation".into(),
                },
            ],
            inputs: vec![],
            display_coords: Some([0.0, 0.0, 1919.0, 1079.0]),
            gaze_coords: None,
            validations: vec![],
        };
        let text = write_asc(&rec);
        let back = parse(&text).unwrap();
        // NaN marks missing values, so compare through the text and the summary.
        assert!(
            write_asc(&back) == text,
            "writing what was read changes the file"
        );
        assert_eq!(back.summary(), rec.summary());
        assert_eq!(
            (back.blocks[0].missing(), back.blocks[0].blinks.len()),
            (10, 1)
        );
        assert_eq!(back.messages, rec.messages);
        assert_eq!(back.blocks[0].fixations, rec.blocks[0].fixations);
    }
}
