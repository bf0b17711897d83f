//! t-tests, as `scipy.stats.ttest_ind` (with and without `equal_var`) and `ttest_rel`.

use super::{Group, StatsError, TestResult, check, t_p, t_quantile};

fn ci(diff: f64, se: f64, df: f64) -> [f64; 2] {
    let q = t_quantile(0.975, df);
    [diff - q * se, diff + q * se]
}

/// Cohen's d with the pooled standard deviation.
fn cohens_d(a: &Group, b: &Group) -> f64 {
    let pooled = (((a.n - 1) as f64 * a.sd.powi(2) + (b.n - 1) as f64 * b.sd.powi(2))
        / (a.n + b.n - 2) as f64)
        .sqrt();
    (a.mean - b.mean) / pooled
}

/// Welch's t-test from group summaries, as the paper reports them (mean ± SD, n).
pub fn welch_t_from_summary(a: Group, b: Group) -> Result<TestResult, StatsError> {
    let (va, vb) = (a.sd.powi(2) / a.n as f64, b.sd.powi(2) / b.n as f64);
    let se = (va + vb).sqrt();
    if se == 0.0 {
        return Err(if a.mean == b.mean {
            StatsError::NoVariance
        } else {
            StatsError::ConstantGroups
        });
    }
    let df = (va + vb).powi(2) / (va.powi(2) / (a.n - 1) as f64 + vb.powi(2) / (b.n - 1) as f64);
    let diff = a.mean - b.mean;
    let t = diff / se;
    Ok(TestResult {
        test: "welch_t",
        statistic: t,
        df: Some(df),
        p: t_p(t, df),
        groups: [a, b],
        mean_difference: diff,
        ci95: Some(ci(diff, se, df)),
        effect_size: Some(cohens_d(&a, &b)),
    })
}

/// Welch's unequal-variance t-test (the default two-sample test).
pub fn welch_t(a: &[f64], b: &[f64]) -> Result<TestResult, StatsError> {
    check(a, b)?;
    welch_t_from_summary(Group::of(a), Group::of(b))
}

/// Student's pooled-variance t-test.
pub fn student_t(a: &[f64], b: &[f64]) -> Result<TestResult, StatsError> {
    check(a, b)?;
    let (ga, gb) = (Group::of(a), Group::of(b));
    let df = (ga.n + gb.n - 2) as f64;
    let pooled = ((ga.n - 1) as f64 * ga.sd.powi(2) + (gb.n - 1) as f64 * gb.sd.powi(2)) / df;
    let se = (pooled * (1.0 / ga.n as f64 + 1.0 / gb.n as f64)).sqrt();
    let diff = ga.mean - gb.mean;
    // Both groups constant and different: t = ±∞, p = 0, as `ttest_ind(equal_var=True)`.
    if se == 0.0 && diff == 0.0 {
        return Err(StatsError::NoVariance);
    }
    let t = diff / se;
    Ok(TestResult {
        test: "student_t",
        statistic: t,
        df: Some(df),
        p: if t.is_infinite() { 0.0 } else { t_p(t, df) },
        groups: [ga, gb],
        mean_difference: diff,
        ci95: Some(ci(diff, se, df)),
        effect_size: Some(cohens_d(&ga, &gb)),
    })
}

