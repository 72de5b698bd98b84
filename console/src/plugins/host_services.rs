//! What the console offers plugins: logging into the console's log file, events
//! into the session's stream, and the LLM service (not configured until the
//! dialogue layer provides one).

use crate::llm::{LlmService, Message, Part, Request, Role};
use base64::engine::general_purpose::STANDARD as BASE64;
use base64::Engine as _;
use moa_plugin_api::abi::HostServices_TO;
use moa_plugin_api::abi_stable::sabi_trait::TD_Opaque;
use moa_plugin_api::abi_stable::std_types::{RArc, RErr, ROk, RResult, RStr, RString};
use moa_plugin_api::{ErrorKind, HostBox, HostServices, LogLevel, PluginError};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// The most of one text a plugin hands the host (a log line, an event, a
/// reason) that is kept; the rest is cut, with its length said.
pub const MAX_PLUGIN_TEXT: usize = 64 * 1024;

/// An event a plugin emitted, with the plugin and instance that emitted it and
/// the stream time it was emitted at.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "event", rename = "PLUGIN")]
pub struct PluginEvent {
    /// The stream's clock when the plugin emitted it (the run's time during an
    /// execution, seconds since the session began while planning).
    #[serde(default)]
    pub t: f64,
    pub plugin: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instance: Option<String>,
    /// The node whose call (or whose action's robot calls) emitted it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uid: Option<u32>,
    pub kind: String,
    pub payload: serde_json::Value,
    /// Emission order among the run's events (engine and plugin), not streamed.
    #[serde(skip)]
    pub seq: u64,
}

type EventSink = Arc<dyn Fn(PluginEvent) + Send + Sync>;

/// Where plugin events go: straight to the session's stream when a sink is set,
/// else into a bounded buffer that the executor drains each tick.
#[derive(Default)]
pub struct PluginEvents {
    buffer: Mutex<Vec<PluginEvent>>,
    sink: Mutex<Option<EventSink>>,
    /// f64 bits of the stream time.
    now: AtomicU64,
    dropped: AtomicU64,
    /// One counter for every event of a run, so plugin and engine events can be
    /// put back in the order they happened.
    seq: AtomicU64,
    /// uid + 1 of the node being served (0: none).
    serving: AtomicU32,
    /// During a run events wait in the buffer for the executor, which merges
    /// them with its own.
    hold: AtomicBool,
}

thread_local! {
    /// The node a plugin call on this thread serves, when the call said so.
    static CALL_UID: std::cell::Cell<Option<Option<u32>>> = const { std::cell::Cell::new(None) };
}

/// Events kept for a drain that never comes (nobody drains while planning
/// without a sink): past this they are counted and dropped.
const BUFFERED: usize = 10_000;

impl PluginEvents {
    pub fn set_sink(&self, sink: Option<EventSink>) {
        *self.sink.lock().unwrap_or_else(|e| e.into_inner()) = sink;
    }

    /// The stream time that events emitted from now on are stamped with.
    pub fn set_time(&self, t: f64) {
        self.now.store(t.to_bits(), Ordering::Relaxed);
    }

    pub fn time(&self) -> f64 {
        f64::from_bits(self.now.load(Ordering::Relaxed))
    }

    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// The next number of the run's one event order.
    pub fn next_seq(&self) -> u64 {
        self.seq.fetch_add(1, Ordering::Relaxed)
    }

    /// The node that events emitted from now on are stamped with.
    /// Runs `f` (a plugin call, on the instance's thread) with the events it
    /// emits there attributed to node `uid`, whatever the loop serves
    /// meanwhile: a policy that thinks while the robot moves emits for its own
    /// action, not for the node the loop is at when the event comes.
    pub fn serving_call<R>(uid: Option<u32>, f: impl FnOnce() -> R) -> R {
        struct Reset(Option<Option<u32>>);
        impl Drop for Reset {
            fn drop(&mut self) {
                CALL_UID.with(|c| c.set(self.0));
            }
        }
        let _reset = Reset(CALL_UID.with(|c| c.replace(Some(uid))));
        f()
    }

    pub fn serve(&self, uid: Option<u32>) {
        self.serving
            .store(uid.map_or(0, |u| u.saturating_add(1)), Ordering::Relaxed);
    }

