//! The ASC text format: one pass over the lines, dispatching on the first token.

use super::num::{float, trim, words};
use super::{
    Block, Event, Eye, EyeTrack, Format, Message, ParseError, Recording, Validation, text_of,
};

/// Where each value sits in a block's sample lines, from its `SAMPLES` line.
#[derive(Debug, Clone, Copy, Default)]
struct Layout {
    left: bool,
    right: bool,
    vel: bool,
    res: bool,
    input: bool,
    htarget: bool,
}

impl Layout {
    fn eyes(&self) -> usize {
        usize::from(self.left) + usize::from(self.right)
    }

    /// Fields before the flags: time, x/y/pupil per eye, velocities, resolution, input.
    fn before_flags(&self) -> usize {
        1 + 3 * self.eyes()
            + if self.vel { 2 * self.eyes() } else { 0 }
            + if self.res { 2 } else { 0 }
            + usize::from(self.input)
    }
}

struct Parser {
    rec: Recording,
    block: Option<(Block, Layout)>,
}

pub fn parse(text: &[u8]) -> Result<Recording, ParseError> {
    let mut p = Parser {
        rec: Recording::empty(Format::Asc),
        block: None,
    };
    let mut source = None;
    for (n, raw) in text.split(|b| *b == b'\n').enumerate() {
        let line = raw.strip_suffix(b"\r").unwrap_or(raw);
        let lineno = n + 1;
        let Some(&first) = line.first() else { continue };
        if first.is_ascii_digit() {
            p.sample(line, lineno)?;
            continue;
        }
        // Calibration dumps continue the previous message on indented or `>` lines.
        if first == b' ' || first == b'\t' || first == b'>' {
            continue;
        }
        let keyword_end = line
            .iter()
            .position(|b| *b == b' ' || *b == b'\t')
            .unwrap_or(line.len());
        let rest = &line[keyword_end..];
        match &line[..keyword_end] {
            b"**" => p.header(trim(rest), &mut source),
            b"MSG" => p.message(rest, lineno)?,
            b"START" => p.start(rest, lineno)?,
            b"END" => p.end(rest, lineno)?,
            b"SAMPLES" => p.samples_header(rest, lineno)?,
            b"EVENTS" | b"PRESCALER" | b"VPRESCALER" | b"PUPIL" => {}
            b"INPUT" | b"BUTTON" => p.input(rest, lineno)?,
            b"SFIX" | b"SSACC" | b"SBLINK" => {}
            b"EFIX" | b"ESACC" | b"EBLINK" => p.event(&line[..keyword_end], rest, lineno)?,
            other => {
                return Err(ParseError::at(
                    lineno,
                    format!(
                        "cannot read a line starting with '{}'",
                        text_of(&other[..other.len().min(40)])
                    ),
                ));
            }
        }
    }
    if let Some((block, _)) = p.block.take() {
        p.rec.blocks.push(block);
    }
    if p.rec.tracker.is_none() {
        p.rec.tracker = source;
    }
    if p.rec.blocks.is_empty() {
        return Err(ParseError::NoData);
    }
    Ok(p.rec)
}

fn eye_of(word: &[u8]) -> Option<Eye> {
    match word {
        b"L" | b"LEFT" => Some(Eye::Left),
        b"R" | b"RIGHT" => Some(Eye::Right),
        _ => None,
    }
}

fn number(field: &[u8], line: usize, what: &str) -> Result<f64, ParseError> {
    float(field).ok_or_else(|| {
        ParseError::at(
            line,
            format!("{what} is not a number: '{}'", text_of(trim(field))),
        )
    })
}

