//! OpenAI-compatible chat completions (`POST {base_url}/chat/completions`): OpenAI,
//! vLLM, Ollama, llama.cpp's server, Gemini's OpenAI endpoint.

use super::server::{Api, Constraint, Server};
use super::{excerpt, LlmError, Part, Request, Role};
use serde_json::{json, Value};

/// An OpenAI-compatible server.
pub type OpenAi = Server<Chat>;

/// The chat completions API.
pub struct Chat;

impl Api for Chat {
    fn body(server: &OpenAi, req: &Request) -> Result<Value, LlmError> {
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
        let mut body = json!({"model": server.model, "messages": messages});
        if let Some(t) = req.temperature.or(server.temperature) {
            body["temperature"] = json!(t);
        }
        if let Some(n) = req.max_tokens.or(server.max_tokens) {
            body["max_tokens"] = json!(n);
        }
        let grammar = match (server.constraint, &req.grammar) {
            (Constraint::Grammar, Some(lark)) => {
                Some(super::gbnf::from_lark(lark).map_err(|e| {
                    LlmError::Config(format!("{}: constraint = \"grammar\": {e}", server.name))
                })?)
            }
            _ => None,
        };
        match (server.constraint, grammar, &req.json_schema) {
            (Constraint::Off, ..) => {}
            // llama.cpp's server refuses a grammar and a schema together.
            (_, Some(gbnf), _) => body["grammar"] = json!(gbnf),
            (_, None, Some(schema)) => {
                body["response_format"] = json!({
                    "type": "json_schema",
                    "json_schema": {"name": "reply", "strict": true, "schema": schema}
                });
            }
            (_, None, None) => {}
        }
        Ok(body)
    }

    fn url(server: &OpenAi) -> String {
        format!("{}/chat/completions", server.base_url)
    }

    fn auth(key: &str) -> (&'static str, String) {
        ("Authorization", format!("Bearer {key}"))
    }

    fn text(provider: &str, reply: &Value) -> Result<String, LlmError> {
        content_of(provider, reply)
    }

    fn usage(v: &Value) -> (Option<&str>, Option<u64>, Option<u64>) {
        (
            v["model"].as_str(),
            v["usage"]["prompt_tokens"].as_u64(),
            v["usage"]["completion_tokens"].as_u64(),
        )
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
