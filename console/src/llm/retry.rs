//! Retries with exponential backoff for transient failures (429, 5xx, timeouts).

use super::LlmError;
use std::time::Duration;

#[derive(Debug, Clone, Copy)]
pub struct RetryPolicy {
    /// Attempts after the first.
    pub retries: u32,
    /// Wait before the first retry; doubled each time, capped at 30 s.
    pub backoff: Duration,
}

impl Default for RetryPolicy {
    fn default() -> Self {
        RetryPolicy {
            retries: 3,
            backoff: Duration::from_millis(500),
        }
    }
}

impl RetryPolicy {
    /// Runs `attempt` until it succeeds, fails for good, or the retries are spent.
    /// `attempt` gets the attempt number (1-based) and may return a server-asked wait
    /// (Retry-After) with its error.
    pub fn run<T>(
        &self,
        provider: &str,
        mut attempt: impl FnMut(u32) -> Result<T, (LlmError, Option<Duration>)>,
    ) -> Result<(T, u32), LlmError> {
        let mut wait = self.backoff;
        for n in 1.. {
            match attempt(n) {
                Ok(v) => return Ok((v, n)),
                Err((e, _)) if !e.is_transient() => return Err(e),
                Err((e, asked)) => {
                    if n > self.retries {
                        return Err(if self.retries == 0 {
                            e
                        } else {
                            LlmError::GaveUp {
                                provider: provider.into(),
                                attempts: n,
                                last: Box::new(e),
                            }
                        });
                    }
                    let pause = asked.unwrap_or(wait).min(Duration::from_secs(30));
                    tracing::warn!(
                        provider,
                        attempt = n,
                        ?pause,
                        "LLM call failed, retrying: {e}"
                    );
                    std::thread::sleep(pause);
                    wait = (wait * 2).min(Duration::from_secs(30));
                }
            }
        }
        unreachable!("the loop returns")
    }
}
