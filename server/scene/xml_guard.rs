//! A cap on the size of any one piece of an XML document (a text node, a comment, a CDATA
//! section, a tag with its attributes). The XML reader holds each piece whole while it reads
//! it, so one 512 MiB comment in an otherwise small upload would take 512 MiB; a CVAT export
//! has no piece near the cap. The bytes pass through unchanged, the pieces followed by a
//! small state machine.

use std::io::{self, Read};

/// The largest piece a CVAT export may have: its longest are tags of a few hundred bytes.
pub const MAX_PIECE_BYTES: usize = 1 << 20;

#[derive(Clone, Copy, PartialEq)]
enum Piece {
    Text,
    /// Inside `<…>`, and inside a quoted attribute value when `Some(quote)`.
    Tag(Option<u8>),
    Comment,
    CData,
}

pub struct Guarded<R> {
    inner: R,
    piece: Piece,
    /// Bytes of the current piece so far.
    length: usize,
    /// The last bytes seen, to find `<!--`, `-->`, `<![CDATA[` and `]]>` across reads.
    recent: [u8; 9],
    limit: usize,
}

impl<R: Read> Guarded<R> {
    pub fn new(inner: R, limit: usize) -> Self {
        Guarded {
            inner,
            piece: Piece::Text,
            length: 0,
            recent: [0; 9],
            limit,
        }
    }

    fn step(&mut self, b: u8) -> io::Result<()> {
        self.recent.rotate_left(1);
        self.recent[8] = b;
        let ends = |s: &[u8]| self.recent.ends_with(s);
        let next = match self.piece {
            Piece::Text if b == b'<' => Some(Piece::Tag(None)),
            Piece::Tag(None) if ends(b"<!--") => Some(Piece::Comment),
            Piece::Tag(None) if ends(b"<![CDATA[") => Some(Piece::CData),
            Piece::Tag(None) if b == b'>' => Some(Piece::Text),
            Piece::Tag(None) if b == b'"' || b == b'\'' => Some(Piece::Tag(Some(b))),
            Piece::Tag(Some(q)) if b == q => Some(Piece::Tag(None)),
            Piece::Comment if ends(b"-->") => Some(Piece::Text),
            Piece::CData if ends(b"]]>") => Some(Piece::Text),
            _ => None,
        };
        match next {
            // A comment or CDATA section continues the tag that opened it.
            Some(p @ (Piece::Comment | Piece::CData)) => self.piece = p,
            Some(Piece::Tag(Some(_)) | Piece::Tag(None)) if matches!(self.piece, Piece::Tag(_)) => {
                self.piece = next.expect("matched");
            }
            Some(p) => {
                self.piece = p;
                self.length = 0;
            }
            None => {}
        }
        self.length += 1;
        if self.length > self.limit {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!(
                    "a text, comment or tag of more than {} KiB, which no CVAT export has",
                    self.limit >> 10
                ),
            ));
        }
        Ok(())
    }
}

impl<R: Read> Read for Guarded<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        for &b in &buf[..n] {
            self.step(b)?;
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read_all(text: &[u8], limit: usize) -> io::Result<Vec<u8>> {
        let mut out = Vec::new();
        // One byte a read: the patterns are found across reads.
        let mut guarded = Guarded::new(io::BufReader::with_capacity(1, text), limit);
        guarded.read_to_end(&mut out)?;
        Ok(out)
    }

    #[test]
    fn pieces_under_the_cap_pass_unchanged_and_a_longer_one_is_refused() {
        let fine = b"<a x=\"1>2\"><!-- a <b> c --><![CDATA[ <x> ]]>short text</a>";
        assert_eq!(read_all(fine, 20).unwrap(), fine);
        let long_text = [b"<a>".as_slice(), &[b'x'; 40], b"</a>"].concat();
        assert!(read_all(&long_text, 16).is_err());
        // A comment is one piece however many tags it seems to hold.
        let comment = [b"<a><!--".as_slice(), &b"<b>".repeat(20), b"--></a>"].concat();
        assert!(read_all(&comment, 16).is_err());
        assert!(read_all(&comment, 80).is_ok());
        // A quoted '>' does not end a tag.
        let attr = [b"<a x=\"".as_slice(), &[b'>'; 40], b"\"/>"].concat();
        assert!(read_all(&attr, 16).is_err());
    }
}
