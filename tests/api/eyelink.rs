//! The EyeLink parser on the real files in `../shared/eyelink-samples/`, read in place.
//!
//! Expected counts were taken independently of our parser, with awk over the raw text
//! (CR stripped, the .gz decompressed with zcat):
//!   blocks = lines starting `START`; samples = lines starting with a digit; missing =
//!   samples whose x field is `.` for every eye of the block (fields 2 and 5 when the START
//!   line names LEFT and RIGHT, else field 2); messages = lines starting `MSG`; fixations /
//!   saccades / blinks = lines starting `EFIX` / `ESACC` / `EBLINK`; inputs = `INPUT` lines.

use std::path::PathBuf;

use gazelab::eyelink::{ParseError, parse};

fn sample(name: &str) -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/eyelink-samples")
        .join(name);
    std::fs::read(&path)
        .unwrap_or_else(|e| panic!("{} must exist (CI has ../shared): {e}", path.display()))
}

struct Expected {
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
fn every_shared_file_parses_with_the_independently_counted_totals() {
    for e in &FILES {
        let s = parse(&sample(e.file))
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

#[test]
fn header_screen_and_validation_are_read() {
    let s = parse(&sample("syelink__left_eye.asc")).unwrap().summary();
    assert!(
        s.tracker
            .as_deref()
            .unwrap()
            .contains("(EyeLink 1000 Plus)"),
        "{:?}",
        s.tracker
    );
    assert_eq!(s.display_coords, Some([0.0, 0.0, 1279.0, 1023.0]));
    let mne = parse(&sample("mne-testing-data__test_eyelink.asc"))
        .unwrap()
        .summary();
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

#[test]
fn fractional_times_and_message_offsets_follow_the_data_viewer_conventions() {
    let rec = parse(&sample("pymovements__eyelink_monocular_2khz_example.asc")).unwrap();
    let b = &rec.blocks[0];
    assert_eq!(b.time[1] - b.time[0], 0.5, "half-millisecond sample times");
    let gz = parse(&sample("eyelinker__mono2000.asc.gz")).unwrap();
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

#[test]
fn crlf_missing_newline_and_missing_end_are_accepted() {
    let text = String::from_utf8(sample("chen-a__0001.asc")).unwrap();
    assert!(text.contains("\r\n"));
    let lf = text.replace("\r\n", "\n");
    let cut_at_end = lf.rfind("\nEND").unwrap();
    let no_end = parse(&lf.as_bytes()[..cut_at_end]).unwrap();
    assert_eq!(no_end.blocks.len(), 2);
    assert_eq!(
        no_end.blocks[1].end, None,
        "a recording that stops before END keeps its samples"
    );
    let no_newline = parse(lf.trim_end().as_bytes()).unwrap();
    assert_eq!(no_newline.summary().samples, 2817);
}

#[test]
fn bad_files_are_refused_with_a_reason_naming_the_line() {
    let text = String::from_utf8(sample("chen-a__0001.asc")).unwrap();
    let middle = text.find("\n3834000\t").unwrap();
    let truncated = &text[..middle + 12];
    let err = parse(truncated.as_bytes()).unwrap_err();
    assert!(matches!(err, ParseError::Line { .. }), "{err}");
    assert!(
        err.to_string()
            .contains("fields where the SAMPLES line promises"),
        "{err}"
    );

    let garbled = text.replacen("\t 1970.3\t", "\t 19x0.3\t", 1);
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
    let mut text = sample("pymovements__eyelink_binocular_example.asc");
    let at = text.windows(5).position(|w| w == b"MSG\t1").unwrap();
    let line_end = at + text[at..].iter().position(|b| *b == b'\n').unwrap();
    text.splice(line_end..line_end, [b' ', 0xC4, 0xD6]);
    let rec = parse(&text).unwrap();
    assert!(rec.messages.iter().any(|m| m.text.ends_with(" ÄÖ")));
}
