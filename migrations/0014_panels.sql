-- What a respondent is told and where they go when they finish: the researchers' contact
-- and the ethics approval on the consent page, and a recruitment panel's completion code or
-- return link ({panel_id} in it stands for the respondent's panel id).
ALTER TABLE questionnaires ADD COLUMN contact TEXT NOT NULL DEFAULT '';
ALTER TABLE questionnaires ADD COLUMN ethics_reference TEXT NOT NULL DEFAULT '';
ALTER TABLE questionnaires ADD COLUMN completion_code TEXT;
ALTER TABLE questionnaires ADD COLUMN completion_url TEXT;
-- The id a panel passed in the public link (?PROLIFIC_PID=…), kept with the response so the
-- panel's records and these answers can be matched.
ALTER TABLE responses ADD COLUMN panel_id TEXT;
