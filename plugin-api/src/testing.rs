//! A fake host for plugin authors' unit tests: records what the plugin logs and
//! emits; the LLM service answers `NotConfigured` unless a reply is scripted.

use crate::abi::{HostBox, HostServices, HostServices_TO};
use crate::error::{ErrorKind, PluginError};
use crate::types::LogLevel;
use abi_stable::sabi_trait::TD_Opaque;
use abi_stable::std_types::{RArc, RErr, ROk, RResult, RStr, RString};
use std::sync::{Arc, Mutex};

#[derive(Debug, Default)]
pub struct Recorded {
    pub logs: Vec<(LogLevel, String)>,
    pub events: Vec<(String, String)>,
    pub llm_requests: Vec<(String, String)>,
}

#[derive(Clone, Default)]
pub struct FakeHost {
    pub recorded: Arc<Mutex<Recorded>>,
    /// When set, every `llm` call gets this reply.
    pub llm_reply: Option<String>,
}

impl FakeHost {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn boxed(&self) -> HostBox {
        HostServices_TO::from_ptr(RArc::new(self.clone()), TD_Opaque)
    }

    pub fn host(&self) -> crate::Host {
        crate::Host::new(self.boxed())
    }
}

impl HostServices for FakeHost {
    fn log(&self, level: LogLevel, message: RStr<'_>) {
        if let Ok(mut r) = self.recorded.lock() {
            r.logs.push((level, message.to_string()));
        }
    }

    fn emit(&self, kind: RStr<'_>, payload_json: RStr<'_>) {
        if let Ok(mut r) = self.recorded.lock() {
            r.events.push((kind.to_string(), payload_json.to_string()));
        }
    }

    fn llm(&self, model: RStr<'_>, request_json: RStr<'_>) -> RResult<RString, PluginError> {
        if let Ok(mut r) = self.recorded.lock() {
            r.llm_requests
                .push((model.to_string(), request_json.to_string()));
        }
        match &self.llm_reply {
            Some(reply) => ROk(RString::from(reply.as_str())),
            None => RErr(PluginError::new(
                ErrorKind::NotConfigured,
                "the fake host has no LLM reply scripted",
            )),
        }
    }
}
