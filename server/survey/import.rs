//! Responses collected elsewhere (on paper, in another tool), in the long format of our own
//! export: one row per answer. Checked row by row; any problem refuses the whole file.

use std::collections::BTreeMap;

/// One imported complete response.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportedResponse {
    pub respondent: String,
    /// Condition indices in watching order.
    pub order: Vec<usize>,
    /// Per condition, the statement indices in the order shown.
    pub statement_orders: Vec<Vec<usize>>,
    /// `values[c][s]`.
    pub values: Vec<Vec<u8>>,
    pub age: Option<i64>,
    pub gender: Option<String>,
}

impl ImportedResponse {
    /// What makes a response the same one again, whatever its respondent's label: the
    /// video order, the order each video's statements were shown in, every answer, age and
    /// gender. An export imported back into its own questionnaire matches every response.
    pub fn content_key(&self) -> String {
        format!(
            "{:?}|{:?}|{:?}|{:?}|{:?}",
            self.order, self.statement_orders, self.values, self.age, self.gender
        )
    }
}

/// One checked row of the file.
struct Row {
    row: usize,
    condition: usize,
    statement: usize,
    position: usize,
    answer: u8,
    order: String,
    age: Option<i64>,
    gender: Option<String>,
}

const REQUIRED: [&str; 6] = [
    "respondent",
    "order",
    "condition_label",
    "statement",
    "position_shown",
    "answer",
];

