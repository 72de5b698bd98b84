//! What the console offers plugins: logging into the console's log file, events
//! into the session's stream, and the LLM service (not configured until the
//! dialogue layer provides one).

use crate::llm::{LlmService, Message, Request, Role};
use moa_plugin_api::abi::HostServices_TO;
use moa_plugin_api::abi_stable::sabi_trait::TD_Opaque;
use moa_plugin_api::abi_stable::std_types::{RArc, RErr, ROk, RResult, RStr, RString};
use moa_plugin_api::{ErrorKind, HostBox, HostServices, LogLevel, PluginError};
use std::sync::{Arc, Mutex};

/// An event a plugin emitted, with the plugin that emitted it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PluginEvent {
    pub plugin: String,
    pub kind: String,
    pub payload: serde_json::Value,
}

#[derive(Clone)]
pub struct ConsoleHost {
    plugin: String,
    events: Arc<Mutex<Vec<PluginEvent>>>,
    llm: Option<Arc<dyn LlmService>>,
}

impl ConsoleHost {
    pub fn new(
        plugin: &str,
        events: Arc<Mutex<Vec<PluginEvent>>>,
        llm: Option<Arc<dyn LlmService>>,
    ) -> ConsoleHost {
        ConsoleHost {
            plugin: plugin.to_string(),
            events,
            llm,
        }
    }

    pub fn boxed(&self) -> HostBox {
        HostServices_TO::from_ptr(RArc::new(self.clone()), TD_Opaque)
    }
}

impl HostServices for ConsoleHost {
    fn log(&self, level: LogLevel, message: RStr<'_>) {
        let plugin = self.plugin.as_str();
        let message = message.as_str();
        match level {
            LogLevel::Error => tracing::error!(target: "plugin", plugin, "{message}"),
            LogLevel::Warn => tracing::warn!(target: "plugin", plugin, "{message}"),
            LogLevel::Info => tracing::info!(target: "plugin", plugin, "{message}"),
            LogLevel::Debug => tracing::debug!(target: "plugin", plugin, "{message}"),
        }
    }

    fn emit(&self, kind: RStr<'_>, payload_json: RStr<'_>) {
        // A payload that is not JSON is kept as text rather than dropped.
        let payload = serde_json::from_str(payload_json.as_str())
            .unwrap_or_else(|_| serde_json::Value::String(payload_json.to_string()));
        if let Ok(mut events) = self.events.lock() {
            events.push(PluginEvent {
                plugin: self.plugin.clone(),
                kind: kind.to_string(),
                payload,
            });
        }
    }

    fn llm(&self, model: RStr<'_>, request_json: RStr<'_>) -> RResult<RString, PluginError> {
        let Some(llm) = &self.llm else {
            return RErr(PluginError::new(
                ErrorKind::NotConfigured,
                format!(
                    "plugin {} asked for model '{model}', but this session configures no models",
                    self.plugin
                ),
            ));
        };
        let request = match parse_request(request_json.as_str()) {
            Ok(r) => r,
            Err(e) => return RErr(PluginError::invalid_input(format!("llm request: {e}"))),
        };
        match llm.complete(model.as_str(), &request) {
            Ok(reply) => match serde_json::to_string(&reply) {
                Ok(j) => ROk(RString::from(j)),
                Err(e) => RErr(PluginError::backend(e.to_string())),
            },
            Err(e) => RErr(PluginError::backend(e.to_string())),
        }
    }
}

/// `{"messages": [{"role", "content"}], "temperature"?, "max_tokens"?}` → a request.
fn parse_request(json: &str) -> Result<Request, String> {
    #[derive(serde::Deserialize)]
    struct Msg {
        role: Role,
        content: String,
    }
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Req {
        messages: Vec<Msg>,
        temperature: Option<f64>,
        max_tokens: Option<u32>,
    }
    let r: Req = serde_json::from_str(json).map_err(|e| e.to_string())?;
    Ok(Request {
        messages: r
            .messages
            .into_iter()
            .map(|m| Message::text(m.role, m.content))
            .collect(),
        temperature: r.temperature,
        max_tokens: r.max_tokens,
        json_schema: None,
        grammar: None,
    })
}
