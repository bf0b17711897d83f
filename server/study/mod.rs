//! Studies and what they contain: the checks a study, participant or video must pass before
//! it is stored. Pure: plain values in, plain values or an [`Invalid`] out.

mod assignment;
mod participant;
mod video;

pub use assignment::{AssignmentState, MAX_NOTE, tally};
pub(crate) use participant::text_enum;
pub use participant::{Group, ParticipantDraft, Sex};
pub use video::{VideoDraft, VideoKind};

use serde::Deserialize;

/// A value a user typed that cannot be accepted, naming the field so a form can show the
/// message beside it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{} {message}", field.replace('_', " "))]
pub struct Invalid {
    pub field: &'static str,
    pub message: String,
}

impl Invalid {
    pub fn new(field: &'static str, message: impl Into<String>) -> Self {
        Invalid {
            field,
            message: message.into(),
        }
    }
}

/// Trimmed text that must not be empty and must fit in `max` characters.
pub(crate) fn required_text(field: &'static str, raw: &str, max: usize) -> Result<String, Invalid> {
    let text = raw.trim();
    if text.is_empty() {
        return Err(Invalid::new(field, "is required"));
    }
    optional_text(field, text, max)
}

pub(crate) fn optional_text(field: &'static str, raw: &str, max: usize) -> Result<String, Invalid> {
    let text = raw.trim();
    if text.chars().count() > max {
        return Err(Invalid::new(
            field,
            format!("must be at most {max} characters"),
        ));
    }
    Ok(text.to_owned())
}

/// A study's editable fields, as a form or JSON body sends them.
#[derive(Debug, Clone, Default, Deserialize, utoipa::ToSchema)]
pub struct StudyDraft {
    pub name: String,
    #[serde(default)]
    pub description: String,
}

impl StudyDraft {
    pub fn validate(self) -> Result<StudyDraft, Invalid> {
        Ok(StudyDraft {
            name: required_text("name", &self.name, 200)?,
            description: optional_text("description", &self.description, 10_000)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_study_needs_a_name() {
        let err = StudyDraft {
            name: "  ".into(),
            description: String::new(),
        }
        .validate()
        .unwrap_err();
        assert_eq!(err.field, "name");
        let ok = StudyDraft {
            name: " Social gaze ".into(),
            description: "x".into(),
        }
        .validate()
        .unwrap();
        assert_eq!(ok.name, "Social gaze");
    }

    #[test]
    fn overlong_text_is_refused_with_its_limit() {
        let err = optional_text("notes", &"a".repeat(11), 10).unwrap_err();
        assert_eq!(err.to_string(), "notes must be at most 10 characters");
    }
}
