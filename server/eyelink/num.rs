//! Number fields as EyeLink prints them: right-aligned fixed point (`  528.2`), `.` for
//! missing, occasionally exponents (`2.2e+006`). Parsed from bytes without allocating.

/// A float field; `.` (missing) is `NaN`. `None` when it is not a number at all.
pub fn float(field: &[u8]) -> Option<f64> {
    let f = trim(field);
    if f == b"." {
        return Some(f64::NAN);
    }
    let (neg, digits) = match f.first()? {
        b'-' => (true, &f[1..]),
        b'+' => (false, &f[1..]),
        _ => (false, f),
    };
    let mut int: u64 = 0;
    let mut i = 0;
    while i < digits.len() && digits[i].is_ascii_digit() && i < 18 {
        int = int * 10 + u64::from(digits[i] - b'0');
        i += 1;
    }
    let mut value = int as f64;
    if i < digits.len() && digits[i] == b'.' {
        i += 1;
        let (mut frac, mut scale) = (0u64, 1u64);
        while i < digits.len() && digits[i].is_ascii_digit() && scale < 1_000_000_000_000 {
            frac = frac * 10 + u64::from(digits[i] - b'0');
            scale *= 10;
            i += 1;
        }
        value += frac as f64 / scale as f64;
    }
    if i == 0 || i < digits.len() {
        // Exponents, long digit runs: rare, so the standard parser is fine.
        return std::str::from_utf8(f).ok()?.parse().ok();
    }
    Some(if neg { -value } else { value })
}

pub fn trim(field: &[u8]) -> &[u8] {
    let start = field
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(field.len());
    let end = field
        .iter()
        .rposition(|b| !b.is_ascii_whitespace())
        .map_or(start, |p| p + 1);
    &field[start..end]
}

/// Splits on any run of spaces and tabs.
pub fn words(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(|b| *b == b' ' || *b == b'\t')
        .filter(|w| !w.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eyelink_number_forms() {
        let close = |f: &[u8], v: f64| (float(f).unwrap() - v).abs() < 1e-9;
        assert!(close(b"  528.2", 528.2));
        assert!(close(b"-5420.0", -5420.0));
        assert!(close(b"2154556.5", 2154556.5));
        assert!(close(b"8258957 ", 8258957.0));
        assert!(close(b"2.2e+006", 2.2e6));
        assert!(close(b"2.3e+06", 2.3e6));
        assert!(float(b"   .").unwrap().is_nan());
        assert_eq!(float(b"abc"), None);
        assert_eq!(float(b""), None);
        assert_eq!(float(b"12x"), None);
    }
}
