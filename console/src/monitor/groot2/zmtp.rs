//! ZMTP 3.0 (RFC 23) with the NULL mechanism: as much of ZeroMQ's wire
//! protocol as a REP and a PUB socket need, read from a peer under limits
//! checked before anything is stored. Pure (no I/O), so it can be fuzzed.
//!
//! The server speaks it itself instead of running a ZeroMQ library behind a
//! proxy: no socket listens but the two the operator asked for, and no length
//! a peer declares sizes an allocation.

/// The greeting's length, each way.
pub const GREETING: usize = 64;
const MORE: u8 = 0x01;
const LONG: u8 = 0x02;
const COMMAND: u8 = 0x04;

/// What one peer may send before the connection is closed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Body bytes of one frame of a message.
    pub frame: usize,
    /// Frames of one message.
    pub frames: usize,
    /// Body bytes of one message, all its frames.
    pub message: usize,
    /// Body bytes of one command (READY, SUBSCRIBE, PING).
    pub command: usize,
}

impl Limits {
    /// A Groot2 request is a REQ envelope, a 6-byte header and a short JSON
    /// or name list; 256 KiB holds a hook on every node of a large tree.
    pub const GROOT2: Limits = Limits {
        frame: 256 << 10,
        frames: 16,
        message: 256 << 10,
        command: 4 << 10,
    };

    /// What an executor may send our client (`attach`): a FULLTREE of at
    /// most 16 MiB (as a log's tree XML), a STATUS of 65,535 nodes, a
    /// blackboard dump; nothing else is large.
    pub const CLIENT: Limits = Limits {
        frame: 16 << 20,
        frames: 8,
        message: 17 << 20,
        command: 4 << 10,
    };

    /// A publisher's BREAKPOINT_REACHED: a header and a uid in decimal.
    pub const SUBSCRIBER: Limits = Limits {
        frame: 4 << 10,
        frames: 4,
        message: 8 << 10,
        command: 4 << 10,
    };
}

/// One thing a peer sent, whole.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Item {
    /// A command: its name and data (RFC 23's command-name and command-data).
    Command { name: Vec<u8>, data: Vec<u8> },
    /// A message: its frames' bodies.
    Message(Vec<Vec<u8>>),
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ZmtpError {
    #[error("not a ZMTP 3 greeting")]
    Greeting,
    #[error("ZMTP {0}.{1}: only 3.0 and later are spoken")]
    Version(u8, u8),
    #[error("security mechanism {0:?}: only NULL is spoken")]
    Mechanism(String),
    #[error("a frame with reserved flag bits set ({0:#04x})")]
    Flags(u8),
    #[error("a command frame flagged MORE or inside a message")]
    CommandInMessage,
    #[error("a command of {len} bytes (at most {max})")]
    CommandSize { len: u64, max: usize },
    #[error("a frame of {len} bytes (at most {max})")]
    FrameSize { len: u64, max: usize },
    #[error("a message of more than {max} frames")]
    Frames { max: usize },
    #[error("a message of more than {max} bytes")]
    MessageSize { max: usize },
    #[error("a command without a name")]
    CommandName,
    #[error("a READY whose properties overrun it")]
    Properties,
}

enum Stage {
    Greeting,
    /// The flags byte and the length: 2 bytes, or 9 with the long form.
    Head,
    Body {
        flags: u8,
        len: usize,
    },
}

/// Reads a peer's bytes as they come, one whole item at a time.
pub struct Decoder {
    limits: Limits,
    stage: Stage,
    /// The greeting or a frame head, as far as it came.
    head: [u8; GREETING],
    got: usize,
    body: Vec<u8>,
    /// The frames of the message under way, and their bytes.
    parts: Vec<Vec<u8>>,
    bytes: usize,
}

impl Decoder {
    pub fn new(limits: Limits) -> Decoder {
        Decoder {
            limits,
            stage: Stage::Greeting,
            head: [0; GREETING],
            got: 0,
            body: Vec::new(),
            parts: Vec::new(),
            bytes: 0,
        }
    }

    /// Bytes held for an item not yet whole (what the peer has made this
    /// connection keep).
    pub fn held(&self) -> usize {
        self.bytes + self.body.len()
    }

