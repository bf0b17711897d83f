//! The questionnaire's results, laid out like the paper's Table 4: per statement, each
//! condition's mean (SD) and a paired comparison of the first two conditions, with the
//! extra columns a careful reader wants (df, CI, d_z, Wilcoxon, Holm).

use serde::Serialize;

use crate::stats::{holm, paired_t, welch_t, wilcoxon_signed_rank};

/// One complete response: its video order and its answers by condition, then statement.
#[derive(Debug, Clone)]
pub struct Answers {
    /// Condition indices in the order watched.
    pub order: Vec<usize>,
    /// `values[c][s]`: the answer (1–5) for condition `c` and statement `s`.
    pub values: Vec<Vec<u8>>,
}

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct ConditionSummary {
    pub mean: f64,
    pub sd: f64,
    /// How many answered 1, 2, 3, 4, 5.
    pub counts: [usize; 5],
}

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct StatementResult {
    pub statement: usize,
    pub conditions: Vec<ConditionSummary>,
    /// Paired t-test of the first condition against the second (`"inf"` / `"-inf"` when
    /// every respondent's difference is the same).
    #[serde(serialize_with = "crate::stats::optional_number_or_infinity")]
    #[schema(value_type = Option<Object>)]
    pub t: Option<f64>,
    pub df: Option<f64>,
    pub p: Option<f64>,
    pub mean_difference: Option<f64>,
    pub ci95: Option<[f64; 2]>,
    #[serde(serialize_with = "crate::stats::optional_number_or_infinity")]
    #[schema(value_type = Option<Object>)]
    pub dz: Option<f64>,
    pub wilcoxon_p: Option<f64>,
    /// Holm-adjusted p over the statements that could be tested (`Results::holm_family`).
    pub p_holm: Option<f64>,
    /// Why there is no t-test (every difference zero, fewer than two respondents).
    pub not_testable: Option<String>,
}

/// Does the order of the videos matter: the per-respondent mean difference (first condition
/// minus second) compared between the two order groups with Welch's test.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct OrderCheck {
    pub n_per_order: Vec<usize>,
    pub mean_difference_per_order: Vec<f64>,
    pub p: Option<f64>,
}

#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct Results {
    pub n_complete: usize,
    pub statements: Vec<StatementResult>,
    /// How many statements Holm's adjustment ran over: those with a t-test.
    pub holm_family: usize,
    pub order_check: OrderCheck,
}

fn summary(values: &[f64]) -> ConditionSummary {
    let g = crate::stats::Group::of(values);
    let mut counts = [0; 5];
    for v in values {
        counts[(*v as usize).clamp(1, 5) - 1] += 1;
    }
    ConditionSummary {
        mean: g.mean,
        sd: if values.len() > 1 { g.sd } else { 0.0 },
        counts,
    }
}

pub fn results(statements: usize, conditions: usize, responses: &[Answers]) -> Results {
    let column = |c: usize, s: usize| -> Vec<f64> {
        responses
            .iter()
            .map(|r| f64::from(r.values[c][s]))
            .collect()
    };
    let mut rows: Vec<StatementResult> = (0..statements)
        .map(|s| {
            let per: Vec<Vec<f64>> = (0..conditions).map(|c| column(c, s)).collect();
            let paired = (conditions >= 2).then(|| paired_t(&per[0], &per[1]));
            let not_testable = paired
                .as_ref()
                .and_then(|r| r.as_ref().err())
                .map(ToString::to_string);
            let paired = paired.and_then(Result::ok);
            let wilcoxon = (conditions >= 2)
                .then(|| wilcoxon_signed_rank(&per[0], &per[1]).ok())
                .flatten();
            StatementResult {
                statement: s,
                conditions: per.iter().map(|v| summary(v)).collect(),
                t: paired.as_ref().map(|r| r.statistic),
                df: paired.as_ref().and_then(|r| r.df),
                p: paired.as_ref().map(|r| r.p),
                mean_difference: paired.as_ref().map(|r| r.mean_difference),
                ci95: paired.as_ref().and_then(|r| r.ci95),
                dz: paired.as_ref().and_then(|r| r.effect_size),
                wilcoxon_p: wilcoxon.map(|r| r.p),
                p_holm: None,
                not_testable,
            }
        })
        .collect();
    let tested: Vec<(usize, f64)> = rows
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.p.map(|p| (i, p)))
        .collect();
    let adjusted = holm(&tested.iter().map(|(_, p)| *p).collect::<Vec<_>>());
    for ((i, _), p) in tested.iter().zip(adjusted) {
        rows[*i].p_holm = Some(p);
    }
    Results {
        n_complete: responses.len(),
        statements: rows,
        holm_family: tested.len(),
        order_check: order_check(statements, conditions, responses),
    }
}

