//! LLM providers behind one small trait: OpenAI-compatible chat completions,
//! Gemini's native `generateContent`, and a replay of recorded exchanges.
//! Keys come from environment variables named in the config, never from files.
//!
//! May import: `bt`, `cancel`, `secrets`. Never: `dialogue`, `exec`, `session`, `ui`.

mod config;
mod embedded;
mod gbnf;
mod gemini;
mod http;
pub mod llama;
mod openai;
mod replay;
mod retry;
mod router;
mod server;

pub use crate::calls::{CallView, InFlight, Progress};
pub use config::{build_provider, ModelConfig, ProviderKind};
pub use embedded::{set_thread_defaults, Embedded, DEFAULT_GGUF};
pub use gemini::{Gemini, GenerateContent};
pub use openai::{Chat, OpenAi};
pub use replay::{Exchange, Replay};
pub use retry::RetryPolicy;
pub use router::{CallReport, CallStage, LlmService, Router};
pub use server::{Api, Constraint, Server};

/// The readers of what a server sends, each a pure function (the fuzz targets
/// call them on any bytes).
pub mod reply {
    pub use super::gemini::text_of as gemini_text;
    pub use super::http::{reply_json, MAX_REPLY_BYTES};
    pub use super::openai::content_of as openai_content;
    pub use super::retry::server_wait;
}

use serde::{Deserialize, Serialize};
use std::time::Duration;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    System,
    User,
    Assistant,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum Part {
    Text {
        text: String,
    },
    /// Base64 image bytes with their MIME type (for VLM checkers).
    Image {
        mime: String,
        base64: String,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Message {
    pub role: Role,
    pub parts: Vec<Part>,
}

impl Message {
    pub fn text(role: Role, text: impl Into<String>) -> Message {
        Message {
            role,
            parts: vec![Part::Text { text: text.into() }],
        }
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Request {
    pub messages: Vec<Message>,
    /// Overrides the model's configured temperature.
    pub temperature: Option<f64>,
    pub max_tokens: Option<u32>,
    /// Structured output: the reply must be JSON matching this schema.
    pub json_schema: Option<serde_json::Value>,
    /// A Lark grammar the reply must follow; enforced by the embedded model and,
    /// as GBNF, by llama.cpp's server (`constraint = "grammar"`); other servers
    /// ignore it (the validator still checks what they return).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grammar: Option<String>,
    /// What the call is for (`generate`, `analyze`, `update`, `repair`, a plugin's
    /// name), for events and the log; never sent to a model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub purpose: Option<String>,
}

impl Request {
    /// The same call to a model: equal in everything the model sees (`purpose`
    /// is the console's own note).
    pub fn same_call(&self, other: &Request) -> bool {
        self.messages == other.messages
            && self.temperature == other.temperature
            && self.max_tokens == other.max_tokens
            && self.json_schema == other.json_schema
            && self.grammar == other.grammar
    }

    pub fn user(text: impl Into<String>) -> Request {
        Request {
            messages: vec![Message::text(Role::User, text)],
            ..Request::default()
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reply {
    pub text: String,
    /// The model that answered, as the server names it.
    pub model: String,
    pub prompt_tokens: Option<u64>,
    pub completion_tokens: Option<u64>,
    pub latency_ms: f64,
    /// 1 when the first attempt answered.
    pub attempts: u32,
    /// Until the first generated token, where the provider knows it (the
    /// embedded model): the prompt's reading; the rest of `latency_ms` is decoding.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_token_ms: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LlmError {
    #[error("{provider}: HTTP {status}: {body}")]
    Http {
        provider: String,
        status: u16,
        body: String,
    },
    #[error("{provider}: no answer within {timeout:?}")]
    Timeout { provider: String, timeout: Duration },
    #[error("{provider}: cannot connect: {message}")]
    Connect { provider: String, message: String },
    #[error("{provider}: the reply is not what the API promises: {message}")]
    Garbled { provider: String, message: String },
    #[error("{provider}: environment variable {var} (named by api_key_env) is not set")]
    MissingKey { provider: String, var: String },
    #[error("{0}")]
    Config(String),
    #[error("replay: {0}")]
    Replay(String),
    #[error("{model}: the call was abandoned: the operator stopped the session")]
    Cancelled { model: String },
    #[error(
        "{provider}: gave up after {attempts} attempts: {}",
        unnamed(provider, last)
    )]
    GaveUp {
        provider: String,
        attempts: u32,
        last: Box<LlmError>,
    },
}

impl LlmError {
    /// The error with every registered secret redacted from its text.
    pub fn redacted(self) -> LlmError {
        let r = |s: String| crate::secrets::redact(&s).into_owned();
        match self {
            LlmError::Http {
                provider,
                status,
                body,
            } => LlmError::Http {
                provider: r(provider),
                status,
                body: r(body),
            },
            LlmError::Timeout { provider, timeout } => LlmError::Timeout {
                provider: r(provider),
                timeout,
            },
            LlmError::Connect { provider, message } => LlmError::Connect {
                provider: r(provider),
                message: r(message),
            },
            LlmError::Garbled { provider, message } => LlmError::Garbled {
                provider: r(provider),
                message: r(message),
            },
            LlmError::MissingKey { provider, var } => LlmError::MissingKey {
                provider: r(provider),
                var,
            },
            LlmError::Config(m) => LlmError::Config(r(m)),
            LlmError::Replay(m) => LlmError::Replay(r(m)),
            LlmError::Cancelled { model } => LlmError::Cancelled { model: r(model) },
            LlmError::GaveUp {
                provider,
                attempts,
                last,
            } => LlmError::GaveUp {
                provider: r(provider),
                attempts,
                last: Box::new(last.redacted()),
            },
        }
    }
}

/// The last attempt's error without the provider's name, said already.
fn unnamed(provider: &str, last: &LlmError) -> String {
    let s = last.to_string();
    match s.strip_prefix(provider).and_then(|r| r.strip_prefix(": ")) {
        Some(rest) => rest.to_string(),
        None => s,
    }
}

impl LlmError {
    /// Worth another attempt: rate limits, server errors, timeouts, dropped connections.
    pub fn is_transient(&self) -> bool {
        match self {
            LlmError::Http { status, .. } => *status == 429 || *status >= 500,
            LlmError::Timeout { .. } | LlmError::Connect { .. } => true,
            _ => false,
        }
    }
}

pub trait Provider: Send + Sync {
    /// `models.NAME` of the config, for errors and the session store.
    fn name(&self) -> &str;
    /// One call; the provider keeps `progress` (tokens decoded, the attempt)
    /// current while it works, for the frontends' view of calls in flight.
    fn complete_with(&self, request: &Request, progress: &Progress) -> Result<Reply, LlmError>;

    fn complete(&self, request: &Request) -> Result<Reply, LlmError> {
        self.complete_with(request, &Progress::default())
    }
}

/// The first `n` characters of a body, for error messages.
pub(crate) fn excerpt(body: &str, n: usize) -> String {
    let mut s: String = body.chars().take(n).collect();
    if body.chars().count() > n {
        s.push('…');
    }
    moa_plugin_api::diagnostics::printable(&s.replace('\n', " ")).into_owned()
}

/// The start of a reply body for an error line: its text, one line and
/// escaped, or, when it is not text (a compressed or binary body), its size.
pub(crate) fn body_excerpt(body: &[u8], n: usize) -> String {
    match std::str::from_utf8(body) {
        Ok(text) if !text.chars().any(|c| c.is_control() && !c.is_whitespace()) => excerpt(text, n),
        _ => format!("({} bytes that are not text)", body.len()),
    }
}
