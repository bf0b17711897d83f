//! Participants are pseudonymous: a code, a group, age and sex, free notes. There are
//! deliberately no fields for names or contact data.

use serde::{Deserialize, Serialize};

use super::{Invalid, optional_text};

#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Group {
    Child,
    Adult,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Sex {
    Female,
    Male,
    Other,
    Unknown,
}

/// `as_str`, `parse`, `ALL`, `TryFrom<String>` and `Display` for an enum stored and shown as
/// text (domain enums and the store's column types alike).
macro_rules! text_enum {
    ($ty:ty, $field:literal, $($variant:ident = $name:literal),+) => {
        impl $ty {
            pub fn as_str(self) -> &'static str {
                match self { $(Self::$variant => $name),+ }
            }
            pub fn parse(raw: &str) -> Result<Self, $crate::study::Invalid> {
                match raw.trim() {
                    $($name => Ok(Self::$variant),)+
                    _ => Err($crate::study::Invalid::new($field, concat!("must be one of: ", $($name, " "),+).trim_end())),
                }
            }
            pub const ALL: &'static [Self] = &[$(Self::$variant),+];
        }

        /// A stored column's text, for the store's row mapping.
        impl TryFrom<String> for $ty {
            type Error = $crate::study::Invalid;
            fn try_from(raw: String) -> Result<Self, $crate::study::Invalid> {
                Self::parse(&raw)
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}
pub(crate) use text_enum;

text_enum!(Group, "group", Child = "child", Adult = "adult");

impl Group {
    /// The word for several.
    pub fn plural(self) -> &'static str {
        match self {
            Group::Child => "children",
            Group::Adult => "adults",
        }
    }
}
text_enum!(
    Sex,
    "sex",
    Female = "female",
    Male = "male",
    Other = "other",
    Unknown = "unknown"
);

/// A participant as entered; [`ParticipantDraft::validate`] trims and checks it.
#[derive(Debug, Clone, Deserialize, utoipa::ToSchema)]
pub struct ParticipantDraft {
    /// Pseudonymous code, unique within the study (for example `C07`).
    pub code: String,
    pub group: Group,
    pub age_years: Option<i64>,
    #[serde(default = "unknown_sex")]
    pub sex: Sex,
    #[serde(default)]
    pub notes: String,
}

fn unknown_sex() -> Sex {
    Sex::Unknown
}

impl ParticipantDraft {
    pub fn validate(self) -> Result<ParticipantDraft, Invalid> {
        let code = self.code.trim();
        if code.is_empty() {
            return Err(Invalid::new("code", "is required"));
        }
        if code.len() > 32
            || !code
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        {
            return Err(Invalid::new(
                "code",
                "must be 1–32 letters, digits, '-', '_' or '.' (a pseudonym, not a name)",
            ));
        }
        if let Some(age) = self.age_years
            && !(0..=120).contains(&age)
        {
            return Err(Invalid::new("age_years", "must be between 0 and 120"));
        }
        Ok(ParticipantDraft {
            code: code.to_owned(),
            notes: optional_text("notes", &self.notes, 2_000)?,
            ..self
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draft(code: &str, age: Option<i64>) -> ParticipantDraft {
        ParticipantDraft {
            code: code.into(),
            group: Group::Child,
            age_years: age,
            sex: Sex::Female,
            notes: String::new(),
        }
    }

    #[test]
    fn codes_are_pseudonyms() {
        assert_eq!(draft(" C07 ", Some(9)).validate().unwrap().code, "C07");
        assert_eq!(draft("", None).validate().unwrap_err().field, "code");
        assert_eq!(
            draft("Anna Schmidt", None).validate().unwrap_err().field,
            "code"
        );
    }

    #[test]
    fn ages_are_plausible() {
        assert_eq!(
            draft("A1", Some(121)).validate().unwrap_err().field,
            "age_years"
        );
        assert_eq!(
            draft("A1", Some(-1)).validate().unwrap_err().field,
            "age_years"
        );
        assert!(draft("A1", None).validate().is_ok());
    }

    #[test]
    fn enums_parse_their_names_and_explain_the_choice() {
        assert_eq!(Group::parse("adult").unwrap(), Group::Adult);
        assert_eq!(
            Group::parse("teen").unwrap_err().message,
            "must be one of: child adult"
        );
        assert_eq!(Sex::parse("other").unwrap(), Sex::Other);
    }
}
