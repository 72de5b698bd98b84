//! A model behind a server's HTTP API: what both server providers are (a name,
//! the server, the model, the call's defaults, the key, retries, the client) and
//! do (one call with its retries), once. What differs, the request's and the
//! reply's shapes, the URL and the key's header, is the API's (`Api`).

use super::http::{AttemptError, HttpJson};
use super::{LlmError, Progress, Provider, Reply, Request, RetryPolicy};
use serde_json::Value;
use std::marker::PhantomData;
use std::time::{Duration, Instant};

/// One server API: how a request is sent and its reply read.
pub trait Api: Send + Sync + Sized + 'static {
    /// The request body for `req` (the server's own shape), or why `req`
    /// cannot be said in it.
    fn body(server: &Server<Self>, req: &Request) -> Result<Value, LlmError>;
    /// Where a call is posted.
    fn url(server: &Server<Self>) -> String;
    /// The header carrying `key`: its name and value.
    fn auth(key: &str) -> (&'static str, String);
    /// The reply's text, or why it has none.
    fn text(provider: &str, reply: &Value) -> Result<String, LlmError>;
    /// The model that answered, and the prompt's and the reply's token counts,
    /// where the reply names them.
    fn usage(reply: &Value) -> (Option<&str>, Option<u64>, Option<u64>);
}

/// How a request's constraint reaches an OpenAI-compatible server
/// (`constraint` under `[models.NAME]`); Gemini sends its schema natively.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize)]
pub enum Constraint {
    /// A JSON schema as `response_format: json_schema` (what OpenAI, vLLM,
    /// Ollama and llama.cpp's server take); a grammar is not sent.
    #[default]
    #[serde(rename = "json_schema")]
    JsonSchema,
    /// llama.cpp's server: a grammar as GBNF in `grammar` (translated from the
    /// planner's Lark), a JSON schema as `response_format` when there is no grammar.
    #[serde(rename = "grammar")]
    Grammar,
    /// Neither: the server writes freely and the validator alone checks.
    #[serde(rename = "none")]
    Off,
}

pub struct Server<A: Api> {
    pub name: String,
    pub base_url: String,
    pub model: String,
    pub temperature: Option<f64>,
    pub max_tokens: Option<u32>,
    pub constraint: Constraint,
    pub api_key: Option<String>,
    pub retry: RetryPolicy,
    http: HttpJson,
    api: PhantomData<A>,
}

impl<A: Api> Server<A> {
    pub fn new(
        name: &str,
        base_url: &str,
        model: &str,
        api_key: Option<String>,
        timeout: Duration,
    ) -> Result<Server<A>, LlmError> {
        let http = HttpJson::new(name, timeout)?;
        Ok(Server {
            name: name.into(),
            base_url: base_url.trim_end_matches('/').into(),
            model: model.into(),
            temperature: None,
            max_tokens: None,
            constraint: Constraint::default(),
            api_key,
            retry: RetryPolicy::default(),
            http,
            api: PhantomData,
        })
    }

    /// The request body for `req`, as the API wants it.
    pub fn body(&self, req: &Request) -> Result<Value, LlmError> {
        A::body(self, req)
    }

    fn attempt(&self, body: &Value) -> Result<(String, Value), AttemptError> {
        let url = A::url(self);
        let auth = self.api_key.as_deref().map(A::auth);
        let v = self.http.post(&url, auth, body)?;
        let text = A::text(&self.name, &v).map_err(|e| (e, None))?;
        Ok((text, v))
    }
}

impl<A: Api> Provider for Server<A> {
    fn name(&self) -> &str {
        &self.name
    }

    fn complete_with(&self, req: &Request, progress: &Progress) -> Result<Reply, LlmError> {
        let body = self.body(req)?;
        let t0 = Instant::now();
        let ((text, v), attempts) = self.retry.run(&self.name, |n| {
            progress.set_attempt(n);
            self.attempt(&body)
        })?;
        let (model, prompt_tokens, completion_tokens) = A::usage(&v);
        Ok(Reply {
            text,
            model: model.unwrap_or(&self.model).to_string(),
            prompt_tokens,
            completion_tokens,
            latency_ms: t0.elapsed().as_secs_f64() * 1e3,
            attempts,
            first_token_ms: None,
        })
    }
}
