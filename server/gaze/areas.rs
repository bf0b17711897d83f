//! The interest-area report (Data Viewer's "Interest Area Report", over moving regions):
//! per interest area how long and how often a viewer fixated it and when first, from
//! fixations rather than frames. The areas are the scene's own regions on every frame
//! (each slot, each person with their hands, the box) and "elsewhere", so no area is drawn
//! by hand. Pure.
//!
//! The rule, stated with every report: a fixation belongs to the area its samples fall in
//! for most of its duration, each sample tested against that frame's regions as the frame
//! labels are (a hand beats its body, within the study's margin the nearest region wins);
//! a fixation counts when it starts inside the interest period, with its whole duration.

use serde::{Deserialize, Serialize};

use super::labels::{Label, label_point};
use crate::scene::{REGIONS, Rect, Scene, Slot};
use crate::study::Invalid;

/// An interest area.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Area {
    /// One region of the scene (L13).
    Slot(Slot),
    /// A person: their body and both hands (L5).
    Person(u8),
    /// No region.
    Elsewhere,
}

impl Area {
    /// Every area in report order: the 13 regions, the 4 persons, elsewhere.
    pub fn all() -> Vec<Area> {
        let mut out: Vec<Area> = Slot::ALL.iter().map(|s| Area::Slot(*s)).collect();
        out.extend((1..=4).map(Area::Person));
        out.push(Area::Elsewhere);
        out
    }

    /// The name in reports and exports (`person1.right_hand`, `person1`, `box`,
    /// `elsewhere`).
    pub fn name(&self) -> String {
        match self {
            Area::Slot(s) => s.name(),
            Area::Person(p) => format!("person{p}"),
            Area::Elsewhere => "elsewhere".into(),
        }
    }

    /// In words, for a page.
    pub fn words(&self) -> String {
        match self {
            Area::Slot(s) => {
                let t = s.title();
                t[..1].to_uppercase() + &t[1..]
            }
            Area::Person(p) => format!("Person {p} (body and hands)"),
            Area::Elsewhere => "Elsewhere (no region)".into(),
        }
    }

    fn visible(&self, regions: &[Option<Rect>; REGIONS]) -> bool {
        match self {
            Area::Slot(s) => regions[s.index()].is_some(),
            Area::Person(p) => Slot::ALL
                .iter()
                .filter(|s| s.person() == Some(*p))
                .any(|s| regions[s.index()].is_some()),
            Area::Elsewhere => true,
        }
    }
}

/// One fixation in video time: onset and duration in ms from the video's start, and its
/// valid samples as (frame, x, y) in video pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoFixation {
    pub onset_ms: f64,
    pub duration_ms: f64,
    pub samples: Vec<(usize, f32, f32)>,
}

/// Which frames of the video the report looks at.
#[derive(Debug, Clone, PartialEq)]
pub struct Period {
    /// Per frame, whether it is inside.
    pub frames: Vec<bool>,
    /// The period's start, from which first-fixation times count (ms into the video).
    pub start_ms: f64,
}

impl Period {
    pub fn whole(frames: usize) -> Period {
        Period {
            frames: vec![true; frames],
            start_ms: 0.0,
        }
    }

    fn contains(&self, frame: usize) -> bool {
        self.frames.get(frame).copied().unwrap_or(false)
    }
}

/// What a person is doing, from the scene's states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Activity {
    Waving,
    Pointing,
    Speaking,
}

/// The part of the video a report looks at.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum PeriodRule {
    Whole,
    /// From `from_s` to `to_s` seconds into the video.
    Span {
        from_s: f64,
        to_s: f64,
    },
    /// The frames where the person is waving, pointing or speaking.
    While {
        person: u8,
        activity: Activity,
    },
}

