-- Online questionnaires: conditions (videos under neutral names), statements, responses
-- with their assigned order and statement permutations, and answers.

CREATE TABLE questionnaires (
    id               INTEGER PRIMARY KEY,
    study_id         INTEGER NOT NULL REFERENCES studies (id) ON DELETE CASCADE,
    slug             TEXT    NOT NULL,
    title            TEXT    NOT NULL,
    introduction     TEXT    NOT NULL DEFAULT '',
    consent          TEXT    NOT NULL DEFAULT '',
    status           TEXT    NOT NULL DEFAULT 'draft' CHECK (status IN ('draft', 'published', 'closed')),
    closes_at        INTEGER,
    max_responses    INTEGER CHECK (max_responses > 0),
    inactive_minutes INTEGER NOT NULL DEFAULT 60 CHECK (inactive_minutes > 0),
    -- Optional attention check: an item shown among the first video's statements whose
    -- instructed answer (1–5) a reading respondent gives.
    attention_text   TEXT,
    attention_answer INTEGER CHECK (attention_answer BETWEEN 1 AND 5),
    created_at       INTEGER NOT NULL,
    published_at     INTEGER,
    CONSTRAINT questionnaires_slug_unique UNIQUE (slug)
);
CREATE INDEX questionnaires_study ON questionnaires (study_id);

CREATE TABLE questionnaire_conditions (
    id               INTEGER PRIMARY KEY,
    questionnaire_id INTEGER NOT NULL REFERENCES questionnaires (id) ON DELETE CASCADE,
    position         INTEGER NOT NULL,
    -- What the condition is (for the experimenter), and the neutral name respondents see.
    name             TEXT    NOT NULL,
    label            TEXT    NOT NULL,
    -- No action on delete: a video in use cannot be deleted, but a whole study can.
    video_id         INTEGER NOT NULL REFERENCES videos (id),
    CONSTRAINT conditions_position_unique UNIQUE (questionnaire_id, position)
);

CREATE TABLE questionnaire_statements (
    id               INTEGER PRIMARY KEY,
    questionnaire_id INTEGER NOT NULL REFERENCES questionnaires (id) ON DELETE CASCADE,
    position         INTEGER NOT NULL,
    text             TEXT    NOT NULL,
    CONSTRAINT statements_position_unique UNIQUE (questionnaire_id, position)
);

-- Extra demographic questions beyond age and gender.
CREATE TABLE questionnaire_questions (
    id               INTEGER PRIMARY KEY,
    questionnaire_id INTEGER NOT NULL REFERENCES questionnaires (id) ON DELETE CASCADE,
    position         INTEGER NOT NULL,
    kind             TEXT    NOT NULL CHECK (kind IN ('choice', 'number', 'text')),
    label            TEXT    NOT NULL,
    -- For a choice: the options, one per line.
    options          TEXT    NOT NULL DEFAULT '',
    CONSTRAINT questions_position_unique UNIQUE (questionnaire_id, position)
);

-- The token lives in the respondent's cookie; only its hash is here. No IP address or user
-- agent is stored.
CREATE TABLE responses (
    id               INTEGER PRIMARY KEY,
    questionnaire_id INTEGER NOT NULL REFERENCES questionnaires (id) ON DELETE CASCADE,
    token_hash       TEXT    NOT NULL,
    order_row        INTEGER NOT NULL,
    -- Condition positions in watching order, and per condition the statement positions in
    -- the order shown, as JSON arrays.
    video_order      TEXT    NOT NULL,
    statement_orders TEXT    NOT NULL,
    stage            TEXT    NOT NULL,
    -- When the current step was shown, in milliseconds: the watched-to-the-end check
    -- compares it with the video's length.
    stage_since_ms   INTEGER NOT NULL,
    age              INTEGER CHECK (age BETWEEN 0 AND 120),
    gender           TEXT,
    started_at       INTEGER NOT NULL,
    last_active_at   INTEGER NOT NULL,
    completed_at     INTEGER,
    -- The invitation code the respondent started with, when the questionnaire uses codes.
    invitation_hash  TEXT,
    -- 1 when the attention check was passed, 0 when failed, NULL without one.
    attention_ok     INTEGER,
    source           TEXT    NOT NULL DEFAULT 'online' CHECK (source IN ('online', 'import')),
    CONSTRAINT responses_token_unique UNIQUE (token_hash)
);
CREATE INDEX responses_questionnaire ON responses (questionnaire_id, completed_at);

CREATE TABLE answers (
    response_id  INTEGER NOT NULL REFERENCES responses (id) ON DELETE CASCADE,
    condition_id INTEGER NOT NULL REFERENCES questionnaire_conditions (id) ON DELETE CASCADE,
    statement_id INTEGER NOT NULL REFERENCES questionnaire_statements (id) ON DELETE CASCADE,
    position     INTEGER NOT NULL,
    value        INTEGER NOT NULL CHECK (value BETWEEN 1 AND 5),
    answered_at  INTEGER NOT NULL,
    PRIMARY KEY (response_id, condition_id, statement_id)
) WITHOUT ROWID;

-- Optional single-use invitation codes (hashed). A code is used up only by the response
-- that completes with it, not by opening the link.
CREATE TABLE invitations (
    questionnaire_id INTEGER NOT NULL REFERENCES questionnaires (id) ON DELETE CASCADE,
    code_hash        TEXT    NOT NULL,
    created_at       INTEGER NOT NULL,
    used_at          INTEGER,
    response_id      INTEGER REFERENCES responses (id) ON DELETE SET NULL,
    PRIMARY KEY (questionnaire_id, code_hash)
) WITHOUT ROWID;

CREATE TABLE question_answers (
    response_id INTEGER NOT NULL REFERENCES responses (id) ON DELETE CASCADE,
    question_id INTEGER NOT NULL REFERENCES questionnaire_questions (id) ON DELETE CASCADE,
    value       TEXT    NOT NULL,
    PRIMARY KEY (response_id, question_id)
) WITHOUT ROWID;
