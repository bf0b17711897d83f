//! EyeLink exports: ASC files (edf2asc output, optionally gzipped) and Data Viewer sample
//! reports, parsed from bytes into blocks of samples, events and messages. Pure: no I/O.
//! The format notes behind every rule here are `docs/formats/eyelink-asc.md`.

mod asc;
mod num;
mod report;
mod summary;
pub mod writer;

use std::borrow::Cow;
use std::io::Read;

pub use summary::{BlockSummary, Summary, ValidationSummary};

/// Which eye a value or event belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Eye {
    #[serde(rename = "L")]
    Left,
    #[serde(rename = "R")]
    Right,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    Asc,
    SampleReport,
}

impl Format {
    /// `asc` or `sample_report`, as stored and in the API.
    pub fn as_str(self) -> &'static str {
        match self {
            Format::Asc => "asc",
            Format::SampleReport => "sample_report",
        }
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A stored column's text, for the store's row mapping.
impl TryFrom<String> for Format {
    type Error = String;
    fn try_from(raw: String) -> Result<Format, String> {
        match raw.as_str() {
            "asc" => Ok(Format::Asc),
            "sample_report" => Ok(Format::SampleReport),
            other => Err(format!("not a file format: '{other}'")),
        }
    }
}

/// One eye's samples in a block; `NaN` marks a missing value.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EyeTrack {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub pupil: Vec<f32>,
}

impl EyeTrack {
    /// Whether sample `i` has a position (a lost eye has `.` positions, or pupil 0).
    pub fn valid(&self, i: usize) -> bool {
        !self.x[i].is_nan() && !self.y[i].is_nan() && self.pupil[i] != 0.0
    }
}

/// A start/end event, or a fixation with its mean position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    pub eye: Eye,
    pub start: f64,
    pub end: f64,
    /// Mean position (fixations) or end position (saccades), when known.
    pub x: f32,
    pub y: f32,
}

/// One `START` … `END` recording block.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Block {
    pub start: f64,
    /// `None` when the file stops before the block's `END`.
    pub end: Option<f64>,
    pub rate_hz: f64,
    /// `true` for HREF samples (head-referenced, not screen pixels).
    pub href: bool,
    /// Sample times in ms; at 2 kHz in old files each time appears twice, in order.
    pub time: Vec<f64>,
    pub left: Option<EyeTrack>,
    pub right: Option<EyeTrack>,
    pub fixations: Vec<Event>,
    pub saccades: Vec<Event>,
    pub blinks: Vec<Event>,
}

impl Block {
    pub fn samples(&self) -> usize {
        self.time.len()
    }

    /// Samples with no position for any recorded eye.
    pub fn missing(&self) -> usize {
        (0..self.samples())
            .filter(|&i| {
                !self.left.as_ref().is_some_and(|e| e.valid(i))
                    && !self.right.as_ref().is_some_and(|e| e.valid(i))
            })
            .count()
    }

    pub fn eyes(&self) -> &'static str {
        match (self.left.is_some(), self.right.is_some()) {
            (true, true) => "LR",
            (true, false) => "L",
            (false, true) => "R",
            (false, false) => "",
        }
    }

    /// The last sample time, standing in for `END` when it is missing.
    pub fn end_or_last(&self) -> f64 {
        self.end
            .or_else(|| self.time.last().copied())
            .unwrap_or(self.start)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    /// The event time: the line's time minus its optional offset (Data Viewer convention).
    pub time: f64,
    pub text: String,
}

/// A `!CAL VALIDATION` result.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Validation {
    pub time: f64,
    pub eye: Eye,
    pub avg_deg: f64,
    pub max_deg: f64,
}

/// The last validation before `time`, of `eye` or of any eye.
pub fn latest_validation(
    validations: &[Validation],
    eye: Option<Eye>,
    time: f64,
) -> Option<&Validation> {
    validations
        .iter()
        .rev()
        .find(|v| v.time <= time && eye.is_none_or(|e| e == v.eye))
}