impl Parser {
    fn header(&mut self, rest: &[u8], source: &mut Option<String>) {
        let text = text_of(rest);
        if let Some(converted) = text.strip_prefix("CONVERTED FROM ") {
            self.rec.converter = converted
                .split_once(" using ")
                .map(|(_, c)| c.trim().to_owned());
        } else if let Some(date) = text.strip_prefix("DATE:") {
            self.rec.recorded = Some(date.trim().to_owned());
        } else if let Some(s) = text.strip_prefix("SOURCE:") {
            *source = Some(s.trim().to_owned());
        } else if text.starts_with("EYELINK") {
            self.rec.tracker = Some(text.split_whitespace().collect::<Vec<_>>().join(" "));
        }
    }

    fn message(&mut self, rest: &[u8], line: usize) -> Result<(), ParseError> {
        let rest = trim(rest);
        let split = rest
            .iter()
            .position(|b| *b == b' ' || *b == b'\t')
            .unwrap_or(rest.len());
        let time = number(&rest[..split], line, "the message time")?;
        let mut text = trim(&rest[split..]);
        let mut offset = 0.0;
        // A leading integer is an offset only when more text follows it.
        if let Some(sp) = text.iter().position(|b| *b == b' ') {
            let head = &text[..sp];
            let is_int = !head.is_empty()
                && head
                    .iter()
                    .enumerate()
                    .all(|(i, b)| b.is_ascii_digit() || (i == 0 && *b == b'-' && head.len() > 1));
            if is_int {
                offset = float(head).unwrap_or(0.0);
                text = trim(&text[sp..]);
            }
        }
        let time = time - offset;
        self.interpret(time, text);
        self.rec.messages.push(Message {
            time,
            text: text_of(text),
        });
        Ok(())
    }

    /// Messages that describe the screen or calibration quality.
    fn interpret(&mut self, time: f64, text: &[u8]) {
        let mut w = words(text);
        match w.next() {
            Some(which @ (b"DISPLAY_COORDS" | b"GAZE_COORDS")) => {
                let values: Vec<f64> = w.filter(|t| *t != b"=").filter_map(float).collect();
                if let [l, t, r, b] = values[..] {
                    if which == b"DISPLAY_COORDS" {
                        self.rec.display_coords = Some([l, t, r, b]);
                    } else {
                        self.rec.gaze_coords = Some([l, t, r, b]);
                    }
                }
            }
            Some(b"!CAL") if w.next() == Some(b"VALIDATION") => {
                let tokens: Vec<&[u8]> = words(text).collect();
                let Some(err) = tokens.iter().position(|t| *t == b"ERROR") else {
                    return;
                };
                let eye = tokens[..err].iter().rev().find_map(|t| match *t {
                    b"LEFT" => Some(Eye::Left),
                    b"RIGHT" => Some(Eye::Right),
                    _ => None,
                });
                let avg = tokens.get(err + 1).and_then(|t| float(t));
                let max = tokens
                    .iter()
                    .position(|t| *t == b"avg.")
                    .and_then(|i| tokens.get(i + 1))
                    .and_then(|t| float(t));
                if let (Some(eye), Some(avg_deg), Some(max_deg)) = (eye, avg, max) {
                    self.rec.validations.push(Validation {
                        time,
                        eye,
                        avg_deg,
                        max_deg,
                    });
                }
            }
            _ => {}
        }
    }

    fn start(&mut self, rest: &[u8], line: usize) -> Result<(), ParseError> {
        if let Some((block, _)) = self.block.take() {
            self.rec.blocks.push(block);
        }
        let start = number(
            words(rest).next().unwrap_or_default(),
            line,
            "the START time",
        )?;
        let block = Block {
            start,
            ..Block::default()
        };
        // The sample layout, eyes included, comes only from the block's SAMPLES line, so the
        // eyes named on START cannot promise tracks that were never made.
        self.block = Some((block, Layout::default()));
        Ok(())
    }

    fn end(&mut self, rest: &[u8], line: usize) -> Result<(), ParseError> {
        let end = number(words(rest).next().unwrap_or_default(), line, "the END time")?;
        match self.block.take() {
            Some((mut block, _)) => {
                block.end = Some(end);
                self.rec.blocks.push(block);
                Ok(())
            }
            None => Err(ParseError::at(line, "END without a START")),
        }
    }

