//! `[models.NAME]`: which provider, which model, how patient.

use super::{Constraint, Gemini, LlmError, OpenAi, Provider, RetryPolicy};
use serde::Deserialize;
use std::sync::Arc;
use std::time::Duration;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProviderKind {
    /// OpenAI-compatible chat completions.
    Openai,
    /// Gemini's native generateContent.
    Gemini,
    /// SmolLM2-135M on the CPU, offline (`make models` fetches it).
    Embedded,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    pub provider: ProviderKind,
    /// e.g. `http://127.0.0.1:8000/v1`, `https://api.openai.com/v1`,
    /// `https://generativelanguage.googleapis.com/v1beta`.
    #[serde(default)]
    pub base_url: String,
    /// The server's model name; for `embedded`, the GGUF file (default: the one
    /// `make models` unpacks).
    #[serde(default)]
    pub model: String,
    /// The environment variable holding the API key (the key itself never goes in a file).
    pub api_key_env: Option<String>,
    /// The paper plans at 0 for stable trees (1.0 in its stochastic experiment).
    #[serde(default)]
    pub temperature: Option<f64>,
    pub max_tokens: Option<u32>,
    #[serde(default = "default_timeout")]
    pub timeout_s: f64,
    #[serde(default = "default_retries")]
    pub retries: u32,
    #[serde(default = "default_backoff")]
    pub backoff_s: f64,
    /// `embedded` only: read the tokens a grammar forces next in one pass over
    /// the weights (default true); false reads one token a pass. The replies
    /// are the same either way.
    pub drafts: Option<bool>,
    /// `openai` only: how a request's constraint is sent: `json_schema`
    /// (default: `response_format`, what every OpenAI-compatible server
    /// takes), `grammar` (llama.cpp's server: the planner's grammars as GBNF
    /// too), `none`.
    pub constraint: Option<Constraint>,
}

fn default_timeout() -> f64 {
    120.0
}

fn default_retries() -> u32 {
    3
}

fn default_backoff() -> f64 {
    0.5
}

/// The longest a call may be given (a day): a number past it is a typo, and
/// `Duration` cannot hold some of them.
pub const MAX_TIMEOUT_S: f64 = 86_400.0;
/// The shortest: a millisecond (less cannot even connect).
pub const MIN_TIMEOUT_S: f64 = 0.001;
/// Retries are waited out (backoff doubles to 30 s): past this a call never ends.
pub const MAX_RETRIES: u32 = 20;

impl ModelConfig {
    /// The numbers that become durations or loop counts, checked: one line
    /// naming the field.
    pub fn check(&self, name: &str) -> Result<(), String> {
        if !(MIN_TIMEOUT_S..=MAX_TIMEOUT_S).contains(&self.timeout_s) {
            return Err(format!(
                "models.{name}.timeout_s = {}: give seconds from {MIN_TIMEOUT_S} to {MAX_TIMEOUT_S}",
                moa_plugin_api::diagnostics::number(self.timeout_s)
            ));
        }
        if !(self.backoff_s.is_finite()
            && self.backoff_s >= 0.0
            && self.backoff_s <= super::retry::MAX_PAUSE.as_secs_f64())
        {
            return Err(format!(
                "models.{name}.backoff_s = {}: give seconds from 0 to {}",
                self.backoff_s,
                super::retry::MAX_PAUSE.as_secs_f64()
            ));
        }
        if self.drafts.is_some() && self.provider != ProviderKind::Embedded {
            return Err(format!(
                "models.{name}.drafts: only the embedded provider drafts tokens"
            ));
        }
        if self.constraint.is_some() && self.provider != ProviderKind::Openai {
            return Err(format!(
                "models.{name}.constraint: only the openai provider takes it (gemini sends its schema natively, embedded enforces every grammar)"
            ));
        }
        if self.retries > MAX_RETRIES {
            return Err(format!(
                "models.{name}.retries = {}: at most {MAX_RETRIES}",
                self.retries
            ));
        }
        Ok(())
    }
}

pub fn build_provider(name: &str, c: &ModelConfig) -> Result<Arc<dyn Provider>, LlmError> {
    let api_key = match &c.api_key_env {
        Some(var) => {
            let key = std::env::var(var).map_err(|_| LlmError::MissingKey {
                provider: name.into(),
                var: var.clone(),
            })?;
            crate::secrets::register(&key);
            Some(key)
        }
        None => None,
    };
    c.check(name).map_err(LlmError::Config)?;
    let timeout = Duration::from_secs_f64(c.timeout_s);
    let retry = RetryPolicy {
        retries: c.retries,
        backoff: Duration::from_secs_f64(c.backoff_s),
    };
    if c.provider != ProviderKind::Embedded && (c.base_url.is_empty() || c.model.is_empty()) {
        return Err(LlmError::Config(format!(
            "models.{name}: base_url and model are required for this provider"
        )));
    }
    Ok(match c.provider {
        ProviderKind::Embedded => {
            let path = if c.model.is_empty() {
                std::path::PathBuf::from(super::DEFAULT_GGUF)
            } else {
                std::path::PathBuf::from(&c.model)
            };
            Arc::new(
                super::Embedded::load(name, &path, c.max_tokens.unwrap_or(1024))?
                    .with_drafts(c.drafts.unwrap_or(true)),
            )
        }
        ProviderKind::Openai => {
            let mut p = OpenAi::new(name, &c.base_url, &c.model, api_key, timeout)?;
            p.temperature = c.temperature;
            p.max_tokens = c.max_tokens;
            p.constraint = c.constraint.unwrap_or_default();
            p.retry = retry;
            Arc::new(p)
        }
        ProviderKind::Gemini => {
            let mut p = Gemini::new(name, &c.base_url, &c.model, api_key, timeout)?;
            p.temperature = c.temperature;
            p.max_tokens = c.max_tokens;
            p.retry = retry;
            Arc::new(p)
        }
    })
}
