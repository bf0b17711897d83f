//! Every text a respondent reads, per language: the questionnaire's own content (title,
//! statements, consent) is the researcher's; the pages' words around it come from here, so a
//! German questionnaire never shows an English button. Pure.

use std::fmt::Display;

use serde::{Deserialize, Serialize};

/// The language of a questionnaire's respondent pages.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub enum Language {
    #[default]
    #[serde(rename = "en")]
    English,
    #[serde(rename = "de")]
    German,
}

crate::study::text_enum!(Language, "language", English = "en", German = "de");

impl Language {
    /// The language's own name, for the builder's choice.
    pub fn name(self) -> &'static str {
        match self {
            Language::English => "English",
            Language::German => "Deutsch",
        }
    }

    pub fn texts(self) -> &'static Texts {
        match self {
            Language::English => &ENGLISH,
            Language::German => &GERMAN,
        }
    }
}

/// Why a respondent is asked again, for the catalogue to put in words.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ask {
    Age,
    Gender,
    /// An extra question (its label) left empty.
    Answer(String),
    /// An extra number question given something else.
    Number(String),
    /// An extra choice question given something not among its options.
    Option(String),
    /// An extra text answer over 500 characters.
    TooLong(String),
    EveryStatement,
    WholeVideo,
    InvitationCode,
    /// The respondent's panel id has already completed the questionnaire.
    PanelDone,
    /// The same client sent too much; try again after this many seconds.
    Wait(u64),
    /// A step sent twice or out of order.
    OutOfTurn,
}

