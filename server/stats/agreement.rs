//! Agreement between annotators: Cohen's κ (two annotators, categories), Fleiss' κ (several),
//! Krippendorff's α for interval values (several, values may be missing) and ICC(2,1)
//! (two-way random effects, absolute agreement, one annotator; Shrout & Fleiss 1979). Each
//! matches the implementation labs use (statsmodels, `krippendorff`, pingouin) on the data
//! of `scripts/agreement_reference.py`. Pure.

/// Cohen's κ of two annotators' categories (0 … k−1) for the same units: observed agreement
/// beyond chance. `None` when chance agreement is total (both always chose one category).
pub fn cohen_kappa(a: &[usize], b: &[usize]) -> Option<f64> {
    let n = a.len().min(b.len());
    if n == 0 {
        return None;
    }
    let k = a.iter().chain(b).max().map_or(0, |m| m + 1);
    let (mut rows, mut cols, mut same) = (vec![0usize; k], vec![0usize; k], 0usize);
    for (&x, &y) in a.iter().zip(b) {
        rows[x] += 1;
        cols[y] += 1;
        same += usize::from(x == y);
    }
    let n = n as f64;
    let observed = same as f64 / n;
    let chance: f64 = rows
        .iter()
        .zip(&cols)
        .map(|(&r, &c)| (r as f64 / n) * (c as f64 / n))
        .sum();
    (chance < 1.0).then(|| (observed - chance) / (1.0 - chance))
}

/// Fleiss' κ: per unit, how many annotators chose each category (every unit rated by the
/// same number of annotators, at least two). `None` when it is undefined.
pub fn fleiss_kappa(counts: &[Vec<usize>]) -> Option<f64> {
    let raters: usize = counts.first()?.iter().sum();
    if raters < 2 || counts.iter().any(|c| c.iter().sum::<usize>() != raters) {
        return None;
    }
    let (units, r) = (counts.len() as f64, raters as f64);
    let k = counts[0].len();
    let shares: Vec<f64> = (0..k)
        .map(|j| counts.iter().map(|c| c[j] as f64).sum::<f64>() / (units * r))
        .collect();
    let agreement: f64 = counts
        .iter()
        .map(|c| (c.iter().map(|&x| (x * x) as f64).sum::<f64>() - r) / (r * (r - 1.0)))
        .sum::<f64>()
        / units;
    let chance: f64 = shares.iter().map(|p| p * p).sum();
    (chance < 1.0).then(|| (agreement - chance) / (1.0 - chance))
}

/// Krippendorff's α for interval values: `values[annotator][unit]`, `None` where an
/// annotator gave none. Units with fewer than two values are left out, as the measure does.
pub fn krippendorff_interval(values: &[Vec<Option<f64>>]) -> Option<f64> {
    let units = values.iter().map(Vec::len).max()?;
    let pairable: Vec<Vec<f64>> = (0..units)
        .map(|u| {
            values
                .iter()
                .filter_map(|row| row.get(u).copied().flatten())
                .collect()
        })
        .filter(|v: &Vec<f64>| v.len() >= 2)
        .collect();
    let n: usize = pairable.iter().map(Vec::len).sum();
    if n < 2 {
        return None;
    }
    // Σ over ordered pairs (a − b)² = 2·m·Σ(a − ā)²: linear in a unit's values, and the
    // pooled expectation linear in all of them (pairing every value with every other is
    // quadratic: 20 annotations of a 3,600-frame video took 15 s). The deviations from the
    // mean keep the sum as exact as the pairs'.
    let squares = |v: &[f64]| -> f64 {
        let m = v.len() as f64;
        let mean = v.iter().sum::<f64>() / m;
        2.0 * m * v.iter().map(|a| (a - mean).powi(2)).sum::<f64>()
    };
    let observed: f64 = pairable
        .iter()
        .map(|v| squares(v) / (v.len() - 1) as f64)
        .sum::<f64>()
        / n as f64;
    let all: Vec<f64> = pairable.concat();
    let expected = squares(&all) / (n * (n - 1)) as f64;
    (expected > 0.0).then(|| 1.0 - observed / expected)
}

/// ICC(2,1): `values[unit][annotator]`, every unit rated by every annotator (at least two
/// units and two annotators).
pub fn icc_2_1(values: &[Vec<f64>]) -> Option<f64> {
    let n = values.len();
    let k = values.first()?.len();
    if n < 2 || k < 2 || values.iter().any(|row| row.len() != k) {
        return None;
    }
    let (nf, kf) = (n as f64, k as f64);
    let grand = values.iter().flatten().sum::<f64>() / (nf * kf);
    let row_means: Vec<f64> = values.iter().map(|r| r.iter().sum::<f64>() / kf).collect();
    let col_means: Vec<f64> = (0..k)
        .map(|j| values.iter().map(|r| r[j]).sum::<f64>() / nf)
        .collect();
    let ss_rows = kf * row_means.iter().map(|m| (m - grand).powi(2)).sum::<f64>();
    let ss_cols = nf * col_means.iter().map(|m| (m - grand).powi(2)).sum::<f64>();
    let ss_total: f64 = values.iter().flatten().map(|v| (v - grand).powi(2)).sum();
    let ms_rows = ss_rows / (nf - 1.0);
    let ms_cols = ss_cols / (kf - 1.0);
    let ms_error = (ss_total - ss_rows - ss_cols) / ((nf - 1.0) * (kf - 1.0));
    let denominator = ms_rows + (kf - 1.0) * ms_error + kf * (ms_cols - ms_error) / nf;
    (denominator > 0.0).then(|| (ms_rows - ms_error) / denominator)
}

