//! Any bytes as a Groot2 client's side of a connection, split at any points:
//! ZMTP framing never panics, never yields a message or command past the
//! limits, never holds more than a message may, and the READY parser never
//! reads past its command.
#![no_main]

use libfuzzer_sys::fuzz_target;
use moa_console::monitor::groot2::zmtp::{self, Decoder, Item, Limits};

fuzz_target!(|data: &[u8]| {
    // The first byte picks the chunk size the bytes arrive in; a greeting is
    // put first half the time, so the frames behind it are reached.
    let Some((&pick, rest)) = data.split_first() else {
        return;
    };
    let mut wire = Vec::with_capacity(rest.len() + zmtp::GREETING);
    if pick & 0x80 != 0 {
        wire.extend_from_slice(&zmtp::greeting());
    }
    wire.extend_from_slice(rest);
    let chunk = usize::from(pick & 0x7f).max(1);
    let limits = Limits {
        frame: 512,
        frames: 4,
        message: 1024,
        command: 256,
    };
    let mut decoder = Decoder::new(limits);
    for piece in wire.chunks(chunk) {
        let mut input = piece;
        loop {
            match decoder.next(&mut input) {
                Ok(Some(Item::Message(parts))) => {
                    assert!(parts.len() <= limits.frames);
                    assert!(parts.iter().all(|p| p.len() <= limits.frame));
                    assert!(parts.iter().map(Vec::len).sum::<usize>() <= limits.message);
                }
                Ok(Some(Item::Command { name, data })) => {
                    assert!(!name.is_empty() && 1 + name.len() + data.len() <= limits.command);
                    if let Ok(Some(t)) = zmtp::socket_type(&data) {
                        assert!(t.len() <= data.len());
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    assert!(!e.to_string().contains('\n'));
                    return;
                }
            }
            assert!(decoder.held() <= limits.message);
        }
        assert!(input.is_empty(), "a piece was not all taken");
    }
});
