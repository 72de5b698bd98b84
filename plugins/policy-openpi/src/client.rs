//! One websocket connection to an openpi policy server, driven from the
//! plugin's calls on a runtime of its own. The server speaks first (its
//! metadata), then strictly one reply per request, with no request ids: a
//! request that times out drops the connection, so a late reply can never be
//! read as the answer to the next observation.

use crate::wire;
use futures_util::{SinkExt, StreamExt};
use rmpv::Value;
use std::time::Duration;
use tokio::net::TcpStream;
use tokio::runtime::Runtime;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

type Socket = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// The most a reply may weigh (a [50, 32] float64 chunk is 13 KB).
const MAX_REPLY: usize = 16 << 20;

pub struct Client {
    rt: Runtime,
    url: String,
    api_key: Option<String>,
    timeout: Duration,
    socket: Option<Socket>,
    /// The server's metadata frame of the current connection.
    pub metadata: Value,
    /// The most msgpack values one reply may hold.
    pub max_items: usize,
}

/// The last line of a Python traceback: the exception.
fn last_line(text: &str) -> &str {
    text.lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or(text)
        .trim()
}

impl Client {
    pub fn new(url: &str, api_key: Option<String>, timeout: Duration) -> Result<Client, String> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| format!("cannot start the client's runtime: {e}"))?;
        Ok(Client {
            rt,
            url: url.to_string(),
            api_key,
            timeout,
            socket: None,
            metadata: Value::Nil,
            max_items: wire::MAX_ITEMS,
        })
    }

    pub fn is_connected(&self) -> bool {
        self.socket.is_some()
    }

    /// `GET /healthz` on the server's HTTP port: readiness before a connect.
    pub fn healthz(&self) -> Result<(), String> {
        let rest = self
            .url
            .strip_prefix("ws://")
            .ok_or_else(|| format!("{}: only ws:// URLs are supported", self.url))?;
        let host = rest.split('/').next().unwrap_or(rest).to_string();
        let timeout = self.timeout;
        self.rt.block_on(async move {
            use tokio::io::{AsyncReadExt, AsyncWriteExt};
            let work = async {
                let mut s = TcpStream::connect(&host).await.map_err(|e| e.to_string())?;
                let req =
                    format!("GET /healthz HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n");
                s.write_all(req.as_bytes())
                    .await
                    .map_err(|e| e.to_string())?;
                let mut head = vec![0u8; 256];
                let n = s.read(&mut head).await.map_err(|e| e.to_string())?;
                let text = String::from_utf8_lossy(&head[..n]).to_string();
                let status = text.lines().next().unwrap_or_default().to_string();
                if status.split_whitespace().nth(1) == Some("200") {
                    Ok(())
                } else {
                    Err(format!("GET /healthz answered {status:?}"))
                }
            };
            match tokio::time::timeout(timeout, work).await {
                Ok(r) => r,
                Err(_) => Err(format!("GET /healthz: no answer within {timeout:?}")),
            }
        })
    }

    /// Opens the connection and reads the metadata frame.
    pub fn connect(&mut self) -> Result<(), String> {
        self.socket = None;
        let mut request = self
            .url
            .as_str()
            .into_client_request()
            .map_err(|e| format!("{}: {e}", self.url))?;
        if let Some(key) = &self.api_key {
            let value = format!("Api-Key {key}")
                .parse()
                .map_err(|_| "the API key is not a valid header value".to_string())?;
            request.headers_mut().insert("Authorization", value);
        }
        let config = WebSocketConfig::default()
            .max_message_size(Some(MAX_REPLY))
            .max_frame_size(Some(MAX_REPLY));
        let (timeout, max_items) = (self.timeout, self.max_items);
        let url = self.url.clone();
        let (socket, metadata) = self.rt.block_on(async move {
            let (mut ws, _) = tokio::time::timeout(
                timeout,
                tokio_tungstenite::connect_async_with_config(request, Some(config), false),
            )
            .await
            .map_err(|_| format!("{url}: no connection within {timeout:?}"))?
            .map_err(|e| format!("{url}: {e}"))?;
            let first = tokio::time::timeout(timeout, read_reply(&mut ws, max_items))
                .await
                .map_err(|_| format!("{url}: no metadata frame within {timeout:?}"))??;
            Ok::<_, String>((ws, first))
        })?;
        self.socket = Some(socket);
        self.metadata = metadata;
        Ok(())
    }

    /// Sends one observation and reads its reply. Any failure drops the connection.
    pub fn infer(&mut self, observation: &Value) -> Result<Value, String> {
        let Some(mut ws) = self.socket.take() else {
            return Err("not connected".into());
        };
        let bytes = wire::encode(observation);
        let (timeout, max_items) = (self.timeout, self.max_items);
        let result = self.rt.block_on(async {
            // One reply per request: a frame that is already there answers
            // nothing asked, and would be taken for this observation's answer.
            if let Some(what) = unsolicited(&mut ws).await {
                return Err(format!(
                    "{what} with no request outstanding; the connection was dropped so it cannot answer the next observation"
                ));
            }
            let exchange = async {
                ws.send(Message::binary(bytes))
                    .await
                    .map_err(|e| format!("send: {e}"))?;
                read_reply(&mut ws, max_items).await
            };
            match tokio::time::timeout(timeout, exchange).await {
                Ok(r) => r,
                Err(_) => Err(format!(
                    "no reply within {timeout:?}; the connection was dropped so a late reply cannot answer the next observation"
                )),
            }
        });
        if result.is_ok() {
            self.socket = Some(ws);
        }
        result
    }

    pub fn close(&mut self) {
        if let Some(mut ws) = self.socket.take() {
            let _ = self.rt.block_on(async {
                tokio::time::timeout(Duration::from_millis(200), ws.close(None)).await
            });
        }
    }
}

