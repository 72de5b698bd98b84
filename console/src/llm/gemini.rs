//! Gemini's native API: `POST {base_url}/models/{model}:generateContent`, the key
//! in the `x-goog-api-key` header (never in the URL, so it cannot reach a log).

use super::http::{AttemptError, HttpJson};
use super::{excerpt, LlmError, Part, Progress, Provider, Reply, Request, RetryPolicy, Role};
use serde_json::{json, Value};
use std::time::{Duration, Instant};

pub struct Gemini {
    pub name: String,
    pub base_url: String,
    pub model: String,
    pub temperature: Option<f64>,
    pub max_tokens: Option<u32>,
    pub api_key: Option<String>,
    pub retry: RetryPolicy,
    http: HttpJson,
}

impl Gemini {
    pub fn new(
        name: &str,
        base_url: &str,
        model: &str,
        api_key: Option<String>,
        timeout: Duration,
    ) -> Result<Gemini, LlmError> {
        let http = HttpJson::new(name, timeout)?;
        Ok(Gemini {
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
        let parts = |m: &super::Message| -> Vec<Value> {
            m.parts
                .iter()
                .map(|p| match p {
                    Part::Text { text } => json!({"text": text}),
                    Part::Image { mime, base64 } => {
                        json!({"inline_data": {"mime_type": mime, "data": base64}})
                    }
                })
                .collect()
        };
        let system: Vec<Value> = req
            .messages
            .iter()
            .filter(|m| m.role == Role::System)
            .flat_map(parts)
            .collect();
        let contents: Vec<Value> = req
            .messages
            .iter()
            .filter(|m| m.role != Role::System)
            .map(|m| {
                let role = if m.role == Role::Assistant {
                    "model"
                } else {
                    "user"
                };
                json!({"role": role, "parts": parts(m)})
            })
            .collect();
        let mut config = json!({});
        if let Some(t) = req.temperature.or(self.temperature) {
            config["temperature"] = json!(t);
        }
        if let Some(n) = req.max_tokens.or(self.max_tokens) {
            config["maxOutputTokens"] = json!(n);
        }
        if let Some(schema) = &req.json_schema {
            config["responseMimeType"] = json!("application/json");
            config["responseSchema"] = schema.clone();
        }
        let mut body = json!({"contents": contents, "generationConfig": config});
        if !system.is_empty() {
            body["systemInstruction"] = json!({"parts": system});
        }
        body
    }

    fn attempt(&self, body: &Value) -> Result<(String, Value), AttemptError> {
        let url = format!("{}/models/{}:generateContent", self.base_url, self.model);
        let auth = self.api_key.as_ref().map(|k| ("x-goog-api-key", k.clone()));
        let v = self.http.post(&url, auth, body)?;
        let text = text_of(&self.name, &v).map_err(|e| (e, None))?;
        Ok((text, v))
    }
}

/// The text of a `generateContent` reply: the text parts of the first candidate.
pub fn text_of(provider: &str, v: &Value) -> Result<String, LlmError> {
    let parts = v["candidates"][0]["content"]["parts"]
        .as_array()
        .ok_or_else(|| LlmError::Garbled {
            provider: provider.to_string(),
            message: format!(
                "no candidates[0].content.parts in {}",
                excerpt(&v.to_string(), 200)
            ),
        })?;
    Ok(parts.iter().filter_map(|p| p["text"].as_str()).collect())
}

impl Provider for Gemini {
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
            model: v["modelVersion"]
                .as_str()
                .unwrap_or(&self.model)
                .to_string(),
            prompt_tokens: v["usageMetadata"]["promptTokenCount"].as_u64(),
            completion_tokens: v["usageMetadata"]["candidatesTokenCount"].as_u64(),
            latency_ms: t0.elapsed().as_secs_f64() * 1e3,
            attempts,
            first_token_ms: None,
        })
    }
}