#[cfg(test)]
mod tests {
    use super::*;

    // The data of scripts/agreement_reference.py; the expected values are what statsmodels
    // 0.15.0, krippendorff 0.9.0 and pingouin 0.7.0 print for it.
    const A: [usize; 20] = [1, 1, 1, 0, 0, 1, 1, 0, 1, 1, 0, 0, 1, 1, 1, 0, 1, 0, 0, 1];
    const B: [usize; 20] = [1, 1, 0, 0, 0, 1, 1, 0, 1, 0, 0, 1, 1, 1, 1, 0, 1, 0, 1, 1];
    const S1: [usize; 14] = [0, 1, 2, 2, 1, 0, 0, 1, 2, 2, 1, 1, 0, 2];
    const S2: [usize; 14] = [0, 1, 2, 1, 1, 0, 2, 1, 2, 2, 0, 1, 0, 2];

    fn close(got: Option<f64>, want: f64) {
        let got = got.expect("defined");
        assert!((got - want).abs() < 1e-12, "{got} vs {want}");
    }

    #[test]
    fn cohens_kappa_matches_statsmodels() {
        close(cohen_kappa(&A, &B), 0.5833333333333334);
        close(cohen_kappa(&S1, &S2), 0.6769230769230768);
        assert_eq!(
            cohen_kappa(&[1, 1], &[1, 1]),
            None,
            "chance agreement is total"
        );
    }

    #[test]
    fn fleiss_kappa_matches_statsmodels() {
        let r3: [[usize; 3]; 12] = [
            [0, 0, 0],
            [0, 0, 1],
            [1, 1, 1],
            [1, 1, 0],
            [2, 2, 2],
            [2, 1, 2],
            [0, 0, 0],
            [1, 2, 1],
            [2, 2, 2],
            [0, 1, 0],
            [1, 1, 1],
            [0, 0, 2],
        ];
        let counts: Vec<Vec<usize>> = r3
            .iter()
            .map(|unit| {
                (0..3)
                    .map(|c| unit.iter().filter(|&&x| x == c).count())
                    .collect()
            })
            .collect();
        close(fleiss_kappa(&counts), 0.4965034965034965);
    }

    #[test]
    fn krippendorffs_alpha_matches_the_krippendorff_package() {
        let d = vec![
            vec![
                Some(1.0),
                Some(1.2),
                Some(2.5),
                Some(3.1),
                None,
                Some(2.0),
                Some(1.1),
                Some(4.0),
            ],
            vec![
                Some(1.1),
                Some(1.0),
                Some(2.7),
                Some(3.0),
                Some(1.8),
                Some(2.2),
                Some(1.0),
                Some(3.6),
            ],
            vec![
                Some(0.9),
                Some(1.3),
                Some(2.4),
                None,
                Some(1.9),
                Some(2.1),
                Some(1.4),
                Some(3.9),
            ],
        ];
        close(krippendorff_interval(&d), 0.9777954004758128);
    }

    /// The definition itself, every pair of values compared (quadratic): the measure the
    /// linear form must equal.
    fn alpha_by_pairs(values: &[Vec<Option<f64>>]) -> f64 {
        let units = values[0].len();
        let pairable: Vec<Vec<f64>> = (0..units)
            .map(|u| values.iter().filter_map(|r| r[u]).collect::<Vec<_>>())
            .filter(|v| v.len() >= 2)
            .collect();
        let n: usize = pairable.iter().map(Vec::len).sum();
        let pairs = |v: &[f64]| {
            let mut s = 0.0;
            for a in v {
                for b in v {
                    s += (a - b).powi(2);
                }
            }
            s
        };
        let observed: f64 = pairable
            .iter()
            .map(|v| pairs(v) / (v.len() - 1) as f64)
            .sum::<f64>()
            / n as f64;
        let expected = pairs(&pairable.concat()) / (n * (n - 1)) as f64;
        1.0 - observed / expected
    }

    #[test]
    fn krippendorffs_alpha_in_linear_time_equals_the_pairwise_definition() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        // Distances near 2 m and angles far from 0, some missing: where a naive Σa² − (Σa)²
        // would lose digits.
        for offset in [2.0, 1000.0] {
            let truth: Vec<f64> = (0..300).map(|_| rng.random_range(0.0..3.0)).collect();
            let d: Vec<Vec<Option<f64>>> = (0..5)
                .map(|_| {
                    truth
                        .iter()
                        .map(|t| {
                            (rng.random_range(0.0..1.0) > 0.1)
                                .then(|| offset + t + rng.random_range(-0.2..0.2))
                        })
                        .collect()
                })
                .collect();
            let linear = krippendorff_interval(&d).unwrap();
            let pairs = alpha_by_pairs(&d);
            assert!((linear - pairs).abs() < 1e-10, "{linear} vs {pairs}");
        }
    }

    #[test]
    fn icc_2_1_matches_pingouin() {
        let angles = [
            [10.0, 20.0],
            [30.0, 18.0],
            [-20.0, -5.0],
            [45.0, 60.0],
            [0.0, 12.0],
            [15.0, 4.0],
            [60.0, 40.0],
            [-40.0, -25.0],
        ];
        let rows: Vec<Vec<f64>> = angles.iter().map(|r| r.to_vec()).collect();
        close(icc_2_1(&rows), 0.8871886700309295);
        assert_eq!(icc_2_1(&rows[..1]), None, "one unit");
    }
}