/// The paired t-test of `a − b`, with Cohen's d_z. Differences that are all equal and not
/// zero give t = ±∞ and p = 0, as `scipy.stats.ttest_rel` does (every respondent moved the
/// same way); all zero, there is nothing to test.
pub fn paired_t(a: &[f64], b: &[f64]) -> Result<TestResult, StatsError> {
    check(a, b)?;
    if a.len() != b.len() {
        return Err(StatsError::Unpaired(a.len(), b.len()));
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let gd = Group::of(&d);
    if gd.sd == 0.0 && gd.mean == 0.0 {
        return Err(StatsError::NoVariance);
    }
    let df = (gd.n - 1) as f64;
    let se = gd.sd / (gd.n as f64).sqrt();
    let t = gd.mean / se;
    Ok(TestResult {
        test: "paired_t",
        statistic: t,
        df: Some(df),
        p: if t.is_infinite() { 0.0 } else { t_p(t, df) },
        groups: [Group::of(a), Group::of(b)],
        mean_difference: gd.mean,
        ci95: Some(ci(gd.mean, se, df)),
        effect_size: Some(gd.mean / gd.sd),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::tests::close;

    // Reference values from SciPy 1.17.1 on the same data:
    //   ttest_ind(A, B, equal_var=False) / (equal_var=True), with .df and
    //   .confidence_interval(0.95); ttest_rel(X, Y) likewise; ttest_ind_from_stats for the
    //   paper's figures; Cohen's d and d_z computed with numpy (pooled SD, ddof=1).
    const A: [f64; 12] = [
        203., 150., 320., 280., 190., 260., 210., 175., 300., 240., 185., 230.,
    ];
    const B: [f64; 12] = [
        286., 310., 150., 410., 290., 330., 260., 305., 270., 350., 220., 300.,
    ];
    const X: [f64; 16] = [
        4., 3., 5., 4., 2., 4., 5., 3., 4., 4., 3., 5., 4., 2., 3., 4.,
    ];
    const Y: [f64; 16] = [
        3., 3., 4., 2., 2., 3., 4., 3., 5., 3., 2., 4., 3., 2., 2., 3.,
    ];

    #[test]
    fn welch_matches_scipy() {
        let r = welch_t(&A, &B).unwrap();
        close(r.statistic, -2.5497244742268266);
        close(r.p, 0.01859758686928839);
        close(r.df.unwrap(), 21.14036198155923);
        let [lo, hi] = r.ci95.unwrap();
        close(lo, -111.64054131432121);
        close(hi, -11.359458685678725);
        close(r.effect_size.unwrap(), -1.0409206577569736);
        close(r.groups[1].sd, 64.76595392549073);
    }

    #[test]
    fn student_matches_scipy() {
        let r = student_t(&A, &B).unwrap();
        close(r.p, 0.018264070855669466);
        assert_eq!(r.df, Some(22.0));
        let [lo, hi] = r.ci95.unwrap();
        close(lo, -111.52234357685779);
        close(hi, -11.47765642314215);
    }

    #[test]
    fn paired_matches_scipy() {
        let r = paired_t(&X, &Y).unwrap();
        close(r.statistic, 3.905393813731995);
        close(r.p, 0.0014056795194428093);
        assert_eq!(r.df, Some(15.0));
        let [lo, hi] = r.ci95.unwrap();
        close(lo, 0.31228263845764714);
        close(hi, 1.0627173615423529);
        close(r.effect_size.unwrap(), 0.9763484534329987);
        close(r.mean_difference, 0.6875);
    }

    #[test]
    fn the_papers_table_3_p_value_is_welchs() {
        // Paper: 203.3 ± 79.6 vs 286.0 ± 119.0, n = 12 each → p = 0.060.
        let a = Group {
            n: 12,
            mean: 203.3,
            sd: 79.6,
        };
        let b = Group {
            n: 12,
            mean: 286.0,
            sd: 119.0,
        };
        let r = welch_t_from_summary(a, b).unwrap();
        close(r.statistic, -2.0010101287875295);
        close(r.p, 0.059729725457026275);
        assert_eq!(format!("{:.3}", r.p), "0.060");
        // Total Label Shifts: 108.2 ± 22.2 vs 79.0 ± 31.6 → p = 0.017 (scipy.stats.
        // ttest_ind_from_stats(..., equal_var=False) gives t = 2.619246698077183,
        // p = 0.016543599693790358).
        let shifts = |mean, sd| Group { n: 12, mean, sd };
        let r = welch_t_from_summary(shifts(108.2, 22.2), shifts(79.0, 31.6)).unwrap();
        close(r.statistic, 2.619246698077183);
        close(r.p, 0.016543599693790358);
        assert_eq!(format!("{:.3}", r.p), "0.017");
    }

    #[test]
    fn equal_non_zero_differences_are_an_infinite_t_as_in_scipy() {
        // scipy.stats.ttest_rel([2, 3, 4], [1, 2, 3]): t = inf, p = 0.0, df = 2.
        let r = paired_t(&[2.0, 3.0, 4.0], &[1.0, 2.0, 3.0]).unwrap();
        assert_eq!((r.statistic, r.p, r.df), (f64::INFINITY, 0.0, Some(2.0)));
        assert_eq!(r.mean_difference, 1.0);
        let down = paired_t(&[1.0, 2.0], &[3.0, 4.0]).unwrap();
        assert_eq!((down.statistic, down.p), (f64::NEG_INFINITY, 0.0));
    }

    #[test]
    fn two_constant_groups_that_differ_are_infinite_for_student_and_undefined_for_welch() {
        // scipy.stats.ttest_ind([1, 1, 1], [2, 2, 2]): t = -inf, p = 0.0; with
        // equal_var=False, df = nan and p = nan.
        let r = student_t(&[1.0, 1.0, 1.0], &[2.0, 2.0, 2.0]).unwrap();
        assert_eq!((r.statistic, r.p), (f64::NEG_INFINITY, 0.0));
        assert_eq!(
            welch_t(&[1.0, 1.0, 1.0], &[2.0, 2.0, 2.0]).unwrap_err(),
            StatsError::ConstantGroups
        );
        assert_eq!(
            welch_t(&[2.0, 2.0], &[2.0, 2.0]).unwrap_err(),
            StatsError::NoVariance
        );
        // JSON has no infinity: the statistic is written as text, keeping its sign.
        let json = serde_json::to_value(&r).unwrap();
        assert_eq!(json["statistic"], "-inf");
        assert_eq!(
            serde_json::to_value(welch_t(&A, &B).unwrap()).unwrap()["statistic"]
                .as_f64()
                .map(|t| (t * 1e6).round()),
            Some(-2549724.0)
        );
    }

    #[test]
    fn degenerate_input_is_refused() {
        assert_eq!(
            welch_t(&[1.0], &[2.0, 3.0]).unwrap_err(),
            StatsError::TooFew(1, 2)
        );
        assert_eq!(
            paired_t(&[1.0, 2.0], &[1.0, 2.0, 3.0]).unwrap_err(),
            StatsError::Unpaired(2, 3)
        );
        assert_eq!(
            paired_t(&[2.0, 3.0], &[2.0, 3.0]).unwrap_err(),
            StatsError::NoVariance
        );
        assert_eq!(
            welch_t(&[1.0, f64::NAN], &[2.0, 3.0]).unwrap_err(),
            StatsError::NotFinite
        );
    }
}
