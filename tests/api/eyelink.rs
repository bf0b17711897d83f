//! The EyeLink parser on real and generated files: the fixtures every clone has
//! (`fixtures/eyelink/`), and the opt-in corpus of real files that may not be redistributed
//! (`GAZELAB_EYELINK_CORPUS`, which CI sets).
//!
//! Expected counts were taken independently of our parser, with awk over the raw text
//! (CR stripped, the .gz decompressed with zcat), by the rules of [`count_lines`]:
//!   blocks = lines starting `START`; samples = lines starting with a digit; missing =
//!   samples whose x field is `.` for every eye of the block (fields 2 and 5 when the START
//!   line names LEFT and RIGHT, else field 2); messages = lines starting `MSG`; fixations /
//!   saccades / blinks = lines starting `EFIX` / `ESACC` / `EBLINK`; inputs = `INPUT` lines.

use gazelab::eyelink::{ParseError, parse};

use crate::fixtures::{Corpus, fixture, generated};

/// Where a file of the table lives.
#[derive(Clone, Copy, PartialEq)]
enum Source {
    Fixture,
    Corpus,
}

fn read(source: Source, name: &str, test: &str) -> Option<Vec<u8>> {
    match source {
        Source::Fixture => Some(fixture(&format!("eyelink/{name}"))),
        Source::Corpus => Corpus::EyeLink.file(test, name),
    }
}

/// A file's text, decompressed where its name ends in `.gz`.
fn plain_text(name: &str, bytes: &[u8]) -> Vec<u8> {
    if name.ends_with(".gz") {
        crate::fixtures::gunzip(bytes)
    } else {
        bytes.to_vec()
    }
}

/// The counts of [`Expected`] by the awk rules above, on the text alone.
fn count_lines(bytes: &[u8]) -> [usize; 8] {
    let text = String::from_utf8_lossy(bytes).replace('\r', "");
    let mut n = [0usize; 8];
    let mut both = false;
    for line in text.lines() {
        let fields: Vec<&str> = line.split_whitespace().collect();
        let Some(first) = fields.first() else {
            continue;
        };
        match *first {
            "START" => {
                n[0] += 1;
                both = line.contains("LEFT") && line.contains("RIGHT");
            }
            "MSG" => n[3] += 1,
            "EFIX" => n[4] += 1,
            "ESACC" => n[5] += 1,
            "EBLINK" => n[6] += 1,
            "INPUT" => n[7] += 1,
            _ if line.starts_with(|c: char| c.is_ascii_digit()) => {
                n[1] += 1;
                let missing = |i: usize| fields.get(i).is_none_or(|f| *f == ".");
                if missing(1) && (!both || missing(4)) {
                    n[2] += 1;
                }
            }
            _ => {}
        }
    }
    n
}

struct Expected {
    source: Source,
    file: &'static str,
    blocks: usize,
    samples: usize,
    missing: usize,
    messages: usize,
    fixations: usize,
    saccades: usize,
    blinks: usize,
    inputs: usize,
    eyes: &'static str,
    rate_hz: f64,
}

const FILES: [Expected; 6] = [
    Expected {
        source: Source::Corpus,
        file: "chen-a__0001.asc",
        blocks: 2,
        samples: 2817,
        missing: 23,
        messages: 140,
        fixations: 7,
        saccades: 6,
        blinks: 1,
        inputs: 8,
        eyes: "R",
        rate_hz: 1000.0,
    },
    Expected {
        source: Source::Corpus,
        file: "mne-testing-data__test_eyelink.asc",
        blocks: 1,
        samples: 30236,
        missing: 285,
        messages: 117,
        fixations: 252,
        saccades: 252,
        blinks: 26,
        inputs: 50,
        eyes: "LR",
        rate_hz: 500.0,
    },
    Expected {
        source: Source::Fixture,
        file: "pymovements__eyelink_binocular_example.asc",
        blocks: 1,
        samples: 368,
        missing: 80,
        messages: 109,
        fixations: 4,
        saccades: 2,
        blinks: 2,
        inputs: 0,
        eyes: "LR",
        rate_hz: 1000.0,
    },
    Expected {
        source: Source::Fixture,
        file: "pymovements__eyelink_monocular_2khz_example.asc",
        blocks: 1,
        samples: 16,
        missing: 0,
        messages: 102,
        fixations: 2,
        saccades: 1,
        blinks: 0,
        inputs: 5,
        eyes: "L",
        rate_hz: 2000.0,
    },
    Expected {
        source: Source::Corpus,
        file: "syelink__left_eye.asc",
        blocks: 4,
        samples: 70291,
        missing: 1356,
        messages: 194,
        fixations: 228,
        saccades: 224,
        blinks: 13,
        inputs: 21,
        eyes: "L",
        rate_hz: 500.0,
    },
    Expected {
        source: Source::Corpus,
        file: "eyelinker__mono2000.asc.gz",
        blocks: 4,
        samples: 8976,
        missing: 0,
        messages: 150,
        fixations: 13,
        saccades: 9,
        blinks: 0,
        inputs: 16,
        eyes: "R",
        rate_hz: 2000.0,
    },
];

