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

#[derive(Debug, thiserror::Error)]
pub enum InputError {
    #[error("{path}: not a regular file (a device, a pipe or a directory); give a file")]
    NotRegular { path: String },
    #[error("{path}: {size_mb:.1} MiB is over the input cap of {max_mb} MiB (set {MAX_MB_ENV} to raise it)")]
    TooLarge {
        path: String,
        size_mb: f64,
        max_mb: u64,
    },
    #[error("{path}: {message}")]
    Io { path: String, message: String },
}

impl InputError {
    /// What is wrong, without the path (for errors that name the file themselves).
    pub fn reason(&self) -> String {
        let full = self.to_string();
        let path = match self {
            InputError::NotRegular { path } | InputError::Io { path, .. } => path,
            InputError::TooLarge { path, .. } => path,
        };
        full.strip_prefix(path.as_str())
            .and_then(|r| r.strip_prefix(": "))
            .unwrap_or(&full)
            .to_string()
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
    let name = path.display().to_string();
    let io = |e: std::io::Error| InputError::Io {
        path: name.clone(),
        message: e.to_string(),
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(InputError::NotRegular { path: name });
    }
    let max = max_bytes();
    let too_large = |size: u64| InputError::TooLarge {
        path: name.clone(),
        size_mb: size as f64 / (1u64 << 20) as f64,
        max_mb: max >> 20,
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
