//! Figures for pages, as plain geometry an SVG template draws: a gaze time series with
//! missing stretches shaded, and a gaze heatmap over the video. Pure.

use crate::gaze::GazeFrame;

/// Plot area in SVG user units.
pub const PLOT_W: f32 = 1000.0;
pub const PLOT_H: f32 = 200.0;

/// Ticks of a time axis over `seconds` of video drawn `PLOT_W` wide: (position, label in
/// seconds), a round step giving at most a dozen.
pub fn time_ticks(seconds: f64) -> Vec<(f32, String)> {
    if seconds <= 0.0 {
        return Vec::new();
    }
    let every = [1.0, 2.0, 5.0, 10.0, 15.0, 30.0, 60.0]
        .into_iter()
        .find(|e| seconds / e <= 12.0)
        .unwrap_or(120.0);
    (0..=(seconds / every) as usize)
        .map(|i| {
            (
                (i as f64 * every / seconds) as f32 * PLOT_W,
                format!("{}", i as f64 * every),
            )
        })
        .collect()
}

/// Gaze x and y (as shares of the video's width and height) over video time.
#[derive(Debug, Clone, PartialEq)]
pub struct TimePlot {
    /// SVG path data, one `M`-started run per stretch of valid frames.
    pub x_path: String,
    pub y_path: String,
    /// Missing stretches: (start, width) along the time axis.
    pub gaps: Vec<(f32, f32)>,
    /// Time axis ticks: (position, label in seconds).
    pub ticks: Vec<(f32, String)>,
}

impl TimePlot {
    pub fn of(frames: &[GazeFrame], fps: f64, width: f32, height: f32) -> TimePlot {
        let n = frames.len().max(1) as f32;
        let at = |k: usize| k as f32 / n * PLOT_W;
        let mut x_path = String::new();
        let mut y_path = String::new();
        let mut gaps = Vec::new();
        let mut gap_start = None;
        let mut pen_down = false;
        // Thin long series to about two points per horizontal unit.
        let step = (frames.len() / 2000).max(1);
        for (k, f) in frames.iter().enumerate() {
            match (f.x, f.y) {
                (Some(x), Some(y)) => {
                    if let Some(s) = gap_start.take() {
                        gaps.push((at(s), at(k) - at(s)));
                    }
                    if k % step == 0 || !pen_down {
                        let cmd = if pen_down { 'L' } else { 'M' };
                        let fx = PLOT_H * (1.0 - (x / width).clamp(0.0, 1.0));
                        let fy = PLOT_H * (1.0 - (y / height).clamp(0.0, 1.0));
                        x_path.push_str(&format!("{cmd}{:.1} {fx:.1}", at(k)));
                        y_path.push_str(&format!("{cmd}{:.1} {fy:.1}", at(k)));
                        pen_down = true;
                    }
                }
                _ => {
                    pen_down = false;
                    gap_start.get_or_insert(k);
                }
            }
        }
        if let Some(s) = gap_start {
            gaps.push((at(s), PLOT_W - at(s)));
        }
        let ticks = time_ticks(frames.len() as f64 / fps);
        TimePlot {
            x_path,
            y_path,
            gaps,
            ticks,
        }
    }
}

/// Counts of gaze frames per cell of a grid laid over the video.
#[derive(Debug, Clone, PartialEq)]
pub struct Heatmap {
    pub width: f32,
    pub height: f32,
    pub cell_w: f32,
    pub cell_h: f32,
    /// Non-empty cells: (x, y, opacity 0..1).
    pub cells: Vec<(f32, f32, f32)>,
    /// The most frames one cell holds.
    pub max_frames: u32,
}

impl Heatmap {
    pub const COLUMNS: usize = 48;

