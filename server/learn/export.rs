//! A dataset as files a Keras user can train on: `X.npy` (float32, n × 30 × 28), `y.npy`
//! (int64, n), `groups.npy` (the participant codes, NumPy unicode strings), and one long CSV.

use ndarray_npy::WriteNpyExt;

use super::{Samples, WINDOW};
use crate::scene::FEATURES;

pub fn x_npy(s: &Samples) -> Vec<u8> {
    let array = ndarray::Array3::from_shape_vec((s.len(), WINDOW, FEATURES), s.x.clone())
        .expect("n × 30 × 28 values");
    let mut out = Vec::new();
    array.write_npy(&mut out).expect("in memory");
    out
}

fn int64_npy(values: impl Iterator<Item = i64>) -> Vec<u8> {
    let mut out = Vec::new();
    ndarray::Array1::from_iter(values)
        .write_npy(&mut out)
        .expect("in memory");
    out
}

pub fn y_npy(s: &Samples) -> Vec<u8> {
    int64_npy(s.y.iter().map(|y| i64::from(*y)))
}

/// Each window's first frame (int64, n): a `start % k == 0` filter keeps the windows a
/// run with window step k trains on.
pub fn start_npy(s: &Samples) -> Vec<u8> {
    int64_npy(s.start.iter().map(|v| i64::from(*v)))
}

/// NumPy's `<U{width}` array of the codes: version 1.0 header, then each string as
/// little-endian UTF-32 padded to the width (ndarray-npy writes numbers only).
pub fn groups_npy(s: &Samples) -> Vec<u8> {
    let width = s
        .participant
        .iter()
        .map(|p| p.chars().count())
        .max()
        .unwrap_or(1)
        .max(1);
    let mut header = format!(
        "{{'descr': '<U{width}', 'fortran_order': False, 'shape': ({},), }}",
        s.len()
    );
    // Magic (6) + version (2) + length (2) + header + newline, padded to 64 bytes.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for p in &s.participant {
        let mut n = 0;
        for c in p.chars() {
            out.extend_from_slice(&(c as u32).to_le_bytes());
            n += 1;
        }
        out.extend(std::iter::repeat_n(0u8, (width - n) * 4));
    }
    out
}

/// One row per window and step: `window,participant,video_id,frame,step,target,` then the
/// 28 features of that frame.
pub fn csv(s: &Samples) -> Vec<u8> {
    let mut w = crate::sheet::Sheet::default();
    let mut header: Vec<String> = [
        "window",
        "participant",
        "video_id",
        "frame",
        "step",
        "target",
    ]
    .map(String::from)
    .to_vec();
    header.extend(crate::scene::table::feature_names());
    w.row(&header);
    for i in 0..s.len() {
        for t in 0..WINDOW {
            let mut row = vec![
                i.to_string(),
                s.participant[i].clone(),
                s.video[i].to_string(),
                (s.start[i] as usize + t).to_string(),
                t.to_string(),
                s.y[i].to_string(),
            ];
            let at = (i * WINDOW + t) * FEATURES;
            row.extend(s.x[at..at + FEATURES].iter().map(|v| v.to_string()));
            w.row(&row);
        }
    }
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_codes_npy_has_numpys_header_and_fixed_width_strings() {
        let s = Samples {
            y: vec![0, 1],
            participant: vec!["C01".into(), "A1".into()],
            ..Samples::default()
        };
        let bytes = groups_npy(&s);
        assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
        let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + len) % 64, 0, "the data starts on a 64-byte boundary");
        let header = std::str::from_utf8(&bytes[10..10 + len]).unwrap();
        assert!(header.starts_with("{'descr': '<U3', 'fortran_order': False, 'shape': (2,), }"));
        assert_eq!(bytes.len(), 10 + len + 2 * 3 * 4);
        assert_eq!(&bytes[10 + len..10 + len + 4], &[b'C', 0, 0, 0]);
        assert_eq!(&bytes[bytes.len() - 4..], &[0, 0, 0, 0], "A1 padded");
    }
}