/// Reads the long CSV against the questionnaire's condition labels ("Video A", …) and its
/// number of statements. `Err` lists the problems, each naming its row (the header is row 1).
pub fn parse_import(
    input: impl std::io::Read,
    labels: &[String],
    statements: usize,
) -> Result<Vec<ImportedResponse>, Vec<String>> {
    let mut reader = csv::ReaderBuilder::new().flexible(false).from_reader(input);
    let header: Vec<String> = match reader.headers() {
        Ok(h) => h.iter().map(|s| s.trim().to_lowercase()).collect(),
        Err(e) => return Err(vec![format!("row 1: {e}")]),
    };
    let col = |name: &str| header.iter().position(|h| h == name);
    let missing: Vec<&str> = REQUIRED
        .iter()
        .copied()
        .filter(|c| col(c).is_none())
        .collect();
    if !missing.is_empty() {
        return Err(vec![format!(
            "row 1: missing column(s) {}",
            missing.join(", ")
        )]);
    }
    let idx = |name: &str| col(name).expect("checked above");
    let letter = |label: &str| label.trim_start_matches("Video ").to_owned();
    let mut problems = Vec::new();
    let mut by_respondent: BTreeMap<String, Vec<Row>> = BTreeMap::new();
    for (i, record) in reader.records().enumerate() {
        let row = i + 2;
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                problems.push(format!("row {row}: {e}"));
                continue;
            }
        };
        let get = |name: &str| record.get(idx(name)).unwrap_or("").trim().to_owned();
        let Some(c) = labels.iter().position(|l| *l == get("condition_label")) else {
            problems.push(format!(
                "row {row}: unknown condition '{}' (expected {})",
                get("condition_label"),
                labels.join(", ")
            ));
            continue;
        };
        let s = match get("statement").parse::<usize>() {
            Ok(s) if (1..=statements).contains(&s) => s - 1,
            _ => {
                problems.push(format!(
                    "row {row}: statement must be 1 to {statements}, not '{}'",
                    get("statement")
                ));
                continue;
            }
        };
        let position = match get("position_shown").parse::<usize>() {
            Ok(p) if (1..=statements).contains(&p) => p - 1,
            _ => {
                problems.push(format!(
                    "row {row}: position_shown must be 1 to {statements}"
                ));
                continue;
            }
        };
        let Some(answer) = super::likert(&get("answer")) else {
            problems.push(format!(
                "row {row}: answer must be 1 to 5, not '{}'",
                get("answer")
            ));
            continue;
        };
        let age = col("age")
            .and_then(|i| record.get(i))
            .map(str::trim)
            .filter(|a| !a.is_empty());
        let age = match age.map(str::parse::<i64>) {
            None => None,
            Some(Ok(a)) if (0..=120).contains(&a) => Some(a),
            Some(_) => {
                problems.push(format!("row {row}: age must be a number of years"));
                continue;
            }
        };
        let gender = col("gender")
            .and_then(|i| record.get(i))
            .map(str::trim)
            .filter(|g| !g.is_empty())
            .map(str::to_owned);
        by_respondent
            .entry(get("respondent"))
            .or_default()
            .push(Row {
                row,
                condition: c,
                statement: s,
                position,
                answer,
                order: get("order"),
                age,
                gender,
            });
    }
    let conditions = labels.len();
    let mut out = Vec::new();
    for (respondent, rows) in by_respondent {
        let first_row = rows.iter().map(|r| r.row).min().unwrap_or(0);
        let order_text = &rows[0].order;
        let order: Option<Vec<usize>> = order_text
            .chars()
            .map(|ch| labels.iter().position(|l| letter(l) == ch.to_string()))
            .collect();
        let order = match order {
            Some(o)
                if o.len() == conditions && {
                    let mut x = o.clone();
                    x.sort();
                    x.dedup();
                    x.len() == conditions
                } =>
            {
                o
            }
            _ => {
                problems.push(format!("row {first_row}: respondent {respondent} has order '{order_text}', not one letter per condition"));
                continue;
            }
        };
        if rows.iter().any(|r| &r.order != order_text) {
            problems.push(format!(
                "row {first_row}: respondent {respondent} has more than one order"
            ));
            continue;
        }
        let mut values = vec![vec![0u8; statements]; conditions];
        let mut shown = vec![vec![usize::MAX; statements]; conditions];
        let mut ok = true;
        for &Row {
            row,
            condition: c,
            statement: s,
            position,
            answer,
            ..
        } in &rows
        {
            if values[c][s] != 0 {
                problems.push(format!(
                    "row {row}: respondent {respondent} answers statement {} of {} twice",
                    s + 1,
                    labels[c]
                ));
                ok = false;
            }
            values[c][s] = answer;
            if shown[c][position] != usize::MAX {
                problems.push(format!(
                    "row {row}: respondent {respondent} shows two statements at position {} of {}",
                    position + 1,
                    labels[c]
                ));
                ok = false;
            }
            shown[c][position] = s;
        }
        if ok && values.iter().flatten().any(|v| *v == 0) {
            problems.push(format!("row {first_row}: respondent {respondent} does not answer every statement for every video"));
            ok = false;
        }
        if ok {
            let (age, gender) = (rows[0].age, rows[0].gender.clone());
            out.push(ImportedResponse {
                respondent,
                order,
                statement_orders: shown,
                values,
                age,
                gender,
            });
        }
        if problems.len() > 50 {
            break;
        }
    }
    if out.is_empty() && problems.is_empty() {
        problems.push("row 2: the file has no answers".into());
    }
    if problems.is_empty() {
        Ok(out)
    } else {
        Err(problems)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labels() -> Vec<String> {
        vec!["Video A".into(), "Video B".into()]
    }

    const GOOD: &str = "respondent,order,condition,condition_label,statement,statement_text,position_shown,answer,age,gender\n\
        7,BA,children,Video A,1,First,2,4,30,female\n\
        7,BA,children,Video A,2,Second,1,5,30,female\n\
        7,BA,adult,Video B,1,First,1,3,30,female\n\
        7,BA,adult,Video B,2,Second,2,2,30,female\n";

    #[test]
    fn our_own_export_format_reads_back() {
        let r = parse_import(GOOD.as_bytes(), &labels(), 2).unwrap();
        assert_eq!(r.len(), 1);
        assert_eq!(r[0].order, vec![1, 0]);
        assert_eq!(r[0].values, vec![vec![4, 5], vec![3, 2]]);
        assert_eq!(r[0].statement_orders, vec![vec![1, 0], vec![0, 1]]);
        assert_eq!(
            (r[0].age, r[0].gender.as_deref()),
            (Some(30), Some("female"))
        );
    }

    #[test]
    fn every_bad_row_is_named_and_nothing_is_accepted() {
        let bad = GOOD
            .replace("Video B,2,Second,2,2", "Video C,2,Second,2,2")
            .replace("Video A,2,Second,1,5", "Video A,2,Second,1,7");
        let problems = parse_import(bad.as_bytes(), &labels(), 2).unwrap_err();
        assert!(
            problems
                .iter()
                .any(|p| p.starts_with("row 3: answer must be 1 to 5, not '7'")),
            "{problems:?}"
        );
        assert!(
            problems
                .iter()
                .any(|p| p.starts_with("row 5: unknown condition 'Video C'")),
            "{problems:?}"
        );
        let incomplete: String = GOOD.lines().take(4).collect::<Vec<_>>().join("\n");
        let problems = parse_import(incomplete.as_bytes(), &labels(), 2).unwrap_err();
        assert!(
            problems[0].contains("does not answer every statement"),
            "{problems:?}"
        );
        assert_eq!(
            parse_import("a,b\n1,2\n".as_bytes(), &labels(), 2).unwrap_err()[0],
            "row 1: missing column(s) respondent, order, condition_label, statement, position_shown, answer"
        );
    }
}
