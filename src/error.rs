//! Error type for input problems: every error names the file and line or the entity.

use std::path::PathBuf;

/// An input error with its location, so the user can find and fix it.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// A problem at a specific line of a text file.
    #[error("{file}:{line}: {message}")]
    AtLine {
        /// The file.
        file: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A problem with a named entity of a file (element, node, set, material...).
    #[error("{file}: {message}")]
    InFile {
        /// The file.
        file: PathBuf,
        /// What is wrong, naming the entity.
        message: String,
    },
    /// A problem with a model entity not tied to a file.
    #[error("{0}")]
    Entity(String),
}

impl InputError {
    /// Error at a line of a file.
    pub fn at_line(file: impl Into<PathBuf>, line: usize, message: impl Into<String>) -> Self {
        InputError::AtLine { file: file.into(), line, message: message.into() }
    }
    /// Error about an entity of a file.
    pub fn in_file(file: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        InputError::InFile { file: file.into(), message: message.into() }
    }
}

/// The 1-based line where a TOML error's span starts, if it has one. (`lines().count()` of
/// the text before the span is one short when the span starts a line, e.g. an unknown key.)
pub fn toml_error_line(text: &str, e: &toml::de::Error) -> Option<usize> {
    e.span().map(|s| text.get(..s.start).unwrap_or(text).matches('\n').count() + 1)
}
