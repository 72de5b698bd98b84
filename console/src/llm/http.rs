//! The HTTP half both server providers share: one blocking client with the
//! call timeout, a JSON POST, and errors that say what happened (status and body
//! start, timeout, connection refused, garbled JSON) with any Retry-After.

use super::{body_excerpt, LlmError};
use serde_json::Value;
use std::time::Duration;

/// The largest reply body read (a chat completion is kilobytes; a server that
/// sends a gigabyte is refused, not buffered).
pub const MAX_REPLY_BYTES: u64 = 16 << 20;

/// Reads at most `limit` bytes of `r`, giving up at `deadline` (`Err(None)`).
/// A blocking read may overrun the deadline by one read's timeout (the
/// client's, the same length), never more.
fn read_until(
    mut r: impl std::io::Read,
    deadline: std::time::Instant,
    limit: u64,
) -> Result<Vec<u8>, Option<std::io::Error>> {
    let mut bytes = Vec::new();
    let mut buf = [0u8; 16 * 1024];
    loop {
        if std::time::Instant::now() >= deadline {
            return Err(None);
        }
        match r.read(&mut buf) {
            Ok(0) => return Ok(bytes),
            Ok(n) => {
                bytes.extend_from_slice(&buf[..n]);
                if bytes.len() as u64 >= limit {
                    return Ok(bytes);
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => return Err(None),
            Err(e) => return Err(Some(e)),
        }
    }
}

/// An attempt's failure, with the wait the server asked for (429 Retry-After).
pub(super) type AttemptError = (LlmError, Option<Duration>);

pub(super) struct HttpJson {
    pub name: String,
    pub timeout: Duration,
    client: reqwest::blocking::Client,
}

impl HttpJson {
    pub fn new(name: &str, timeout: Duration) -> Result<HttpJson, LlmError> {
        let client = reqwest::blocking::Client::builder()
            .timeout(timeout)
            .build()
            .map_err(|e| LlmError::Config(format!("{name}: cannot build the HTTP client: {e}")))?;
        Ok(HttpJson {
            name: name.into(),
            timeout,
            client,
        })
    }

    pub fn garbled(&self, message: String) -> AttemptError {
        (
            LlmError::Garbled {
                provider: self.name.clone(),
                message,
            },
            None,
        )
    }

    fn too_large(&self) -> AttemptError {
        self.garbled(format!(
            "the reply is over {} MiB; refused unread",
            MAX_REPLY_BYTES >> 20
        ))
    }

    /// POSTs `body` with the `auth` header (name, value), and parses a 2xx reply.
    pub fn post(
        &self,
        url: &str,
        auth: Option<(&str, String)>,
        body: &Value,
    ) -> Result<Value, AttemptError> {
        // The timeout bounds the whole exchange: reqwest's bounds each read,
        // and a server that trickles a byte at a time would never be done.
        let deadline = std::time::Instant::now() + self.timeout;
        let mut rb = self.client.post(url).json(body);
        if let Some((header, value)) = auth {
            rb = rb.header(header, value);
        }
        let resp = rb
            .send()
            .map_err(|e| (self.transport_error(e, url), None))?;
        let status = resp.status().as_u16();
        let retry_after = resp
            .headers()
            .get(reqwest::header::RETRY_AFTER)
            .and_then(|v| v.to_str().ok())
            .and_then(super::retry::server_wait);
        if resp.content_length().is_some_and(|n| n > MAX_REPLY_BYTES) {
            return Err(self.too_large());
        }
        let bytes = read_until(resp, deadline, MAX_REPLY_BYTES + 1).map_err(|e| {
            let error = match e {
                None => LlmError::Timeout {
                    provider: self.name.clone(),
                    timeout: self.timeout,
                },
                Some(e) => LlmError::Connect {
                    provider: self.name.clone(),
                    message: format!("reading the reply: {e}"),
                },
            };
            (error, None)
        })?;
        if bytes.len() as u64 > MAX_REPLY_BYTES {
            return Err(self.too_large());
        }
        reply_json(&self.name, status, &bytes).map_err(|e| {
            let wait = matches!(e, LlmError::Http { .. })
                .then_some(retry_after)
                .flatten();
            (e, wait)
        })
    }

    fn transport_error(&self, e: reqwest::Error, url: &str) -> LlmError {
        if e.is_timeout() {
            return LlmError::Timeout {
                provider: self.name.clone(),
                timeout: self.timeout,
            };
        }
        // The error chain without the URL's path and query (where some APIs put
        // keys): the server is named by its origin.
        let e = e.without_url();
        let origin = reqwest::Url::parse(url)
            .map(|u| u.origin().ascii_serialization())
            .unwrap_or_default();
        let mut message = format!("{origin}: {e}");
        let mut src = std::error::Error::source(&e);
        while let Some(s) = src {
            message = format!("{message}: {s}");
            src = s.source();
        }
        LlmError::Connect {
            provider: self.name.clone(),
            message,
        }
    }
}

/// A reply as the providers read it: a 2xx body parsed as JSON; any other status
/// as an HTTP error with the body's start.
pub fn reply_json(provider: &str, status: u16, body: &[u8]) -> Result<Value, LlmError> {
    if !(200..300).contains(&status) {
        return Err(LlmError::Http {
            provider: provider.to_string(),
            status,
            body: body_excerpt(body, 300),
        });
    }
    serde_json::from_slice(body).map_err(|e| LlmError::Garbled {
        provider: provider.to_string(),
        message: format!("{e}: {}", body_excerpt(body, 200)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_error_body_is_one_escaped_line_or_its_size_when_it_is_not_text() {
        let gzip = [
            0x1f, 0x8b, 0x08, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x03, 0xff,
        ];
        let e = reply_json("p", 502, &gzip).unwrap_err().to_string();
        assert_eq!(e, "p: HTTP 502: (11 bytes that are not text)");
        let e = reply_json("p", 401, b"bad\n\x1b[2Jkey")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "p: HTTP 401: (11 bytes that are not text)");
        let e = reply_json("p", 401, "bad key\nsee docs \u{202e}".as_bytes())
            .unwrap_err()
            .to_string();
        assert_eq!(e, "p: HTTP 401: bad key see docs \\u{202e}");
    }
}