#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub format: Format,
    pub tracker: Option<String>,
    pub recorded: Option<String>,
    pub converter: Option<String>,
    pub blocks: Vec<Block>,
    pub messages: Vec<Message>,
    /// `INPUT`/`BUTTON` port changes: (time, value).
    pub inputs: Vec<(f64, f64)>,
    /// `DISPLAY_COORDS left top right bottom`, the screen in pixels.
    pub display_coords: Option<[f64; 4]>,
    /// `GAZE_COORDS`, the gaze coordinate frame, a stand-in when `DISPLAY_COORDS` is absent.
    pub gaze_coords: Option<[f64; 4]>,
    pub validations: Vec<Validation>,
}

impl Recording {
    pub fn empty(format: Format) -> Recording {
        Recording {
            format,
            tracker: None,
            recorded: None,
            converter: None,
            blocks: Vec::new(),
            messages: Vec::new(),
            inputs: Vec::new(),
            display_coords: None,
            gaze_coords: None,
            validations: Vec::new(),
        }
    }

    pub fn summary(&self) -> Summary {
        Summary::of(self)
    }

    /// SHA-256 of what the recording holds, not how its file spells it: every block's
    /// samples (times, each eye's position and pupil), events and the messages. The same
    /// recording sent as `.asc`, as `.asc.gz` or with CRLF line endings has one digest, so a
    /// second import of it is found whatever its bytes.
    pub fn content_digest(&self) -> String {
        use sha2::{Digest, Sha256};
        let mut sha = Sha256::new();
        let floats = |sha: &mut Sha256, values: &[f32]| {
            for v in values {
                sha.update(v.to_bits().to_le_bytes());
            }
        };
        for block in &self.blocks {
            sha.update(b"block");
            sha.update(block.rate_hz.to_bits().to_le_bytes());
            sha.update([u8::from(block.href)]);
            for t in &block.time {
                sha.update(t.to_bits().to_le_bytes());
            }
            for (name, eye) in [(b"left", &block.left), (b"rght", &block.right)] {
                if let Some(eye) = eye {
                    sha.update(name);
                    floats(&mut sha, &eye.x);
                    floats(&mut sha, &eye.y);
                    floats(&mut sha, &eye.pupil);
                }
            }
            for (name, events) in [
                (b"fix", &block.fixations),
                (b"sac", &block.saccades),
                (b"bli", &block.blinks),
            ] {
                sha.update(name);
                for e in events {
                    sha.update([u8::from(e.eye == Eye::Right)]);
                    sha.update(e.start.to_bits().to_le_bytes());
                    sha.update(e.end.to_bits().to_le_bytes());
                    floats(&mut sha, &[e.x, e.y]);
                }
            }
        }
        sha.update(b"msg");
        for m in &self.messages {
            sha.update(m.time.to_bits().to_le_bytes());
            // A message's text as the line held it, less a line end's carriage return.
            sha.update(m.text.trim_end_matches('\r').as_bytes());
            sha.update([0]);
        }
        sha.finalize().iter().map(|b| format!("{b:02x}")).collect()
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ParseError {
    #[error("this is an EyeLink EDF (binary) file; convert it with edf2asc first")]
    Edf,
    #[error(
        "this is a binary file, not an EyeLink ASC file or sample report; if it is an EDF file, convert it with edf2asc first"
    )]
    Binary,
    #[error("the .gz file could not be decompressed: {0}")]
    Gzip(String),
    #[error("the file is empty")]
    Empty,
    #[error("line {line}: {message}")]
    Line { line: usize, message: String },
    #[error("the file has no recording block (no START line and no samples)")]
    NoData,
    /// A `.gz` file that inflates past the ceiling (a decompression bomb, or a session far
    /// larger than any eye tracker records).
    #[error("the .gz file decompresses to more than {limit} bytes")]
    TooLarge { limit: u64 },
}

