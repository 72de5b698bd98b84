//! OpenAI-compatible chat completions (`POST {base_url}/chat/completions`): OpenAI,
//! vLLM, Ollama, llama.cpp's server, Gemini's OpenAI endpoint.

use super::{excerpt, LlmError, Part, Provider, Reply, Request, RetryPolicy, Role};
use serde_json::{json, Value};
use std::time::{Duration, Instant};

pub struct OpenAi {
    pub name: String,
    pub base_url: String,
    pub model: String,
    pub temperature: Option<f64>,
    pub max_tokens: Option<u32>,
    pub api_key: Option<String>,
    pub timeout: Duration,
    pub retry: RetryPolicy,
    client: reqwest::blocking::Client,
}

impl OpenAi {
    pub fn new(
        name: &str,
        base_url: &str,
        model: &str,
        api_key: Option<String>,
        timeout: Duration,
    ) -> Result<OpenAi, LlmError> {
        let client = reqwest::blocking::Client::builder()
            .timeout(timeout)
            .build()
            .map_err(|e| LlmError::Config(format!("{name}: cannot build the HTTP client: {e}")))?;
        Ok(OpenAi {
            name: name.into(),
            base_url: base_url.trim_end_matches('/').into(),
            model: model.into(),
            temperature: None,
            max_tokens: None,
            api_key,
            timeout,
            retry: RetryPolicy::default(),
            client,
        })
    }

    pub fn body(&self, req: &Request) -> Value {
        let messages: Vec<Value> = req
            .messages
            .iter()
            .map(|m| {
                let role = match m.role {
                    Role::System => "system",
                    Role::User => "user",
                    Role::Assistant => "assistant",
                };
                // Plain text stays a string (every server takes that); images need parts.
                let content = match m.parts.as_slice() {
                    [Part::Text { text }] => json!(text),
                    parts => json!(parts
                        .iter()
                        .map(|p| match p {
                            Part::Text { text } => json!({"type": "text", "text": text}),
                            Part::Image { mime, base64 } => json!({
                                "type": "image_url",
                                "image_url": {"url": format!("data:{mime};base64,{base64}")}
                            }),
                        })
                        .collect::<Vec<_>>()),
                };
                json!({"role": role, "content": content})
            })
            .collect();
        let mut body = json!({"model": self.model, "messages": messages});
        if let Some(t) = req.temperature.or(self.temperature) {
            body["temperature"] = json!(t);
        }
        if let Some(n) = req.max_tokens.or(self.max_tokens) {
            body["max_tokens"] = json!(n);
        }
        if let Some(schema) = &req.json_schema {
            body["response_format"] = json!({
                "type": "json_schema",
                "json_schema": {"name": "reply", "strict": true, "schema": schema}
            });
        }
        body
    }

    fn attempt(&self, body: &Value) -> Result<(String, Value), (LlmError, Option<Duration>)> {
        let url = format!("{}/chat/completions", self.base_url);
        let mut rb = self.client.post(&url).json(body);
        if let Some(k) = &self.api_key {
            rb = rb.bearer_auth(k);
        }
        let resp = rb
            .send()
            .map_err(|e| (transport_error(&self.name, self.timeout, e), None))?;
        let status = resp.status().as_u16();
        let retry_after = resp
            .headers()
            .get(reqwest::header::RETRY_AFTER)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim().parse::<f64>().ok())
            .map(Duration::from_secs_f64);
        let text = resp
            .text()
            .map_err(|e| (transport_error(&self.name, self.timeout, e), None))?;
        if !(200..300).contains(&status) {
            return Err((
                LlmError::Http {
                    provider: self.name.clone(),
                    status,
                    body: excerpt(&text, 300),
                },
                retry_after,
            ));
        }
        let garbled = |message: String| {
            (
                LlmError::Garbled {
                    provider: self.name.clone(),
                    message,
                },
                None,
            )
        };
        let v: Value = serde_json::from_str(&text)
            .map_err(|e| garbled(format!("{e}: {}", excerpt(&text, 200))))?;
        let content = v["choices"][0]["message"]["content"]
            .as_str()
            .ok_or_else(|| {
                garbled(format!(
                    "no choices[0].message.content in {}",
                    excerpt(&text, 200)
                ))
            })?;
        Ok((content.to_string(), v))
    }
}

pub(super) fn transport_error(provider: &str, timeout: Duration, e: reqwest::Error) -> LlmError {
    if e.is_timeout() {
        LlmError::Timeout {
            provider: provider.into(),
            timeout,
        }
    } else {
        // The error chain without the URL's query (where some APIs put keys).
        let e = e.without_url();
        let mut message = e.to_string();
        let mut src = std::error::Error::source(&e);
        while let Some(s) = src {
            message = format!("{message}: {s}");
            src = s.source();
        }
        LlmError::Connect {
            provider: provider.into(),
            message,
        }
    }
}

impl Provider for OpenAi {
    fn name(&self) -> &str {
        &self.name
    }

    fn complete(&self, req: &Request) -> Result<Reply, LlmError> {
        let body = self.body(req);
        let t0 = Instant::now();
        let ((text, v), attempts) = self.retry.run(&self.name, |_| self.attempt(&body))?;
        Ok(Reply {
            text,
            model: v["model"].as_str().unwrap_or(&self.model).to_string(),
            prompt_tokens: v["usage"]["prompt_tokens"].as_u64(),
            completion_tokens: v["usage"]["completion_tokens"].as_u64(),
            latency_ms: t0.elapsed().as_secs_f64() * 1e3,
            attempts,
        })
    }
}