impl PeriodRule {
    /// From a request: `from_s`/`to_s` (either may be left out), or `while` as
    /// `person2.speaking`; not both.
    pub fn parse(
        from_s: Option<f64>,
        to_s: Option<f64>,
        during: Option<&str>,
    ) -> Result<PeriodRule, Invalid> {
        match (
            from_s,
            to_s,
            during.map(str::trim).filter(|w| !w.is_empty()),
        ) {
            (None, None, None) => Ok(PeriodRule::Whole),
            (_, _, Some(w)) if from_s.is_none() && to_s.is_none() => {
                let bad = || {
                    Invalid::new(
                        "while",
                        "must be a person's activity such as person2.speaking (waving, pointing, speaking)",
                    )
                };
                let (who, what) = w.split_once('.').ok_or_else(bad)?;
                let person = who
                    .strip_prefix("person")
                    .and_then(|p| p.parse::<u8>().ok())
                    .filter(|p| (1..=4).contains(p))
                    .ok_or_else(bad)?;
                let activity = match what {
                    "waving" => Activity::Waving,
                    "pointing" => Activity::Pointing,
                    "speaking" => Activity::Speaking,
                    _ => return Err(bad()),
                };
                Ok(PeriodRule::While { person, activity })
            }
            (_, _, Some(_)) => Err(Invalid::new(
                "while",
                "cannot be combined with from_s and to_s",
            )),
            (from, to, None) => {
                let (from_s, to_s) = (from.unwrap_or(0.0), to.unwrap_or(f64::INFINITY));
                if !(from_s >= 0.0 && to_s > from_s) {
                    return Err(Invalid::new(
                        "to_s",
                        "must be after from_s, both at least 0",
                    ));
                }
                Ok(PeriodRule::Span { from_s, to_s })
            }
        }
    }

    /// The frames of a `frames`-frame video at `fps` it keeps, under the video's scene.
    pub fn period(&self, scene: &Scene, frames: usize, fps: f64) -> Period {
        match *self {
            PeriodRule::Whole => Period::whole(frames),
            PeriodRule::Span { from_s, to_s } => Period {
                frames: (0..frames)
                    .map(|k| {
                        let t = k as f64 / fps;
                        t >= from_s && t < to_s
                    })
                    .collect(),
                start_ms: from_s * 1000.0,
            },
            PeriodRule::While { person, activity } => {
                let states = scene.states.iter().find(|s| s.person == person);
                Period {
                    frames: (0..frames)
                        .map(|k| {
                            states
                                .and_then(|s| s.at(k as u32))
                                .is_some_and(|st| match activity {
                                    Activity::Waving => st.waving,
                                    Activity::Pointing => st.pointing,
                                    Activity::Speaking => st.speaking,
                                })
                        })
                        .collect(),
                    start_ms: 0.0,
                }
            }
        }
    }

    /// The period in words.
    pub fn describe(&self) -> String {
        match self {
            PeriodRule::Whole => "the whole video".into(),
            PeriodRule::Span { from_s, to_s } if to_s.is_infinite() => {
                format!(
                    "from {from_s}\u{a0}s to the end (first fixation times from {from_s}\u{a0}s)"
                )
            }
            PeriodRule::Span { from_s, to_s } => {
                format!(
                    "from {from_s}\u{a0}s to {to_s}\u{a0}s (first fixation times from {from_s}\u{a0}s)"
                )
            }
            PeriodRule::While { person, activity } => format!(
                "the frames where person {person} is {} (first fixation times from the video's start)",
                match activity {
                    Activity::Waving => "waving",
                    Activity::Pointing => "pointing",
                    Activity::Speaking => "speaking",
                }
            ),
        }
    }
}

/// How a fixation is given its area, in words, for every report.
pub const RULE: &str = "A fixation belongs to the area its samples fall in for most of its duration, each sample tested against that frame's regions as the frame labels are (a hand beats its body; within the study's margin the nearest region wins); it counts when it starts inside the period, with its whole duration.";

