//! Single-use invitation codes: 65 bits of randomness, written in Crockford's base32 (no
//! I, L, O or U) in three groups, `7KQ4-MZ2D-X9TB-A`, easy to read aloud and to type on a
//! phone. What a respondent types is read leniently: case, spaces and dashes do not matter,
//! and the letters people confuse with digits are read as those digits.

/// Crockford's base32 alphabet.
const ALPHABET: &[u8; 32] = b"0123456789ABCDEFGHJKMNPQRSTVWXYZ";

/// Characters of a code: 13 × 5 = 65 bits.
const LENGTH: usize = 13;

/// A new code, grouped for reading.
pub fn new_code() -> String {
    let mut random = [0u8; LENGTH];
    getrandom::fill(&mut random).expect("the operating system's random source is available");
    let mut out = String::with_capacity(LENGTH + 3);
    for (i, b) in random.iter().enumerate() {
        if i > 0 && i % 4 == 0 {
            out.push('-');
        }
        // 256 is a multiple of 32, so every character is equally likely.
        out.push(ALPHABET[(*b % 32) as usize] as char);
    }
    out
}

/// The code as it is stored (hashed) and compared: upper case, without spaces or dashes,
/// `O` read as `0` and `I`, `L` as `1`.
pub fn normalise(typed: &str) -> String {
    typed
        .chars()
        .filter(|c| !c.is_whitespace() && *c != '-')
        .map(|c| match c.to_ascii_uppercase() {
            'O' => '0',
            'I' | 'L' => '1',
            c => c,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_carry_65_bits_in_readable_groups() {
        let code = new_code();
        assert_eq!(code.len(), LENGTH + 3, "{code}");
        assert_eq!(code.matches('-').count(), 3, "{code}");
        let plain = normalise(&code);
        assert_eq!(plain.len(), LENGTH);
        assert!(plain.bytes().all(|b| ALPHABET.contains(&b)), "{code}");
        assert_ne!(new_code(), new_code());
    }

    #[test]
    fn what_people_type_is_read_leniently() {
        assert_eq!(normalise(" 7kq4-mz2d xotb-a "), "7KQ4MZ2DX0TBA");
        assert_eq!(normalise("ILl1"), "1111");
        // Codes of the earlier format (eight hex digits) still read as they were stored.
        assert_eq!(normalise("3FA9C0D2"), "3FA9C0D2");
    }
}
