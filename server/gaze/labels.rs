//! Gaze labels (docs/ARCHITECTURE.md, "Labelling"): each frame's gaze point is given the region it
//! falls in. A hand beats its body (the smaller region wins where regions overlap); within
//! a tolerance margin the nearest region wins; otherwise the frame is `none`. Missing gaze
//! stays missing. Pure.

use serde::{Deserialize, Serialize};

use super::GazeFrame;
use crate::scene::{REGIONS, Rect, Slot};
use crate::study::Invalid;

/// The label sets of the paper: L5 counts a hand as its person, L13 keeps hands apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub enum LabelSet {
    L5,
    L13,
}

impl std::fmt::Display for LabelSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A stored column's text, for the store's row mapping.
impl TryFrom<String> for LabelSet {
    type Error = Invalid;
    fn try_from(raw: String) -> Result<LabelSet, Invalid> {
        LabelSet::parse(&raw)
    }
}

impl LabelSet {
    pub fn parse(text: &str) -> Result<LabelSet, Invalid> {
        match text {
            "L5" | "l5" => Ok(LabelSet::L5),
            "L13" | "l13" => Ok(LabelSet::L13),
            other => Err(Invalid::new(
                "set",
                format!("must be L5 or L13, not '{other}'"),
            )),
        }
    }

    /// "L5" or "L13", as stored and shown.
    pub fn name(self) -> &'static str {
        match self {
            LabelSet::L5 => "L5",
            LabelSet::L13 => "L13",
        }
    }

    /// The label names, in the set's order.
    pub fn names(self) -> Vec<String> {
        match self {
            LabelSet::L5 => ["person1", "person2", "person3", "person4", "box"]
                .map(String::from)
                .to_vec(),
            LabelSet::L13 => Slot::ALL.iter().map(|s| label_name(*s)).collect(),
        }
    }

    /// The name of a slot's label in this set, without building the list of names (labels
    /// are named once per frame).
    pub fn label(self, slot: Slot) -> String {
        match (self, slot) {
            (LabelSet::L13, s) => label_name(s),
            (LabelSet::L5, Slot::Body(p) | Slot::RightHand(p) | Slot::LeftHand(p)) => {
                format!("person{p}")
            }
            (LabelSet::L5, Slot::Box) => "box".into(),
        }
    }

    /// The index of a slot's label in this set.
    pub fn index(self, slot: Slot) -> usize {
        match (self, slot) {
            (LabelSet::L13, s) => s.index(),
            (LabelSet::L5, Slot::Body(p) | Slot::RightHand(p) | Slot::LeftHand(p)) => {
                usize::from(p) - 1
            }
            (LabelSet::L5, Slot::Box) => 4,
        }
    }

    /// The region a label of this set is drawn as: a person's body for L5's persons.
    pub fn slot(self, index: usize) -> Option<Slot> {
        match self {
            LabelSet::L13 => Slot::ALL.get(index).copied(),
            LabelSet::L5 if index < 4 => Some(Slot::Body(index as u8 + 1)),
            LabelSet::L5 => (index == 4).then_some(Slot::Box),
        }
    }

    /// How many labels the set has.
    pub fn count(self) -> usize {
        match self {
            LabelSet::L5 => 5,
            LabelSet::L13 => REGIONS,
        }
    }
}

/// `person1`, `person1_right_hand`, …, `box`: the L13 name of a slot.
pub fn label_name(slot: Slot) -> String {
    match slot {
        Slot::Body(p) => format!("person{p}"),
        Slot::RightHand(p) => format!("person{p}_right_hand"),
        Slot::LeftHand(p) => format!("person{p}_left_hand"),
        Slot::Box => "box".into(),
    }
}

/// How far outside every region a gaze point may fall and still be given the nearest one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(tag = "unit", content = "value", rename_all = "snake_case")]
pub enum Margin {
    /// Degrees of visual angle at the screen's centre.
    Degrees(f64),
    /// Screen pixels.
    Pixels(f64),
}

/// The labelling rule of a study; stored with it and reported with every result.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default)]
pub struct LabelRule {
    pub margin: Margin,
    /// The screen's visible width, for converting degrees to pixels.
    pub screen_width_mm: f64,
    /// Eye to screen.
    pub viewing_distance_mm: f64,
    /// Runs of one label end at a gap (missing or `none` frames) longer than this; `None`,
    /// the paper's rule, bridges every gap.
    pub split_runs_after_ms: Option<f64>,
}

