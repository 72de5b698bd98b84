//! The client's two sockets, blocking and bounded: a REQ connection to the
//! executor's REP port (one request in flight, a deadline on each) and a SUB
//! connection to its PUB port (BREAKPOINT_REACHED), both spoken in ZMTP by
//! `groot2::zmtp` under limits checked before anything is stored.

use super::ClientError;
use crate::monitor::groot2::zmtp::{self, Decoder, Item, Limits};
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

/// One read from the executor.
const READ_CHUNK: usize = 64 << 10;

/// A REQ connection: requests go out one at a time, each reply awaited
/// until its deadline.
pub struct Req {
    stream: TcpStream,
    decoder: Decoder,
    /// Bytes read past the last reply (the peer may send commands after it).
    spare: Vec<u8>,
    next_id: u32,
}

fn io(e: std::io::Error) -> ClientError {
    match e.kind() {
        ErrorKind::TimedOut | ErrorKind::WouldBlock => ClientError::Timeout,
        _ => ClientError::Io(e.to_string()),
    }
}

/// Connects, greets, says READY as `ours` and waits for the peer's READY
/// as one of `theirs`, all within `timeout`.
fn handshake(
    addr: SocketAddr,
    ours: &[u8],
    theirs: &[&[u8]],
    limits: Limits,
    timeout: Duration,
) -> Result<(TcpStream, Decoder, Vec<u8>), ClientError> {
    let deadline = Instant::now() + timeout;
    let mut stream = TcpStream::connect_timeout(&addr, timeout).map_err(io)?;
    let _ = stream.set_nodelay(true);
    stream.set_write_timeout(Some(timeout)).map_err(io)?;
    let mut hello = zmtp::greeting().to_vec();
    zmtp::encode_ready(&mut hello, ours);
    stream.write_all(&hello).map_err(io)?;
    let mut decoder = Decoder::new(limits);
    let mut buf = vec![0u8; READ_CHUNK];
    loop {
        let n = read_some(&mut stream, &mut buf, deadline)?;
        let mut input = &buf[..n];
        if let Some(item) = decoder.next(&mut input).map_err(ClientError::Zmtp)? {
            return match item {
                Item::Command { name, data } => {
                    zmtp::check_peer(&name, &data, theirs).map_err(ClientError::Handshake)?;
                    Ok((stream, decoder, input.to_vec()))
                }
                Item::Message(_) => Err(ClientError::Handshake("a message before READY".into())),
            };
        }
    }
}

/// Reads what came, waiting at most until `deadline`; a closed connection
/// is an error.
fn read_some(
    stream: &mut TcpStream,
    buf: &mut [u8],
    deadline: Instant,
) -> Result<usize, ClientError> {
    let left = deadline.saturating_duration_since(Instant::now());
    if left.is_zero() {
        return Err(ClientError::Timeout);
    }
    stream.set_read_timeout(Some(left)).map_err(io)?;
    match stream.read(buf) {
        Ok(0) => Err(ClientError::Io("the executor closed the connection".into())),
        Ok(n) => Ok(n),
        Err(e) => Err(io(e)),
    }
}

impl Req {
    pub fn connect(addr: SocketAddr, timeout: Duration) -> Result<Req, ClientError> {
        let (stream, decoder, spare) =
            handshake(addr, b"REQ", &[b"REP", b"ROUTER"], Limits::CLIENT, timeout)?;
        Ok(Req {
            stream,
            decoder,
            spare,
            next_id: 1,
        })
    }

    /// Bytes the decoder holds for a reply not yet whole.
    pub fn held(&self) -> usize {
        self.decoder.held()
    }