    /// Takes bytes from the front of `input` until one item is whole (Some),
    /// or `input` is used up (None). An error means the peer broke the
    /// protocol or a limit: close its connection.
    pub fn next(&mut self, input: &mut &[u8]) -> Result<Option<Item>, ZmtpError> {
        loop {
            match self.stage {
                Stage::Greeting => {
                    if !self.fill(input, GREETING) {
                        return Ok(None);
                    }
                    check_greeting(&self.head)?;
                    self.got = 0;
                    self.stage = Stage::Head;
                }
                Stage::Head => {
                    if !self.fill(input, 1) {
                        return Ok(None);
                    }
                    let flags = self.head[0];
                    if !self.fill(input, if flags & LONG != 0 { 9 } else { 2 }) {
                        return Ok(None);
                    }
                    let len = if flags & LONG != 0 {
                        let mut l = [0u8; 8];
                        l.copy_from_slice(&self.head[1..9]);
                        u64::from_be_bytes(l)
                    } else {
                        u64::from(self.head[1])
                    };
                    self.got = 0;
                    let len = self.admit(flags, len)?;
                    self.stage = Stage::Body { flags, len };
                }
                Stage::Body { flags, len } => {
                    // Grows with the bytes that came, never by the length said.
                    let take = (len - self.body.len()).min(input.len());
                    self.body.extend_from_slice(&input[..take]);
                    *input = &input[take..];
                    if self.body.len() < len {
                        return Ok(None);
                    }
                    self.stage = Stage::Head;
                    let body = std::mem::take(&mut self.body);
                    if flags & COMMAND != 0 {
                        return command(body).map(Some);
                    }
                    self.bytes += body.len();
                    self.parts.push(body);
                    if flags & MORE == 0 {
                        self.bytes = 0;
                        return Ok(Some(Item::Message(std::mem::take(&mut self.parts))));
                    }
                }
            }
        }
    }

    /// Copies into `head` until it holds `n` bytes; true when it does.
    fn fill(&mut self, input: &mut &[u8], n: usize) -> bool {
        let take = n.saturating_sub(self.got).min(input.len());
        self.head[self.got..self.got + take].copy_from_slice(&input[..take]);
        self.got += take;
        *input = &input[take..];
        self.got >= n
    }

    /// A frame head checked against the limits before its body is read.
    fn admit(&self, flags: u8, len: u64) -> Result<usize, ZmtpError> {
        if flags & !(MORE | LONG | COMMAND) != 0 {
            return Err(ZmtpError::Flags(flags));
        }
        let l = &self.limits;
        if flags & COMMAND != 0 {
            if flags & MORE != 0 || !self.parts.is_empty() {
                return Err(ZmtpError::CommandInMessage);
            }
            return within(len, l.command).ok_or(ZmtpError::CommandSize {
                len,
                max: l.command,
            });
        }
        let len = within(len, l.frame).ok_or(ZmtpError::FrameSize { len, max: l.frame })?;
        if self.parts.len() >= l.frames {
            return Err(ZmtpError::Frames { max: l.frames });
        }
        if self.bytes + len > l.message {
            return Err(ZmtpError::MessageSize { max: l.message });
        }
        Ok(len)
    }
}

fn within(len: u64, max: usize) -> Option<usize> {
    usize::try_from(len).ok().filter(|l| *l <= max)
}

fn check_greeting(g: &[u8; GREETING]) -> Result<(), ZmtpError> {
    if g[0] != 0xff || g[9] & 0x01 != 0x01 {
        return Err(ZmtpError::Greeting);
    }
    if g[10] < 3 {
        return Err(ZmtpError::Version(g[10], g[11]));
    }
    let mechanism = &g[12..32];
    let name_len = mechanism.iter().position(|b| *b == 0).unwrap_or(20);
    if &mechanism[..name_len] != b"NULL" {
        let name = String::from_utf8_lossy(&mechanism[..name_len]);
        return Err(ZmtpError::Mechanism(name.chars().take(20).collect()));
    }
    Ok(())
}

fn command(body: Vec<u8>) -> Result<Item, ZmtpError> {
    let n = usize::from(*body.first().ok_or(ZmtpError::CommandName)?);
    if n == 0 || body.len() < 1 + n {
        return Err(ZmtpError::CommandName);
    }
    Ok(Item::Command {
        name: body[1..1 + n].to_vec(),
        data: body[1 + n..].to_vec(),
    })
}

/// A READY command's `Socket-Type`, if it names one.
pub fn socket_type(ready: &[u8]) -> Result<Option<Vec<u8>>, ZmtpError> {
    let mut rest = ready;
    let mut found = None;
    while !rest.is_empty() {
        let n = usize::from(rest[0]);
        let name = rest.get(1..1 + n).ok_or(ZmtpError::Properties)?;
        let len = rest.get(1 + n..5 + n).ok_or(ZmtpError::Properties)?;
        let len = u32::from_be_bytes([len[0], len[1], len[2], len[3]]) as usize;
        let value = rest
            .get(5 + n..(5 + n).saturating_add(len))
            .ok_or(ZmtpError::Properties)?;
        if name.eq_ignore_ascii_case(b"Socket-Type") {
            found = Some(value.to_vec());
        }
        rest = &rest[5 + n + len..];
    }
    Ok(found)
}