impl Default for LabelRule {
    /// 1° on a 24-inch 16:9 screen (531 mm wide) at 60 cm, a usual EyeLink desktop set-up.
    fn default() -> Self {
        LabelRule {
            margin: Margin::Degrees(1.0),
            screen_width_mm: 531.0,
            viewing_distance_mm: 600.0,
            split_runs_after_ms: None,
        }
    }
}

impl LabelRule {
    pub fn validate(&self) -> Result<(), Invalid> {
        let ok = match self.margin {
            Margin::Degrees(d) => d.is_finite() && (0.0..=20.0).contains(&d),
            Margin::Pixels(p) => p.is_finite() && (0.0..=500.0).contains(&p),
        };
        if !ok {
            return Err(Invalid::new(
                "margin",
                "must be 0 to 20 degrees or 0 to 500 pixels",
            ));
        }
        if let Some(ms) = self.split_runs_after_ms
            && !(ms.is_finite() && ms > 0.0 && ms <= 60_000.0)
        {
            return Err(Invalid::new(
                "split_runs_after_ms",
                "must be more than 0 and at most 60000 ms, or left empty",
            ));
        }
        for (field, v) in [
            ("screen_width_mm", self.screen_width_mm),
            ("viewing_distance_mm", self.viewing_distance_mm),
        ] {
            if !(v.is_finite() && v > 10.0 && v < 10_000.0) {
                return Err(Invalid::new(field, "must be between 10 and 10000 mm"));
            }
        }
        Ok(())
    }

    /// The gap, in frames of a `fps` video, beyond which a run ends (`None`: never).
    pub fn split_after_frames(&self, fps: f64) -> Option<f64> {
        self.split_runs_after_ms.map(|ms| ms * fps / 1000.0)
    }

    /// The margin in video pixels for a recording whose screen is `screen_width_px` wide
    /// and which showed the video `video_width_px` wide in a rectangle `shown_width_px` wide.
    pub fn margin_video_px(
        &self,
        screen_width_px: f64,
        shown_width_px: f64,
        video_width_px: f64,
    ) -> f64 {
        let screen_px = match self.margin {
            Margin::Pixels(p) => p,
            Margin::Degrees(d) => {
                let mm = self.viewing_distance_mm * d.to_radians().tan();
                mm * screen_width_px / self.screen_width_mm
            }
        };
        screen_px * video_width_px / shown_width_px
    }
}

/// One frame's label.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Label {
    /// No gaze for the frame (blink, tracking loss, off screen).
    Missing,
    /// Gaze, but on no region (within the margin).
    None,
    Slot(Slot),
}

fn area(r: &Rect) -> f32 {
    r.w * r.h
}

/// Distance from a point to a box (0 inside).
fn distance(r: &Rect, x: f32, y: f32) -> f32 {
    let dx = (r.x - x).max(0.0).max(x - (r.x + r.w));
    let dy = (r.y - y).max(0.0).max(y - (r.y + r.h));
    dx.hypot(dy)
}

/// The label of one gaze point among a frame's regions (L13 order).
pub fn label_point(x: f32, y: f32, regions: &[Option<Rect>; REGIONS], margin: f32) -> Label {
    let mut best: Option<(f32, f32, Slot)> = None;
    for (slot, r) in Slot::ALL.iter().zip(regions) {
        let Some(r) = r else { continue };
        let d = distance(r, x, y);
        if d > margin {
            continue;
        }
        // Inside beats near; among insides the smaller region (a hand on its body) wins.
        let key = (d, area(r));
        if best.is_none_or(|(bd, ba, _)| key < (bd, ba)) {
            best = Some((key.0, key.1, *slot));
        }
    }
    best.map_or(Label::None, |(_, _, s)| Label::Slot(s))
}

/// Labels for every frame; frames past the scene's end are `none` where gaze exists.
pub fn labels(
    frames: &[GazeFrame],
    regions: &[[Option<Rect>; REGIONS]],
    margin: f32,
) -> Vec<Label> {
    frames
        .iter()
        .enumerate()
        .map(|(k, f)| match (f.x, f.y, regions.get(k)) {
            (Some(x), Some(y), Some(row)) => label_point(x, y, row, margin),
            (Some(_), Some(_), None) => Label::None,
            _ => Label::Missing,
        })
        .collect()
}

