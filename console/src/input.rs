//! Reading the files a user names (trees, session configs, answers, streams):
//! refused when they are not regular files (a device or a pipe may never end)
//! and by size before they are read, so a file cannot take the memory a limit
//! further on was meant to protect.

use std::io::Read;
use std::path::Path;

/// The default cap on one input file: 64 MiB (a 1,000,000-node tree, the
/// validator's limit, is about 40 MB of XML).
pub const DEFAULT_MAX_MB: u64 = 64;
/// Raises or lowers the cap, in MiB.
pub const MAX_MB_ENV: &str = "MOA_MAX_INPUT_MB";

/// A file that was not read, and why.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {problem}")]
pub struct InputError {
    pub path: String,
    pub problem: Problem,
}

#[derive(Debug, thiserror::Error)]
pub enum Problem {
    #[error("not a regular file (a device, a pipe or a directory); give a file")]
    NotRegular,
    #[error(
        "{size_mb:.1} MiB is over the input cap of {max_mb} MiB (set {MAX_MB_ENV} to raise it)"
    )]
    TooLarge { size_mb: f64, max_mb: u64 },
    #[error("{0}")]
    Io(String),
}

impl InputError {
    /// What is wrong, without the path (for errors that name the file themselves).
    pub fn reason(&self) -> String {
        self.problem.to_string()
    }
}

/// The cap in bytes: `MOA_MAX_INPUT_MB` when it is a whole number, else the default.
pub fn max_bytes() -> u64 {
    std::env::var(MAX_MB_ENV)
        .ok()
        .and_then(|v| v.trim().parse::<u64>().ok())
        .unwrap_or(DEFAULT_MAX_MB)
        .saturating_mul(1 << 20)
}

/// The text of `path`, refused before reading when it is not a regular file or
/// is over the cap (and while reading, should it grow past it).
pub fn read_text(path: &Path) -> Result<String, InputError> {
    let fail = |problem: Problem| InputError {
        path: path.display().to_string(),
        problem,
    };
    let io = |e: std::io::Error| fail(Problem::Io(e.to_string()));
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(fail(Problem::NotRegular));
    }
    let max = max_bytes();
    let too_large = |size: u64| {
        fail(Problem::TooLarge {
            size_mb: size as f64 / (1u64 << 20) as f64,
            max_mb: max >> 20,
        })
    };
    if meta.len() > max {
        return Err(too_large(meta.len()));
    }
    let mut text = String::new();
    std::fs::File::open(path)
        .map_err(io)?
        .take(max.saturating_add(1))
        .read_to_string(&mut text)
        .map_err(io)?;
    if text.len() as u64 > max {
        return Err(too_large(text.len() as u64));
    }
    Ok(text)
}

/// One line for a TOML error: `file:line:col: section.key: message`. toml's own
/// rendering quotes the offending line, which spans five lines and may echo a
/// value that is a secret.
pub fn toml_error(text: &str, file: &str, e: &toml::de::Error) -> String {
    moa_plugin_api::diagnostics::error_at(text, file, e.span(), e.message())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_toml_error_is_one_line_naming_the_field_and_never_quoting_the_line() {
        let text = "[models.m]\nprovider = \"openaii\"\napi_key = \"sk-secret\"\n";
        #[derive(serde::Deserialize)]
        #[allow(dead_code)]
        struct M {
            provider: Kind,
        }
        #[derive(serde::Deserialize)]
        #[serde(rename_all = "lowercase")]
        #[allow(dead_code)]
        enum Kind {
            Openai,
            Gemini,
        }
        #[derive(serde::Deserialize)]
        #[allow(dead_code)]
        struct C {
            models: std::collections::BTreeMap<String, M>,
        }
        let e = toml::from_str::<C>(text).err().unwrap();
        let line = toml_error(text, "s.toml", &e);
        assert_eq!(
            line,
            "s.toml:2:12: models.m.provider: unknown variant `openaii` (did you mean openai?)"
        );
        assert!(!line.contains("sk-secret"));
    }
}
