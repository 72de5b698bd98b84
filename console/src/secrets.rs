//! The session's own secrets (the API keys its config names by environment
//! variable), kept in memory so that any text about to be printed, logged or
//! stored can be cleaned of them: a server that echoes the key it was sent
//! ("Incorrect API key provided: sk-…") must not put it on a terminal or disk.
//! A leaf: it imports nothing of the crate.

use std::borrow::Cow;
use std::sync::RwLock;

static SECRETS: RwLock<Vec<String>> = RwLock::new(Vec::new());

/// What stands where a secret was.
pub const REDACTED: &str = "[redacted]";

/// Shorter values are not searched for: they would match ordinary text.
const MIN_LEN: usize = 8;

/// Remembers `value` as a secret of this process.
pub fn register(value: &str) {
    let value = value.trim();
    if value.len() < MIN_LEN {
        return;
    }
    let mut s = SECRETS.write().unwrap_or_else(|e| e.into_inner());
    if !s.iter().any(|v| v == value) {
        s.push(value.to_string());
        // Longest first, so a key that contains another is redacted whole.
        s.sort_by_key(|v| std::cmp::Reverse(v.len()));
    }
}

/// Registers the value of every environment variable a session config names
/// under a secret-like `…_env` key (`api_key_env = "OPENAI_API_KEY"`), in the
/// models and in every plugin's config.
pub fn register_from_config(table: &toml::Table) {
    fn walk(v: &toml::Value) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    if let (Some(name), toml::Value::String(var)) = (k.strip_suffix("_env"), v) {
                        if is_secret_key(name) {
                            if let Ok(value) = std::env::var(var) {
                                register(&value);
                            }
                        }
                    }
                    walk(v);
                }
            }
            toml::Value::Array(a) => a.iter().for_each(walk),
            _ => {}
        }
    }
    for v in table.values() {
        walk(v);
    }
}

/// Whether any secret is registered (nothing to redact otherwise).
pub fn any() -> bool {
    !SECRETS.read().unwrap_or_else(|e| e.into_inner()).is_empty()
}

/// Whether a config key names a secret (`api_key`, `token`, `password`, …); a
/// key ending in `_env` names an environment variable and is kept.
pub fn is_secret_key(key: &str) -> bool {
    let k = key.to_ascii_lowercase();
    if k.ends_with("_env") {
        return false;
    }
    k == "key"
        || k.ends_with("_key")
        || [
            "apikey",
            "api_key",
            "secret",
            "password",
            "passwd",
            "token",
            "bearer",
            "credential",
        ]
        .iter()
        .any(|s| k.contains(s))
}

/// The config text as the store keeps it: every value under a secret-like key,
/// at any depth, replaced by [`REDACTED`] (comments and layout are not kept).
pub fn redact_config(text: &str) -> String {
    fn walk(v: &mut toml::Value) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t.iter_mut() {
                    if is_secret_key(k) {
                        *v = toml::Value::String(REDACTED.into());
                    } else {
                        walk(v);
                    }
                }
            }
            toml::Value::Array(a) => a.iter_mut().for_each(walk),
            _ => {}
        }
    }
    match toml::from_str::<toml::Value>(text) {
        Ok(mut v) => {
            walk(&mut v);
            toml::to_string(&v).unwrap_or_default()
        }
        // Only validated configs are stored; an unreadable one is not kept at all.
        Err(_) => String::new(),
    }
}

/// `text` with every registered secret replaced by [`REDACTED`].
pub fn redact(text: &str) -> Cow<'_, str> {
    let s = SECRETS.read().unwrap_or_else(|e| e.into_inner());
    if !s.iter().any(|v| text.contains(v.as_str())) {
        return Cow::Borrowed(text);
    }
    let mut out = text.to_string();
    for v in s.iter() {
        out = out.replace(v.as_str(), REDACTED);
    }
    Cow::Owned(out)
}

/// The text a terminal may be shown: secrets redacted, escapes made harmless
/// (line breaks kept).
pub fn for_terminal(text: &str) -> Cow<'_, str> {
    match redact(text) {
        Cow::Borrowed(t) => moa_plugin_api::diagnostics::terminal(t),
        Cow::Owned(t) => Cow::Owned(moa_plugin_api::diagnostics::terminal(&t).into_owned()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_registered_key_is_redacted_wherever_it_is_echoed() {
        register("sk-test-redact-0123456789");
        register("short");
        let echoed = "HTTP 401: Incorrect API key provided: Bearer sk-test-redact-0123456789.";
        assert_eq!(
            redact(echoed),
            "HTTP 401: Incorrect API key provided: Bearer [redacted]."
        );
        assert!(matches!(redact("short and plain"), Cow::Borrowed(_)));
        assert_eq!(
            for_terminal("\x1b[2Jsk-test-redact-0123456789\n"),
            "\\u001b[2J[redacted]\n"
        );
    }

    #[test]
    fn keys_named_by_a_config_are_registered_from_the_environment() {
        std::env::set_var("MOA_TEST_SECRET_FROM_CONFIG", "tok-from-config-abcdef");
        let t: toml::Table = toml::from_str(
            "[models.m]\napi_key_env = \"MOA_TEST_SECRET_FROM_CONFIG\"\n[policies.p]\nconfig = { url_env = \"HOME\" }\n",
        )
        .unwrap();
        register_from_config(&t);
        assert_eq!(redact("got tok-from-config-abcdef"), "got [redacted]");
    }
}
