//! Any bytes as a server's reply (status from the first byte, then the body) and
//! as a Retry-After header: the OpenAI and Gemini readers never panic, an error
//! is one line, and a server's wait is clamped.
#![no_main]

use libfuzzer_sys::fuzz_target;
use moa_console::llm::reply::{gemini_text, openai_content, reply_json, server_wait};

fuzz_target!(|data: &[u8]| {
    let Some((&first, body)) = data.split_first() else {
        return;
    };
    // Mostly 200, sometimes an error status.
    let status = match first {
        0..=191 => 200,
        192..=223 => 429,
        224..=239 => 500,
        _ => 100 + u16::from(first),
    };
    let one_line = |e: &moa_console::llm::LlmError| {
        let s = e.to_string();
        assert!(
            !s.contains('\n'),
            "a reply error of more than one line: {s}"
        );
    };
    match reply_json("fuzz", status, body) {
        Ok(v) => {
            for r in [openai_content("fuzz", &v), gemini_text("fuzz", &v)] {
                if let Err(e) = r {
                    one_line(&e);
                }
            }
        }
        Err(e) => one_line(&e),
    }
    if let Some(w) = server_wait(&String::from_utf8_lossy(body)) {
        assert!(w.as_secs() <= 30, "a server wait of {w:?} was not clamped");
    }
});
