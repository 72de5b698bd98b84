//! The one error type that crosses the plugin boundary.

use abi_stable::std_types::RString;
use abi_stable::StableAbi;
use std::fmt;

/// What went wrong, so the host can decide (a panic is shown differently from a
/// bad configuration).
#[repr(u8)]
#[derive(StableAbi, Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// The plugin panicked; the message is the panic's, with its location.
    Panicked,
    /// The configuration given to a constructor is wrong.
    InvalidConfig,
    /// A request the plugin cannot serve (an unknown skill, a wrong image size).
    InvalidInput,
    /// The library does not provide this kind.
    NotProvided,
    /// A host service that is not set up (the LLM service before a provider is configured).
    NotConfigured,
    /// Hardware, a server or a model failed.
    Backend,
}

impl ErrorKind {
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorKind::Panicked => "panicked",
            ErrorKind::InvalidConfig => "invalid config",
            ErrorKind::InvalidInput => "invalid input",
            ErrorKind::NotProvided => "not provided",
            ErrorKind::NotConfigured => "not configured",
            ErrorKind::Backend => "backend error",
        }
    }
}

#[repr(C)]
#[derive(StableAbi, Debug, Clone, PartialEq, Eq)]
pub struct PluginError {
    pub kind: ErrorKind,
    pub message: RString,
}

impl PluginError {
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        PluginError {
            kind,
            message: RString::from(message.into()),
        }
    }

    /// A config the plugin refuses; serde's "unknown field `X`, expected one
    /// of …" is told the key it is close to, as the console's own files are.
    pub fn invalid_config(message: impl Into<String>) -> Self {
        let message = crate::diagnostics::with_did_you_mean(&message.into());
        Self::new(ErrorKind::InvalidConfig, message)
    }

    pub fn invalid_input(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::InvalidInput, message)
    }

    pub fn backend(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Backend, message)
    }
}

impl fmt::Display for PluginError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.kind.as_str(), self.message)
    }
}

impl std::error::Error for PluginError {}