    pub fn of(frames: &[GazeFrame], width: f32, height: f32) -> Heatmap {
        let cols = Self::COLUMNS;
        let rows = ((cols as f32 * height / width).round() as usize).max(1);
        let (cell_w, cell_h) = (width / cols as f32, height / rows as f32);
        let mut counts = vec![0u32; cols * rows];
        for f in frames {
            if let (Some(x), Some(y)) = (f.x, f.y)
                && (0.0..width).contains(&x)
                && (0.0..height).contains(&y)
            {
                counts[(y / cell_h) as usize * cols + (x / cell_w) as usize] += 1;
            }
        }
        let max_frames = counts.iter().copied().max().unwrap_or(0);
        let max = max_frames.max(1) as f32;
        let cells = counts
            .iter()
            .enumerate()
            .filter(|(_, c)| **c > 0)
            .map(|(i, c)| {
                (
                    (i % cols) as f32 * cell_w,
                    (i / cols) as f32 * cell_h,
                    Self::opacity(*c as f32 / max),
                )
            })
            .collect();
        Heatmap {
            width,
            height,
            cell_w,
            cell_h,
            cells,
            max_frames,
        }
    }

    /// A cell's opacity for its share of the fullest cell's frames. Square root so brief
    /// glances stay visible beside long dwells.
    fn opacity(share: f32) -> f32 {
        0.15 + 0.7 * share.sqrt()
    }