/// One area's figures for one recording. Names follow EyeLink Data Viewer's interest-area
/// report where it has the figure (`IA_DWELL_TIME`, …); the others are gazelab's.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct AreaRow {
    pub area: String,
    /// IA_DWELL_TIME: the durations of its fixations, summed (ms).
    pub dwell_ms: f64,
    /// IA_DWELL_TIME_%: of the period's time.
    pub dwell_pct: f64,
    /// Dwell time as a share of the time the area was on screen in the period (%); none
    /// when it never was.
    pub dwell_pct_visible: Option<f64>,
    /// IA_FIXATION_COUNT.
    pub fixations: usize,
    /// IA_FIRST_FIXATION_TIME: from the period's start (ms).
    pub first_fixation_ms: Option<f64>,
    /// IA_FIRST_FIXATION_DURATION (ms).
    pub first_fixation_duration_ms: Option<f64>,
    /// IA_RUN_COUNT: runs of consecutive fixations on the area.
    pub runs: usize,
    /// Runs after the first.
    pub revisits: usize,
    /// IA_FIRST_RUN_DWELL_TIME (ms).
    pub first_run_dwell_ms: Option<f64>,
    /// Mean fixation duration (ms).
    pub mean_fixation_ms: Option<f64>,
    /// On screen in the period, never fixated.
    pub skipped: bool,
    /// How long the area was on screen in the period (ms).
    pub visible_ms: f64,
}

/// The areas a fixation belongs to: its region (or elsewhere), and its person.
fn areas_of(
    f: &VideoFixation,
    regions: &[[Option<Rect>; REGIONS]],
    margin: f32,
) -> (Area, Option<Area>) {
    let mut slots = [0usize; REGIONS];
    let mut persons = [0usize; 5];
    let mut outside = 0usize;
    for &(frame, x, y) in &f.samples {
        let label = regions
            .get(frame)
            .map_or(Label::None, |row| label_point(x, y, row, margin));
        match label {
            Label::Slot(s) => {
                slots[s.index()] += 1;
                if let Some(p) = s.person() {
                    persons[usize::from(p)] += 1;
                }
            }
            _ => outside += 1,
        }
    }
    // The most samples win; on a tie the earlier area in the report's order.
    let (best, n) = slots
        .iter()
        .enumerate()
        .fold((0, 0), |b, (i, &n)| if n > b.1 { (i, n) } else { b });
    let region = if n > outside {
        Area::Slot(Slot::ALL[best])
    } else {
        Area::Elsewhere
    };
    let boxed = slots[Slot::Box.index()];
    let (person, pn) = persons
        .iter()
        .enumerate()
        .fold((0, 0), |b, (i, &n)| if n > b.1 { (i, n) } else { b });
    let person = (pn > outside && pn > boxed).then_some(Area::Person(person as u8));
    (region, person)
}

