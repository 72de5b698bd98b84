//! Any bytes as a session config: nothing panics, an error is one line, and a
//! config that loads stores (redacted) as TOML that reads back with every
//! secret-named value gone.
#![no_main]

use libfuzzer_sys::fuzz_target;
use moa_console::session::config::{is_secret_key, redacted, SessionConfig};

fn secrets_redacted(v: &toml::Value) -> bool {
    match v {
        toml::Value::Table(t) => t.iter().all(|(k, v)| {
            if is_secret_key(k) {
                v.as_str() == Some("<redacted>")
            } else {
                secrets_redacted(v)
            }
        }),
        toml::Value::Array(a) => a.iter().all(secrets_redacted),
        _ => true,
    }
}

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    match SessionConfig::parse(&text, "fuzz.toml") {
        Err(e) => {
            let line = e.to_string();
            assert!(
                !line.contains('\n'),
                "a config error of more than one line: {line}"
            );
        }
        Ok(_) => {
            let stored = redacted(&text);
            let back: toml::Value = toml::from_str(&stored).expect("the stored config reads back");
            assert!(secrets_redacted(&back), "a secret survived: {stored}");
        }
    }
});
