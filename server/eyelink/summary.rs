//! What `gazelab inspect --json` prints: an interface scripts depend on, so fields are only
//! ever added, never renamed.

use serde::Serialize;

use super::{Eye, Format, Recording};

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BlockSummary {
    pub start: f64,
    pub end: f64,
    pub eyes: &'static str,
    pub rate_hz: f64,
    pub samples: usize,
    pub missing: usize,
    pub fixations: usize,
    pub saccades: usize,
    pub blinks: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ValidationSummary {
    pub eye: Eye,
    pub avg_deg: f64,
    pub max_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub format: Format,
    pub tracker: Option<String>,
    pub recorded: Option<String>,
    pub converter: Option<String>,
    pub blocks: Vec<BlockSummary>,
    pub samples: usize,
    pub missing: usize,
    pub messages: usize,
    pub inputs: usize,
    pub fixations: usize,
    pub saccades: usize,
    pub blinks: usize,
    pub display_coords: Option<[f64; 4]>,
    pub validation: Vec<ValidationSummary>,
}

impl Summary {
    pub fn of(rec: &Recording) -> Summary {
        let blocks: Vec<BlockSummary> = rec
            .blocks
            .iter()
            .map(|b| BlockSummary {
                start: b.start,
                end: b.end_or_last(),
                eyes: b.eyes(),
                rate_hz: b.rate_hz,
                samples: b.samples(),
                missing: b.missing(),
                fixations: b.fixations.len(),
                saccades: b.saccades.len(),
                blinks: b.blinks.len(),
            })
            .collect();
        let sum = |f: fn(&BlockSummary) -> usize| blocks.iter().map(f).sum();
        Summary {
            format: rec.format,
            tracker: rec.tracker.clone(),
            recorded: rec.recorded.clone(),
            converter: rec.converter.clone(),
            samples: sum(|b| b.samples),
            missing: sum(|b| b.missing),
            fixations: sum(|b| b.fixations),
            saccades: sum(|b| b.saccades),
            blinks: sum(|b| b.blinks),
            blocks,
            messages: rec.messages.len(),
            inputs: rec.inputs.len(),
            display_coords: rec.display_coords,
            validation: rec
                .validations
                .iter()
                .map(|v| ValidationSummary {
                    eye: v.eye,
                    avg_deg: v.avg_deg,
                    max_deg: v.max_deg,
                })
                .collect(),
        }
    }

    /// The human-readable form of `gazelab inspect`.
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        let line = |out: &mut String, s: String| {
            out.push_str(&s);
            out.push('\n');
        };
        let format = match self.format {
            Format::Asc => "EyeLink ASC",
            Format::SampleReport => "Data Viewer sample report",
        };
        line(&mut out, format!("format:     {format}"));
        line(
            &mut out,
            format!(
                "tracker:    {}",
                self.tracker.as_deref().unwrap_or("unknown")
            ),
        );
        if let Some(d) = &self.recorded {
            line(&mut out, format!("recorded:   {d}"));
        }
        if let Some([l, t, r, b]) = self.display_coords {
            line(
                &mut out,
                format!(
                    "display:    {l} {t} {r} {b} ({} × {} px)",
                    r - l + 1.0,
                    b - t + 1.0
                ),
            );
        }
        for v in &self.validation {
            line(
                &mut out,
                format!(
                    "validation: {:?} eye {:.2}° average, {:.2}° max",
                    v.eye, v.avg_deg, v.max_deg
                ),
            );
        }
        line(
            &mut out,
            format!("messages:   {}   inputs: {}", self.messages, self.inputs),
        );
        line(&mut out, format!("blocks:     {}", self.blocks.len()));
        for (i, b) in self.blocks.iter().enumerate() {
            let seconds = (b.end - b.start) / 1000.0;
            line(
                &mut out,
                format!(
                    "  {}: {:.1}–{:.1} ({seconds:.1} s) eyes {} at {} Hz: {} samples, {} missing ({:.1} %), {} fixations, {} saccades, {} blinks",
                    i + 1,
                    b.start,
                    b.end,
                    b.eyes,
                    b.rate_hz,
                    b.samples,
                    b.missing,
                    100.0 * b.missing as f64 / b.samples.max(1) as f64,
                    b.fixations,
                    b.saccades,
                    b.blinks
                ),
            );
        }
        line(
            &mut out,
            format!(
                "total:      {} samples, {} missing, {} fixations, {} saccades, {} blinks",
                self.samples, self.missing, self.fixations, self.saccades, self.blinks
            ),
        );
        out
    }
}