/// One language's words. Texts with `{…}` take a value through the methods below.
pub struct Texts {
    /// The `lang` attribute of the pages.
    pub code: &'static str,
    pub consent: &'static str,
    takes_about: &'static str,
    pub contact: &'static str,
    pub ethics: &'static str,
    pub invitation_code: &'static str,
    pub agree: &'static str,
    pub decline: &'static str,
    pub declined: &'static str,
    pub closed: &'static str,
    pub closed_on_date: &'static str,
    pub closed_full: &'static str,
    step_of: &'static str,
    pub about_you: &'static str,
    pub age: &'static str,
    pub gender: &'static str,
    /// The labels of [`super::respondent::GENDERS`], in their order.
    pub genders: [&'static str; 4],
    pub next: &'static str,
    pub back: &'static str,
    pub submit: &'static str,
    watch: &'static str,
    pub to_statements: &'static str,
    how_much: &'static str,
    pub thanks: &'static str,
    pub saved: &'static str,
    pub close_page: &'static str,
    pub completion_code: &'static str,
    pub back_to_panel: &'static str,
    /// The five Likert anchors, 1 … 5.
    pub likert: [&'static str; 5],
    age_range: &'static str,
    choose_gender: &'static str,
    answer: &'static str,
    number: &'static str,
    option: &'static str,
    too_long: &'static str,
    every_statement: &'static str,
    whole_video: &'static str,
    invitation_invalid: &'static str,
    panel_done: &'static str,
    wait: &'static str,
    /// No respondent cookie: the pages need one.
    pub cookies: &'static str,
    out_of_turn: &'static str,
}

impl Texts {
    // The values are anything printable, so templates can pass their fields as they hold them.
    pub fn takes_about(&self, minutes: impl Display, videos: impl Display) -> String {
        self.takes_about
            .replace("{minutes}", &minutes.to_string())
            .replace("{videos}", &videos.to_string())
    }

    pub fn step_of(&self, done: impl Display, total: impl Display) -> String {
        self.step_of
            .replace("{done}", &done.to_string())
            .replace("{total}", &total.to_string())
    }

    pub fn watch(&self, seconds: impl Display) -> String {
        self.watch.replace("{seconds}", &seconds.to_string())
    }

    pub fn how_much(&self, video: &str) -> String {
        self.how_much.replace("{video}", video)
    }

    /// What to fix, in the respondent's language.
    pub fn ask(&self, ask: &Ask) -> String {
        let label = |pattern: &str, label: &str| pattern.replace("{label}", label);
        match ask {
            Ask::Age => self.age_range.to_owned(),
            Ask::Gender => self.choose_gender.to_owned(),
            Ask::Answer(l) => label(self.answer, l),
            Ask::Number(l) => label(self.number, l),
            Ask::Option(l) => label(self.option, l),
            Ask::TooLong(l) => label(self.too_long, l),
            Ask::EveryStatement => self.every_statement.to_owned(),
            Ask::WholeVideo => self.whole_video.to_owned(),
            Ask::InvitationCode => self.invitation_invalid.to_owned(),
            Ask::PanelDone => self.panel_done.to_owned(),
            Ask::Wait(s) => self.wait.replace("{seconds}", &s.to_string()),
            Ask::OutOfTurn => self.out_of_turn.to_owned(),
        }
    }
}

static ENGLISH: Texts = Texts {
    code: "en",
    consent: "Consent",
    takes_about: "Your answers are anonymous: no name, address or device details are stored. It takes about {minutes} minutes, with {videos} short videos.",
    contact: "Questions about the study:",
    ethics: "Ethics approval:",
    invitation_code: "Invitation code",
    agree: "I agree, start",
    decline: "I do not agree",
    declined: "You chose not to take part, and nothing was stored. Thank you for your time; you can close this page.",
    closed: "This questionnaire is closed. Thank you for your interest.",
    closed_on_date: "This questionnaire closed on its end date. Thank you for your interest.",
    closed_full: "This questionnaire has all the responses it needs. Thank you for your interest.",
    step_of: "Step {done} of {total}",
    about_you: "About you",
    age: "Age in years",
    gender: "Gender",
    genders: ["female", "male", "diverse", "prefer not to say"],
    next: "Continue",
    back: "Back",
    submit: "Submit",
    watch: "Watch the whole video (about {seconds} seconds). The statements follow once it has played to the end. You can watch it again, but not skip ahead.",
    to_statements: "Continue to the statements",
    how_much: "{video}: how much do you agree?",
    thanks: "Thank you!",
    saved: "Your answers have been saved.",
    close_page: "You can close this page.",
    completion_code: "Your completion code:",
    back_to_panel: "Back to the study's panel",
    // The standard English wording of a Likert item (the paper's translation says "totally"
    // for "strongly").
    likert: [
        "Strongly disagree",
        "Disagree",
        "Neither agree nor disagree",
        "Agree",
        "Strongly agree",
    ],
    age_range: "Please give your age in years (10–120).",
    choose_gender: "Please choose one of the gender options.",
    answer: "Please answer “{label}”.",
    number: "“{label}” needs a number.",
    option: "Please choose one of the options for “{label}”.",
    too_long: "The answer to “{label}” is too long.",
    every_statement: "Please answer every statement.",
    whole_video: "Please watch the whole video first.",
    invitation_invalid: "This invitation code is not valid or has already been used.",
    panel_done: "You have already completed this questionnaire; it can be taken once. Thank you for taking part.",
    wait: "Too many submissions from your network. Please wait {seconds} seconds and try again.",
    cookies: "Please start the questionnaire from its link (the pages need cookies).",
    out_of_turn: "This step was already submitted or is not the current one; reload the page to continue.",
};

static GERMAN: Texts = Texts {
    code: "de",
    consent: "Einwilligung",
    takes_about: "Ihre Antworten sind anonym: Es werden weder Name noch Adresse oder Angaben zu Ihrem Gerät gespeichert. Die Teilnahme dauert etwa {minutes} Minuten, mit {videos} kurzen Videos.",
    contact: "Fragen zur Studie:",
    ethics: "Ethikvotum:",
    invitation_code: "Einladungscode",
    agree: "Ich stimme zu, los geht’s",
    decline: "Ich stimme nicht zu",
    declined: "Sie haben sich gegen die Teilnahme entschieden; es wurde nichts gespeichert. Vielen Dank für Ihre Zeit. Sie können diese Seite schließen.",
    closed: "Dieser Fragebogen ist geschlossen. Vielen Dank für Ihr Interesse.",
    closed_on_date: "Dieser Fragebogen ist seit seinem Enddatum geschlossen. Vielen Dank für Ihr Interesse.",
    closed_full: "Dieser Fragebogen hat alle Antworten, die er braucht. Vielen Dank für Ihr Interesse.",
    step_of: "Schritt {done} von {total}",
    about_you: "Über Sie",
    age: "Alter in Jahren",
    gender: "Geschlecht",
    genders: ["weiblich", "männlich", "divers", "keine Angabe"],
    next: "Weiter",
    back: "Zurück",
    submit: "Absenden",
    watch: "Sehen Sie sich das ganze Video an (etwa {seconds} Sekunden). Die Aussagen folgen, sobald es bis zum Ende gelaufen ist. Sie können es erneut ansehen, aber nicht vorspulen.",
    to_statements: "Weiter zu den Aussagen",
    how_much: "{video}: Wie sehr stimmen Sie zu?",
    thanks: "Vielen Dank!",
    saved: "Ihre Antworten wurden gespeichert.",
    close_page: "Sie können diese Seite schließen.",
    completion_code: "Ihr Abschlusscode:",
    back_to_panel: "Zurück zum Panel der Studie",
    likert: [
        "Stimme überhaupt nicht zu",
        "Stimme eher nicht zu",
        "Weder noch",
        "Stimme eher zu",
        "Stimme voll und ganz zu",
    ],
    age_range: "Bitte geben Sie Ihr Alter in Jahren an (10–120).",
    choose_gender: "Bitte wählen Sie eine der Angaben zum Geschlecht.",
    answer: "Bitte beantworten Sie „{label}“.",
    number: "Für „{label}“ wird eine Zahl benötigt.",
    option: "Bitte wählen Sie eine der Optionen für „{label}“.",
    too_long: "Die Antwort auf „{label}“ ist zu lang.",
    every_statement: "Bitte beantworten Sie jede Aussage.",
    whole_video: "Bitte sehen Sie sich zuerst das ganze Video an.",
    invitation_invalid: "Dieser Einladungscode ist ungültig oder wurde bereits verwendet.",
    panel_done: "Sie haben diesen Fragebogen bereits ausgefüllt; er kann nur einmal ausgefüllt werden. Vielen Dank für Ihre Teilnahme.",
    wait: "Zu viele Eingaben aus Ihrem Netzwerk. Bitte warten Sie {seconds} Sekunden und versuchen Sie es erneut.",
    cookies: "Bitte beginnen Sie den Fragebogen über seinen Link (die Seiten benötigen Cookies).",
    out_of_turn: "Dieser Schritt wurde bereits abgeschickt oder ist nicht der aktuelle; laden Sie die Seite neu, um fortzufahren.",
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_language_fills_its_values_and_leaves_no_placeholder() {
        for language in Language::ALL {
            let t = language.texts();
            let filled = [
                t.takes_about(7, 2),
                t.step_of(3, 6),
                t.watch(40),
                t.how_much("Video A"),
                t.ask(&Ask::Answer("Handedness".into())),
                t.ask(&Ask::Wait(12)),
            ];
            for text in &filled {
                assert!(!text.contains('{'), "{language}: {text}");
            }
            assert!(filled[0].contains('7') && filled[1].contains('6') && filled[5].contains("12"));
            assert!(filled[4].contains("Handedness"));
            assert_eq!(t.code, language.as_str());
        }
        assert_ne!(
            Language::German.texts().likert,
            Language::English.texts().likert
        );
        assert_eq!(Language::parse("de"), Ok(Language::German));
    }
}
