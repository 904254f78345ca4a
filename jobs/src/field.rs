//! A bad field of a request or a job: the one error the job model's checks return.

/// A request field that is missing, malformed or out of range, by its path (`z0[3]`, `dx`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct FieldError {
    /// Dotted path of the field.
    pub field: String,
    /// What is wrong with it.
    pub reason: String,
    /// What the refusal means to a caller that plans many jobs.
    pub kind: RefusalKind,
}

/// What a refusal means to a caller that plans many jobs (a study's grid).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RefusalKind {
    /// The value is wrong whatever else the request holds.
    #[default]
    Invalid,
    /// The scene does not run this start of a collision: a body in or too near a wall, or bodies
    /// that barely pass. A study leaves such a start out of its grid.
    StartNotRun,
}

impl FieldError {
    /// A field error.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        FieldError {
            field: field.into(),
            reason: reason.into(),
            kind: RefusalKind::Invalid,
        }
    }

    /// A collision start the scene does not run ([`RefusalKind::StartNotRun`]).
    pub fn start_not_run(field: impl Into<String>, reason: impl Into<String>) -> Self {
        FieldError {
            kind: RefusalKind::StartNotRun,
            ..FieldError::new(field, reason)
        }
    }

    /// The field a serde error points at: its path, or at the top level the field a "missing field"
    /// or "unknown field" message names in backquotes; `body` for a syntax error (path "?").
    pub fn from_path_error<E: std::fmt::Display>(e: serde_path_to_error::Error<E>) -> Self {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string();
        let root = path == "." || path == "?";
        let named = inner
            .find('`')
            .and_then(|s| inner[s + 1..].split('`').next())
            .map(str::to_string);
        let field = match (root, named) {
            (true, Some(f)) if !inner.starts_with("expected") && !inner.contains("EOF") => f,
            (true, _) => "body".to_string(),
            (false, _) => path,
        };
        FieldError::new(field, inner)
    }
}
