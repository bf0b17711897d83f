//! Stimulus videos: title, kind and the geometry and timing every frame-based analysis
//! depends on (width, height, fps, frame count). These come from the container and can be
//! corrected by the user, since a wrong fps would shift every gaze frame.

use serde::{Deserialize, Serialize};

use super::participant::text_enum;
use super::{Invalid, required_text};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum VideoKind {
    Animation,
    LiveAction,
    Other,
}

text_enum!(
    VideoKind,
    "kind",
    Animation = "animation",
    LiveAction = "live_action",
    Other = "other"
);

impl VideoKind {
    /// The kind as people read it ("live action"); `as_str` is the API's and the CSVs' code.
    pub fn words(self) -> &'static str {
        match self {
            VideoKind::Animation => "animation",
            VideoKind::LiveAction => "live action",
            VideoKind::Other => "other",
        }
    }
}

/// The editable description of a video.
#[derive(Debug, Clone, PartialEq, Deserialize, utoipa::ToSchema)]
pub struct VideoDraft {
    pub title: String,
    pub kind: VideoKind,
    pub width: i64,
    pub height: i64,
    pub fps: f64,
    pub frame_count: i64,
}

/// The most frames a study video may have (9 hours at 30 fps).
pub const MAX_FRAMES: i64 = 1_000_000;

impl VideoDraft {
    pub fn validate(self) -> Result<VideoDraft, Invalid> {
        let title = required_text("title", &self.title, 200)?;
        if !(1..=16_384).contains(&self.width) {
            return Err(Invalid::new("width", "must be between 1 and 16384 pixels"));
        }
        if !(1..=16_384).contains(&self.height) {
            return Err(Invalid::new("height", "must be between 1 and 16384 pixels"));
        }
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= 1_000.0) {
            return Err(Invalid::new(
                "fps",
                "must be a frame rate above 0 and at most 1000",
            ));
        }
        // A stimulus runs minutes; every per-frame view (features, labels, replays) is held
        // in memory, so a frame count beyond this is a mistake, not a video.
        if !(1..=MAX_FRAMES).contains(&self.frame_count) {
            return Err(Invalid::new(
                "frame_count",
                format!("must be between 1 and {MAX_FRAMES}"),
            ));
        }
        Ok(VideoDraft { title, ..self })
    }

    pub fn duration_s(&self) -> f64 {
        self.frame_count as f64 / self.fps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_video() -> VideoDraft {
        VideoDraft {
            title: "Animation".into(),
            kind: VideoKind::Animation,
            width: 1920,
            height: 1080,
            fps: 30.0,
            frame_count: 3600,
        }
    }

    #[test]
    fn the_papers_stimulus_is_two_minutes() {
        let v = paper_video().validate().unwrap();
        assert_eq!(v.duration_s(), 120.0);
    }

    #[test]
    fn impossible_geometry_is_refused() {
        let p = paper_video;
        let cases = [
            (VideoDraft { fps: 0.0, ..p() }, "fps"),
            (
                VideoDraft {
                    fps: f64::NAN,
                    ..p()
                },
                "fps",
            ),
            (VideoDraft { width: 0, ..p() }, "width"),
            (
                VideoDraft {
                    frame_count: 0,
                    ..p()
                },
                "frame_count",
            ),
            (
                VideoDraft {
                    title: " ".into(),
                    ..p()
                },
                "title",
            ),
        ];
        for (draft, field) in cases {
            assert_eq!(draft.validate().unwrap_err().field, field);
        }
    }

    #[test]
    fn kinds_use_the_papers_names() {
        assert_eq!(
            VideoKind::parse("live_action").unwrap(),
            VideoKind::LiveAction
        );
        assert!(VideoKind::parse("cartoon").is_err());
    }
}
