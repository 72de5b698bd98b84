//! Any bytes as a Foxglove client's WebSocket frames, cut anywhere: the
//! guard's framing never panics, answers the same however the bytes arrive,
//! and answers what a reading by hand of RFC 6455 gives (a message over the
//! bound, a long or fragmented control frame, a reserved opcode: refused at
//! that frame's header; anything else passes).
#![no_main]

use libfuzzer_sys::fuzz_target;
use moa_console::monitor::foxglove::guard::{Framing, Refused, MAX_MESSAGE};

/// The frame headers of `bytes` read by hand: the first refusal, if any
/// comes before the bytes end.
fn by_hand(bytes: &[u8]) -> Result<(), &'static str> {
    let mut at = 0usize;
    let mut message = 0u64;
    loop {
        let Some(h) = bytes.get(at..at + 2) else {
            return Ok(());
        };
        let (fin, opcode, len7) = (h[0] & 0x80 != 0, h[0] & 0x0f, h[1] & 0x7f);
        let ext = match len7 {
            126 => 2,
            127 => 8,
            _ => 0,
        };
        let mask = if h[1] & 0x80 != 0 { 4 } else { 0 };
        let header = 2 + ext + mask;
        if bytes.len() < at + header {
            return Ok(());
        }
        let len = match ext {
            0 => u64::from(len7),
            _ => bytes[at + 2..at + 2 + ext]
                .iter()
                .fold(0u64, |a, b| a << 8 | u64::from(*b)),
        };
        match opcode {
            3..=7 | 11..=15 => return Err("malformed"),
            8.. if len > 125 => return Err("control"),
            8.. if !fin => return Err("fragmented"),
            8.. => {}
            0 => message = message.saturating_add(len),
            _ => message = len,
        }
        if message > MAX_MESSAGE {
            return Err("message");
        }
        match (at + header).checked_add(usize::try_from(len).unwrap_or(usize::MAX)) {
            Some(end) if end < bytes.len() => at = end,
            _ => return Ok(()),
        }
    }
}

fn kind(r: Result<(), Refused>) -> Result<(), &'static str> {
    r.map_err(|e| match e {
        Refused::Message => "message",
        Refused::Control(_) => "control",
        Refused::FragmentedControl => "fragmented",
        Refused::Malformed(_) => "malformed",
    })
}

fuzz_target!(|data: &[u8]| {
    // The first two bytes say where the rest is cut in three reads.
    let [a, b, bytes @ ..] = data else { return };
    let whole = kind(Framing::default().feed(bytes));
    let (i, j) = {
        let i = usize::from(*a) * bytes.len() / 255;
        let j = usize::from(*b) * bytes.len() / 255;
        (i.min(j), i.max(j))
    };
    let mut f = Framing::default();
    let cut = f
        .feed(&bytes[..i])
        .and_then(|()| f.feed(&bytes[i..j]))
        .and_then(|()| f.feed(&bytes[j..]));
    assert_eq!(whole, kind(cut), "cut at {i} and {j}");
    assert_eq!(whole, by_hand(bytes));
});