/// A READY from a peer that must be one of `types`: its socket type, or why
/// not (a command other than READY, or another type).
pub fn check_peer(name: &[u8], data: &[u8], types: &[&[u8]]) -> Result<(), String> {
    if name != b"READY" {
        return Err(format!(
            "{:?} before READY",
            String::from_utf8_lossy(name)
                .chars()
                .take(20)
                .collect::<String>()
        ));
    }
    match socket_type(data).map_err(|e| e.to_string())? {
        Some(t) if types.iter().any(|k| t.eq_ignore_ascii_case(k)) => Ok(()),
        Some(t) => Err(format!(
            "a {} socket, not {}",
            String::from_utf8_lossy(&t)
                .chars()
                .take(20)
                .collect::<String>(),
            String::from_utf8_lossy(types[0])
        )),
        None => Err("a READY without Socket-Type".into()),
    }
}

/// Our greeting: ZMTP 3.0, NULL, not as server (NULL has no roles).
pub fn greeting() -> [u8; GREETING] {
    let mut g = [0u8; GREETING];
    g[0] = 0xff;
    g[9] = 0x7f;
    g[10] = 3;
    g[11] = 0;
    g[12..16].copy_from_slice(b"NULL");
    g
}

fn put_frame(out: &mut Vec<u8>, flags: u8, body: &[u8]) {
    if body.len() > 255 {
        out.push(flags | LONG);
        out.extend_from_slice(&(body.len() as u64).to_be_bytes());
    } else {
        out.push(flags);
        out.push(body.len() as u8);
    }
    out.extend_from_slice(body);
}

/// A command frame.
pub fn encode_command(out: &mut Vec<u8>, name: &[u8], data: &[u8]) {
    let mut body = Vec::with_capacity(1 + name.len() + data.len());
    body.push(name.len() as u8);
    body.extend_from_slice(name);
    body.extend_from_slice(data);
    put_frame(out, COMMAND, &body);
}

/// READY saying we are a `socket_type` socket.
pub fn encode_ready(out: &mut Vec<u8>, socket_type: &[u8]) {
    let mut data = Vec::new();
    data.push(11);
    data.extend_from_slice(b"Socket-Type");
    data.extend_from_slice(&(socket_type.len() as u32).to_be_bytes());
    data.extend_from_slice(socket_type);
    encode_command(out, b"READY", &data);
}

