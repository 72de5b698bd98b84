//! Gemini's native API: `POST {base_url}/models/{model}:generateContent`, the key
//! in the `x-goog-api-key` header (never in the URL, so it cannot reach a log).

use super::server::{Api, Server};
use super::{excerpt, LlmError, Part, Request, Role};
use serde_json::{json, Value};

/// A server of Gemini's native API.
pub type Gemini = Server<GenerateContent>;

/// The `generateContent` API.
pub struct GenerateContent;

impl Api for GenerateContent {
    fn body(server: &Gemini, req: &Request) -> Result<Value, LlmError> {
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
        if let Some(t) = req.temperature.or(server.temperature) {
            config["temperature"] = json!(t);
        }
        if let Some(n) = req.max_tokens.or(server.max_tokens) {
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
        Ok(body)
    }

    fn url(server: &Gemini) -> String {
        format!(
            "{}/models/{}:generateContent",
            server.base_url, server.model
        )
    }

    fn auth(key: &str) -> (&'static str, String) {
        ("x-goog-api-key", key.to_string())
    }

    fn text(provider: &str, reply: &Value) -> Result<String, LlmError> {
        text_of(provider, reply)
    }

    fn usage(v: &Value) -> (Option<&str>, Option<u64>, Option<u64>) {
        (
            v["modelVersion"].as_str(),
            v["usageMetadata"]["promptTokenCount"].as_u64(),
            v["usageMetadata"]["candidatesTokenCount"].as_u64(),
        )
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
