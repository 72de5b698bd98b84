//! Logs go to a file, never to the terminal the operator is reading.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use tracing_appender::non_blocking::WorkerGuard;

static PATH: OnceLock<PathBuf> = OnceLock::new();

/// The log file in use, if logging is on (the TUI's log pane tails it).
pub fn path() -> Option<PathBuf> {
    PATH.get().cloned()
}

fn default_dir() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_STATE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/state")))?;
    Some(base.join("moa-console"))
}

/// Starts file logging (filter from `MOA_LOG`, default `info`). A log that cannot be
/// opened is reported once on stderr and the command goes on without it.
pub fn init(file: Option<&Path>) -> Option<WorkerGuard> {
    let path = match file {
        Some(f) => f.to_path_buf(),
        None => default_dir()?.join("moa-console.log"),
    };
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if let Err(e) = std::fs::create_dir_all(dir) {
        errln!(
            "warning: cannot create log directory {}: {e}; logging is off",
            dir.display()
        );
        return None;
    }
    let mut options = std::fs::OpenOptions::new();
    options.create(true).append(true);
    // The log may name hosts, prompts and paths: the operator's only.
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
    let appender = match options.open(&path) {
        Ok(f) => {
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                let _ = f.set_permissions(std::fs::Permissions::from_mode(0o600));
            }
            f
        }
        Err(e) => {
            errln!(
                "warning: cannot open log file {}: {e}; logging is off",
                path.display()
            );
            return None;
        }
    };
    let _ = PATH.set(path.clone());
    let (writer, guard) = tracing_appender::non_blocking(Redacting(appender));
    let filter =
        tracing_subscriber::EnvFilter::try_from_env("MOA_LOG").unwrap_or_else(|_| "info".into());
    let _ = tracing_subscriber::fmt()
        .with_writer(writer)
        .with_ansi(false)
        .with_env_filter(filter)
        .try_init();
    Some(guard)
}

/// The log file, with the session's secrets redacted from every line (a server
/// that echoes a key in an error, a plugin that logs its config). The
/// non-blocking writer hands over each event's text whole.
struct Redacting(std::fs::File);

impl std::io::Write for Redacting {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let text = String::from_utf8_lossy(buf);
        self.0
            .write_all(moa_console::secrets::redact(&text).as_bytes())?;
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()
    }
}
