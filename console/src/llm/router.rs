//! The models of a session by name, every exchange recorded before its reply is
//! used, and a memo of a killed session's exchanges so that a resumed session
//! re-runs to where it stopped without calling any model again.

use super::{Exchange, LlmError, Provider, Reply, Request};
use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Mutex};

/// What the planner, the experts and plugins call.
pub trait LlmService: Send + Sync {
    fn complete(&self, model: &str, request: &Request) -> Result<Reply, LlmError>;
}

type Recorder = Box<dyn Fn(&Exchange) -> Result<(), String> + Send + Sync>;

pub struct Router {
    providers: BTreeMap<String, Arc<dyn Provider>>,
    recorder: Option<Recorder>,
    memo: Mutex<VecDeque<Exchange>>,
    calls: Mutex<u64>,
}

impl Router {
    pub fn new(providers: BTreeMap<String, Arc<dyn Provider>>) -> Router {
        Router {
            providers,
            recorder: None,
            memo: Mutex::new(VecDeque::new()),
            calls: Mutex::new(0),
        }
    }

    /// Called with every live exchange; an error stops the call (nothing unrecorded is used).
    pub fn with_recorder(
        mut self,
        r: impl Fn(&Exchange) -> Result<(), String> + Send + Sync + 'static,
    ) -> Self {
        self.recorder = Some(Box::new(r));
        self
    }

    /// Exchanges of an earlier run of this session, answered in order while the
    /// requests match.
    pub fn with_memo(self, recorded: Vec<Exchange>) -> Self {
        *self.memo.lock().unwrap_or_else(|e| e.into_inner()) = recorded.into();
        self
    }

    /// Live calls made so far (memoized ones not counted).
    pub fn live_calls(&self) -> u64 {
        *self.calls.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.providers.keys().map(String::as_str)
    }
}

impl LlmService for Router {
    fn complete(&self, model: &str, request: &Request) -> Result<Reply, LlmError> {
        {
            let mut memo = self.memo.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(front) = memo.front() {
                if front.model == model && &front.request == request {
                    return Ok(memo.pop_front().expect("front exists").reply);
                }
                tracing::warn!(
                    model,
                    left = memo.len(),
                    "resumed session diverged from its recording; calling models live from here"
                );
                memo.clear();
            }
        }
        let provider = self.providers.get(model).ok_or_else(|| {
            LlmError::Config(format!(
                "no model '{model}' in the config{}",
                crate::bt::diagnostics::did_you_mean(
                    model,
                    self.providers.keys().map(String::as_str)
                )
            ))
        })?;
        let reply = provider.complete(request)?;
        *self.calls.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        if let Some(rec) = &self.recorder {
            rec(&Exchange {
                model: model.to_string(),
                request: request.clone(),
                reply: reply.clone(),
            })
            .map_err(|e| LlmError::Config(format!("cannot record the exchange: {e}")))?;
        }
        Ok(reply)
    }
}
