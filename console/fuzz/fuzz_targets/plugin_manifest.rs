//! Any bytes as a plugin's manifest (fields split at NUL bytes) and as the
//! layout report abi_stable writes about a library: the readers never panic, a
//! refusal is one line, and what is kept has no raw control characters.
#![no_main]

use libfuzzer_sys::fuzz_target;
use moa_console::plugins::api::abi_stable::std_types::{RString, RVec};
use moa_console::plugins::api::{Manifest, PluginKind};
use moa_console::plugins::{read_manifest, summarize_layout_report};

fuzz_target!(|data: &[u8]| {
    let mut fields = data.split(|b| *b == 0).map(String::from_utf8_lossy);
    let mut next = || RString::from(fields.next().unwrap_or_default().as_ref());
    let (name, version, api_version, description, kinds, config_example) =
        (next(), next(), next(), next(), next(), next());
    let kinds: RVec<PluginKind> = kinds
        .bytes()
        .map(|b| PluginKind::ALL[usize::from(b) % PluginKind::ALL.len()])
        .collect();
    let m = Manifest {
        name,
        version,
        api_version,
        description,
        kinds,
        config_example,
    };
    match read_manifest(&m) {
        Ok(info) => {
            assert!(!info.name.is_empty());
            assert!(!info.kinds.is_empty());
            assert!(!info.description.chars().any(char::is_control));
            assert!(!info
                .config_example
                .chars()
                .any(|c| c.is_control() && c != '\n' && c != '\t'));
        }
        Err(e) => assert!(
            !e.contains('\n'),
            "a manifest refusal of more than one line: {e}"
        ),
    }
    let _ = summarize_layout_report(&String::from_utf8_lossy(data));
});
