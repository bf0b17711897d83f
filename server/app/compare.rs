//! Group comparisons of gaze metrics: two selections of recordings, one value per
//! participant, a test per metric and Holm's adjustment over those that could be tested.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::AppError;
use super::metrics::MetricsRow;
use crate::gaze::labels::{LabelRule, LabelSet};
use crate::gaze::metrics::Metrics;
use crate::ids::VideoId;
use crate::stats::{self, StatsError, TestResult};
use crate::store::videos::Video;
use crate::study::{Group, Invalid, VideoKind};

/// Which recordings form one side of a comparison; every field left out matches all.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct Selection {
    pub group: Option<Group>,
    pub video_id: Option<VideoId>,
    pub video_kind: Option<VideoKind>,
}

impl Selection {
    fn matches(&self, s: &Sample) -> bool {
        self.group.is_none_or(|g| g == s.group)
            && self.video_id.is_none_or(|v| v == s.video_id)
            && self.video_kind.is_none_or(|k| k == s.video_kind)
    }

    /// "children, Animation (synthetic)", for tables and plots.
    pub fn describe(&self, videos: &[Video]) -> String {
        let mut parts = vec![match self.group {
            Some(Group::Child) => "children".to_owned(),
            Some(Group::Adult) => "adults".to_owned(),
            None => "everyone".to_owned(),
        }];
        if let Some(v) = self.video_id {
            parts.push(
                videos
                    .iter()
                    .find(|x| x.id == v)
                    .map_or_else(|| format!("video {v}"), |x| x.title.clone()),
            );
        }
        if let Some(k) = self.video_kind {
            parts.push(k.as_str().replace('_', " "));
        }
        parts.join(", ")
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum TestKind {
    /// Welch's two-sample t-test (the paper's).
    #[default]
    Welch,
    Student,
    /// Paired t-test over the participants in both selections.
    Paired,
    /// Wilcoxon signed-rank (Pratt), paired.
    Wilcoxon,
    MannWhitney,
}

impl TestKind {
    pub fn paired(self) -> bool {
        matches!(self, TestKind::Paired | TestKind::Wilcoxon)
    }

    /// The name results carry (`TestResult::test`).
    pub fn slug(self) -> &'static str {
        match self {
            TestKind::Welch => "welch_t",
            TestKind::Student => "student_t",
            TestKind::Paired => "paired_t",
            TestKind::Wilcoxon => "wilcoxon",
            TestKind::MannWhitney => "mann_whitney_u",
        }
    }

    /// The name people read.
    pub fn title(self) -> &'static str {
        match self {
            TestKind::Welch => "Welch's t-test",
            TestKind::Student => "Student's t-test",
            TestKind::Paired => "paired t-test",
            TestKind::Wilcoxon => "Wilcoxon signed-rank test (Pratt's zeros)",
            TestKind::MannWhitney => "Mann–Whitney U test",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    MaxLabelFrame,
    TotalLabelShifts,
    MeanLabelFrame,
}

impl Metric {
    pub const ALL: [Metric; 3] = [
        Metric::MaxLabelFrame,
        Metric::TotalLabelShifts,
        Metric::MeanLabelFrame,
    ];

    /// What the metric counts, for a plot's axis.
    pub fn unit(self) -> &'static str {
        match self {
            Metric::MaxLabelFrame | Metric::MeanLabelFrame => "video frames",
            Metric::TotalLabelShifts => "label changes",
        }
    }

    pub fn title(self) -> &'static str {
        match self {
            Metric::MaxLabelFrame => "Max Label Frame",
            Metric::TotalLabelShifts => "Total Label Shifts",
            Metric::MeanLabelFrame => "Mean Label Frame",
        }
    }

    fn of(self, m: &Metrics) -> f64 {
        match self {
            Metric::MaxLabelFrame => m.max_label_frame as f64,
            Metric::TotalLabelShifts => m.total_label_shifts as f64,
            Metric::MeanLabelFrame => m.mean_label_frame,
        }
    }
}

/// A figure of the interest-area report (`gaze::areas`), compared like a metric.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum AreaColumn {
    DwellMs,
    DwellPct,
    DwellPctVisible,
    Fixations,
    FirstFixationMs,
    FirstFixationDurationMs,
    Runs,
    Revisits,
    FirstRunDwellMs,
    MeanFixationMs,
}

