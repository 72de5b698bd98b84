//! Load-time findings with the place they refer to.

use super::Span;
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    Error,
    Warning,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Diagnostic {
    pub file: String,
    pub span: Span,
    pub severity: Severity,
    pub message: String,
}

impl Diagnostic {
    pub fn error(file: &str, span: Span, message: impl Into<String>) -> Self {
        Diagnostic {
            file: file.to_string(),
            span,
            severity: Severity::Error,
            message: message.into(),
        }
    }

    pub fn warning(file: &str, span: Span, message: impl Into<String>) -> Self {
        Diagnostic {
            file: file.to_string(),
            span,
            severity: Severity::Warning,
            message: message.into(),
        }
    }

    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }
}

/// `file:line:col: message` for errors, `file:line:col: warning: message` for warnings:
/// the form editors and CI annotators parse.
impl std::fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.severity {
            Severity::Error => write!(f, "{}:{}: {}", self.file, self.span, self.message),
            Severity::Warning => {
                write!(f, "{}:{}: warning: {}", self.file, self.span, self.message)
            }
        }
    }
}

pub use crate::text::{did_you_mean, suggestions};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suggests_the_retry_spelling() {
        let known = ["RetryUntilSuccessful", "Repeat", "Sequence"];
        assert_eq!(
            did_you_mean("RetryUntilSuccesful", known),
            " (did you mean RetryUntilSuccessful?)"
        );
        assert_eq!(did_you_mean("Blender", known), "");
    }
}
