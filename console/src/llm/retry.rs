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

/// The longest pause between attempts, whatever the backoff or the server asks.
pub const MAX_PAUSE: Duration = Duration::from_secs(30);

/// The wait a `Retry-After` header asks for, in seconds: a negative, non-finite
/// or unreadable value is ignored (the backoff applies), a huge one is cut to
/// `MAX_PAUSE`. (`Duration::from_secs_f64` panics on what a server may send.)
pub fn server_wait(header: &str) -> Option<Duration> {
    let s: f64 = header.trim().parse().ok()?;
    if !(s.is_finite() && s >= 0.0) {
        return None;
    }
    Some(Duration::from_secs_f64(s.min(MAX_PAUSE.as_secs_f64())))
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
                    let pause = asked.unwrap_or(wait).min(MAX_PAUSE);
                    tracing::warn!(
                        provider,
                        attempt = n,
                        ?pause,
                        "LLM call failed, retrying: {e}"
                    );
                    std::thread::sleep(pause);
                    wait = wait.saturating_mul(2).min(MAX_PAUSE);
                }
            }
        }
        unreachable!("the loop returns")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn what_a_server_asks_is_clamped_or_ignored_never_a_panic() {
        assert_eq!(server_wait("2"), Some(Duration::from_secs(2)));
        assert_eq!(server_wait(" 0.5 "), Some(Duration::from_millis(500)));
        assert_eq!(server_wait("1e300"), Some(MAX_PAUSE));
        for bad in [
            "-1",
            "NaN",
            "inf",
            "-inf",
            "Wed, 21 Oct 2015 07:28:00 GMT",
            "",
        ] {
            assert_eq!(server_wait(bad), None, "{bad}");
        }
    }

    #[test]
    fn a_huge_backoff_saturates_instead_of_overflowing() {
        let policy = RetryPolicy {
            retries: 3,
            backoff: Duration::from_secs(10u64.pow(19)),
        };
        let (v, attempts) = policy
            .run("p", |n| {
                if n < 3 {
                    Err((
                        LlmError::Timeout {
                            provider: "p".into(),
                            timeout: Duration::from_secs(1),
                        },
                        Some(Duration::ZERO),
                    ))
                } else {
                    Ok(n)
                }
            })
            .unwrap();
        assert_eq!((v, attempts), (3, 3));
    }
}
