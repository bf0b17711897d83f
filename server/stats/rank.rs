//! Rank tests, as `scipy.stats.wilcoxon(zero_method="pratt")` and `mannwhitneyu`, with
//! SciPy's automatic choice between exact and asymptotic p-values (SciPy 1.17).

use super::{Group, StatsError, TestResult, check, normal_p};

/// Average ranks (1-based) and the sizes of the groups of tied values.
fn ranks(values: &[f64]) -> (Vec<f64>, Vec<usize>) {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let mut r = vec![0.0; values.len()];
    let mut ties = Vec::new();
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && values[order[j + 1]] == values[order[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for &k in &order[i..=j] {
            r[k] = avg;
        }
        ties.push(j - i + 1);
        i = j + 1;
    }
    (r, ties)
}

/// Number of ways each sum of a subset of 1..=n can arise: the null distribution of W+.
fn signed_rank_counts(n: usize) -> Vec<f64> {
    let max = n * (n + 1) / 2;
    let mut c = vec![0.0; max + 1];
    c[0] = 1.0;
    for k in 1..=n {
        for s in (k..=max).rev() {
            c[s] += c[s - k];
        }
    }
    c
}

/// Wilcoxon's signed-rank test of `a − b`, zeros treated as Pratt proposed (ranked, then
/// left out of the sums). Exact without ties and zeros up to n = 50; by enumerating all sign
/// flips with ties or zeros up to n = 13; else the normal approximation with tie correction.
pub fn wilcoxon_signed_rank(a: &[f64], b: &[f64]) -> Result<TestResult, StatsError> {
    check(a, b)?;
    if a.len() != b.len() {
        return Err(StatsError::Unpaired(a.len(), b.len()));
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let n = d.len();
    let abs: Vec<f64> = d.iter().map(|v| v.abs()).collect();
    let (r, ties) = ranks(&abs);
    let plus: f64 = d
        .iter()
        .zip(&r)
        .filter(|(v, _)| **v > 0.0)
        .map(|(_, r)| r)
        .sum();
    let minus: f64 = d
        .iter()
        .zip(&r)
        .filter(|(v, _)| **v < 0.0)
        .map(|(_, r)| r)
        .sum();
    let zeros = d.iter().filter(|v| **v == 0.0).count();
    if zeros == n {
        return Err(StatsError::NoVariance);
    }
    let tied = ties.iter().any(|t| *t > 1);
    let p = if n <= 50 && !tied && zeros == 0 {
        let counts = signed_rank_counts(n);
        let total: f64 = counts.iter().sum();
        let w = plus.round() as usize;
        let le: f64 = counts[..=w].iter().sum::<f64>() / total;
        let ge: f64 = counts[w..].iter().sum::<f64>() / total;
        (2.0 * le.min(ge)).min(1.0)
    } else if n <= 13 {
        // Every assignment of signs to the non-zero differences, ranks held fixed.
        let nonzero: Vec<f64> = d
            .iter()
            .zip(&r)
            .filter(|(v, _)| **v != 0.0)
            .map(|(_, r)| *r)
            .collect();
        let total = 1u32 << nonzero.len();
        let tol = 1e-12 * plus.abs().max(1.0);
        let (mut le, mut ge) = (0u32, 0u32);
        for mask in 0..total {
            let s: f64 = nonzero
                .iter()
                .enumerate()
                .filter(|(i, _)| mask & (1 << i) != 0)
                .map(|(_, r)| r)
                .sum();
            le += u32::from(s <= plus + tol);
            ge += u32::from(s >= plus - tol);
        }
        (2.0 * f64::from(le.min(ge)) / f64::from(total)).min(1.0)
    } else {
        let (nf, zf) = (n as f64, zeros as f64);
        let mean = nf * (nf + 1.0) / 4.0 - zf * (zf + 1.0) / 4.0;
        let mut var = nf * (nf + 1.0) * (2.0 * nf + 1.0) - zf * (zf + 1.0) * (2.0 * zf + 1.0);
        // Tie correction over the non-zero groups (the zeros' group is the first).
        let skip = usize::from(zeros > 0);
        var -= ties
            .iter()
            .skip(skip)
            .map(|&t| (t * t * t - t) as f64)
            .sum::<f64>()
            / 2.0;
        normal_p((plus - mean) / (var / 24.0).sqrt())
    };
    Ok(TestResult {
        test: "wilcoxon",
        statistic: plus.min(minus),
        df: None,
        p,
        groups: [Group::of(a), Group::of(b)],
        mean_difference: d.iter().sum::<f64>() / n as f64,
        ci95: None,
        effect_size: None,
    })
}

/// Ways to draw `u` as the Mann–Whitney statistic with samples of m and n: c(m, n, u).
fn mwu_counts(m: usize, n: usize) -> Vec<f64> {
    // c[i][j][u] built up by adding the largest value to one sample or the other.
    let max = m * n;
    let mut table = vec![vec![vec![0.0; max + 1]; n + 1]; m + 1];
    for i in 0..=m {
        for j in 0..=n {
            if i == 0 || j == 0 {
                table[i][j][0] = 1.0;
                continue;
            }
            for u in 0..=i * j {
                let from_x = if u >= j { table[i - 1][j][u - j] } else { 0.0 };
                table[i][j][u] = from_x + table[i][j - 1][u];
            }
        }
    }
    std::mem::take(&mut table[m][n])
}

/// The Mann–Whitney U test (statistic U of `a`). Exact without ties when a sample has at
/// most 8 values; else the normal approximation with tie and continuity correction.
pub fn mann_whitney_u(a: &[f64], b: &[f64]) -> Result<TestResult, StatsError> {
    check(a, b)?;
    let (m, n) = (a.len(), b.len());
    let all: Vec<f64> = a.iter().chain(b).copied().collect();
    let (r, ties) = ranks(&all);
    let r1: f64 = r[..m].iter().sum();
    let u1 = r1 - (m * (m + 1)) as f64 / 2.0;
    let u2 = (m * n) as f64 - u1;
    let big = u1.max(u2);
    let tied = ties.iter().any(|t| *t > 1);
    let p = if (m <= 8 || n <= 8) && !tied {
        let counts = mwu_counts(m, n);
        let total: f64 = counts.iter().sum();
        let ge: f64 = counts[big.round() as usize..].iter().sum();
        (2.0 * ge / total).min(1.0)
    } else {
        let total = (m + n) as f64;
        let tie_term: f64 =
            ties.iter().map(|&t| (t * t * t - t) as f64).sum::<f64>() / (total * (total - 1.0));
        let sd = ((m * n) as f64 / 12.0 * ((total + 1.0) - tie_term)).sqrt();
        if sd == 0.0 {
            return Err(StatsError::NoVariance);
        }
        let z = (big - (m * n) as f64 / 2.0 - 0.5) / sd;
        normal_p(z)
    };
    let (ga, gb) = (Group::of(a), Group::of(b));
    Ok(TestResult {
        test: "mann_whitney_u",
        statistic: u1,
        df: None,
        p,
        groups: [ga, gb],
        mean_difference: ga.mean - gb.mean,
        ci95: None,
        effect_size: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::tests::close;

    // Reference values from SciPy 1.17.1:
    //   wilcoxon(X, Y, zero_method="pratt"); wilcoxon(XS, YS, zero_method="pratt");
    //   wilcoxon(D, zero_method="pratt"); mannwhitneyu(U, V); mannwhitneyu(A, B).
    const X: [f64; 16] = [
        4., 3., 5., 4., 2., 4., 5., 3., 4., 4., 3., 5., 4., 2., 3., 4.,
    ];
    const Y: [f64; 16] = [
        3., 3., 4., 2., 2., 3., 4., 3., 5., 3., 2., 4., 3., 2., 2., 3.,
    ];

    #[test]
    fn wilcoxon_with_ties_and_zeros_uses_the_normal_approximation_like_scipy() {
        let r = wilcoxon_signed_rank(&X, &Y).unwrap();
        assert_eq!(r.statistic, 10.0);
        close(r.p, 0.003994891147583564);
    }

    #[test]
    fn wilcoxon_of_a_small_tied_sample_enumerates_the_sign_flips() {
        let xs = [4., 3., 5., 4., 2., 4., 5., 3.];
        let ys = [3., 3., 4., 2., 2., 3., 4., 1.];
        let r = wilcoxon_signed_rank(&xs, &ys).unwrap();
        assert_eq!(r.statistic, 0.0);
        close(r.p, 0.03125);
    }

    #[test]
    fn wilcoxon_without_ties_is_exact() {
        let d = [1.5, -2.25, 3.1, 4.7, 5.2, -0.3, 6.9, 7.4, 8.8, -9.6];
        let r = wilcoxon_signed_rank(&d, &[0.0; 10]).unwrap();
        assert_eq!(r.statistic, 14.0);
        close(r.p, 0.193359375);
    }

    #[test]
    fn mann_whitney_matches_scipy_exact_and_asymptotic() {
        let r =
            mann_whitney_u(&[1.1, 2.3, 0.4, 5.6, 3.2], &[7.1, 6.3, 8.4, 2.2, 9.0, 4.4]).unwrap();
        assert_eq!(r.statistic, 4.0);
        close(r.p, 0.05194805194805195);
        let a = [
            203., 150., 320., 280., 190., 260., 210., 175., 300., 240., 185., 230.,
        ];
        let b = [
            286., 310., 150., 410., 290., 330., 260., 305., 270., 350., 220., 300.,
        ];
        let r = mann_whitney_u(&a, &b).unwrap();
        assert_eq!(r.statistic, 31.5);
        close(r.p, 0.020837899360329985);
    }
}
