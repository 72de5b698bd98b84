//! The model calls in flight, as a frontend shows them while they last: who was
//! called for what, for how long, the tokens decoded so far (streamed or
//! embedded calls) and the attempt. Providers write their counters; frontends
//! read a snapshot on their own clock, so a call costs no event per token.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What a provider tells about the call it is making.
#[derive(Debug, Default)]
pub struct Progress {
    tokens: AtomicU64,
    attempt: AtomicU32,
}

impl Progress {
    /// Tokens decoded so far.
    pub fn set_tokens(&self, n: u64) {
        self.tokens.store(n, Ordering::Relaxed);
    }

    /// The attempt under way, 1 for the first.
    pub fn set_attempt(&self, n: u32) {
        self.attempt.store(n, Ordering::Relaxed);
    }

    pub fn tokens(&self) -> u64 {
        self.tokens.load(Ordering::Relaxed)
    }

    pub fn attempt(&self) -> u32 {
        self.attempt.load(Ordering::Relaxed).max(1)
    }
}

struct Entry {
    model: String,
    purpose: String,
    started: Instant,
    progress: Arc<Progress>,
}

/// The live calls of a session, by call number.
#[derive(Clone, Default)]
pub struct InFlight {
    calls: Arc<Mutex<BTreeMap<u64, Entry>>>,
}

/// One live call at the moment of a snapshot.
#[derive(Debug, Clone, PartialEq)]
pub struct CallView {
    pub call: u64,
    pub model: String,
    pub purpose: String,
    pub elapsed: Duration,
    /// Decoded so far; 0 where the provider does not say (a non-streamed HTTP call).
    pub tokens: u64,
    /// Attempts after the first.
    pub retries: u32,
}

impl CallView {
    /// Tokens per second so far, once there are tokens to count.
    pub fn tokens_per_s(&self) -> Option<f64> {
        let s = self.elapsed.as_secs_f64();
        (self.tokens > 0 && s > 0.0).then(|| self.tokens as f64 / s)
    }

    /// One line: `planner (drafting the tree) 12.3 s, 140 tokens, 11.4 tokens/s, retry 1`.
    pub fn line(&self) -> String {
        let mut s = format!(
            "{} ({}) {:.1} s",
            self.model,
            purpose_words(&self.purpose),
            self.elapsed.as_secs_f64()
        );
        if let Some(rate) = self.tokens_per_s() {
            let noun = if self.tokens == 1 { "token" } else { "tokens" };
            s += &format!(", {} {noun}, {rate:.1} tokens/s", self.tokens);
        }
        if self.retries > 0 {
            s += &format!(", retry {}", self.retries);
        }
        s
    }
}

/// What a call's purpose means to an operator.
fn purpose_words(purpose: &str) -> String {
    match purpose {
        "generate" => "drafting the tree".into(),
        "analyze" => "finding what is still open".into(),
        "update" => "updating the tree".into(),
        "" => "a call".into(),
        p => match p.strip_prefix("plugin ") {
            Some(plugin) => format!("for {plugin}"),
            None => p.to_string(),
        },
    }
}

/// Removes its call from the live set when the call ends, however it ends.
pub struct Registered {
    calls: Arc<Mutex<BTreeMap<u64, Entry>>>,
    call: u64,
    pub progress: Arc<Progress>,
}

impl Drop for Registered {
    fn drop(&mut self) {
        lock(&self.calls).remove(&self.call);
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl InFlight {
    pub fn register(&self, call: u64, model: &str, purpose: &str) -> Registered {
        let progress = Arc::new(Progress::default());
        lock(&self.calls).insert(
            call,
            Entry {
                model: model.to_string(),
                purpose: purpose.to_string(),
                started: Instant::now(),
                progress: progress.clone(),
            },
        );
        Registered {
            calls: self.calls.clone(),
            call,
            progress,
        }
    }

    /// The calls under way now, oldest first.
    pub fn snapshot(&self) -> Vec<CallView> {
        lock(&self.calls)
            .iter()
            .map(|(call, e)| CallView {
                call: *call,
                model: e.model.clone(),
                purpose: e.purpose.clone(),
                elapsed: e.started.elapsed(),
                tokens: e.progress.tokens(),
                retries: e.progress.attempt() - 1,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_call_is_listed_with_its_counters_until_it_ends() {
        let live = InFlight::default();
        let call = live.register(7, "planner", "generate");
        call.progress.set_tokens(40);
        call.progress.set_attempt(2);
        let views = live.snapshot();
        assert_eq!(views.len(), 1);
        assert_eq!(
            (views[0].call, views[0].tokens, views[0].retries),
            (7, 40, 1)
        );
        let line = views[0].line();
        assert!(line.starts_with("planner (drafting the tree) "), "{line}");
        assert!(
            line.contains("40 tokens") && line.ends_with("retry 1"),
            "{line}"
        );
        drop(call);
        assert!(live.snapshot().is_empty());
    }

    #[test]
    fn a_call_without_tokens_says_only_its_time() {
        let v = CallView {
            call: 1,
            model: "vlm".into(),
            purpose: "plugin checker-vlm".into(),
            elapsed: Duration::from_millis(2500),
            tokens: 0,
            retries: 0,
        };
        assert_eq!(v.line(), "vlm (for checker-vlm) 2.5 s");
    }
}