    fn samples_header(&mut self, rest: &[u8], line: usize) -> Result<(), ParseError> {
        let Some((block, layout)) = self.block.as_mut() else {
            return Err(ParseError::at(line, "SAMPLES outside a START block"));
        };
        let mut fresh = Layout::default();
        let mut w = words(rest).peekable();
        while let Some(word) = w.next() {
            match word {
                b"GAZE" => block.href = false,
                b"HREF" => block.href = true,
                b"LEFT" => fresh.left = true,
                b"RIGHT" => fresh.right = true,
                b"VEL" => fresh.vel = true,
                b"RES" => fresh.res = true,
                b"HTARGET" => fresh.htarget = true,
                b"INPUT" => fresh.input = true,
                b"RATE" => {
                    block.rate_hz = number(w.next().unwrap_or_default(), line, "the sample rate")?
                }
                b"TRACKING" | b"FILTER" => {
                    w.next();
                }
                _ => {}
            }
        }
        if fresh.eyes() == 0 {
            return Err(ParseError::at(line, "the SAMPLES line names no eye"));
        }
        if block.rate_hz <= 0.0 {
            return Err(ParseError::at(line, "the SAMPLES line has no RATE"));
        }
        block.left = fresh.left.then(EyeTrack::default);
        block.right = fresh.right.then(EyeTrack::default);
        *layout = fresh;
        Ok(())
    }

    fn sample(&mut self, line: &[u8], lineno: usize) -> Result<(), ParseError> {
        let Some((block, layout)) = self.block.as_mut() else {
            return Err(ParseError::at(
                lineno,
                "a sample outside a START … END block",
            ));
        };
        if layout.eyes() == 0 {
            return Err(ParseError::at(
                lineno,
                "a sample before the block's SAMPLES line",
            ));
        }
        let mut fields = [&b""[..]; 8];
        let mut count = 0;
        for field in line.split(|b| *b == b'\t') {
            if count < fields.len() {
                fields[count] = field;
            }
            count += 1;
        }
        // Flags follow the values; HTARGET adds three more fields, when they are present.
        let needed = layout.before_flags();
        if count < needed {
            return Err(ParseError::at(
                lineno,
                format!(
                    "a sample with {count} fields where the SAMPLES line promises {}",
                    needed + 1
                ),
            ));
        }
        let value = |i: usize, what: &str| -> Result<f32, ParseError> {
            let field = if i < fields.len() {
                fields[i]
            } else {
                line.split(|b| *b == b'\t').nth(i).unwrap_or_default()
            };
            float(field).map(|v| v as f32).ok_or_else(|| {
                ParseError::at(
                    lineno,
                    format!("{what} is not a number: '{}'", text_of(trim(field))),
                )
            })
        };
        let time = float(fields[0])
            .ok_or_else(|| ParseError::at(lineno, "the sample time is not a number"))?;
        block.time.push(time);
        let mut at = 1;
        for (present, track) in [
            (layout.left, &mut block.left),
            (layout.right, &mut block.right),
        ] {
            if !present {
                continue;
            }
            let track = track
                .as_mut()
                .expect("a track exists for each eye in the layout");
            track.x.push(value(at, "gaze x")?);
            track.y.push(value(at + 1, "gaze y")?);
            track.pupil.push(value(at + 2, "pupil size")?);
            at += 3;
        }
        Ok(())
    }

    fn input(&mut self, rest: &[u8], line: usize) -> Result<(), ParseError> {
        let mut w = words(rest);
        let time = number(w.next().unwrap_or_default(), line, "the INPUT time")?;
        let value = number(w.next().unwrap_or_default(), line, "the INPUT value")?;
        self.rec.inputs.push((time, value));
        Ok(())
    }

