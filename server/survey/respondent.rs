//! What a respondent sends, checked: their age, gender and extra answers, and one video's
//! statements rated 1–5. Each refusal says, in the respondent's words, what to fix. Pure.

use super::{Ask, Question, likert};
use crate::ids::StatementId;
use crate::study::Invalid;

/// The gender options offered, in order, as stored (each language's words for them are in
/// the catalogue).
pub const GENDERS: [&str; 4] = ["female", "male", "diverse", "prefer not to say"];

/// Age, gender and the answers to the extra questions (question id, value).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Demographics {
    pub age: Option<i64>,
    pub gender: Option<String>,
    pub extra: Vec<(i64, String)>,
}

/// The value of a form field, empty when it is missing.
pub fn field<'a>(form: &'a [(String, String)], name: &str) -> &'a str {
    form.iter()
        .find(|(k, _)| k == name)
        .map_or("", |(_, v)| v.as_str())
}

/// The demographics page's answers (`age`, `gender`, `question_<id>`), or what to ask again.
pub fn demographics(
    form: &[(String, String)],
    questions: &[Question],
) -> Result<Demographics, Ask> {
    let age = field(form, "age")
        .trim()
        .parse::<i64>()
        .ok()
        .filter(|a| (10..=120).contains(a))
        .ok_or(Ask::Age)?;
    let gender = GENDERS
        .iter()
        .find(|g| **g == field(form, "gender").trim())
        .ok_or(Ask::Gender)?;
    let mut extra = Vec::with_capacity(questions.len());
    for question in questions {
        extra.push((
            question.id,
            question.check(field(form, &format!("question_{}", question.id)))?,
        ));
    }
    Ok(Demographics {
        age: Some(age),
        gender: Some((*gender).to_owned()),
        extra,
    })
}

/// Why a video's statements cannot be stored.
#[derive(Debug, PartialEq)]
pub enum AnswerError {
    /// A statement this respondent was not shown.
    Unknown,
    /// An answer that is not 1–5, or a statement answered twice.
    Invalid(Invalid),
    /// Something left unanswered: ask again.
    Incomplete,
}

/// One rated statement: which, where it was shown (0-based), the rating.
pub type Rating = (StatementId, i64, u8);

/// The ratings of a video's statements (`s<statement id>` fields), `shown` the statement
/// ids in the order shown; with an attention item (`attention` field) when `attention` is
/// the instructed answer, whether it was given.
pub fn ratings(
    form: &[(String, String)],
    shown: &[StatementId],
    attention: Option<i64>,
) -> Result<(Vec<Rating>, Option<bool>), AnswerError> {
    let mut chosen: Vec<Rating> = Vec::with_capacity(shown.len());
    for (key, value) in form {
        let Some(id) = key.strip_prefix('s').and_then(|id| id.parse::<i64>().ok()) else {
            continue;
        };
        let Some(position) = shown.iter().position(|s| s.0 == id) else {
            return Err(AnswerError::Unknown);
        };
        let value = likert(value).ok_or_else(|| {
            AnswerError::Invalid(Invalid::new(
                "answer",
                format!("answers are 1 to 5, not '{value}'"),
            ))
        })?;
        if chosen.iter().any(|(s, _, _)| s.0 == id) {
            return Err(AnswerError::Invalid(Invalid::new(
                "statement",
                format!("{key} is answered twice"),
            )));
        }
        chosen.push((StatementId(id), position as i64, value));
    }
    if chosen.len() < shown.len() {
        return Err(AnswerError::Incomplete);
    }
    let attention_ok = match attention {
        Some(expected) => {
            let given = likert(field(form, "attention")).ok_or(AnswerError::Incomplete)?;
            Some(i64::from(given) == expected)
        }
        None => None,
    };
    Ok((chosen, attention_ok))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn form(fields: &[(&str, &str)]) -> Vec<(String, String)> {
        fields
            .iter()
            .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
            .collect()
    }

    #[test]
    fn demographics_need_an_age_a_gender_and_every_extra_answer() {
        let hand = Question {
            id: 3,
            kind: crate::survey::QuestionKind::Choice,
            label: "Hand".into(),
            options: "left\nright".into(),
        };
        let ok = demographics(
            &form(&[
                ("age", " 34 "),
                ("gender", "diverse"),
                ("question_3", "left"),
            ]),
            std::slice::from_ref(&hand),
        );
        assert_eq!(
            ok,
            Ok(Demographics {
                age: Some(34),
                gender: Some("diverse".into()),
                extra: vec![(3, "left".into())],
            })
        );
        let asks = |fields: &[(&str, &str)]| {
            demographics(&form(fields), std::slice::from_ref(&hand)).unwrap_err()
        };
        assert_eq!(asks(&[("age", "9"), ("gender", "male")]), Ask::Age);
        assert_eq!(asks(&[("age", "30"), ("gender", "robot")]), Ask::Gender);
        assert_eq!(
            asks(&[("age", "30"), ("gender", "male"), ("question_3", "both")]),
            Ask::Option("Hand".into())
        );
    }

    #[test]
    fn ratings_are_every_shown_statement_once_from_1_to_5() {
        let shown = [StatementId(7), StatementId(5)];
        let (r, attention) = ratings(
            &form(&[("s5", "2"), ("s7", "4"), ("attention", "2")]),
            &shown,
            Some(2),
        )
        .unwrap();
        assert_eq!(r, vec![(StatementId(5), 1, 2), (StatementId(7), 0, 4)]);
        assert_eq!(attention, Some(true));
        let refused = |fields: &[(&str, &str)]| ratings(&form(fields), &shown, None).unwrap_err();
        assert_eq!(refused(&[("s9", "3")]), AnswerError::Unknown);
        assert!(matches!(refused(&[("s5", "6")]), AnswerError::Invalid(_)));
        assert!(matches!(
            refused(&[("s5", "1"), ("s5", "2")]),
            AnswerError::Invalid(_)
        ));
        assert_eq!(refused(&[("s5", "1")]), AnswerError::Incomplete);
        assert_eq!(
            ratings(&form(&[("s5", "2"), ("s7", "4")]), &shown, Some(1)),
            Err(AnswerError::Incomplete)
        );
    }
}
