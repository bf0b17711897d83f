//! Group statistics with SciPy's conventions: Welch's and Student's two-sample t-tests, the
//! paired t-test, Wilcoxon's signed-rank test (Pratt's treatment of zeros), Mann–Whitney U,
//! effect sizes and Holm's adjustment. Pure; distributions come from `statrs`.
//!
//! The paper's two-sample p-values match Welch's test (docs/ARCHITECTURE.md, "Statistics"), so that is
//! the default two-sample test.

pub mod agreement;
mod rank;
mod ttest;

pub use rank::{mann_whitney_u, wilcoxon_signed_rank};
pub use ttest::{paired_t, student_t, welch_t, welch_t_from_summary};

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, Normal, StudentsT};

/// Mean and sample standard deviation (n − 1) of a group.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Group {
    pub n: usize,
    pub mean: f64,
    pub sd: f64,
}

impl Group {
    pub fn of(values: &[f64]) -> Group {
        let n = values.len();
        let mean = values.iter().sum::<f64>() / n as f64;
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0);
        Group {
            n,
            mean,
            sd: var.sqrt(),
        }
    }
}

/// One test's result, two-sided.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct TestResult {
    /// `welch_t`, `student_t`, `paired_t`, `wilcoxon`, `mann_whitney_u`.
    pub test: &'static str,
    /// A number, or `"inf"` / `"-inf"` when every difference was the same.
    #[serde(serialize_with = "number_or_infinity")]
    #[schema(value_type = Object)]
    pub statistic: f64,
    /// Degrees of freedom (t-tests only).
    pub df: Option<f64>,
    pub p: f64,
    pub groups: [Group; 2],
    /// Mean of the first minus the second (of the differences, when paired).
    pub mean_difference: f64,
    /// 95 % confidence interval of the mean difference (t-tests only).
    pub ci95: Option<[f64; 2]>,
    /// Cohen's d (two samples) or d_z (paired); may be `"inf"` / `"-inf"` as `statistic`.
    #[serde(serialize_with = "optional_number_or_infinity")]
    #[schema(value_type = Option<Object>)]
    pub effect_size: Option<f64>,
}

/// An infinite statistic as the text `inf` or `-inf`: JSON has no infinite numbers and
/// serde_json would write `null`, losing the sign.
pub fn number_or_infinity<S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_infinite() {
        s.serialize_str(if *v > 0.0 { "inf" } else { "-inf" })
    } else {
        s.serialize_f64(*v)
    }
}

pub fn optional_number_or_infinity<S: serde::Serializer>(
    v: &Option<f64>,
    s: S,
) -> Result<S::Ok, S::Error> {
    match v {
        Some(v) => number_or_infinity(v, s),
        None => s.serialize_none(),
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StatsError {
    #[error("each group needs at least two values (got {0} and {1})")]
    TooFew(usize, usize),
    #[error("paired samples must have the same length (got {0} and {1})")]
    Unpaired(usize, usize),
    #[error("all values are equal: the test is not defined")]
    NoVariance,
    /// Both groups constant but different: Welch's df is 0/0 (SciPy gives p = nan).
    #[error(
        "every value within each group is the same (the groups differ): Welch's test is not defined; Student's gives t = ±∞"
    )]
    ConstantGroups,
    #[error("a value is not a finite number")]
    NotFinite,
}

pub(crate) fn check(a: &[f64], b: &[f64]) -> Result<(), StatsError> {
    if a.len() < 2 || b.len() < 2 {
        return Err(StatsError::TooFew(a.len(), b.len()));
    }
    if a.iter().chain(b).any(|v| !v.is_finite()) {
        return Err(StatsError::NotFinite);
    }
    Ok(())
}

/// Two-sided p of a t statistic.
pub(crate) fn t_p(t: f64, df: f64) -> f64 {
    let dist = StudentsT::new(0.0, 1.0, df).expect("df > 0");
    (2.0 * dist.cdf(-t.abs())).min(1.0)
}

pub(crate) fn t_quantile(q: f64, df: f64) -> f64 {
    StudentsT::new(0.0, 1.0, df).expect("df > 0").inverse_cdf(q)
}

pub(crate) fn normal_p(z: f64) -> f64 {
    let dist = Normal::new(0.0, 1.0).expect("the standard normal");
    (2.0 * dist.cdf(-z.abs())).min(1.0)
}

/// Holm's step-down adjustment of a family of p-values, in their original order.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    let mut adjusted = vec![0.0; m];
    let mut running = 0.0f64;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as f64 * p[i]).min(1.0));
        adjusted[i] = running;
    }
    adjusted
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Agreement with SciPy's reference values, to 1e-6.
    pub(crate) fn close(a: f64, b: f64) {
        assert!((a - b).abs() < 1e-6, "{a} vs {b}");
    }

    #[test]
    fn holm_multiplies_by_the_remaining_family_size_and_keeps_order() {
        // Sorted 0.005, 0.01, 0.03, 0.04 × 4, 3, 2, 1 = 0.02, 0.03, 0.06, 0.04 → running max.
        let adjusted = holm(&[0.01, 0.04, 0.03, 0.005]);
        let expected = [0.03, 0.06, 0.06, 0.02];
        for (a, e) in adjusted.iter().zip(expected) {
            assert!((a - e).abs() < 1e-12, "{adjusted:?}");
        }
        assert_eq!(holm(&[0.9, 0.8]), vec![1.0, 1.0]);
    }
}
