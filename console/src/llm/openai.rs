//! OpenAI-compatible chat completions (`POST {base_url}/chat/completions`): OpenAI,
//! vLLM, Ollama, llama.cpp's server, Gemini's OpenAI endpoint.

use super::http::{AttemptError, HttpJson};
use super::{excerpt, LlmError, Part, Progress, Provider, Reply, Request, RetryPolicy, Role};
use serde_json::{json, Value};
use std::time::{Duration, Instant};

pub struct OpenAi {
    pub name: String,
    pub base_url: String,
    pub model: String,
    pub temperature: Option<f64>,
    pub max_tokens: Option<u32>,
    pub api_key: Option<String>,
    pub retry: RetryPolicy,
    http: HttpJson,
}

impl OpenAi {
    pub fn new(
        name: &str,
        base_url: &str,
        model: &str,
        api_key: Option<String>,
        timeout: Duration,
    ) -> Result<OpenAi, LlmError> {
        let http = HttpJson::new(name, timeout)?;
        Ok(OpenAi {
            name: name.into(),
            base_url: base_url.trim_end_matches('/').into(),
            model: model.into(),
            temperature: None,
            max_tokens: None,
            api_key,
            retry: RetryPolicy::default(),
            http,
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

    fn attempt(&self, body: &Value) -> Result<(String, Value), AttemptError> {
        let url = format!("{}/chat/completions", self.base_url);
        let auth = self
            .api_key
            .as_ref()
            .map(|k| ("Authorization", format!("Bearer {k}")));
        let v = self.http.post(&url, auth, body)?;
        let content = content_of(&self.name, &v).map_err(|e| (e, None))?;
        Ok((content, v))
    }
}

/// The text of a chat completion: `choices[0].message.content`.
pub fn content_of(provider: &str, v: &Value) -> Result<String, LlmError> {
    v["choices"][0]["message"]["content"]
        .as_str()
        .map(str::to_string)
        .ok_or_else(|| LlmError::Garbled {
            provider: provider.to_string(),
            message: format!(
                "no choices[0].message.content in {}",
                excerpt(&v.to_string(), 200)
            ),
        })
}

impl Provider for OpenAi {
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
        Ok(Reply {
            text,
            model: v["model"].as_str().unwrap_or(&self.model).to_string(),
            prompt_tokens: v["usage"]["prompt_tokens"].as_u64(),
            completion_tokens: v["usage"]["completion_tokens"].as_u64(),
            latency_ms: t0.elapsed().as_secs_f64() * 1e3,
            attempts,
            first_token_ms: None,
        })
    }
}