#[test]
fn every_real_file_parses_with_the_independently_counted_totals() {
    for e in &FILES {
        let Some(bytes) = read(e.source, e.file, "every_real_file") else {
            continue;
        };
        let text = plain_text(e.file, &bytes);
        assert_eq!(
            count_lines(&text),
            [
                e.blocks,
                e.samples,
                e.missing,
                e.messages,
                e.fixations,
                e.saccades,
                e.blinks,
                e.inputs
            ],
            "{}: the table's counts are the text's",
            e.file
        );
        let s = parse(&bytes)
            .unwrap_or_else(|err| panic!("{}: {err}", e.file))
            .summary();
        let got = (
            s.blocks.len(),
            s.samples,
            s.missing,
            s.messages,
            s.fixations,
            s.saccades,
            s.blinks,
            s.inputs,
        );
        let want = (
            e.blocks,
            e.samples,
            e.missing,
            e.messages,
            e.fixations,
            e.saccades,
            e.blinks,
            e.inputs,
        );
        assert_eq!(
            got, want,
            "{}: (blocks, samples, missing, messages, fixations, saccades, blinks, inputs)",
            e.file
        );
        assert!(
            s.blocks
                .iter()
                .all(|b| b.eyes == e.eyes && b.rate_hz == e.rate_hz),
            "{}",
            e.file
        );
    }
}

/// The generated fixtures read back as the recordings they were written from, and their
/// text gives the same counts as the parser.
#[test]
fn generated_files_read_back_with_the_counts_of_their_text() {
    for (name, bytes) in generated() {
        if !name.starts_with("eyelink/") {
            continue;
        }
        let s = parse(&bytes)
            .unwrap_or_else(|e| panic!("{name}: {e}"))
            .summary();
        let plain = plain_text(name, &bytes);
        assert_eq!(
            [
                s.blocks.len(),
                s.samples,
                s.missing,
                s.messages,
                s.fixations,
                s.saccades,
                s.blinks,
                s.inputs
            ],
            count_lines(&plain),
            "{name}"
        );
    }
    let two = crate::fixtures::two_block_session();
    let s = parse(&fixture(
        "eyelink/generated/right_500hz_two_blocks_crlf.asc",
    ))
    .unwrap()
    .summary();
    assert_eq!(
        s.blocks
            .iter()
            .map(|b| (b.eyes, b.rate_hz, b.samples))
            .collect::<Vec<_>>(),
        two.blocks
            .iter()
            .map(|b| ("R", 500.0, b.samples()))
            .collect::<Vec<_>>()
    );
}

#[test]
fn header_screen_and_validation_are_read() {
    let s = parse(&fixture("eyelink/generated/binocular_1000hz.asc"))
        .unwrap()
        .summary();
    assert!(
        s.tracker
            .as_deref()
            .unwrap()
            .contains("(EyeLink 1000 Plus)"),
        "{:?}",
        s.tracker
    );
    assert_eq!(s.display_coords, Some([0.0, 0.0, 1919.0, 1079.0]));
    // MSG … !CAL VALIDATION HV9 LR LEFT  GOOD ERROR 0.41 avg. 0.80 max …
    let left = s
        .validation
        .iter()
        .find(|v| v.eye == gazelab::eyelink::Eye::Left)
        .unwrap();
    assert_eq!((left.avg_deg, left.max_deg), (0.41, 0.80));

    let test = "header_screen_and_validation_are_read";
    if let Some(syelink) = Corpus::EyeLink.file(test, "syelink__left_eye.asc") {
        let s = parse(&syelink).unwrap().summary();
        assert_eq!(s.display_coords, Some([0.0, 0.0, 1279.0, 1023.0]));
    }
    if let Some(mne) = Corpus::EyeLink.file(test, "mne-testing-data__test_eyelink.asc") {
        let mne = parse(&mne).unwrap().summary();
        assert_eq!(
            mne.display_coords,
            Some([0.0, 0.0, 1919.0, 1079.0]),
            "the `DISPLAY_COORDS = …` form"
        );
        // MSG 5504329 !CAL VALIDATION HV13 LR LEFT  GOOD ERROR 0.30 avg. 0.90 max …
        let left = mne
            .validation
            .iter()
            .find(|v| v.eye == gazelab::eyelink::Eye::Left)
            .unwrap();
        assert_eq!((left.avg_deg, left.max_deg), (0.30, 0.90));
    }
}