impl AreaColumn {
    pub const ALL: [AreaColumn; 10] = [
        AreaColumn::DwellMs,
        AreaColumn::DwellPct,
        AreaColumn::DwellPctVisible,
        AreaColumn::Fixations,
        AreaColumn::FirstFixationMs,
        AreaColumn::FirstFixationDurationMs,
        AreaColumn::Runs,
        AreaColumn::Revisits,
        AreaColumn::FirstRunDwellMs,
        AreaColumn::MeanFixationMs,
    ];

    /// The form's and the API's name.
    pub fn slug(self) -> &'static str {
        match self {
            AreaColumn::DwellMs => "dwell_ms",
            AreaColumn::DwellPct => "dwell_pct",
            AreaColumn::DwellPctVisible => "dwell_pct_visible",
            AreaColumn::Fixations => "fixations",
            AreaColumn::FirstFixationMs => "first_fixation_ms",
            AreaColumn::FirstFixationDurationMs => "first_fixation_duration_ms",
            AreaColumn::Runs => "runs",
            AreaColumn::Revisits => "revisits",
            AreaColumn::FirstRunDwellMs => "first_run_dwell_ms",
            AreaColumn::MeanFixationMs => "mean_fixation_ms",
        }
    }

    pub fn parse(raw: &str) -> Option<AreaColumn> {
        AreaColumn::ALL.into_iter().find(|c| c.slug() == raw)
    }

    pub fn title(self) -> &'static str {
        match self {
            AreaColumn::DwellMs => "Dwell time",
            AreaColumn::DwellPct => "Dwell time, % of the period",
            AreaColumn::DwellPctVisible => "Dwell time, % of its time on screen",
            AreaColumn::Fixations => "Fixation count",
            AreaColumn::FirstFixationMs => "Time to first fixation",
            AreaColumn::FirstFixationDurationMs => "First fixation duration",
            AreaColumn::Runs => "Run count",
            AreaColumn::Revisits => "Revisits",
            AreaColumn::FirstRunDwellMs => "First-run dwell time",
            AreaColumn::MeanFixationMs => "Mean fixation duration",
        }
    }

    pub fn unit(self) -> &'static str {
        match self {
            AreaColumn::DwellPct | AreaColumn::DwellPctVisible => "%",
            AreaColumn::Fixations => "fixations",
            AreaColumn::Runs | AreaColumn::Revisits => "runs",
            _ => "ms",
        }
    }

    /// The figure of one report row; none where the row has none (a first fixation of an
    /// area never fixated): that recording then gives no value.
    pub fn of(self, r: &crate::gaze::areas::AreaRow) -> Option<f64> {
        match self {
            AreaColumn::DwellMs => Some(r.dwell_ms),
            AreaColumn::DwellPct => Some(r.dwell_pct),
            AreaColumn::DwellPctVisible => r.dwell_pct_visible,
            AreaColumn::Fixations => Some(r.fixations as f64),
            AreaColumn::FirstFixationMs => r.first_fixation_ms,
            AreaColumn::FirstFixationDurationMs => r.first_fixation_duration_ms,
            AreaColumn::Runs => Some(r.runs as f64),
            AreaColumn::Revisits => Some(r.revisits as f64),
            AreaColumn::FirstRunDwellMs => r.first_run_dwell_ms,
            AreaColumn::MeanFixationMs => r.mean_fixation_ms,
        }
    }
}

/// An interest area's figure to compare: `area` as the report names it (`person1`,
/// `person2.right_hand`, `box`, `elsewhere`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct AreaMeasure {
    pub area: String,
    pub column: AreaColumn,
}

impl AreaMeasure {
    /// Whether `area` names an interest area.
    pub fn check(&self) -> Result<(), Invalid> {
        self.index().map(|_| ())
    }

    fn index(&self) -> Result<usize, Invalid> {
        crate::gaze::areas::Area::all()
            .iter()
            .position(|a| a.name() == self.area)
            .ok_or_else(|| {
                Invalid::new(
                    "areas",
                    format!(
                        "'{}' is no interest area (person1, person1.body, box, elsewhere, …)",
                        self.area
                    ),
                )
            })
    }