/// Per frame the label's index in `set`, `None` for missing and `none` frames: the input
/// of the metrics.
pub fn indices(labels: &[Label], set: LabelSet) -> Vec<Option<usize>> {
    labels
        .iter()
        .map(|l| match l {
            Label::Slot(s) => Some(set.index(*s)),
            _ => None,
        })
        .collect()
}

/// A label's name in `set`: the region's, `none`, or empty for missing.
pub fn name(label: Label, set: LabelSet) -> Option<String> {
    match label {
        Label::Missing => None,
        Label::None => Some("none".into()),
        Label::Slot(s) => Some(set.label(s)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(x: f32, y: f32, w: f32, h: f32) -> Option<Rect> {
        Some(Rect { x, y, w, h })
    }

    #[test]
    fn a_hand_beats_its_body_and_the_margin_gives_the_nearest() {
        let mut regions = [None; REGIONS];
        regions[Slot::Body(1).index()] = rect(100.0, 100.0, 200.0, 400.0);
        regions[Slot::RightHand(1).index()] = rect(280.0, 200.0, 40.0, 40.0);
        regions[Slot::Body(2).index()] = rect(400.0, 100.0, 200.0, 400.0);
        regions[Slot::Box.index()] = rect(300.0, 600.0, 100.0, 80.0);
        // On the hand, which overlaps the body: the hand.
        assert_eq!(
            label_point(290.0, 210.0, &regions, 10.0),
            Label::Slot(Slot::RightHand(1))
        );
        assert_eq!(
            label_point(150.0, 300.0, &regions, 10.0),
            Label::Slot(Slot::Body(1))
        );
        // Between persons 1 and 2, nearer 2 and within the margin.
        assert_eq!(
            label_point(395.0, 450.0, &regions, 10.0),
            Label::Slot(Slot::Body(2))
        );
        // Too far from everything.
        assert_eq!(label_point(700.0, 50.0, &regions, 10.0), Label::None);
        // L5 folds the hand into its person.
        assert_eq!(LabelSet::L5.index(Slot::RightHand(1)), 0);
        assert_eq!(LabelSet::L13.names()[1], "person1_right_hand");
        for set in [LabelSet::L5, LabelSet::L13] {
            for slot in Slot::ALL {
                assert_eq!(set.label(slot), set.names()[set.index(slot)]);
            }
        }
        let frames = [
            GazeFrame {
                x: Some(290.0),
                y: Some(210.0),
                valid: 1.0,
            },
            GazeFrame {
                x: None,
                y: None,
                valid: 0.1,
            },
            GazeFrame {
                x: Some(700.0),
                y: Some(50.0),
                valid: 1.0,
            },
        ];
        let ls = labels(&frames, &[regions; 3], 10.0);
        assert_eq!(indices(&ls, LabelSet::L5), vec![Some(0), None, None]);
        assert_eq!(name(ls[0], LabelSet::L5).as_deref(), Some("person1"));
        assert_eq!(name(ls[1], LabelSet::L5), None);
        assert_eq!(name(ls[2], LabelSet::L13).as_deref(), Some("none"));
    }

    #[test]
    fn every_label_is_drawn_as_the_region_it_names() {
        for set in [LabelSet::L5, LabelSet::L13] {
            for k in 0..set.count() {
                let slot = set.slot(k).unwrap();
                assert_eq!(set.index(slot), k);
                assert_eq!(set.label(slot), set.names()[k]);
            }
            assert_eq!(set.slot(set.count()), None);
        }
    }

    #[test]
    fn one_degree_is_about_38_screen_pixels_at_60_cm() {
        let rule = LabelRule::default();
        let px = rule.margin_video_px(1920.0, 1920.0, 1920.0);
        assert!((px - 37.88).abs() < 0.05, "{px}");
        // A 640-pixel-wide video shown full screen: a third of that in video pixels.
        assert!((rule.margin_video_px(1920.0, 1920.0, 640.0) - px / 3.0).abs() < 1e-9);
        let fixed = LabelRule {
            margin: Margin::Pixels(30.0),
            ..rule
        };
        assert_eq!(fixed.margin_video_px(1920.0, 1920.0, 1920.0), 30.0);
        assert!(
            LabelRule {
                margin: Margin::Degrees(-1.0),
                ..rule
            }
            .validate()
            .is_err()
        );
        assert!(
            LabelRule {
                viewing_distance_mm: 0.0,
                ..rule
            }
            .validate()
            .is_err()
        );
    }
}
