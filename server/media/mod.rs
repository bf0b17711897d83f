//! Reads a stimulus video's geometry and timing from its container (MP4 or WebM), so the
//! user only has to confirm them. Pure: works on any `Read + Seek`.

mod webm;

use std::io::{Read, Seek, SeekFrom};

/// What the container says about its first video track.
#[derive(Debug, Clone, PartialEq)]
pub struct Probe {
    pub content_type: &'static str,
    pub width: i64,
    pub height: i64,
    pub fps: f64,
    pub frame_count: i64,
}

#[derive(Debug, thiserror::Error)]
pub enum MediaError {
    #[error("this is not an MP4 or WebM video; convert it to H.264 MP4 first")]
    NotAVideo,
    #[error("the video file could not be read: {0}")]
    Corrupt(String),
    #[error("the video file has no video track")]
    NoVideoTrack,
    #[error("reading the file failed: {0}")]
    Io(#[from] std::io::Error),
}

/// Reads the header of a video file of `size` bytes, recognising the container by its first
/// bytes rather than by the file's name.
pub fn probe<R: Read + Seek>(mut reader: R, size: u64) -> Result<Probe, MediaError> {
    let mut head = [0u8; 12];
    reader
        .read_exact(&mut head)
        .map_err(|_| MediaError::NotAVideo)?;
    reader.seek(SeekFrom::Start(0))?;
    // Both parsers assert on some malformed input; a bad upload must be refused, not panic.
    let parsed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        if head[..4] == webm::EBML_MAGIC {
            webm::probe(reader)
        } else if &head[4..8] == b"ftyp" {
            probe_mp4(reader, size)
        } else {
            Err(MediaError::NotAVideo)
        }
    }));
    parsed.unwrap_or_else(|_| Err(MediaError::Corrupt("the container is malformed".into())))
}

fn probe_mp4<R: Read + Seek>(reader: R, size: u64) -> Result<Probe, MediaError> {
    let mp4 = mp4::Mp4Reader::read_header(reader, size)
        .map_err(|e| MediaError::Corrupt(e.to_string()))?;
    let mut tracks: Vec<_> = mp4.tracks().values().collect();
    tracks.sort_by_key(|t| t.track_id());
    let track = tracks
        .into_iter()
        .find(|t| matches!(t.track_type(), Ok(mp4::TrackType::Video)))
        .ok_or(MediaError::NoVideoTrack)?;
    let frames = i64::from(track.sample_count());
    let units = track.trak.mdia.mdhd.duration as f64;
    let timescale = f64::from(track.trak.mdia.mdhd.timescale);
    if frames == 0 || units <= 0.0 || timescale <= 0.0 {
        return Err(MediaError::Corrupt("the video track has no frames".into()));
    }
    Ok(Probe {
        content_type: "video/mp4",
        width: i64::from(track.width()),
        height: i64::from(track.height()),
        fps: round_fps(frames as f64 * timescale / units),
        frame_count: frames,
    })
}

/// Three decimals keep NTSC rates (29.97) exact enough while hiding rounding noise from
/// the track's duration.
pub(crate) fn round_fps(fps: f64) -> f64 {
    (fps * 1000.0).round() / 1000.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;

    #[test]
    fn the_fixture_video_reports_its_geometry() {
        let bytes =
            std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/tiny.mp4")).unwrap();
        let p = probe(Cursor::new(&bytes), bytes.len() as u64).unwrap();
        assert_eq!(
            (p.width, p.height, p.fps, p.frame_count),
            (320, 180, 30.0, 60)
        );
        assert_eq!(p.content_type, "video/mp4");
    }

    #[test]
    fn a_webm_file_reports_its_geometry_too() {
        let bytes =
            std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/tiny.webm")).unwrap();
        let p = probe(Cursor::new(&bytes), bytes.len() as u64).unwrap();
        assert_eq!(
            (p.width, p.height, p.fps, p.frame_count),
            (320, 180, 30.0, 60)
        );
        assert_eq!(p.content_type, "video/webm");
        let cut = &bytes[..60];
        assert!(probe(Cursor::new(cut), cut.len() as u64).is_err());
    }

    #[test]
    fn garbage_and_truncated_files_are_refused_with_a_reason() {
        let err = probe(Cursor::new(b"hello, this is text".to_vec()), 19).unwrap_err();
        assert!(matches!(err, MediaError::NotAVideo));
        let bytes =
            std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/tiny.mp4")).unwrap();
        let cut = &bytes[..40];
        assert!(probe(Cursor::new(cut), cut.len() as u64).is_err());
    }
}
