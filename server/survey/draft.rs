//! A questionnaire as the builder form or the API sends it, and the rules a draft must
//! keep before it is saved: a title, two or more distinct videos of the study with distinct
//! neutral names, statements (the paper's ten when none are given), well-formed extra
//! questions. Pure: the study's videos are passed in.

use serde::{Deserialize, Serialize};

use super::{Ask, Language, MAX_CONDITIONS, PAPER_STATEMENTS};
use crate::ids::VideoId;
use crate::study::{Invalid, optional_text, required_text};

/// What an extra question asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum QuestionKind {
    /// One of the question's options.
    Choice,
    Number,
    /// Free text, up to 500 characters.
    Text,
}

crate::study::text_enum!(
    QuestionKind,
    "questions",
    Choice = "choice",
    Number = "number",
    Text = "text"
);

impl QuestionKind {
    pub fn is_choice(self) -> bool {
        self == QuestionKind::Choice
    }

    pub fn is_number(self) -> bool {
        self == QuestionKind::Number
    }
}

/// An extra demographic question.
#[derive(Debug, Clone, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Question {
    #[serde(default)]
    pub id: i64,
    pub kind: QuestionKind,
    pub label: String,
    /// A choice's options, one per line.
    #[serde(default)]
    pub options: String,
}

impl Question {
    pub fn choices(&self) -> Vec<&str> {
        self.options
            .lines()
            .map(str::trim)
            .filter(|o| !o.is_empty())
            .collect()
    }

    /// The answer as stored, or why it is not acceptable.
    pub fn check(&self, raw: &str) -> Result<String, Ask> {
        let v = raw.trim();
        let label = || self.label.clone();
        if v.is_empty() {
            return Err(Ask::Answer(label()));
        }
        match self.kind {
            QuestionKind::Number => v
                .parse::<f64>()
                .map(|_| v.to_owned())
                .map_err(|_| Ask::Number(label())),
            QuestionKind::Choice if !self.choices().contains(&v) => Err(Ask::Option(label())),
            _ if v.chars().count() > 500 => Err(Ask::TooLong(label())),
            _ => Ok(v.to_owned()),
        }
    }
}

/// A questionnaire as the builder form or the API sends it.
#[derive(Debug, Clone, Default, Deserialize, utoipa::ToSchema)]
pub struct QuestionnaireDraft {
    pub title: String,
    #[serde(default)]
    pub introduction: String,
    #[serde(default)]
    pub consent: String,
    /// (name, neutral label, video) per condition, in order.
    pub conditions: Vec<ConditionDraft>,
    pub statements: Vec<String>,
    /// Unix time after which no new respondent may start.
    pub closes_at: Option<i64>,
    pub max_responses: Option<i64>,
    /// A started response inactive this long no longer counts for balancing (default 60).
    pub inactive_minutes: Option<i64>,
    /// An attention-check item ("Please choose 'Disagree' here.") and its instructed answer.
    pub attention: Option<(String, u8)>,
    /// Extra demographic questions.
    #[serde(default)]
    pub questions: Vec<Question>,
    /// Who respondents may write to (shown with the consent).
    #[serde(default)]
    pub contact: String,
    /// The ethics committee's approval (shown with the consent).
    #[serde(default)]
    pub ethics_reference: String,
    /// A code shown at the end, for a recruitment panel's records (Prolific's completion
    /// code, say).
    #[serde(default)]
    pub completion_code: Option<String>,
    /// Where the end sends respondents back to; `{panel_id}` stands for the id the panel
    /// passed in the public link.
    #[serde(default)]
    pub completion_url: Option<String>,
    /// The language of the respondent's pages (default English).
    #[serde(default)]
    pub language: Language,
    /// The questionnaire's own answer labels, 1 … 5; none for the language's standard ones.
    #[serde(default)]
    #[schema(value_type = Option<Vec<String>>, min_items = 5, max_items = 5)]
    pub anchors: Option<Anchors>,
}

/// A questionnaire's own labels for the answers 1 … 5.
pub type Anchors = [String; 5];

