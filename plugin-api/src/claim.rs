//! Exclusive claims on what a driver commands (a serial device, a simulated
//! world, a log that stands for the motors): one process at a time holds one,
//! through an exclusive lock on a file that names the holder. The kernel
//! releases it however the process ends, so a crash never leaves one stale.
//! The console holds its sessions the same way.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::Path;

/// A claim this process holds; dropping it releases it.
#[derive(Debug)]
pub struct Claim {
    _file: File,
}

#[derive(Debug)]
pub enum ClaimError {
    /// Another process holds it: `P on host H` as that process wrote it.
    Held {
        holder: String,
    },
    Io(String),
}

impl std::fmt::Display for ClaimError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ClaimError::Held { holder } => write!(f, "held by process {holder}"),
            ClaimError::Io(m) => f.write_str(m),
        }
    }
}

/// This process as a claim names it: `PID on host HOST`.
pub fn this_process() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "?".into());
    format!(
        "{} on host {}",
        std::process::id(),
        crate::diagnostics::printable(host.trim())
    )
}

/// Claims `path` (created if missing) for this process, or says who has it.
pub fn claim(path: &Path) -> Result<Claim, ClaimError> {
    let io = |e: std::io::Error| ClaimError::Io(format!("{}: {e}", path.display()));
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(io)?;
    match file.try_lock() {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => {
            let mut holder = String::new();
            let _ = (&file).take(256).read_to_string(&mut holder);
            let holder = holder.trim();
            return Err(ClaimError::Held {
                holder: if holder.is_empty() {
                    "another process".into()
                } else {
                    crate::diagnostics::printable(holder).into_owned()
                },
            });
        }
        Err(TryLockError::Error(e)) => return Err(io(e)),
    }
    // Ours now: name the holder for whoever is refused next.
    file.set_len(0).map_err(io)?;
    file.rewind().map_err(io)?;
    writeln!(file, "{}", this_process()).map_err(io)?;
    Ok(Claim { _file: file })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_claim_is_exclusive_names_its_holder_and_is_released_when_dropped() {
        let path = std::env::temp_dir().join(format!("claim-test-{}.lock", std::process::id()));
        let held = claim(&path).unwrap();
        match claim(&path) {
            Err(ClaimError::Held { holder }) => assert_eq!(holder, this_process()),
            other => panic!("{other:?}"),
        }
        drop(held);
        let again = claim(&path).unwrap();
        drop(again);
        let _ = std::fs::remove_file(&path);
    }
}