/// The report of one recording: a row per area of [`Area::all`], in that order.
pub fn report(
    fixations: &[VideoFixation],
    regions: &[[Option<Rect>; REGIONS]],
    margin: f32,
    fps: f64,
    period: &Period,
) -> Vec<AreaRow> {
    let frame_ms = 1000.0 / fps;
    let frame_of = |ms: f64| (ms / frame_ms).floor();
    // Fixations starting inside the period, in time order, with their areas.
    let counted: Vec<(&VideoFixation, Area, Option<Area>)> = fixations
        .iter()
        .filter(|f| f.onset_ms >= 0.0 && period.contains(frame_of(f.onset_ms) as usize))
        .map(|f| {
            let (region, person) = areas_of(f, regions, margin);
            (f, region, person)
        })
        .collect();
    let period_ms = period.frames.iter().filter(|x| **x).count() as f64 * 1000.0 / fps;
    Area::all()
        .into_iter()
        .map(|area| {
            let hits: Vec<(usize, &VideoFixation)> = counted
                .iter()
                .enumerate()
                .filter(|(_, (_, region, person))| *region == area || *person == Some(area))
                .map(|(i, (f, _, _))| (i, *f))
                .collect();
            let dwell: f64 = hits.iter().map(|(_, f)| f.duration_ms).sum();
            // Runs: hits whose positions in the fixation sequence follow each other.
            let runs = hits
                .iter()
                .enumerate()
                .filter(|(k, (i, _))| *k == 0 || hits[k - 1].0 + 1 != *i)
                .count();
            let first_run: f64 = hits
                .iter()
                .enumerate()
                .take_while(|(k, (i, _))| *k == 0 || hits[k - 1].0 + 1 == *i)
                .map(|(_, (_, f))| f.duration_ms)
                .sum();
            let visible_ms = period
                .frames
                .iter()
                .enumerate()
                .filter(|(k, inside)| {
                    // Past the scene's end only "elsewhere" is on screen.
                    **inside
                        && regions
                            .get(*k)
                            .map_or(area == Area::Elsewhere, |row| area.visible(row))
                })
                .count() as f64
                * 1000.0
                / fps;
            let first = hits.first().map(|(_, f)| *f);
            AreaRow {
                area: area.name(),
                dwell_ms: dwell,
                dwell_pct: if period_ms > 0.0 {
                    100.0 * dwell / period_ms
                } else {
                    0.0
                },
                dwell_pct_visible: (visible_ms > 0.0).then(|| 100.0 * dwell / visible_ms),
                fixations: hits.len(),
                first_fixation_ms: first.map(|f| f.onset_ms - period.start_ms),
                first_fixation_duration_ms: first.map(|f| f.duration_ms),
                runs,
                revisits: runs.saturating_sub(1),
                first_run_dwell_ms: first.map(|_| first_run),
                mean_fixation_ms: (!hits.is_empty()).then(|| dwell / hits.len() as f64),
                skipped: visible_ms > 0.0 && hits.is_empty(),
                visible_ms,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rect(x: f32, y: f32, w: f32, h: f32) -> Option<Rect> {
        Some(Rect { x, y, w, h })
    }

    /// 30 fps, 90 frames: person 1's body at the left for all of it, their right hand on
    /// the body from frame 30, the box at the right until frame 60.
    fn scene() -> Vec<[Option<Rect>; REGIONS]> {
        (0..90)
            .map(|k| {
                let mut row: [Option<Rect>; REGIONS] = Default::default();
                row[Slot::Body(1).index()] = rect(0.0, 0.0, 100.0, 200.0);
                if k >= 30 {
                    row[Slot::RightHand(1).index()] = rect(10.0, 10.0, 20.0, 20.0);
                }
                if k < 60 {
                    row[Slot::Box.index()] = rect(300.0, 0.0, 50.0, 50.0);
                }
                row
            })
            .collect()
    }

    /// A fixation from `onset_ms` lasting `ms`, every sample at (x, y), one per ms.
    fn at(onset_ms: f64, ms: usize, x: f32, y: f32) -> VideoFixation {
        VideoFixation {
            onset_ms,
            duration_ms: ms as f64,
            samples: (0..ms)
                .map(|i| (((onset_ms + i as f64) * 0.03) as usize, x, y))
                .collect(),
        }
    }

    fn row<'a>(rows: &'a [AreaRow], name: &str) -> &'a AreaRow {
        rows.iter().find(|r| r.area == name).unwrap()
    }

    #[test]
    fn dwell_counts_runs_and_first_fixations_per_area() {
        let fixations = [
            at(100.0, 200, 50.0, 100.0),   // body
            at(400.0, 300, 320.0, 20.0),   // box
            at(800.0, 200, 50.0, 150.0),   // body again: a revisit
            at(1100.0, 250, 20.0, 20.0),   // the hand (frame 33 on): hand and person 1
            at(1500.0, 150, 500.0, 500.0), // elsewhere
        ];
        let rows = report(&fixations, &scene(), 0.0, 30.0, &Period::whole(90));
        let body = row(&rows, "person1.body");
        assert_eq!(
            (body.fixations, body.dwell_ms, body.runs, body.revisits),
            (2, 400.0, 2, 1)
        );
        assert_eq!(body.first_fixation_ms, Some(100.0));
        assert_eq!(body.first_run_dwell_ms, Some(200.0));
        let hand = row(&rows, "person1.right_hand");
        assert_eq!(
            (hand.fixations, hand.dwell_ms),
            (1, 250.0),
            "a hand beats its body"
        );
        assert_eq!(hand.visible_ms, 2000.0, "on screen from frame 30 to 90");
        let person = row(&rows, "person1");
        assert_eq!(
            (person.fixations, person.dwell_ms, person.runs),
            (3, 650.0, 2)
        );
        assert_eq!(person.first_run_dwell_ms, Some(200.0));
        let boxed = row(&rows, "box");
        assert_eq!((boxed.dwell_ms, boxed.visible_ms), (300.0, 2000.0));
        assert!((boxed.dwell_pct - 10.0).abs() < 1e-9, "300 of 3000 ms");
        assert!(
            (boxed.dwell_pct_visible.unwrap() - 15.0).abs() < 1e-9,
            "of its 2000 ms on screen"
        );
        assert_eq!(row(&rows, "elsewhere").fixations, 1);
        let absent = row(&rows, "person2.body");
        assert!(
            !absent.skipped && absent.visible_ms == 0.0,
            "never on screen: not skipped"
        );
        assert!(row(&rows, "person1.left_hand").first_fixation_ms.is_none());
    }

    #[test]
    fn periods_come_from_spans_or_the_scenes_states() {
        assert_eq!(PeriodRule::parse(None, None, None), Ok(PeriodRule::Whole));
        let span = PeriodRule::parse(Some(1.0), Some(2.0), None).unwrap();
        let p = span.period(&Scene::default(), 90, 30.0);
        assert_eq!(p.frames.iter().filter(|x| **x).count(), 30);
        assert!(p.frames[30] && !p.frames[60] && p.start_ms == 1000.0);
        let mut scene = Scene::default();
        let state = |frame, speaking| crate::scene::StateKeyframe {
            frame,
            present: None,
            distance_m: 1.0,
            waving: false,
            pointing: false,
            speaking,
            angle_deg: 0.0,
            movement: 0,
        };
        scene.states.push(crate::scene::PersonStates {
            person: 2,
            keyframes: vec![state(10, true), state(40, false)],
        });
        let talk = PeriodRule::parse(None, None, Some("person2.speaking")).unwrap();
        let p = talk.period(&scene, 90, 30.0);
        assert_eq!(
            p.frames.iter().filter(|x| **x).count(),
            30,
            "frames 10 to 39"
        );
        assert!(PeriodRule::parse(None, None, Some("person9.speaking")).is_err());
        assert!(PeriodRule::parse(Some(1.0), None, Some("person2.speaking")).is_err());
        assert!(PeriodRule::parse(Some(2.0), Some(1.0), None).is_err());
    }

    #[test]
    fn a_fixation_belongs_where_most_of_its_samples_are_and_periods_restrict_it() {
        // 120 ms on the box, then 80 ms off it: the box's.
        let mut f = at(300.0, 120, 320.0, 20.0);
        f.samples.extend(at(420.0, 80, 500.0, 500.0).samples);
        f.duration_ms = 200.0;
        let rows = report(&[f.clone()], &scene(), 0.0, 30.0, &Period::whole(90));
        assert_eq!(row(&rows, "box").dwell_ms, 200.0, "its whole duration");
        // A period of frames 30–89 (1 s to 3 s): the fixation at 300 ms starts before it.
        let late = Period {
            frames: (0..90).map(|k| k >= 30).collect(),
            start_ms: 1000.0,
        };
        let rows = report(
            &[f, at(1200.0, 100, 50.0, 100.0)],
            &scene(),
            0.0,
            30.0,
            &late,
        );
        assert_eq!(row(&rows, "box").fixations, 0);
        assert!(
            row(&rows, "box").skipped,
            "on screen from 1 s to 2 s, never fixated"
        );
        assert_eq!(
            row(&rows, "person1.body").first_fixation_ms,
            Some(200.0),
            "from the period's start"
        );
        assert!(
            (row(&rows, "person1.body").dwell_pct - 5.0).abs() < 1e-9,
            "100 of 2000 ms"
        );
    }
}
