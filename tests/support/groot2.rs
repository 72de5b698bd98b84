//! A Groot2 client (ZeroMQ REQ), as Groot2 asks a server: the console's own
//! (`monitor::groot2_client::wire`), with the fixed request id and panics a
//! test wants.

use moa_console::monitor::groot2_client::wire::Req;
use std::time::Duration;

/// A REQ client; each reply awaited at most 5 s.
pub struct Client {
    req: Req,
}

const TIMEOUT: Duration = Duration::from_secs(5);

impl Client {
    /// Connects, trying again for 30 s while nothing listens yet (as a
    /// ZeroMQ socket's connect does).
    pub fn connect(port: u16) -> Client {
        let addr = std::net::SocketAddr::from(([127, 0, 0, 1], port));
        let t0 = std::time::Instant::now();
        loop {
            match Req::connect(addr, TIMEOUT) {
                Ok(req) => return Client { req },
                Err(_) if t0.elapsed() < Duration::from_secs(30) => {
                    std::thread::sleep(Duration::from_millis(50));
                }
                Err(e) => panic!("no Groot2 server at {addr}: {e}"),
            }
        }
    }

    pub fn ask_raw(&mut self, frames: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        self.req
            .ask_raw(frames, TIMEOUT)
            .expect("a reply within 5 s")
    }

    pub fn ask(&mut self, letter: u8, payload: Option<&[u8]>) -> Vec<Vec<u8>> {
        let mut frames = vec![vec![2, letter, 0x44, 0x33, 0x22, 0x11]];
        frames.extend(payload.map(|p| p.to_vec()));
        self.ask_raw(frames)
    }

    /// HOOK_INSERT of one hook: `mode` 0 a breakpoint, 1 a replace hook.
    pub fn insert_hook(&mut self, uid: u32, position: u8, mode: u8, desired: &str) -> Vec<Vec<u8>> {
        let hook = serde_json::json!({
            "enabled": true, "uid": uid, "mode": mode, "once": false,
            "desired_status": desired, "position": position,
        });
        self.ask(b'I', Some(hook.to_string().as_bytes()))
    }

    /// BREAKPOINT_UNLOCK: go on (SKIPPED: tick the node) and remove it.
    pub fn unlock(&mut self, uid: u32, position: u8, desired: &str) -> Vec<Vec<u8>> {
        let j = serde_json::json!({
            "uid": uid, "position": position, "desired_status": desired, "remove_when_done": true,
        });
        self.ask(b'U', Some(j.to_string().as_bytes()))
    }
}

/// A peer that writes ZMTP 3.0 by hand (RFC 23), so a test can send what no
/// well-behaved library would.
pub mod raw {
    use std::io::Write;
    use std::net::TcpStream;

    pub const MORE: u8 = 0x01;
    pub const LONG: u8 = 0x02;
    pub const COMMAND: u8 = 0x04;

    /// The 64-byte greeting: ZMTP 3.0, the NULL mechanism.
    pub fn greeting() -> Vec<u8> {
        let mut g = vec![0u8; 64];
        g[0] = 0xff;
        g[9] = 0x7f;
        g[10] = 3;
        g[12..16].copy_from_slice(b"NULL");
        g
    }

    /// A frame's flags, length and body (the long form past 255 bytes).
    pub fn frame(flags: u8, body: &[u8]) -> Vec<u8> {
        let mut v = Vec::with_capacity(body.len() + 9);
        if body.len() > 255 {
            v.push(flags | LONG);
            v.extend_from_slice(&(body.len() as u64).to_be_bytes());
        } else {
            v.push(flags);
            v.push(body.len() as u8);
        }
        v.extend_from_slice(body);
        v
    }

    /// READY with `Socket-Type`.
    pub fn ready(socket_type: &str) -> Vec<u8> {
        let mut body = vec![5];
        body.extend_from_slice(b"READY");
        body.push(11);
        body.extend_from_slice(b"Socket-Type");
        body.extend_from_slice(&(socket_type.len() as u32).to_be_bytes());
        body.extend_from_slice(socket_type.as_bytes());
        frame(COMMAND, &body)
    }

    /// A connection that has greeted and said it is a `socket_type`.
    pub fn connect(port: u16, socket_type: &str) -> TcpStream {
        let mut s = TcpStream::connect(("127.0.0.1", port)).expect("connects");
        s.set_write_timeout(Some(std::time::Duration::from_secs(20)))
            .expect("timeout");
        s.write_all(&greeting()).expect("greeting sent");
        s.write_all(&ready(socket_type)).expect("READY sent");
        s
    }

    /// A REQ request as a REQ socket sends it: the empty delimiter, then `parts`.
    pub fn request(parts: &[&[u8]]) -> Vec<u8> {
        let mut v = frame(MORE, b"");
        for (k, p) in parts.iter().enumerate() {
            let more = if k + 1 < parts.len() { MORE } else { 0 };
            v.extend(frame(more, p));
        }
        v
    }

    /// Writes `chunk` until the peer closes the connection or `limit` bytes
    /// went out: the bytes written before a write failed, or None if none did.
    /// A write that times out is no close: it panics.
    pub fn write_until_closed(s: &mut TcpStream, chunk: &[u8], limit: usize) -> Option<usize> {
        let mut sent = 0;
        while sent < limit {
            match s.write_all(chunk) {
                Ok(()) => sent += chunk.len(),
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock
                    ) =>
                {
                    panic!("the server stopped reading without closing: {e}")
                }
                Err(_) => return Some(sent),
            }
        }
        None
    }
}
