//! The models of a session by name, every exchange recorded before its reply is
//! used, and a memo of a killed session's exchanges so that a resumed session
//! re-runs to where it stopped without calling any model again.

use super::{Exchange, LlmError, Provider, Reply, Request};
use crate::cancel::CancelToken;
use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Mutex};

/// What the planner, the experts and plugins call.
pub trait LlmService: Send + Sync {
    fn complete(&self, model: &str, request: &Request) -> Result<Reply, LlmError>;
}

type Recorder = Box<dyn Fn(&Exchange) -> Result<(), String> + Send + Sync>;
type Observer = Box<dyn Fn(CallReport<'_>) + Send + Sync>;

/// What the router tells its observer about each call.
#[derive(Debug, Clone, Copy)]
pub struct CallReport<'a> {
    pub model: &'a str,
    pub request: &'a Request,
    pub reply: Option<&'a Reply>,
    pub error: Option<&'a LlmError>,
    /// Answered from a resumed session's recording.
    pub memoized: bool,
}

pub struct Router {
    providers: BTreeMap<String, Arc<dyn Provider>>,
    recorder: Option<Recorder>,
    observer: Option<Observer>,
    cancel: Option<CancelToken>,
    memo: Mutex<VecDeque<Exchange>>,
}

/// How often a cancellable call looks at its token.
const CANCEL_POLL: std::time::Duration = std::time::Duration::from_millis(20);

impl Router {
    pub fn new(providers: BTreeMap<String, Arc<dyn Provider>>) -> Router {
        Router {
            providers,
            recorder: None,
            observer: None,
            cancel: None,
            memo: Mutex::new(VecDeque::new()),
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

    /// Told of every call, memoized or live, answered or failed (LLM_CALL events).
    pub fn with_observer(mut self, o: impl Fn(CallReport<'_>) + Send + Sync + 'static) -> Self {
        self.observer = Some(Box::new(o));
        self
    }

    /// Calls give up as soon as `cancel` is set, even mid-request or during a
    /// retry's backoff (the provider's thread is left to finish on its own; its
    /// reply is neither recorded nor used).
    pub fn with_cancel(mut self, cancel: CancelToken) -> Self {
        self.cancel = Some(cancel);
        self
    }

    fn observe(&self, report: CallReport<'_>) {
        if let Some(o) = &self.observer {
            o(report);
        }
    }

    fn call_provider(
        &self,
        model: &str,
        provider: &Arc<dyn Provider>,
        request: &Request,
    ) -> Result<Reply, LlmError> {
        let Some(cancel) = &self.cancel else {
            return provider.complete(request);
        };
        let cancelled = || LlmError::Cancelled {
            model: model.to_string(),
        };
        if cancel.is_cancelled() {
            return Err(cancelled());
        }
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        let (p, r) = (provider.clone(), request.clone());
        std::thread::Builder::new()
            .name(format!("llm {model}"))
            .spawn(move || {
                let _ = tx.send(p.complete(&r));
            })
            .map_err(|e| LlmError::Config(format!("cannot start a thread for the call: {e}")))?;
        loop {
            match rx.recv_timeout(CANCEL_POLL) {
                Ok(r) => return r,
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) if cancel.is_cancelled() => {
                    tracing::warn!(
                        model,
                        "LLM call abandoned: the operator stopped the session"
                    );
                    return Err(cancelled());
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(LlmError::Config(format!(
                        "{model}: the call's thread ended without a reply"
                    )))
                }
            }
        }
    }

    /// Exchanges of an earlier run of this session, answered in order while the
    /// requests match.
    pub fn with_memo(self, recorded: Vec<Exchange>) -> Self {
        *self.memo.lock().unwrap_or_else(|e| e.into_inner()) = recorded.into();
        self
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
                if front.model == model && front.request.same_call(request) {
                    let reply = memo.pop_front().expect("front exists").reply;
                    drop(memo);
                    self.observe(CallReport {
                        model,
                        request,
                        reply: Some(&reply),
                        error: None,
                        memoized: true,
                    });
                    return Ok(reply);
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
        let reply = match self.call_provider(model, provider, request) {
            Ok(r) => r,
            Err(e) => {
                self.observe(CallReport {
                    model,
                    request,
                    reply: None,
                    error: Some(&e),
                    memoized: false,
                });
                return Err(e);
            }
        };
        if let Some(rec) = &self.recorder {
            rec(&Exchange {
                model: model.to_string(),
                request: request.clone(),
                reply: reply.clone(),
            })
            .map_err(|e| LlmError::Config(format!("cannot record the exchange: {e}")))?;
        }
        self.observe(CallReport {
            model,
            request,
            reply: Some(&reply),
            error: None,
            memoized: false,
        });
        Ok(reply)
    }
}