    fn event(&mut self, kind: &[u8], rest: &[u8], line: usize) -> Result<(), ParseError> {
        let mut w = words(rest);
        let eye = w
            .next()
            .and_then(eye_of)
            .ok_or_else(|| ParseError::at(line, "an event without its eye (L or R)"))?;
        let start = number(w.next().unwrap_or_default(), line, "the event start")?;
        let end = number(w.next().unwrap_or_default(), line, "the event end")?;
        let _duration = w.next();
        let (x, y) = match kind {
            b"EFIX" => (w.next().and_then(float), w.next().and_then(float)),
            b"ESACC" => {
                let (_sx, _sy) = (w.next(), w.next());
                (w.next().and_then(float), w.next().and_then(float))
            }
            _ => (None, None),
        };
        let event = Event {
            eye,
            start,
            end,
            x: x.unwrap_or(f64::NAN) as f32,
            y: y.unwrap_or(f64::NAN) as f32,
        };
        // Events belong to the open block; one after END (the tracker's parser closes it
        // late) goes to the block that just ended.
        let block = match self.block.as_mut() {
            Some((block, _)) => block,
            None => self
                .rec
                .blocks
                .last_mut()
                .ok_or_else(|| ParseError::at(line, "an event before any recording block"))?,
        };
        match kind {
            b"EFIX" => block.fixations.push(event),
            b"ESACC" => block.saccades.push(event),
            _ => block.blinks.push(event),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::{ParseError, parse};

    const BLOCK: &str = "START\t100 \tRIGHT\tSAMPLES\tEVENTS\n";

    #[test]
    fn remote_mode_target_fields_follow_the_flags() {
        // docs/formats/eyelink-asc.md §5.5: HTARGET adds target x, y and "distance flags" after the flags.
        let text = format!(
            "{BLOCK}SAMPLES\tGAZE\tRIGHT\tHTARGET\tRATE\t 250.00\tTRACKING\tCR\tFILTER\t2\n\
             100\t  513.2\t  402.0\t  228.0\t... \t 4717.0\t 2908.0\t  611.2 .............\n\
             104\t   .\t   .\t    0.0\t... \t   .\t   .\t   . .............\nEND\t104 \tSAMPLES\tEVENTS\n"
        );
        let b = &parse(text.as_bytes()).unwrap().blocks[0];
        assert_eq!((b.samples(), b.missing(), b.rate_hz), (2, 1, 250.0));
        assert_eq!(b.right.as_ref().unwrap().x[0], 513.2);
    }

    #[test]
    fn velocity_resolution_and_input_columns_sit_after_the_positions() {
        // docs/formats/eyelink-asc.md §5.11: binocular + VEL + RES + INPUT, 15 fields.
        let text = "START\t114409 \tLEFT\tRIGHT\tSAMPLES\tEVENTS\n\
            SAMPLES\tGAZE\tLEFT\tRIGHT\tVEL\tRES\tRATE\t 500.00\tTRACKING\tCR\tFILTER\t2\tINPUT\n\
            114409\t 1920.8\t 1091.8\t  296.0\t 1924.5\t 1090.0\t  410.0\t    8.4\t   17.0\t   -1.5\t   -0.3\t  48.50\t  48.75\t  127.0\t.....\n";
        let b = &parse(text.as_bytes()).unwrap().blocks[0];
        assert_eq!(b.right.as_ref().unwrap().x[0], 1924.5);
        assert_eq!(b.left.as_ref().unwrap().pupil[0], 296.0);
        assert_eq!(b.end, None);
    }

    /// Found by the fuzzer: eyes on START but no SAMPLES line, then a sample.
    #[test]
    fn a_sample_without_a_samples_line_is_an_error_not_a_panic() {
        let err = parse(b"START\t8 \tLEFT\tSAMPLES\tEVENTS\n8\t1.0\t2.0\t3.0\t...\n").unwrap_err();
        assert_eq!(
            err,
            ParseError::at(2, "a sample before the block's SAMPLES line")
        );
    }
}
