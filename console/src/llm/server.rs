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
    /// The request body for `req` (the server's own shape).
    fn body(server: &Server<Self>, req: &Request) -> Value;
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

pub struct Server<A: Api> {
    pub name: String,
    pub base_url: String,
    pub model: String,
    pub temperature: Option<f64>,
    pub max_tokens: Option<u32>,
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
            api_key,
            retry: RetryPolicy::default(),
            http,
            api: PhantomData,
        })
    }

    /// The request body for `req`, as the API wants it.
    pub fn body(&self, req: &Request) -> Value {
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
        let body = self.body(req);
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