/// The query parameters a recruitment panel puts its respondent's id in, tried in order:
/// Prolific's, MTurk's, and a plain one for any other.
pub const PANEL_ID_PARAMETERS: [&str; 3] = ["PROLIFIC_PID", "workerId", "panel_id"];

/// A panel's respondent id as kept: letters, digits, `-` and `_`, at most 100; anything
/// else is not an id and is not kept.
pub fn panel_id(raw: &str) -> Option<String> {
    let id = raw.trim();
    (!id.is_empty()
        && id.len() <= 100
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_'))
    .then(|| id.to_owned())
}

/// The link the end of the questionnaire sends a respondent to, `{panel_id}` filled in.
pub fn completion_link(url: &str, panel_id: Option<&str>) -> String {
    let id: String =
        form_urlencoded::byte_serialize(panel_id.unwrap_or_default().as_bytes()).collect();
    url.replace("{panel_id}", &id)
}

#[derive(Debug, Clone, Deserialize, utoipa::ToSchema)]
pub struct ConditionDraft {
    pub name: String,
    pub label: String,
    pub video_id: VideoId,
}

/// Why a draft cannot be saved.
#[derive(Debug)]
pub enum DraftError {
    Invalid(Invalid),
    /// A condition names a video that is not the study's.
    UnknownVideo(VideoId),
}

impl From<Invalid> for DraftError {
    fn from(e: Invalid) -> DraftError {
        DraftError::Invalid(e)
    }
}

impl QuestionnaireDraft {
    /// The draft trimmed, defaults filled in (the paper's statements, "Video A" …, the
    /// video's title as the condition's name), or the first rule it breaks. `title_of`
    /// gives the title of one of the study's videos, none for any other id.
    pub fn validate(
        mut self,
        title_of: impl Fn(VideoId) -> Option<String>,
    ) -> Result<QuestionnaireDraft, DraftError> {
        let d = &mut self;
        d.title = required_text("title", &d.title, 200)?;
        if d.statements.iter().all(|s| s.trim().is_empty()) {
            d.statements = PAPER_STATEMENTS.iter().map(|s| (*s).to_owned()).collect();
        }
        d.statements = d
            .statements
            .iter()
            .map(|s| s.trim().to_owned())
            .filter(|s| !s.is_empty())
            .collect();
        if d.statements.iter().any(|s| s.chars().count() > 500) {
            return Err(Invalid::new("statements", "must each be at most 500 characters").into());
        }
        if d.conditions.len() < 2 {
            return Err(Invalid::new("conditions", "need at least two videos to compare").into());
        }
        if d.conditions.len() > MAX_CONDITIONS {
            return Err(Invalid::new(
                "conditions",
                format!(
                    "can be at most {MAX_CONDITIONS} videos: every respondent watches each of them"
                ),
            )
            .into());
        }
        for (i, c) in d.conditions.iter_mut().enumerate() {
            // Another study's video is, for this study, no video at all.
            let title = title_of(c.video_id).ok_or(DraftError::UnknownVideo(c.video_id))?;
            c.label = if c.label.trim().is_empty() {
                format!("Video {}", (b'A' + i as u8) as char)
            } else {
                c.label.trim().to_owned()
            };
            c.name = if c.name.trim().is_empty() {
                title
            } else {
                c.name.trim().to_owned()
            };
        }
        let mut labels: Vec<&str> = d.conditions.iter().map(|c| c.label.as_str()).collect();
        labels.sort();
        labels.dedup();
        if labels.len() != d.conditions.len() {
            return Err(Invalid::new(
                "conditions",
                "need distinct neutral names (Video A, Video B)",
            )
            .into());
        }
        for question in &mut d.questions {
            question.label = required_text("questions", &question.label, 300)?;
            if question.kind.is_choice() && question.choices().len() < 2 {
                return Err(Invalid::new(
                    "questions",
                    format!("“{}” needs at least two options", question.label),
                )
                .into());
            }
        }
        if d.max_responses.is_some_and(|m| m < 1) {
            return Err(Invalid::new("max_responses", "must be at least 1").into());
        }
        d.contact = optional_text("contact", &d.contact, 500)?;
        d.ethics_reference = optional_text("ethics_reference", &d.ethics_reference, 300)?;
        d.completion_code = match d.completion_code.as_deref().map(str::trim) {
            None | Some("") => None,
            Some(code) => Some(required_text("completion_code", code, 100)?),
        };
        d.completion_url = match d.completion_url.as_deref().map(str::trim) {
            None | Some("") => None,
            Some(url) if !(url.starts_with("https://") || url.starts_with("http://")) => {
                return Err(Invalid::new(
                    "completion_url",
                    "must be a web address starting with https://",
                )
                .into());
            }
            Some(url) => Some(required_text("completion_url", url, 500)?),
        };
        d.anchors = match d.anchors.take() {
            Some(mut given) if given.iter().any(|a| !a.trim().is_empty()) => {
                for a in given.iter_mut() {
                    *a = required_text("anchors", a, 60)?;
                }
                Some(given)
            }
            _ => None,
        };
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draft(videos: &[i64]) -> QuestionnaireDraft {
        QuestionnaireDraft {
            title: " Robots ".into(),
            conditions: videos
                .iter()
                .map(|v| ConditionDraft {
                    name: String::new(),
                    label: String::new(),
                    video_id: VideoId(*v),
                })
                .collect(),
            ..QuestionnaireDraft::default()
        }
    }

    fn studys(v: VideoId) -> Option<String> {
        (v.0 < 10).then(|| format!("clip {}", v.0))
    }

    #[test]
    fn a_draft_gets_the_papers_statements_neutral_names_and_video_titles() {
        let d = draft(&[1, 2]).validate(studys).unwrap();
        assert_eq!(d.title, "Robots");
        assert_eq!(d.statements.len(), 10);
        assert_eq!(d.statements[0], PAPER_STATEMENTS[0]);
        let named: Vec<(&str, &str)> = d
            .conditions
            .iter()
            .map(|c| (c.name.as_str(), c.label.as_str()))
            .collect();
        assert_eq!(named, [("clip 1", "Video A"), ("clip 2", "Video B")]);
    }

    #[test]
    fn a_panel_id_is_kept_only_when_it_is_one_and_fills_the_return_link() {
        assert_eq!(panel_id(" 5f1e9a0b2c "), Some("5f1e9a0b2c".into()));
        assert_eq!(panel_id("<script>"), None);
        assert_eq!(panel_id(""), None);
        assert_eq!(panel_id(&"x".repeat(101)), None);
        assert_eq!(
            completion_link(
                "https://app.prolific.com/submissions/complete?cc=C1&pid={panel_id}",
                Some("ab_1")
            ),
            "https://app.prolific.com/submissions/complete?cc=C1&pid=ab_1"
        );
        let mut d = draft(&[1, 2]);
        d.completion_url = Some("javascript:alert(1)".into());
        assert!(
            matches!(d.validate(studys), Err(DraftError::Invalid(e)) if e.field == "completion_url")
        );
    }

    #[test]
    fn a_draft_breaking_a_rule_is_refused_naming_it() {
        let field = |d: QuestionnaireDraft| match d.validate(studys) {
            Err(DraftError::Invalid(e)) => e.field,
            other => panic!("{other:?}"),
        };
        assert_eq!(field(draft(&[1])), "conditions");
        assert_eq!(field(draft(&[1; 9])), "conditions");
        let mut same = draft(&[1, 2]);
        same.conditions[1].label = "Video A".into();
        assert_eq!(field(same), "conditions");
        let mut bad = draft(&[1, 2]);
        bad.questions.push(Question {
            id: 0,
            kind: QuestionKind::Choice,
            label: "Hand".into(),
            options: "left".into(),
        });
        assert_eq!(field(bad), "questions");
        let mut half = draft(&[1, 2]);
        half.anchors = Some([
            "Never".into(),
            String::new(),
            "".into(),
            "".into(),
            "".into(),
        ]);
        assert_eq!(field(half), "anchors", "all five labels or none");
        assert!(matches!(
            draft(&[1, 42]).validate(studys),
            Err(DraftError::UnknownVideo(VideoId(42)))
        ));
    }
}