    /// "Dwell time, % of its time on screen: Person 1 (body and hands)".
    pub fn title(&self) -> String {
        let area = crate::gaze::areas::Area::all()
            .into_iter()
            .find(|a| a.name() == self.area)
            .map_or_else(|| self.area.clone(), |a| a.words());
        format!("{}: {area}", self.column.title())
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct CompareRequest {
    pub set: LabelSet,
    pub test: TestKind,
    pub a: Selection,
    pub b: Selection,
    /// Default: the paper's three.
    pub metrics: Vec<Metric>,
    /// Figures of the interest-area report to compare too (its defaults: the files'
    /// fixations, the whole video).
    pub areas: Vec<AreaMeasure>,
}

impl Default for CompareRequest {
    fn default() -> Self {
        CompareRequest {
            set: LabelSet::L5,
            test: TestKind::Welch,
            a: Selection::default(),
            b: Selection::default(),
            metrics: Metric::ALL.to_vec(),
            areas: Vec::new(),
        }
    }
}

/// One metric's comparison: the values per side (one per participant) and the test.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct MetricComparison {
    /// The gaze metric compared, or none for an interest area's figure (`area`).
    pub metric: Option<Metric>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub area: Option<AreaMeasure>,
    pub title: String,
    /// The values' unit.
    pub unit: &'static str,
    /// Participant codes and values, side A then side B, in the same order (paired tests
    /// pair them by position).
    pub a: Vec<(String, f64)>,
    pub b: Vec<(String, f64)>,
    /// Each side's n, mean and SD (n − 1), whether or not the test could be made.
    pub groups: [stats::Group; 2],
    /// `None` when the metric cannot be tested (`not_testable` says why).
    pub result: Option<TestResult>,
    pub not_testable: Option<String>,
    /// Holm-adjusted over the metrics that could be tested (`Comparison::holm_family`).
    pub p_holm: Option<f64>,
}

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Comparison {
    pub request: CompareRequest,
    pub a_label: String,
    pub b_label: String,
    pub rule: LabelRule,
    pub rows: Vec<MetricComparison>,
    /// How many metrics Holm's adjustment ran over: those that could be tested.
    pub holm_family: usize,
}

/// One recording's value of a measure, with what selections match on.
pub struct Sample {
    pub code: String,
    pub group: Group,
    pub video_id: VideoId,
    pub video_kind: VideoKind,
    pub value: Option<f64>,
}

/// Per participant, the mean of the selected recordings' values (one value each: the
/// participant is the unit of the test); recordings without a value are left out.
fn per_participant(samples: &[Sample], sel: &Selection) -> BTreeMap<String, f64> {
    let mut sums: BTreeMap<String, (f64, usize)> = BTreeMap::new();
    for s in samples.iter().filter(|s| sel.matches(s)) {
        if let Some(v) = s.value {
            let e = sums.entry(s.code.clone()).or_default();
            e.0 += v;
            e.1 += 1;
        }
    }
    sums.into_iter()
        .map(|(k, (s, n))| (k, s / n as f64))
        .collect()
}

/// The gaze metrics' samples of one metric.
fn metric_samples(rows: &[MetricsRow], metric: Metric) -> Vec<Sample> {
    rows.iter()
        .map(|r| Sample {
            code: r.participant_code.clone(),
            group: r.group,
            video_id: r.video_id,
            video_kind: r.video_kind,
            value: Some(metric.of(&r.metrics)),
        })
        .collect()
}

/// An interest area's samples: one per recording of the report.
fn area_samples(
    report: &super::areas::Report,
    measure: &AreaMeasure,
    videos: &[Video],
) -> Result<Vec<Sample>, AppError> {
    let index = measure.index()?;
    Ok(report
        .recordings
        .iter()
        .map(|r| Sample {
            code: r.recording.participant_code.clone(),
            group: r.recording.participant_group,
            video_id: r.recording.video_id,
            video_kind: videos
                .iter()
                .find(|v| v.id == r.recording.video_id)
                .map_or(VideoKind::Animation, |v| v.kind),
            value: measure.column.of(&r.rows[index]),
        })
        .collect())
}

/// Tests one measure's two sides with the request's test.
fn test_one(
    samples: &[Sample],
    request: &CompareRequest,
    metric: Option<Metric>,
    area: Option<AreaMeasure>,
    title: String,
    unit: &'static str,
) -> Result<MetricComparison, AppError> {
    let mut a: Vec<(String, f64)> = per_participant(samples, &request.a).into_iter().collect();
    let mut b: Vec<(String, f64)> = per_participant(samples, &request.b).into_iter().collect();
    if request.test.paired() {
        let in_b: BTreeMap<String, f64> = b.iter().cloned().collect();
        a.retain(|(code, _)| in_b.contains_key(code));
        b = a
            .iter()
            .map(|(code, _)| (code.clone(), in_b[code]))
            .collect();
        if a.len() < 2 {
            return Err(Invalid::new(
                "test",
                "a paired test needs at least two participants in both selections",
            )
            .into());
        }
    }
    let (va, vb): (Vec<f64>, Vec<f64>) = (
        a.iter().map(|x| x.1).collect(),
        b.iter().map(|x| x.1).collect(),
    );
    let result = match request.test {
        TestKind::Welch => stats::welch_t(&va, &vb),
        TestKind::Student => stats::student_t(&va, &vb),
        TestKind::Paired => stats::paired_t(&va, &vb),
        TestKind::Wilcoxon => stats::wilcoxon_signed_rank(&va, &vb),
        TestKind::MannWhitney => stats::mann_whitney_u(&va, &vb),
    };
    // A measure every participant shares (no shifts at all, say) cannot be tested; the
    // others still can, so it is reported as such instead of ending the request.
    let (result, not_testable) = match result {
        Ok(r) => (Some(r), None),
        Err(e @ (StatsError::NoVariance | StatsError::ConstantGroups)) => {
            (None, Some(e.to_string()))
        }
        // An area few participants fixated (a first fixation time, say) is reported as
        // such; the gaze metrics always have a value per participant.
        Err(e @ StatsError::TooFew(..)) if area.is_some() => (None, Some(e.to_string())),
        Err(e) => return Err(e.into()),
    };
    Ok(MetricComparison {
        metric,
        area,
        title,
        unit,
        groups: [stats::Group::of(&va), stats::Group::of(&vb)],
        a,
        b,
        result,
        not_testable,
        p_holm: None,
    })
}

/// Compares two selections on each requested metric and interest-area figure (`report`,
/// needed when the request names areas). Pure over the rows.
pub fn compare(
    rows: &[MetricsRow],
    report: Option<&super::areas::Report>,
    request: &CompareRequest,
    videos: &[Video],
    rule: LabelRule,
) -> Result<Comparison, AppError> {
    if request.metrics.is_empty() && request.areas.is_empty() {
        return Err(Invalid::new("metrics", "name at least one metric").into());
    }
    let mut out = Vec::new();
    for &metric in &request.metrics {
        out.push(test_one(
            &metric_samples(rows, metric),
            request,
            Some(metric),
            None,
            metric.title().to_owned(),
            metric.unit(),
        )?);
    }
    for measure in &request.areas {
        let report = report.ok_or_else(|| AppError::internal("the areas' report was not made"))?;
        out.push(test_one(
            &area_samples(report, measure, videos)?,
            request,
            None,
            Some(measure.clone()),
            measure.title(),
            measure.column.unit(),
        )?);
    }
    let tested: Vec<usize> = (0..out.len())
        .filter(|&i| out[i].result.is_some())
        .collect();
    let p: Vec<f64> = tested
        .iter()
        .filter_map(|&i| out[i].result.as_ref().map(|r| r.p))
        .collect();
    for (&i, adjusted) in tested.iter().zip(stats::holm(&p)) {
        out[i].p_holm = Some(adjusted);
    }
    Ok(Comparison {
        request: request.clone(),
        a_label: request.a.describe(videos),
        b_label: request.b.describe(videos),
        rule,
        rows: out,
        holm_family: tested.len(),
    })
}

/// The comparison as CSV: one row per metric, the paper's columns and the extra ones; the
/// conventions (SD with n − 1, Holm's family, why a metric was not tested) in columns of
/// their own, so the file says how it was made wherever it goes.
pub fn comparison_csv(c: &Comparison) -> Vec<u8> {
    let mut w = crate::sheet::Sheet::default();
    let header = [
        "metric",
        "group_a",
        "n_a",
        "mean_a",
        "sd_a",
        "group_b",
        "n_b",
        "mean_b",
        "sd_b",
        "sd_convention",
        "test",
        "statistic",
        "df",
        "p",
        "p_holm",
        "holm_family",
        "mean_difference",
        "ci95_low",
        "ci95_high",
        "effect_size",
        "not_testable",
    ];
    w.row(header);
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    let family = format!(
        "{} of {} metrics (those testable)",
        c.holm_family,
        c.rows.len()
    );
    for m in &c.rows {
        let [ga, gb] = m.groups;
        let r = m.result.as_ref();
        w.row([
            m.title.clone(),
            c.a_label.clone(),
            ga.n.to_string(),
            ga.mean.to_string(),
            ga.sd.to_string(),
            c.b_label.clone(),
            gb.n.to_string(),
            gb.mean.to_string(),
            gb.sd.to_string(),
            "sample SD (n - 1)".to_owned(),
            c.request.test.slug().to_owned(),
            opt(r.map(|r| r.statistic)),
            opt(r.and_then(|r| r.df)),
            opt(r.map(|r| r.p)),
            opt(m.p_holm),
            family.clone(),
            opt(r.map(|r| r.mean_difference)),
            opt(r.and_then(|r| r.ci95.map(|c| c[0]))),
            opt(r.and_then(|r| r.ci95.map(|c| c[1]))),
            opt(r.and_then(|r| r.effect_size)),
            m.not_testable.clone().unwrap_or_default(),
        ]);
    }
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gaze::metrics::metrics;
    use crate::ids::{ParticipantId, RecordingId};

    /// A participant's metrics row on video 1: `longest` frames at most, `shifts` shifts.
    fn row(code: &str, group: &str, longest: usize, shifts: usize) -> MetricsRow {
        let mut labels = vec![Some(0); longest];
        for k in 0..shifts {
            labels.push(Some((k + 1) % 2));
        }
        MetricsRow {
            recording_id: RecordingId(1),
            participant_id: ParticipantId(1),
            participant_code: code.into(),
            group: Group::parse(group).unwrap(),
            video_id: VideoId(1),
            video_title: "v".into(),
            video_kind: VideoKind::Animation,
            video_fps: 30.0,
            annotation_id: None,
            scene_version: 1,
            metrics: metrics(&labels, 2, None),
        }
    }

    #[test]
    fn a_metric_everybody_shares_is_not_testable_and_the_others_are_still_tested() {
        // Everybody's longest run is 40 frames; the shifts differ between the groups.
        let rows = [
            row("C1", "child", 40, 30),
            row("C2", "child", 40, 34),
            row("C3", "child", 40, 31),
            row("A1", "adult", 40, 10),
            row("A2", "adult", 40, 12),
            row("A3", "adult", 40, 15),
        ];
        let request = CompareRequest {
            a: Selection {
                group: Some(Group::Child),
                ..Selection::default()
            },
            b: Selection {
                group: Some(Group::Adult),
                ..Selection::default()
            },
            metrics: vec![Metric::MaxLabelFrame, Metric::TotalLabelShifts],
            ..CompareRequest::default()
        };
        let c = compare(&rows, None, &request, &[], LabelRule::default()).unwrap();
        let (max, shifts) = (&c.rows[0], &c.rows[1]);
        assert!(max.result.is_none() && max.p_holm.is_none());
        assert!(max.not_testable.as_deref().unwrap().contains("equal"));
        assert_eq!((max.groups[0].mean, max.groups[0].sd), (40.0, 0.0));
        let tested = shifts.result.as_ref().unwrap();
        assert!(tested.p < 0.01, "{tested:?}");
        assert_eq!(c.holm_family, 1);
        assert_eq!(shifts.p_holm, Some(tested.p), "a family of one");
        let csv = String::from_utf8(comparison_csv(&c)).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert!(lines[0].contains("sd_convention") && lines[0].contains("holm_family"));
        assert!(lines[1].contains("not testable") || lines[1].ends_with("the test is not defined"));
        assert!(lines[2].contains("1 of 2 metrics"));
    }
}
