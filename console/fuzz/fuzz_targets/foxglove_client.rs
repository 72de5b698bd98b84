//! Any bytes as all a Foxglove client sends, cut anywhere, down the path the
//! console's server takes them: the guard finds the upgrade request's head
//! however the reads cut it, and lets frames pass only within its bounds
//! (`ws_framing` checks those against RFC 6455 by hand); every message that
//! passes is what the Foxglove SDK's server then reads (its v1 client-message
//! parser, the one its connections call): nothing panics, and no message
//! the server reads is over the guard's bound.
#![no_main]

use foxglove::protocol::v1::client::ClientMessage;
use libfuzzer_sys::fuzz_target;
use moa_console::monitor::foxglove::guard::{head_end, Framing, MAX_MESSAGE, MAX_REQUEST};

/// The head's end as the guard's reads find it, the bytes arriving cut at `cuts`.
fn head_in_reads(bytes: &[u8], cuts: [usize; 2]) -> Option<usize> {
    let mut got = 0;
    for end in [cuts[0], cuts[1], bytes.len()] {
        let before = got;
        got = end.min(bytes.len()).max(got);
        if let Some(e) = head_end(&bytes[..got], before) {
            return Some(e);
        }
    }
    None
}

/// The frames of `bytes`, unmasked, as the server's WebSocket library reads
/// them; their messages (text and binary, continuations joined) to the SDK's
/// parser. Control frames are the library's own.
fn messages(mut bytes: &[u8]) {
    let mut message: Option<(u8, Vec<u8>)> = None;
    while let [b0, b1, rest @ ..] = bytes {
        let (fin, opcode, masked, len7) = (b0 & 0x80 != 0, b0 & 0x0f, b1 & 0x80 != 0, b1 & 0x7f);
        let ext = match len7 {
            126 => 2,
            127 => 8,
            _ => 0,
        };
        let mask_len = if masked { 4 } else { 0 };
        let Some(head) = rest.get(..ext + mask_len) else {
            return;
        };
        let len = match ext {
            0 => u64::from(len7),
            _ => head[..ext].iter().fold(0u64, |a, b| a << 8 | u64::from(*b)),
        };
        let Ok(len) = usize::try_from(len) else {
            return;
        };
        let rest = &rest[ext + mask_len..];
        let Some(payload) = rest.get(..len) else {
            return;
        };
        let mut payload = payload.to_vec();
        if masked {
            for (i, b) in payload.iter_mut().enumerate() {
                *b ^= head[ext + i % 4];
            }
        }
        bytes = &rest[len..];
        match opcode {
            0 => match message.as_mut() {
                Some((_, m)) => m.extend_from_slice(&payload),
                None => return, // the library closes the connection
            },
            1 | 2 if message.is_none() => message = Some((opcode, payload)),
            1 | 2 => return,
            _ => continue,
        }
        if !fin {
            continue;
        }
        let Some((op, m)) = message.take() else {
            continue;
        };
        assert!(
            m.len() as u64 <= MAX_MESSAGE,
            "a message of {} bytes reached the server",
            m.len()
        );
        let parsed = if op == 1 {
            match std::str::from_utf8(&m) {
                Ok(text) => ClientMessage::parse_json(text).map(ClientMessage::into_owned),
                Err(_) => return, // the library closes the connection
            }
        } else {
            ClientMessage::parse_binary(&m).map(ClientMessage::into_owned)
        };
        let _ = parsed;
    }
}

fuzz_target!(|data: &[u8]| {
    // The first two bytes say where the rest is cut, into three reads.
    let [a, b, bytes @ ..] = data else { return };
    let at = |x: &u8| usize::from(*x) * bytes.len() / 255;
    let cuts = [at(a).min(at(b)), at(a).max(at(b))];
    let window = &bytes[..bytes.len().min(MAX_REQUEST)];
    let head = head_in_reads(window, cuts);
    let first = window
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .map(|i| i + 4);
    assert_eq!(head, first, "the head's end, read cut at {cuts:?}");
    let Some(head) = head else { return };
    let frames = &bytes[head..];
    let mut framing = Framing::default();
    let j = cuts[1].saturating_sub(head).min(frames.len());
    // The guard forwards a read only if the framing takes it.
    let mut passed = 0;
    for piece in [&frames[..j], &frames[j..]] {
        if framing.feed(piece).is_err() {
            break;
        }
        passed += piece.len();
    }
    messages(&frames[..passed]);
});
