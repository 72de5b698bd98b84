//! A guard in front of the Foxglove server: clients connect here, and their
//! bytes reach the server only within bounds, read as they pass (RFC 6455:
//! an HTTP upgrade request, then frames).
//!
//! The `foxglove` crate (0.30) leaves its WebSocket library at its defaults,
//! which it does not let us change: per connection, a message of up to 64 MiB
//! held in fragments until its final frame and a frame of up to 16 MiB
//! reserved when its header arrives, with no cap on connections. Here a
//! client's message (its frames until the final one) is at most
//! [`MAX_MESSAGE`], a control frame at most 125 bytes (RFC 6455 §5.5), the
//! upgrade request at most [`MAX_REQUEST`] within [`REQUEST_WAIT`], and at
//! most [`MAX_CLIENTS`] are connected at once. A client over a bound loses its
//! connection before the frame that would pass it reaches the server; the
//! others and the session go on.

use super::lock::PeerLock;
use std::io::Cursor;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio_tungstenite::tungstenite::protocol::frame::coding::{Data, OpCode};
use tokio_tungstenite::tungstenite::protocol::frame::FrameHeader;

/// Clients at once; one more is answered 503 and closed.
pub const MAX_CLIENTS: usize = 16;
/// A client's message, all its frames together. What a Foxglove client sends
/// is JSON of a few hundred bytes (subscribe, unsubscribe); this server takes
/// no client publishing, services or assets.
pub const MAX_MESSAGE: u64 = 1 << 20;
/// RFC 6455 §5.5: a control frame's payload.
const MAX_CONTROL: u64 = 125;
/// The HTTP upgrade request (Foxglove's is about 500 bytes).
pub const MAX_REQUEST: usize = 16 << 10;
/// How long a client may take to send its upgrade request.
pub const REQUEST_WAIT: Duration = Duration::from_secs(10);
/// The longest frame header: 2 bytes, a 64-bit length, a mask.
const MAX_HEADER: usize = 14;
const BUSY: &[u8] =
    b"HTTP/1.1 503 Service Unavailable\r\nConnection: close\r\nContent-Length: 0\r\n\r\n";

/// Why a client's frames were refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refused {
    #[error("a message of more than {MAX_MESSAGE} bytes")]
    Message,
    #[error("a control frame of {0} bytes (at most {MAX_CONTROL})")]
    Control(u64),
    #[error("a fragmented control frame")]
    FragmentedControl,
    #[error("not a WebSocket frame: {0}")]
    Malformed(String),
}

/// A client's frames as they pass: the header being read, what is left of the
/// payload, and the size of the message so far. Payloads are only counted.
#[derive(Debug, Default)]
pub struct Framing {
    head: [u8; MAX_HEADER],
    have: usize,
    left: u64,
    message: u64,
}

impl Framing {
    /// Reads `bytes`, the next a client sent. An error means they pass a bound
    /// (or are no WebSocket frames): none of them may reach the server.
    pub fn feed(&mut self, mut bytes: &[u8]) -> Result<(), Refused> {
        while !bytes.is_empty() {
            if self.left > 0 {
                let n = self.left.min(bytes.len() as u64) as usize;
                self.left -= n as u64;
                bytes = &bytes[n..];
                continue;
            }
            let take = (MAX_HEADER - self.have).min(bytes.len());
            self.head[self.have..self.have + take].copy_from_slice(&bytes[..take]);
            let mut cursor = Cursor::new(&self.head[..self.have + take]);
            match FrameHeader::parse(&mut cursor) {
                Ok(Some((header, len))) => {
                    let used = cursor.position() as usize - self.have;
                    self.have = 0;
                    bytes = &bytes[used..];
                    self.frame(&header, len)?;
                    self.left = len;
                }
                // A header is never longer than MAX_HEADER: with that many
                // bytes there is one or an error.
                Ok(None) if take > 0 => {
                    self.have += take;
                    bytes = &bytes[take..];
                }
                Ok(None) => return Err(Refused::Malformed("a header too long".into())),
                Err(e) => return Err(Refused::Malformed(e.to_string())),
            }
        }
        Ok(())
    }

    fn frame(&mut self, header: &FrameHeader, len: u64) -> Result<(), Refused> {
        match header.opcode {
            OpCode::Control(_) if len > MAX_CONTROL => return Err(Refused::Control(len)),
            OpCode::Control(_) if !header.is_final => return Err(Refused::FragmentedControl),
            OpCode::Control(_) => return Ok(()),
            // A continuation without a message to continue is the server's to
            // refuse; counted all the same.
            OpCode::Data(Data::Continue) => self.message = self.message.saturating_add(len),
            OpCode::Data(_) => self.message = len,
        }
        if self.message > MAX_MESSAGE {
            return Err(Refused::Message);
        }
        Ok(())
    }
}

