//! The models of a session by name, every exchange recorded before its reply is
//! used, and a memo of a killed session's exchanges so that a resumed session
//! re-runs to where it stopped without calling any model again.

use super::{Exchange, InFlight, LlmError, Progress, Provider, Reply, Request};
use crate::cancel::CancelToken;
use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// What the planner, the experts and plugins call.
pub trait LlmService: Send + Sync {
    fn complete(&self, model: &str, request: &Request) -> Result<Reply, LlmError>;
}

type Recorder = Box<dyn Fn(&Exchange) -> Result<(), String> + Send + Sync>;
type Observer = Box<dyn Fn(CallReport<'_>) + Send + Sync>;

/// Where a call is when the observer hears of it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CallStage {
    /// A live call goes to its provider (not said of a memoized one).
    Started,
    /// Answered, failed, or answered from a recording.
    Ended,
}

/// What the router tells its observer about each call.
#[derive(Debug, Clone, Copy)]
pub struct CallReport<'a> {
    /// The call's number in this session, from 1; its start and end share it.
    pub call: u64,
    pub stage: CallStage,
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
    in_flight: InFlight,
    calls: AtomicU64,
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
            in_flight: InFlight::default(),
            calls: AtomicU64::new(0),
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

    /// Live calls are listed in `in_flight` while they last (the frontends'
    /// progress lines).
    pub fn with_in_flight(mut self, in_flight: InFlight) -> Self {
        self.in_flight = in_flight;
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
        progress: Arc<Progress>,
    ) -> Result<Reply, LlmError> {
        let Some(cancel) = &self.cancel else {
            return provider.complete_with(request, &progress);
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
                let _ = tx.send(p.complete_with(&r, &progress));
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
        let call = self.calls.fetch_add(1, Ordering::Relaxed) + 1;
        let base = CallReport {
            call,
            stage: CallStage::Ended,
            model,
            request,
            reply: None,
            error: None,
            memoized: false,
        };
        {
            let mut memo = self.memo.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(front) = memo.front() {
                if front.model == model && front.request.same_call(request) {
                    let reply = memo.pop_front().expect("front exists").reply;
                    drop(memo);
                    self.observe(CallReport {
                        reply: Some(&reply),
                        memoized: true,
                        ..base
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
                crate::text::did_you_mean(model, self.providers.keys().map(String::as_str))
            ))
        })?;
        let purpose = request.purpose.as_deref().unwrap_or_default();
        let live = self.in_flight.register(call, model, purpose);
        self.observe(CallReport {
            stage: CallStage::Started,
            ..base
        });
        // A server that echoes the key (in an error, or in its reply) echoes
        // it to no one: not the planner, the record, a stream or a monitor.
        let reply = self
            .call_provider(model, provider, request, live.progress.clone())
            .map(|mut r| {
                r.text = crate::secrets::redact(&r.text).into_owned();
                r.model = crate::secrets::redact(&r.model).into_owned();
                r
            })
            .map_err(LlmError::redacted);
        drop(live);
        let reply = match reply {
            Ok(r) => r,
            Err(e) => {
                self.observe(CallReport {
                    error: Some(&e),
                    ..base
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
            reply: Some(&reply),
            ..base
        });
        Ok(reply)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::mpsc;

    /// Says it decoded 7 tokens, then waits to be let go.
    struct Slow {
        go: Mutex<mpsc::Receiver<()>>,
    }

    impl Provider for Slow {
        fn name(&self) -> &str {
            "slow"
        }
        fn complete_with(&self, _: &Request, progress: &Progress) -> Result<Reply, LlmError> {
            progress.set_tokens(7);
            let _ = self.go.lock().unwrap().recv();
            Ok(Reply {
                text: "done".into(),
                model: "slow".into(),
                prompt_tokens: None,
                completion_tokens: Some(7),
                latency_ms: 1.0,
                attempts: 1,
                first_token_ms: None,
            })
        }
    }

    #[test]
    fn a_live_call_is_started_listed_with_its_tokens_then_ended() {
        let (go, rx) = mpsc::channel();
        let providers: BTreeMap<String, Arc<dyn Provider>> = [(
            "m".to_string(),
            Arc::new(Slow { go: Mutex::new(rx) }) as Arc<dyn Provider>,
        )]
        .into();
        let live = InFlight::default();
        let seen = Arc::new(Mutex::new(Vec::new()));
        let log = seen.clone();
        let router = Arc::new(
            Router::new(providers)
                .with_in_flight(live.clone())
                .with_observer(move |r| log.lock().unwrap().push((r.call, r.stage))),
        );
        let r = router.clone();
        let call = std::thread::spawn(move || {
            let mut req = Request::user("hi");
            req.purpose = Some("generate".into());
            r.complete("m", &req)
        });
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        let view = loop {
            match live.snapshot().first() {
                Some(v) if v.tokens == 7 => break v.clone(),
                _ if std::time::Instant::now() > deadline => panic!("the call never showed"),
                _ => std::thread::sleep(std::time::Duration::from_millis(5)),
            }
        };
        assert_eq!(
            (view.call, view.model.as_str(), view.purpose.as_str()),
            (1, "m", "generate")
        );
        assert_eq!(*seen.lock().unwrap(), [(1, CallStage::Started)]);
        go.send(()).unwrap();
        assert_eq!(call.join().unwrap().unwrap().text, "done");
        assert!(
            live.snapshot().is_empty(),
            "an ended call is no longer listed"
        );
        assert_eq!(
            *seen.lock().unwrap(),
            [(1, CallStage::Started), (1, CallStage::Ended)]
        );
    }
}