impl ParseError {
    pub(crate) fn at(line: usize, message: impl Into<String>) -> ParseError {
        ParseError::Line {
            line,
            message: message.into(),
        }
    }
}

/// How much text a `.gz` file may inflate to unless told otherwise: about nine times a
/// two-hour 1000 Hz binocular session (some 450 MB of ASC text, at the 7.45 MB per two
/// minutes that `benches/README.md` measured).
pub const DEFAULT_MAX_TEXT_BYTES: u64 = 4 << 30;

/// Parses an ASC file, a gzipped ASC file or a sample report; the kind is told by content.
pub fn parse(bytes: &[u8]) -> Result<Recording, ParseError> {
    parse_within(bytes, DEFAULT_MAX_TEXT_BYTES)
}

/// [`parse`], with a `.gz` file inflated to at most `max_text` bytes.
pub fn parse_within(bytes: &[u8], max_text: u64) -> Result<Recording, ParseError> {
    let text = decompress(bytes, max_text)?;
    let text: &[u8] = &text;
    if text.iter().all(|b| b.is_ascii_whitespace()) {
        return Err(ParseError::Empty);
    }
    if text.starts_with(b"SR_RESEARCH") {
        return Err(ParseError::Edf);
    }
    if text[..text.len().min(4096)].contains(&0) {
        return Err(ParseError::Binary);
    }
    if report::looks_like(text) {
        report::parse(text)
    } else {
        asc::parse(text)
    }
}

/// Whether `head` (a file's first bytes) starts a gzip stream.
pub fn is_gzip(head: &[u8]) -> bool {
    head.starts_with(&[0x1f, 0x8b])
}

/// Inflates the gzip stream `gz` into `out` as it comes, never past `max_text` bytes. The
/// text's first 4 KiB are looked at before more is inflated: an EDF or binary file (a gzip
/// of zeros, say) is refused there, not after gigabytes. The text then goes where the
/// caller keeps it (a scratch file to be mapped), not into this process's memory.
pub fn inflate(
    gz: impl Read,
    mut out: impl std::io::Write,
    max_text: u64,
) -> Result<u64, ParseError> {
    let gzip = |e: std::io::Error| ParseError::Gzip(e.to_string());
    let mut text = flate2::read::MultiGzDecoder::new(gz).take(max_text.saturating_add(1));
    let mut head = Vec::with_capacity(4096);
    (&mut text)
        .take(4096)
        .read_to_end(&mut head)
        .map_err(gzip)?;
    if head.starts_with(b"SR_RESEARCH") {
        return Err(ParseError::Edf);
    }
    if head.contains(&0) {
        return Err(ParseError::Binary);
    }
    out.write_all(&head).map_err(gzip)?;
    let written = head.len() as u64 + std::io::copy(&mut text, &mut out).map_err(gzip)?;
    if written > max_text {
        return Err(ParseError::TooLarge { limit: max_text });
    }
    out.flush().map_err(gzip)?;
    Ok(written)
}

/// Inflates a `.gz` file into memory with [`inflate`] (a plain file is borrowed as it is).
fn decompress(bytes: &[u8], max_text: u64) -> Result<Cow<'_, [u8]>, ParseError> {
    if !is_gzip(bytes) {
        return Ok(Cow::Borrowed(bytes));
    }
    // ASC text compresses about sixfold; the guess is only where the buffer starts.
    let guess = (bytes.len() as u64).saturating_mul(6).min(max_text) as usize;
    let mut out = Vec::with_capacity(guess);
    inflate(bytes, &mut out, max_text)?;
    Ok(Cow::Owned(out))
}

/// Message text as UTF-8 where it is, Latin-1 where it is not (old Windows experiments).
pub(crate) fn text_of(bytes: &[u8]) -> String {
    match std::str::from_utf8(bytes) {
        Ok(s) => s.to_owned(),
        Err(_) => bytes.iter().map(|&b| b as char).collect(),
    }
}
