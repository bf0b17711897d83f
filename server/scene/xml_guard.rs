//! A cap on the size of any one piece of an XML document (a text node, a comment, a CDATA
//! section, a processing instruction, a tag with its attributes). The XML reader holds each
//! piece whole while it reads it, so one 512 MiB comment in an otherwise small upload would
//! take 512 MiB; a CVAT export has no piece near the cap. The bytes pass through unchanged,
//! the pieces followed by a small state machine that ends a piece where the reader
//! (quick-xml) ends it, or later, never sooner: after `<!` the next byte decides, as it
//! does for the reader (`-` a comment, `[` a CDATA section); a DOCTYPE or other declaration,
//! which no CVAT export has, is refused outright.

use std::io::{self, Read};

/// The largest piece a CVAT export may have: its longest are tags of a few hundred bytes.
pub const MAX_PIECE_BYTES: usize = 1 << 20;

#[derive(Clone, Copy, PartialEq)]
enum Piece {
    Text,
    /// Just after `<`: a tag, `<!…` or `<?…` follows.
    Open,
    /// Just after `<!`.
    Bang,
    /// Inside `<…>`, and inside a quoted attribute value when `Some(quote)`.
    Tag(Option<u8>),
    /// Each with the piece's length where its body began: its end must lie past it.
    Comment(usize),
    CData(usize),
    Instruction(usize),
}

pub struct Guarded<R> {
    inner: R,
    piece: Piece,
    /// Bytes of the current piece so far.
    length: usize,
    /// The last bytes seen, to find `-->`, `]]>` and `?>` across reads.
    recent: [u8; 3],
    limit: usize,
}

impl<R: Read> Guarded<R> {
    pub fn new(inner: R, limit: usize) -> Self {
        Guarded {
            inner,
            piece: Piece::Text,
            length: 0,
            recent: [0; 3],
            limit,
        }
    }

    fn step(&mut self, b: u8) -> io::Result<()> {
        self.recent.rotate_left(1);
        self.recent[2] = b;
        self.length += 1;
        let ends = |s: &[u8]| self.recent.ends_with(s);
        // Past `<!--`, `<![CDATA[` or `<?` and the end marker's own bytes.
        let past = |since: usize, body: usize| self.length >= since + body;
        let (next, ended) = match self.piece {
            Piece::Text if b == b'<' => (Piece::Open, true),
            Piece::Text => (Piece::Text, false),
            Piece::Open if b == b'!' => (Piece::Bang, false),
            Piece::Open if b == b'?' => (Piece::Instruction(self.length), false),
            Piece::Open | Piece::Tag(None) if b == b'>' => (Piece::Text, true),
            Piece::Open | Piece::Tag(None) if b == b'"' || b == b'\'' => {
                (Piece::Tag(Some(b)), false)
            }
            Piece::Open | Piece::Tag(None) => (Piece::Tag(None), false),
            Piece::Tag(Some(q)) if b == q => (Piece::Tag(None), false),
            Piece::Tag(quoted) => (Piece::Tag(quoted), false),
            Piece::Bang if b == b'-' => (Piece::Comment(self.length), false),
            Piece::Bang if b == b'[' => (Piece::CData(self.length), false),
            Piece::Bang => {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidData,
                    "a DOCTYPE or other declaration, which no CVAT export has",
                ));
            }
            // `<!-` then `-`, at least nothing, and `-->`; `<![` then `CDATA[` and `]]>`.
            Piece::Comment(at) if ends(b"-->") && past(at, 4) => (Piece::Text, true),
            Piece::CData(at) if ends(b"]]>") && past(at, 9) => (Piece::Text, true),
            Piece::Instruction(at) if ends(b"?>") && past(at, 2) => (Piece::Text, true),
            other => (other, false),
        };
        self.piece = next;
        if self.length > self.limit {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!(
                    "a text, comment or tag of more than {} KiB, which no CVAT export has",
                    self.limit >> 10
                ),
            ));
        }
        if ended {
            self.length = 0;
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
        let fine =
            b"<?xml version=\"1.0\"?><a x=\"1>2\"><!-- a <b> c --><![CDATA[ <x> ]]>short</a>";
        assert_eq!(read_all(fine, 24).unwrap(), fine);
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

    /// Where the reader goes on holding one piece, the guard does too: each of these is a
    /// single piece for quick-xml, whatever `>` it contains.
    #[test]
    fn pieces_end_where_the_reader_ends_them_or_later() {
        let many = b"a>".repeat(40);
        let tags = b"<a>".repeat(40);
        for (start, body, end) in [
            (b"<![x".as_slice(), many.as_slice(), b"]]>".as_slice()),
            (b"<!-x", &many, b"-->"),
            (b"<!-->", &tags, b"-->"),
            (b"<?p", &many, b"?>"),
            (b"<![CDATA[", &tags, b"]]>"),
        ] {
            let doc = [b"<a>".as_slice(), start, body, end, b"</a>"].concat();
            assert!(
                read_all(&doc, 40).is_err(),
                "{}",
                String::from_utf8_lossy(start)
            );
        }
        let doctype = b"<!DOCTYPE a [ <!ELEMENT b ANY> ]><a/>";
        assert!(read_all(doctype, 1 << 20).is_err());
    }
}
