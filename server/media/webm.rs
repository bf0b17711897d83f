//! WebM (Matroska) through the `matroska` crate, which reads only the header elements.

use std::io::{Read, Seek};

use super::{MediaError, Probe, round_fps};

pub const EBML_MAGIC: [u8; 4] = [0x1A, 0x45, 0xDF, 0xA3];

pub fn probe<R: Read + Seek>(reader: R) -> Result<Probe, MediaError> {
    let corrupt = |what: &str| MediaError::Corrupt(format!("WebM: {what}"));
    let mkv = matroska::Matroska::open(reader).map_err(|e| corrupt(&e.to_string()))?;
    let (track, video) = mkv
        .tracks
        .iter()
        .find_map(|t| match &t.settings {
            matroska::Settings::Video(v) => Some((t, v)),
            _ => None,
        })
        .ok_or(MediaError::NoVideoTrack)?;
    let frame = track
        .default_duration
        .filter(|d| !d.is_zero())
        .ok_or_else(|| corrupt("the video track does not state its frame rate"))?;
    let duration = mkv
        .info
        .duration
        .ok_or_else(|| corrupt("the file does not state its duration"))?;
    Ok(Probe {
        content_type: "video/webm",
        width: video.pixel_width as i64,
        height: video.pixel_height as i64,
        fps: round_fps(1.0 / frame.as_secs_f64()),
        frame_count: (duration.as_secs_f64() / frame.as_secs_f64())
            .round()
            .max(1.0) as i64,
    })
}