/// What the server sent unasked, if anything is waiting: the stream is polled
/// without waiting, once before and once after the runtime has looked at the
/// socket (`yield_now` lets the I/O driver run).
async fn unsolicited(ws: &mut Socket) -> Option<String> {
    use futures_util::FutureExt;
    for _ in 0..2 {
        loop {
            match ws.next().now_or_never() {
                None => break,
                Some(Some(Ok(Message::Ping(_) | Message::Pong(_) | Message::Frame(_)))) => {}
                Some(Some(Ok(Message::Binary(b)))) => {
                    return Some(format!("the server sent a {}-byte frame", b.len()))
                }
                Some(Some(Ok(Message::Text(_)))) => {
                    return Some("the server sent a text frame".into())
                }
                Some(Some(Ok(Message::Close(_))) | None) => {
                    return Some("the server closed the connection".into())
                }
                Some(Some(Err(e))) => return Some(format!("the connection broke ({e})")),
            }
        }
        tokio::task::yield_now().await;
    }
    None
}

/// The next binary frame as msgpack; a text frame is the server's traceback.
async fn read_reply(ws: &mut Socket, max_items: usize) -> Result<Value, String> {
    loop {
        match ws.next().await {
            Some(Ok(Message::Binary(b))) => return wire::decode(&b, max_items),
            Some(Ok(Message::Text(t))) => {
                return Err(format!("the server failed: {}", last_line(t.as_str())))
            }
            Some(Ok(Message::Close(frame))) => {
                return Err(match frame {
                    Some(f) => format!(
                        "the server closed the connection ({}: {})",
                        u16::from(f.code),
                        f.reason
                    ),
                    None => "the server closed the connection".into(),
                })
            }
            // Pings are answered by the library as the stream is read.
            Some(Ok(_)) => continue,
            Some(Err(e)) => return Err(format!("the connection broke: {e}")),
            None => return Err("the server closed the connection".into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::last_line;

    #[test]
    fn a_traceback_is_told_by_its_last_line() {
        let tb = "Traceback (most recent call last):\n  File \"x.py\", line 3, in infer\n    raise ValueError('bad state')\nValueError: bad state\n";
        assert_eq!(last_line(tb), "ValueError: bad state");
    }
}