/// A message: every frame flagged MORE but the last.
pub fn encode_message(out: &mut Vec<u8>, parts: &[Vec<u8>]) {
    for (k, p) in parts.iter().enumerate() {
        let more = if k + 1 < parts.len() { MORE } else { 0 };
        put_frame(out, more, p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn items(d: &mut Decoder, mut input: &[u8]) -> Result<Vec<Item>, ZmtpError> {
        let mut out = Vec::new();
        while let Some(i) = d.next(&mut input)? {
            out.push(i);
        }
        assert!(input.is_empty(), "all input taken");
        Ok(out)
    }

    fn peer() -> Vec<u8> {
        let mut v = greeting().to_vec();
        encode_ready(&mut v, b"REQ");
        v
    }

    #[test]
    fn a_request_reads_whole_however_its_bytes_are_split() {
        let mut wire = peer();
        let big = vec![7u8; 300];
        encode_message(&mut wire, &[vec![], vec![2, b'T', 1, 0, 0, 0], big.clone()]);
        let want = vec![
            Item::Command {
                name: b"READY".to_vec(),
                data: {
                    let mut d = vec![11];
                    d.extend_from_slice(b"Socket-Type");
                    d.extend_from_slice(&3u32.to_be_bytes());
                    d.extend_from_slice(b"REQ");
                    d
                },
            },
            Item::Message(vec![vec![], vec![2, b'T', 1, 0, 0, 0], big]),
        ];
        for split in [1, 2, 7, 64, 65, wire.len()] {
            let mut d = Decoder::new(Limits::GROOT2);
            let mut got = Vec::new();
            for chunk in wire.chunks(split) {
                got.extend(items(&mut d, chunk).unwrap());
            }
            assert_eq!(got, want, "split every {split} bytes");
            assert_eq!(d.held(), 0);
        }
        let Item::Command { data, .. } = &want[0] else {
            unreachable!()
        };
        assert_eq!(socket_type(data).unwrap().as_deref(), Some(&b"REQ"[..]));
    }

    #[test]
    fn a_declared_length_past_a_limit_is_refused_before_its_body_comes() {
        let limits = Limits {
            frame: 10,
            frames: 3,
            message: 15,
            command: 8,
        };
        let with = |tail: &[u8]| {
            let mut v = greeting().to_vec();
            v.extend_from_slice(tail);
            items(&mut Decoder::new(limits), &v)
        };
        let mut huge = vec![COMMAND | LONG];
        huge.extend_from_slice(&(1u64 << 62).to_be_bytes());
        assert_eq!(
            with(&huge),
            Err(ZmtpError::CommandSize {
                len: 1 << 62,
                max: 8
            })
        );
        let mut long = vec![LONG];
        long.extend_from_slice(&u64::MAX.to_be_bytes());
        assert!(matches!(with(&long), Err(ZmtpError::FrameSize { .. })));
        // Three frames of 6: the third passes the message's 15 bytes.
        let mut m = Vec::new();
        for _ in 0..3 {
            put_frame(&mut m, MORE, &[1; 6]);
        }
        assert_eq!(with(&m), Err(ZmtpError::MessageSize { max: 15 }));
        let empty: Vec<u8> = [MORE, 0].repeat(4);
        assert_eq!(with(&empty), Err(ZmtpError::Frames { max: 3 }));
        assert_eq!(with(&[0x08, 0]), Err(ZmtpError::Flags(0x08)));
        assert_eq!(
            with(&[MORE, 0, COMMAND, 1]),
            Err(ZmtpError::CommandInMessage)
        );
        assert_eq!(with(&[COMMAND, 0]), Err(ZmtpError::CommandName));
    }

    #[test]
    fn only_zmtp_3_with_the_null_mechanism_is_spoken() {
        let mut g = greeting();
        g[10] = 2;
        assert_eq!(
            items(&mut Decoder::new(Limits::GROOT2), &g),
            Err(ZmtpError::Version(2, 0))
        );
        let mut g = greeting();
        g[12..17].copy_from_slice(b"PLAIN");
        assert_eq!(
            items(&mut Decoder::new(Limits::GROOT2), &g),
            Err(ZmtpError::Mechanism("PLAIN".into()))
        );
        let mut g = greeting();
        g[0] = 0;
        assert_eq!(
            items(&mut Decoder::new(Limits::GROOT2), &g),
            Err(ZmtpError::Greeting)
        );
    }

    #[test]
    fn ready_properties_that_overrun_are_refused() {
        assert_eq!(socket_type(&[]), Ok(None));
        assert_eq!(socket_type(&[11, b'S']), Err(ZmtpError::Properties));
        let mut p = vec![1, b'x'];
        p.extend_from_slice(&u32::MAX.to_be_bytes());
        assert_eq!(socket_type(&p), Err(ZmtpError::Properties));
    }
    proptest::proptest! {
        /// Any bytes, split anywhere: no panic, every item within the limits,
        /// and never more held than a message may hold.
        #[test]
        fn any_bytes_decode_within_the_limits(
            tail in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..2048),
            split in 1..300usize,
        ) {
            let limits = Limits { frame: 100, frames: 4, message: 150, command: 40 };
            let mut wire = greeting().to_vec();
            wire.extend(tail);
            let mut d = Decoder::new(limits);
            'feed: for chunk in wire.chunks(split) {
                let mut input = chunk;
                loop {
                    match d.next(&mut input) {
                        Ok(Some(Item::Message(parts))) => {
                            proptest::prop_assert!(parts.len() <= limits.frames);
                            proptest::prop_assert!(parts.iter().map(Vec::len).sum::<usize>() <= limits.message);
                        }
                        Ok(Some(Item::Command { name, data })) => {
                            proptest::prop_assert!(1 + name.len() + data.len() <= limits.command);
                        }
                        Ok(None) => break,
                        Err(_) => break 'feed,
                    }
                    proptest::prop_assert!(d.held() <= limits.message);
                }
            }
        }

        /// What we encode, the decoder reads back, however it is split.
        #[test]
        fn encoded_messages_read_back(
            parts in proptest::collection::vec(proptest::collection::vec(proptest::prelude::any::<u8>(), 0..400), 1..5),
            split in 1..500usize,
        ) {
            let mut wire = greeting().to_vec();
            encode_message(&mut wire, &parts);
            let mut d = Decoder::new(Limits::GROOT2);
            let mut got = Vec::new();
            for chunk in wire.chunks(split) {
                got.extend(items(&mut d, chunk).unwrap());
            }
            proptest::prop_assert_eq!(got, vec![Item::Message(parts)]);
        }
    }
}
