//! NumPy's `.npy` format (version 1.0) written as the values come: a table too large to
//! hold (a million-frame video's regions, 208 MB as float32) streams through a small buffer
//! instead of being built as an array first. Arrays that fit in memory go through
//! `ndarray-npy`; this module's test reads what it writes back with it.

use std::io::{self, Write};

/// Writes a C-order little-endian float32 array of `shape` whose values, in order, are
/// `values`; refuses a count that does not fill the shape.
pub fn write_f32(
    mut out: impl Write,
    shape: &[usize],
    values: impl Iterator<Item = f32>,
) -> io::Result<()> {
    out.write_all(&header(shape))?;
    let want: usize = shape.iter().product();
    let mut written = 0usize;
    for v in values {
        out.write_all(&v.to_le_bytes())?;
        written += 1;
    }
    if written != want {
        return Err(io::Error::other(format!(
            "{written} values for a shape of {want}"
        )));
    }
    out.flush()
}

/// The magic, version, header length and the header's dictionary, padded with spaces to a
/// multiple of 64 bytes and ended by a newline (the format's rule).
fn header(shape: &[usize]) -> Vec<u8> {
    let dims = match shape {
        [one] => format!("({one},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {dims}, }}");
    let unpadded = 10 + dict.len() + 1;
    dict.push_str(&" ".repeat(unpadded.next_multiple_of(64) - unpadded));
    dict.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    bytes.extend_from_slice(dict.as_bytes());
    bytes
}

#[cfg(test)]
mod tests {
    use ndarray_npy::ReadNpyExt;

    #[test]
    fn what_is_written_reads_back_as_the_same_array() {
        for shape in [vec![3usize, 13, 4], vec![5], vec![0, 28]] {
            let n: usize = shape.iter().product();
            let values: Vec<f32> = (0..n).map(|i| i as f32 * 0.5 - 3.0).collect();
            let mut out = Vec::new();
            super::write_f32(&mut out, &shape, values.iter().copied()).unwrap();
            let back = ndarray::ArrayD::<f32>::read_npy(&out[..]).unwrap();
            assert_eq!(back.shape(), &shape[..]);
            assert_eq!(back.iter().copied().collect::<Vec<_>>(), values);
        }
        assert!(super::write_f32(Vec::new(), &[2, 2], [1.0f32].into_iter()).is_err());
    }
}