#[test]
fn fractional_times_and_message_offsets_follow_the_data_viewer_conventions() {
    let rec = parse(&fixture(
        "eyelink/pymovements__eyelink_monocular_2khz_example.asc",
    ))
    .unwrap();
    let b = &rec.blocks[0];
    assert_eq!(b.time[1] - b.time[0], 0.5, "half-millisecond sample times");
    // MSG 2096367.0 -4 SYNCTIME 766 0: the event happened at 2096367 − (−4).
    let sync = rec
        .messages
        .iter()
        .find(|m| m.text.starts_with("SYNCTIME 766"))
        .unwrap();
    assert_eq!(sync.time, 2096371.0);
    if let Some(gz) = Corpus::EyeLink.file("fractional_times", "eyelinker__mono2000.asc.gz") {
        let gz = parse(&gz).unwrap();
        // MSG 8259022 -6 !V DRAW_LIST …: the event happened at 8259022 − (−6).
        let draw = gz
            .messages
            .iter()
            .find(|m| m.text.starts_with("!V DRAW_LIST"))
            .unwrap();
        assert_eq!(draw.time, 8259028.0);
        assert_eq!(
            gz.blocks[0].time[0], gz.blocks[0].time[1],
            "integer times repeat at 2 kHz, kept in order"
        );
    }
}

/// The two-block CRLF fixture as text, and the same with LF line ends.
fn two_blocks() -> (String, String) {
    let text =
        String::from_utf8(fixture("eyelink/generated/right_500hz_two_blocks_crlf.asc")).unwrap();
    let lf = text.replace("\r\n", "\n");
    (text, lf)
}

#[test]
fn crlf_missing_newline_and_missing_end_are_accepted() {
    let (text, lf) = two_blocks();
    assert!(text.contains("\r\n"));
    let samples = parse(text.as_bytes()).unwrap().summary().samples;
    let cut_at_end = lf.rfind("\nEND").unwrap();
    let no_end = parse(&lf.as_bytes()[..cut_at_end]).unwrap();
    assert_eq!(no_end.blocks.len(), 2);
    assert_eq!(
        no_end.blocks[1].end, None,
        "a recording that stops before END keeps its samples"
    );
    let no_newline = parse(lf.trim_end().as_bytes()).unwrap();
    assert_eq!(no_newline.summary().samples, samples);
}

#[test]
fn bad_files_are_refused_with_a_reason_naming_the_line() {
    let (text, _) = two_blocks();
    // Cut inside a sample line of the second block, after its time and first value.
    let second = text.match_indices("\nSTART").nth(1).unwrap().0;
    let line = second + text[second..].find("\n106").unwrap() + 1;
    let cut = line + text[line..].find('\t').unwrap() + 8;
    let err = parse(&text.as_bytes()[..cut]).unwrap_err();
    assert!(matches!(err, ParseError::Line { .. }), "{err}");
    assert!(
        err.to_string()
            .contains("fields where the SAMPLES line promises"),
        "{err}"
    );

    let value = text[line..].split('\t').nth(1).unwrap().to_owned();
    let garbled = text.replacen(&format!("\t{value}\t"), "\t 19x0.3\t", 1);
    assert!(garbled != text, "a value was garbled");
    let err = parse(garbled.as_bytes()).unwrap_err().to_string();
    assert!(
        err.starts_with("line ") && err.contains("'19x0.3'"),
        "{err}"
    );
    let mut edf = b"SR_RESEARCH_COMBFILE\0\0\x01".to_vec();
    edf.extend_from_slice(&[0u8; 64]);
    assert_eq!(
        parse(&edf).unwrap_err().to_string(),
        "this is an EyeLink EDF (binary) file; convert it with edf2asc first"
    );
    assert_eq!(parse(b"").unwrap_err(), ParseError::Empty);
    let err = parse(b"hello world\nthis is not eye data\n")
        .unwrap_err()
        .to_string();
    assert_eq!(err, "line 1: cannot read a line starting with 'hello'");
    assert!(matches!(
        parse(&[0x1f, 0x8b, 0, 1, 2]).unwrap_err(),
        ParseError::Gzip(_)
    ));
}

#[test]
fn non_utf8_message_bytes_are_kept_as_latin1() {
    let mut text = fixture("eyelink/pymovements__eyelink_binocular_example.asc");
    let at = text.windows(5).position(|w| w == b"MSG\t1").unwrap();
    let line_end = at + text[at..].iter().position(|b| *b == b'\n').unwrap();
    text.splice(line_end..line_end, [b' ', 0xC4, 0xD6]);
    let rec = parse(&text).unwrap();
    assert!(rec.messages.iter().any(|m| m.text.ends_with(" ÄÖ")));
}