    /// The colour scale under the map: (opacity, "frames (seconds)" of gaze in a cell) for
    /// five steps up to the fullest cell.
    pub fn scale(&self, fps: f64) -> Vec<(f32, String)> {
        [0.05f32, 0.25, 0.5, 0.75, 1.0]
            .iter()
            .map(|share| {
                let frames = (share * self.max_frames as f32).round().max(1.0);
                (
                    Self::opacity(*share),
                    format!("{frames:.0} ({:.1} s)", f64::from(frames) / fps),
                )
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f(x: Option<f32>) -> GazeFrame {
        GazeFrame {
            x,
            y: x,
            valid: if x.is_some() { 1.0 } else { 0.0 },
        }
    }

    #[test]
    fn missing_stretches_become_shaded_gaps_and_break_the_line() {
        let frames = [
            f(Some(10.0)),
            f(Some(20.0)),
            f(None),
            f(None),
            f(Some(30.0)),
        ];
        let plot = TimePlot::of(&frames, 30.0, 100.0, 100.0);
        assert_eq!(plot.gaps, vec![(400.0, 400.0)]);
        assert_eq!(plot.x_path.matches('M').count(), 2, "{}", plot.x_path);
    }

    #[test]
    fn the_heatmap_counts_gaze_in_its_cells() {
        let frames = [f(Some(1.0)), f(Some(1.5)), f(Some(99.0)), f(None)];
        let h = Heatmap::of(&frames, 100.0, 100.0);
        assert_eq!(h.cells.len(), 2);
        assert!(
            h.cells[0].2 > h.cells[1].2,
            "two frames weigh more than one"
        );
    }
}

/// A diverging stacked bar per statement and condition: disagreement to the left of the
/// neutral midpoint, agreement to the right (the usual picture of Likert answers).
#[derive(Debug, Clone, PartialEq)]
pub struct LikertBar {
    pub y: f32,
    pub label: String,
    /// (x, width, answer 1–5, count) in a 0–600 wide plot with the midpoint at 300.
    pub segments: Vec<(f32, f32, usize, usize)>,
}

pub const LIKERT_MID: f32 = 300.0;

pub fn likert_bars(rows: &[(String, [usize; 5])]) -> Vec<LikertBar> {
    rows.iter()
        .enumerate()
        .map(|(i, (label, counts))| {
            let n = counts.iter().sum::<usize>().max(1) as f32;
            let w: Vec<f32> = counts.iter().map(|c| *c as f32 / n * LIKERT_MID).collect();
            // Left edge: the disagreeing answers and half the neutral ones lie left of 300.
            let mut x = LIKERT_MID - w[0] - w[1] - w[2] / 2.0;
            let mut segments = Vec::new();
            for (k, width) in w.iter().enumerate() {
                if counts[k] > 0 {
                    segments.push((x, *width, k + 1, counts[k]));
                }
                x += width;
            }
            LikertBar {
                y: i as f32 * 22.0,
                label: label.clone(),
                segments,
            }
        })
        .collect()
}

/// Label colours: one hue per person and the box; in L13 a person's hands are lighter and
/// darker shades of the person's hue, so the plot reads at both levels.
pub fn label_colour(set: crate::gaze::labels::LabelSet, index: usize) -> &'static str {
    const PERSONS: [[&str; 3]; 4] = [
        ["#1f77b4", "#6baed6", "#08306b"],
        ["#d62728", "#fc9272", "#67000d"],
        ["#2ca02c", "#a1d99b", "#00441b"],
        ["#9467bd", "#cbc9e2", "#3f007d"],
    ];
    const BOX: &str = "#ff7f0e";
    match set {
        crate::gaze::labels::LabelSet::L5 => {
            if index < 4 {
                PERSONS[index][0]
            } else {
                BOX
            }
        }
        crate::gaze::labels::LabelSet::L13 => {
            if index < 12 {
                PERSONS[index / 3][index % 3]
            } else {
                BOX
            }
        }
    }
}

/// One participant's labels over video time: runs of one label as (x, width, label index)
/// on a 0–1000 axis; missing and `none` frames are left empty.
pub fn label_runs(labels: &[Option<usize>]) -> Vec<(f32, f32, usize)> {
    let n = labels.len().max(1) as f32;
    let mut out: Vec<(f32, f32, usize)> = Vec::new();
    let mut start = 0;
    for k in 1..=labels.len() {
        if k == labels.len() || labels[k] != labels[start] {
            if let Some(l) = labels[start] {
                out.push((
                    start as f32 / n * PLOT_W,
                    (k - start) as f32 / n * PLOT_W,
                    l,
                ));
            }
            start = k;
        }
    }
    out
}

/// A box plot with the points strewn over it, one per group, in a 400 × 200 plot.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxStrip {
    pub groups: Vec<BoxGroup>,
    /// Value axis ticks: (y, label).
    pub ticks: Vec<(f32, String)>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct BoxGroup {
    pub name: String,
    pub x: f32,
    /// y of the first quartile, median, third quartile and whisker ends (min and max
    /// within 1.5 IQR of the box).
    pub q1: f32,
    pub median: f32,
    pub q3: f32,
    pub low: f32,
    pub high: f32,
    /// (x, y, title) per value.
    pub points: Vec<(f32, f32, String)>,
}

pub const BOX_W: f32 = 400.0;
pub const BOX_H: f32 = 200.0;

/// The `q` quantile of sorted values, linear between order statistics (NumPy's default).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos.fract());
    let next = sorted.get(i + 1).copied().unwrap_or(sorted[i]);
    sorted[i] + (next - sorted[i]) * frac
}

pub fn box_strip(groups: &[(String, Vec<(String, f64)>)]) -> BoxStrip {
    let all: Vec<f64> = groups
        .iter()
        .flat_map(|(_, v)| v.iter().map(|x| x.1))
        .collect();
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min).min(0.0);
    let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let hi = if hi > lo { hi * 1.05 } else { lo + 1.0 };
    let y = |v: f64| (BOX_H as f64 * (1.0 - (v - lo) / (hi - lo))) as f32;
    let slot = BOX_W / groups.len().max(1) as f32;
    let out = groups
        .iter()
        .enumerate()
        .filter(|(_, (_, v))| !v.is_empty())
        .map(|(i, (name, values))| {
            let mut sorted: Vec<f64> = values.iter().map(|x| x.1).collect();
            sorted.sort_by(f64::total_cmp);
            let (q1, med, q3) = (
                quantile(&sorted, 0.25),
                quantile(&sorted, 0.5),
                quantile(&sorted, 0.75),
            );
            let reach = 1.5 * (q3 - q1);
            let low = sorted
                .iter()
                .copied()
                .find(|v| *v >= q1 - reach)
                .unwrap_or(q1);
            let high = sorted
                .iter()
                .rev()
                .copied()
                .find(|v| *v <= q3 + reach)
                .unwrap_or(q3);
            let x = slot * (i as f32 + 0.5);
            let points = values
                .iter()
                .enumerate()
                .map(|(j, (code, v))| {
                    // A fixed jitter by position, so the picture is the same on every load.
                    let jitter = ((j * 7919) % 23) as f32 / 22.0 - 0.5;
                    (x + jitter * slot * 0.35, y(*v), format!("{code}: {v:.1}"))
                })
                .collect();
            BoxGroup {
                name: name.clone(),
                x,
                q1: y(q1),
                median: y(med),
                q3: y(q3),
                low: y(low),
                high: y(high),
                points,
            }
        })
        .collect();
    let ticks = (0..=4)
        .map(|t| {
            let v = lo + (hi - lo) * t as f64 / 4.0;
            (y(v), format!("{v:.0}"))
        })
        .collect();
    BoxStrip { groups: out, ticks }
}

