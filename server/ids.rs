//! Typed row ids, so a participant id cannot be passed where a video id is expected.

macro_rules! id_type {
    ($($name:ident),+ $(,)?) => {$(
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        #[derive(serde::Serialize, serde::Deserialize, sqlx::Type, utoipa::ToSchema)]
        #[serde(transparent)]
        #[sqlx(transparent)]
        pub struct $name(pub i64);

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                self.0.fmt(f)
            }
        }
    )+};
}

id_type!(
    UserId,
    StudyId,
    ParticipantId,
    VideoId,
    TokenId,
    RecordingId,
    QuestionnaireId,
    ResponseId,
    ConditionId,
    StatementId,
    DatasetId,
    JobId,
    ModelId,
    AnnotationId
);