    /// Holds events in the buffer for the executor (during a run) or not.
    pub fn hold(&self, on: bool) {
        self.hold.store(on, Ordering::Relaxed);
    }

    fn push(&self, mut e: PluginEvent) {
        e.seq = self.next_seq();
        e.uid = CALL_UID
            .with(|c| c.get())
            .unwrap_or_else(|| self.serving.load(Ordering::Relaxed).checked_sub(1));
        let sink = if self.hold.load(Ordering::Relaxed) {
            None
        } else {
            self.sink.lock().unwrap_or_else(|e| e.into_inner()).clone()
        };
        if let Some(sink) = sink {
            return sink(e);
        }
        let mut b = self.buffer.lock().unwrap_or_else(|e| e.into_inner());
        if b.len() < BUFFERED {
            b.push(e);
        } else {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    pub fn drain(&self) -> Vec<PluginEvent> {
        std::mem::take(&mut *self.buffer.lock().unwrap_or_else(|e| e.into_inner()))
    }
}

#[derive(Clone)]
pub struct ConsoleHost {
    plugin: String,
    instance: Option<String>,
    events: Arc<PluginEvents>,
    llm: Option<Arc<dyn LlmService>>,
}

impl ConsoleHost {
    pub fn new(
        plugin: &str,
        instance: Option<&str>,
        events: Arc<PluginEvents>,
        llm: Option<Arc<dyn LlmService>>,
    ) -> ConsoleHost {
        ConsoleHost {
            plugin: plugin.to_string(),
            instance: instance.map(str::to_string),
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
        let message = moa_plugin_api::diagnostics::cut(message.as_str(), MAX_PLUGIN_TEXT);
        match level {
            LogLevel::Error => tracing::error!(target: "plugin", plugin, "{message}"),
            LogLevel::Warn => tracing::warn!(target: "plugin", plugin, "{message}"),
            LogLevel::Info => tracing::info!(target: "plugin", plugin, "{message}"),
            LogLevel::Debug => tracing::debug!(target: "plugin", plugin, "{message}"),
        }
    }

    fn emit(&self, kind: RStr<'_>, payload_json: RStr<'_>) {
        // A payload that is not JSON is kept as text rather than dropped; a
        // payload over the bound is kept as its cut text.
        let text = payload_json.as_str();
        let payload = match serde_json::from_str(text) {
            Ok(v) if text.len() <= MAX_PLUGIN_TEXT => v,
            _ => serde_json::Value::String(
                moa_plugin_api::diagnostics::cut(text, MAX_PLUGIN_TEXT).into_owned(),
            ),
        };
        self.events.push(PluginEvent {
            t: self.events.time(),
            plugin: self.plugin.clone(),
            instance: self.instance.clone(),
            uid: None,
            kind: kind.to_string(),
            payload,
            seq: 0,
        });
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
            Ok(mut r) => {
                r.purpose = Some(format!("plugin {}", self.plugin));
                r
            }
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

/// `{"messages": [{"role", "content" | "parts"}], "temperature"?, "max_tokens"?,
/// "json_schema"?}` → a request. `parts` carries images for VLM checkers:
/// `{"type": "text", "text"}` or `{"type": "image", "mime": "image/png", "base64"}`.
fn parse_request(json: &str) -> Result<Request, String> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Msg {
        role: Role,
        content: Option<String>,
        parts: Option<Vec<Part>>,
    }
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Req {
        messages: Vec<Msg>,
        temperature: Option<f64>,
        max_tokens: Option<u32>,
        json_schema: Option<serde_json::Value>,
    }
    let r: Req = serde_json::from_str(json).map_err(|e| e.to_string())?;
    let messages = r
        .messages
        .into_iter()
        .enumerate()
        .map(|(k, m)| match (m.content, m.parts) {
            (Some(text), None) => Ok(Message::text(m.role, text)),
            (None, Some(parts)) => {
                for (j, part) in parts.iter().enumerate() {
                    if let Part::Image { mime, base64 } = part {
                        let at = format!("messages[{k}].parts[{j}]");
                        if !mime.starts_with("image/") {
                            return Err(format!("{at}: mime {mime:?} is not an image type"));
                        }
                        BASE64
                            .decode(base64)
                            .map_err(|e| format!("{at}: the image is not base64: {e}"))?;
                    }
                }
                Ok(Message {
                    role: m.role,
                    parts,
                })
            }
            _ => Err(format!(
                "messages[{k}]: give exactly one of \"content\" (text) or \"parts\""
            )),
        })
        .collect::<Result<Vec<_>, String>>()?;
    if let Some(schema) = &r.json_schema {
        if !schema.is_object() {
            return Err("json_schema must be a JSON Schema object".into());
        }
    }
    Ok(Request {
        messages,
        temperature: r.temperature,
        max_tokens: r.max_tokens,
        json_schema: r.json_schema,
        grammar: None,
        purpose: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn event(t: f64) -> PluginEvent {
        PluginEvent {
            t,
            plugin: "p".into(),
            instance: None,
            uid: None,
            kind: "k".into(),
            payload: serde_json::Value::Null,
            seq: 0,
        }
    }

    #[test]
    fn undrained_plugin_events_are_bounded_and_a_sink_gets_them_stamped() {
        let events = PluginEvents::default();
        for k in 0..BUFFERED + 5 {
            events.push(event(k as f64));
        }
        assert_eq!(events.drain().len(), BUFFERED);
        assert_eq!(events.dropped(), 5);
        let got = Arc::new(Mutex::new(Vec::new()));
        let g = got.clone();
        events.set_sink(Some(Arc::new(move |e| g.lock().unwrap().push(e))));
        events.set_time(2.5);
        let host = ConsoleHost::new("p", Some("robot"), Arc::new(events), None);
        host.emit("moved".into(), r#"{"x": 1}"#.into());
        let got = got.lock().unwrap();
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].t, 2.5);
        assert_eq!(got[0].instance.as_deref(), Some("robot"));
        assert_eq!(got[0].payload["x"], 1);
        assert!(
            host.events.drain().is_empty(),
            "nothing buffered once a sink is set"
        );
    }

    #[test]
    fn text_messages_parse_as_before() {
        let r = parse_request(
            r#"{"messages": [{"role": "user", "content": "hi"}], "temperature": 0.5}"#,
        )
        .unwrap();
        assert_eq!(r.messages, vec![Message::text(Role::User, "hi")]);
        assert_eq!(r.temperature, Some(0.5));
        assert!(r.json_schema.is_none());
    }

    #[test]
    fn image_parts_and_a_schema_reach_the_request() {
        let r = parse_request(
            r#"{"messages": [{"role": "user", "parts": [
                {"type": "text", "text": "before, after"},
                {"type": "image", "mime": "image/png", "base64": "iVBORw0KGgo="},
                {"type": "image", "mime": "image/png", "base64": "iVBORw0KGgo="}]}],
               "json_schema": {"type": "object"}}"#,
        )
        .unwrap();
        assert_eq!(r.messages[0].parts.len(), 3);
        assert!(matches!(&r.messages[0].parts[1], Part::Image { mime, .. } if mime == "image/png"));
        assert_eq!(r.json_schema, Some(serde_json::json!({"type": "object"})));
    }

    #[test]
    fn bad_messages_name_their_place() {
        for (json, says) in [
            (
                r#"{"messages": [{"role": "user"}]}"#,
                "messages[0]: give exactly one",
            ),
            (
                r#"{"messages": [{"role": "user", "content": "a", "parts": []}]}"#,
                "messages[0]: give exactly one",
            ),
            (
                r#"{"messages": [{"role": "user", "parts": [{"type": "image", "mime": "text/plain", "base64": "AA=="}]}]}"#,
                "messages[0].parts[0]: mime",
            ),
            (
                r#"{"messages": [{"role": "user", "parts": [{"type": "image", "mime": "image/png", "base64": "not base64!"}]}]}"#,
                "messages[0].parts[0]: the image is not base64",
            ),
            (
                r#"{"messages": [], "json_schema": "object"}"#,
                "json_schema must be",
            ),
            (r#"{"messages": [], "tools": []}"#, "unknown field `tools`"),
        ] {
            let e = parse_request(json).expect_err(json);
            assert!(e.contains(says), "{json}: {e}");
        }
    }
}