#[cfg(test)]
mod figure_tests {
    use super::*;

    #[test]
    fn runs_skip_missing_frames_and_span_the_axis() {
        let runs = label_runs(&[Some(0), Some(0), None, Some(4), Some(4)]);
        assert_eq!(runs, vec![(0.0, 400.0, 0), (600.0, 400.0, 4)]);
    }

    #[test]
    fn a_box_spans_the_quartiles_and_keeps_every_point() {
        let values: Vec<(String, f64)> = (1..=5)
            .map(|v| (format!("P{v}"), v as f64 * 10.0))
            .collect();
        let b = box_strip(&[("a".into(), values)]);
        let g = &b.groups[0];
        assert_eq!(g.points.len(), 5);
        // Quartiles 20, 30, 40 of a 0–52.5 axis, drawn top-down.
        assert!(g.q3 < g.median && g.median < g.q1);
        assert!((g.median - BOX_H * (1.0 - 30.0 / 52.5)).abs() < 1e-3);
    }
}

/// The paper's Figure 6 view: accuracy against the number of attempts (top-1, 2, 3), one
/// line per model with error bars of ± 1 SD, on a 300 × 200 plot (0–100 % upwards).
#[derive(Debug, Clone, PartialEq)]
pub struct AttemptsLine {
    pub name: String,
    pub colour: &'static str,
    /// SVG path through the means.
    pub path: String,
    /// (x, y of the mean, y of mean − SD, y of mean + SD, label).
    pub points: Vec<(f32, f32, f32, f32, String)>,
}

pub fn attempts(lines: &[(String, [f64; 3], [f64; 3])]) -> Vec<AttemptsLine> {
    const COLOURS: [&str; 4] = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd"];
    let y = |v: f64| (200.0 * (1.0 - v.clamp(0.0, 1.0))) as f32;
    lines
        .iter()
        .enumerate()
        .map(|(i, (name, mean, sd))| {
            let points: Vec<(f32, f32, f32, f32, String)> = (0..3)
                .map(|k| {
                    let x = 50.0 + 100.0 * k as f32;
                    (
                        x,
                        y(mean[k]),
                        y(mean[k] - sd[k]),
                        y(mean[k] + sd[k]),
                        format!("{:.1}\u{a0}% ± {:.1}", mean[k] * 100.0, sd[k] * 100.0),
                    )
                })
                .collect();
            let path = points
                .iter()
                .enumerate()
                .map(|(k, p)| format!("{}{:.1} {:.1}", if k == 0 { 'M' } else { 'L' }, p.0, p.1))
                .collect::<String>();
            AttemptsLine {
                name: name.clone(),
                colour: COLOURS[i % COLOURS.len()],
                path,
                points,
            }
        })
        .collect()
}