/// Why a client's connection ended.
#[derive(Debug, thiserror::Error)]
enum Ended {
    #[error("{0}")]
    Refused(#[from] Refused),
    #[error("no upgrade request of at most {MAX_REQUEST} bytes")]
    Request,
    #[error("no upgrade request within {} s", REQUEST_WAIT.as_secs())]
    Slow,
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

/// Accepts clients on `front` and relays each to the server at `inner`
/// (locked to the guard by `lock`) until `stop` gives a deadline; then lets
/// the relays finish (a stopped server's last bytes reach its clients) until
/// that deadline at most.
pub async fn serve(
    front: TcpListener,
    inner: SocketAddr,
    lock: Arc<PeerLock>,
    stop: tokio::sync::oneshot::Receiver<std::time::Instant>,
) {
    let slots = Arc::new(tokio::sync::Semaphore::new(MAX_CLIENTS));
    let accept = async {
        loop {
            let Ok((client, from)) = front.accept().await else {
                tokio::time::sleep(Duration::from_millis(10)).await;
                continue;
            };
            let Ok(slot) = slots.clone().try_acquire_owned() else {
                // A fresh socket's empty send buffer takes this at once.
                let _ = client.try_write(BUSY);
                tracing::debug!(%from, "Foxglove: {MAX_CLIENTS} clients already, one more refused");
                continue;
            };
            let lock = lock.clone();
            tokio::spawn(async move {
                let _slot = slot;
                match relay(client, inner, &lock).await {
                    Ok(()) => {}
                    Err(e @ (Ended::Refused(_) | Ended::Request | Ended::Slow)) => {
                        tracing::warn!(%from, "Foxglove client cut: {e}");
                    }
                    Err(e) => tracing::debug!(%from, "Foxglove client gone: {e}"),
                }
            });
        }
    };
    let deadline = tokio::select! {
        () = accept => return,
        d = stop => d.ok(),
    };
    drop(front);
    if let Some(d) = deadline {
        // Every slot back: every relay ended.
        let all = slots.acquire_many(MAX_CLIENTS as u32);
        let _ = tokio::time::timeout_at(d.into(), all).await;
    }
}

async fn relay(
    mut client: TcpStream,
    inner: SocketAddr,
    lock: &Arc<PeerLock>,
) -> Result<(), Ended> {
    let mut request = vec![0u8; MAX_REQUEST];
    let (head, got) = tokio::time::timeout(REQUEST_WAIT, read_request(&mut client, &mut request))
        .await
        .map_err(|_| Ended::Slow)??;
    let mut server = lock.connect(inner).await?;
    let (mut from_server, mut to_server) = server.stream().split();
    let (mut from_client, mut to_client) = client.split();
    let mut framing = Framing::default();
    let up = async {
        to_server.write_all(&request[..head]).await?;
        let mut buf = request;
        let mut n = got - head;
        buf.copy_within(head..got, 0);
        loop {
            framing.feed(&buf[..n])?;
            to_server.write_all(&buf[..n]).await?;
            n = from_client.read(&mut buf).await?;
            if n == 0 {
                to_server.shutdown().await?;
                return Ok::<(), Ended>(());
            }
        }
    };
    let down = tokio::io::copy(&mut from_server, &mut to_client);
    tokio::pin!(up, down);
    tokio::select! {
        r = &mut down => r.map(drop).map_err(Ended::from),
        // A client over a bound is cut now. One that left (or whose server
        // left) still gets what the server sent before it closed: its close
        // frame, the session's last events.
        r = &mut up => match r {
            Err(e @ Ended::Refused(_)) => Err(e),
            _ => down.await.map(drop).map_err(Ended::from),
        },
    }
}

/// Reads the upgrade request into `buf`: (the end of its head, the bytes read).
async fn read_request(client: &mut TcpStream, buf: &mut [u8]) -> Result<(usize, usize), Ended> {
    let mut got = 0;
    loop {
        if got == buf.len() {
            return Err(Ended::Request);
        }
        let n = client.read(&mut buf[got..]).await?;
        if n == 0 {
            return Err(Ended::Request);
        }
        let before = got;
        got += n;
        if let Some(end) = head_end(&buf[..got], before) {
            return Ok((end, got));
        }
    }
}

/// Where an upgrade request's head ends (just past its blank line) in
/// `bytes`, of which the first `before` were searched already, by an earlier
/// read: the end may straddle two reads. Pure, for the `foxglove_client`
/// fuzz target.
pub fn head_end(bytes: &[u8], before: usize) -> Option<usize> {
    let from = before.min(bytes.len()).saturating_sub(3);
    let i = bytes[from..].windows(4).position(|w| w == b"\r\n\r\n")?;
    Some(from + i + 4)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A client's frame: masked, with a 7-, 16- or 64-bit length.
    fn frame(fin: bool, opcode: u8, len: u64) -> Vec<u8> {
        let mut f = vec![if fin { 0x80 } else { 0 } | opcode];
        match len {
            0..=125 => f.push(0x80 | len as u8),
            126..=0xffff => {
                f.push(0x80 | 126);
                f.extend_from_slice(&(len as u16).to_be_bytes());
            }
            _ => {
                f.push(0x80 | 127);
                f.extend_from_slice(&len.to_be_bytes());
            }
        }
        f.extend_from_slice(&[1, 2, 3, 4]);
        f.resize(f.len() + len.min(1 << 16) as usize, 0x55);
        f
    }

    /// Fed whole and fed a byte at a time: the same answer.
    fn feed(bytes: &[u8]) -> Result<(), Refused> {
        let whole = Framing::default().feed(bytes);
        let mut f = Framing::default();
        let bytewise = bytes.iter().try_for_each(|b| f.feed(&[*b]));
        assert_eq!(whole, bytewise);
        whole
    }

    #[test]
    fn the_request_head_ends_where_its_blank_line_does_even_across_reads() {
        let req = b"GET / HTTP/1.1\r\nHost: x\r\n\r\nFRAMES";
        let end = req.len() - "FRAMES".len();
        for cut in 0..=req.len() {
            let found = head_end(&req[..cut], 0).or_else(|| head_end(req, cut));
            assert_eq!(found, Some(end), "cut at {cut}");
        }
        assert_eq!(head_end(b"GET / HTTP/1.1\r\n\r", 0), None);
        // More said searched than there are: no panic.
        assert_eq!(head_end(b"\r\n\r\nx", 9), None);
    }

    #[test]
    fn messages_within_the_bound_pass_in_any_split() {
        let mut ok = frame(true, 1, 20);
        ok.extend(frame(false, 2, 300));
        ok.extend(frame(true, 9, 4)); // a ping between fragments
        ok.extend(frame(true, 0, 60_000));
        ok.extend(frame(true, 8, 2));
        assert_eq!(feed(&ok), Ok(()));
    }

    #[test]
    fn a_message_over_the_bound_is_refused_at_the_frame_that_passes_it() {
        // Endless continuations of an unfinished message: 16 of 64 KiB are
        // the bound, the 17th passes it.
        let mut f = Framing::default();
        f.feed(&frame(false, 1, 1 << 16)).unwrap();
        for _ in 1..16 {
            f.feed(&frame(false, 0, 1 << 16)).unwrap();
        }
        assert_eq!(f.feed(&frame(false, 0, 1)), Err(Refused::Message));
        // One frame declaring more, in each length format.
        assert_eq!(
            feed(&frame(true, 2, MAX_MESSAGE + 1)),
            Err(Refused::Message)
        );
        assert_eq!(feed(&frame(true, 2, u64::MAX)[..14]), Err(Refused::Message));
        // A new message starts the count again.
        let mut f = Framing::default();
        for _ in 0..40 {
            f.feed(&frame(true, 1, 1 << 16)).unwrap();
        }
    }

    proptest::proptest! {
        /// However a client's bytes arrive, the answer is the same (the fuzz
        /// target `ws_framing` also checks it against a reading by hand).
        #[test]
        fn any_bytes_cut_anywhere_get_the_same_answer(
            bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..300),
            i in proptest::prelude::any::<proptest::sample::Index>(),
            j in proptest::prelude::any::<proptest::sample::Index>(),
        ) {
            let (i, j) = (i.index(bytes.len() + 1), j.index(bytes.len() + 1));
            let (i, j) = (i.min(j), i.max(j));
            let mut f = Framing::default();
            let cut = f
                .feed(&bytes[..i])
                .and_then(|()| f.feed(&bytes[i..j]))
                .and_then(|()| f.feed(&bytes[j..]));
            proptest::prop_assert_eq!(Framing::default().feed(&bytes), cut);
        }
    }

    #[test]
    fn control_frames_are_short_and_whole() {
        assert_eq!(feed(&frame(true, 9, 126)), Err(Refused::Control(126)));
        assert_eq!(feed(&frame(false, 10, 3)), Err(Refused::FragmentedControl));
        // A reserved opcode (3).
        assert!(matches!(
            feed(&[0x83, 0x80, 1, 2, 3, 4]),
            Err(Refused::Malformed(_))
        ));
    }
}