fn order_check(statements: usize, conditions: usize, responses: &[Answers]) -> OrderCheck {
    let mut orders: Vec<Vec<usize>> = responses.iter().map(|r| r.order.clone()).collect();
    orders.sort();
    orders.dedup();
    let groups: Vec<Vec<f64>> = orders
        .iter()
        .map(|o| {
            responses
                .iter()
                .filter(|r| &r.order == o && conditions >= 2)
                .map(|r| {
                    (0..statements)
                        .map(|s| f64::from(r.values[0][s]) - f64::from(r.values[1][s]))
                        .sum::<f64>()
                        / statements as f64
                })
                .collect()
        })
        .collect();
    let p = (groups.len() == 2)
        .then(|| welch_t(&groups[0], &groups[1]).ok().map(|r| r.p))
        .flatten();
    OrderCheck {
        n_per_order: groups.iter().map(Vec::len).collect(),
        mean_difference_per_order: groups
            .iter()
            .map(|g| g.iter().sum::<f64>() / g.len().max(1) as f64)
            .collect(),
        p,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statement_results_are_the_paired_tests_of_the_two_conditions() {
        // X and Y of the stats tests as one statement's answers under conditions A and B;
        // SciPy 1.17.1: ttest_rel(X, Y) t = 3.905393813731995, p = 0.0014056795194428093;
        // wilcoxon(X, Y, zero_method="pratt") p = 0.003994891147583564.
        let x = [4, 3, 5, 4, 2, 4, 5, 3, 4, 4, 3, 5, 4, 2, 3, 4];
        let y = [3, 3, 4, 2, 2, 3, 4, 3, 5, 3, 2, 4, 3, 2, 2, 3];
        let responses: Vec<Answers> = x
            .iter()
            .zip(y)
            .enumerate()
            .map(|(i, (a, b))| Answers {
                order: if i % 2 == 0 { vec![0, 1] } else { vec![1, 0] },
                values: vec![vec![*a, 3], vec![b, 3]],
            })
            .collect();
        let r = results(2, 2, &responses);
        let s = &r.statements[0];
        assert!((s.t.unwrap() - 3.905393813731995).abs() < 1e-6);
        assert!((s.p.unwrap() - 0.0014056795194428093).abs() < 1e-6);
        assert!((s.wilcoxon_p.unwrap() - 0.003994891147583564).abs() < 1e-6);
        assert_eq!(s.conditions[1].counts, [0, 5, 7, 3, 1]);
        assert!(
            r.statements[1].p.is_none(),
            "identical answers have no t-test"
        );
        assert!(r.statements[1].not_testable.is_some());
        assert_eq!(s.p_holm, s.p, "a family of one is not adjusted");
        assert_eq!(r.holm_family, 1);
        assert_eq!(r.order_check.n_per_order, vec![8, 8]);
        assert_eq!(r.n_complete, 16);
    }

    #[test]
    fn a_statement_everyone_rates_one_point_higher_is_tested_and_stays_in_holms_family() {
        // Statement 0: everybody rates A one above B (t = +∞, p = 0 in SciPy); statement 1:
        // the X/Y answers above.
        let x = [4, 3, 5, 4, 2, 4, 5, 3, 4, 4, 3, 5, 4, 2, 3, 4];
        let y = [3, 3, 4, 2, 2, 3, 4, 3, 5, 3, 2, 4, 3, 2, 2, 3];
        let responses: Vec<Answers> = x
            .iter()
            .zip(y)
            .map(|(a, b)| Answers {
                order: vec![0, 1],
                values: vec![vec![4, *a], vec![3, b]],
            })
            .collect();
        let r = results(2, 2, &responses);
        let (same, varied) = (&r.statements[0], &r.statements[1]);
        assert_eq!((same.t, same.p), (Some(f64::INFINITY), Some(0.0)));
        assert_eq!(same.not_testable, None);
        assert_eq!(r.holm_family, 2, "the family is not shrunk");
        assert_eq!(same.p_holm, Some(0.0));
        // Holm: the larger p is the second of two, so it is not multiplied.
        assert_eq!(varied.p_holm, varied.p);
    }
}