    /// A request of `letter` with an optional payload: the reply's frames
    /// after the REQ envelope, checked against the request (header, id).
    pub fn ask(
        &mut self,
        letter: u8,
        payload: Option<&[u8]>,
        timeout: Duration,
    ) -> Result<super::Reply, ClientError> {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1);
        let mut head = vec![super::PROTOCOL_ID, letter];
        head.extend_from_slice(&id.to_le_bytes());
        let mut frames = vec![head];
        frames.extend(payload.map(<[u8]>::to_vec));
        let reply = self.ask_raw(frames, timeout)?;
        super::reply(letter, id, reply)
    }

    /// Any frames as one request (the REQ envelope added); the reply's
    /// frames without it.
    pub fn ask_raw(
        &mut self,
        frames: Vec<Vec<u8>>,
        timeout: Duration,
    ) -> Result<Vec<Vec<u8>>, ClientError> {
        let deadline = Instant::now() + timeout;
        let mut parts = vec![Vec::new()];
        parts.extend(frames);
        let mut wire = Vec::new();
        zmtp::encode_message(&mut wire, &parts);
        self.stream.write_all(&wire).map_err(io)?;
        let mut buf = vec![0u8; READ_CHUNK];
        let mut pending = std::mem::take(&mut self.spare);
        loop {
            let mut input = pending.as_slice();
            while let Some(item) = self.decoder.next(&mut input).map_err(ClientError::Zmtp)? {
                match item {
                    Item::Message(mut parts) => {
                        self.spare = input.to_vec();
                        // A REP reply starts with the empty delimiter.
                        if parts.first().is_some_and(Vec::is_empty) {
                            parts.remove(0);
                        }
                        return Ok(parts);
                    }
                    Item::Command { name, data } if name == b"PING" => self.pong(&data)?,
                    Item::Command { .. } => {}
                }
            }
            let n = read_some(&mut self.stream, &mut buf, deadline)?;
            pending = buf[..n].to_vec();
        }
    }

    /// PONG to a PING: its context back (RFC 37).
    fn pong(&mut self, ping: &[u8]) -> Result<(), ClientError> {
        let context = ping.get(2..).unwrap_or_default();
        let mut out = Vec::new();
        zmtp::encode_command(&mut out, b"PONG", &context[..context.len().min(16)]);
        self.stream.write_all(&out).map_err(io)
    }
}

/// A SUB connection subscribed to everything the publisher sends, read
/// without blocking.
pub struct Sub {
    stream: TcpStream,
    decoder: Decoder,
    spare: Vec<u8>,
}

impl Sub {
    pub fn connect(addr: SocketAddr, timeout: Duration) -> Result<Sub, ClientError> {
        let (mut stream, decoder, spare) = handshake(
            addr,
            b"SUB",
            &[b"PUB", b"XPUB"],
            Limits::SUBSCRIBER,
            timeout,
        )?;
        // ZMTP 3.0's subscription: a message of 1 then the topic (all: empty).
        let mut sub = Vec::new();
        zmtp::encode_message(&mut sub, &[vec![1]]);
        stream.write_all(&sub).map_err(io)?;
        stream.set_nonblocking(true).map_err(io)?;
        Ok(Sub {
            stream,
            decoder,
            spare,
        })
    }

    /// The messages that came since the last call, at most `max`.
    pub fn drain(&mut self, max: usize) -> Result<Vec<Vec<Vec<u8>>>, ClientError> {
        let mut out = Vec::new();
        let mut buf = vec![0u8; 8 << 10];
        let mut pending = std::mem::take(&mut self.spare);
        loop {
            let mut input = pending.as_slice();
            while let Some(item) = self.decoder.next(&mut input).map_err(ClientError::Zmtp)? {
                if let Item::Message(parts) = item {
                    out.push(parts);
                    if out.len() >= max {
                        self.spare = input.to_vec();
                        return Ok(out);
                    }
                }
            }
            match self.stream.read(&mut buf) {
                Ok(0) => {
                    return Err(ClientError::Io(
                        "the publisher closed the connection".into(),
                    ))
                }
                Ok(n) => pending = buf[..n].to_vec(),
                Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(out),
                Err(e) if e.kind() == ErrorKind::Interrupted => pending.clear(),
                Err(e) => return Err(io(e)),
            }
        }
    }
}
