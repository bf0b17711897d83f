-- The language a questionnaire speaks to its respondents in (every text of the respondent's
-- pages comes from that language's catalogue), and its own five answer labels, as a JSON
-- array; none means the language's standard Likert wording.
ALTER TABLE questionnaires ADD COLUMN language TEXT NOT NULL DEFAULT 'en';
ALTER TABLE questionnaires ADD COLUMN anchors TEXT;
