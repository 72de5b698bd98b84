//! Everything the commands print goes through here: text from outside (models,
//! servers, plugins, files) reaches the terminal with its escape sequences made
//! harmless and the session's secrets redacted, and a closed stdout (`| head`,
//! a dead SSH pipe) is an error the command returns, never a panic.

use moa_console::secrets::for_terminal;
use std::fmt;
use std::io::{self, Write};

/// Writes `args` (and a newline) to stdout, made safe.
pub fn stdout(args: fmt::Arguments<'_>, newline: bool) -> io::Result<()> {
    let text = args.to_string();
    let mut out = io::stdout().lock();
    out.write_all(for_terminal(&text).as_bytes())?;
    if newline {
        out.write_all(b"\n")?;
    }
    out.flush()
}

/// Writes one line to stderr, made safe; a closed stderr is not reported
/// anywhere else, so it is ignored.
pub fn stderr(args: fmt::Arguments<'_>) {
    let text = args.to_string();
    let mut err = io::stderr().lock();
    let _ = err.write_all(for_terminal(&text).as_bytes());
    let _ = err.write_all(b"\n");
}

/// Whether an error chain ends in a closed pipe.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<io::Error>()
            .is_some_and(|io| io.kind() == io::ErrorKind::BrokenPipe)
    })
}

/// `println!` that returns the write's error.
macro_rules! outln {
    () => { $crate::cli::out::stdout(format_args!(""), true) };
    ($($t:tt)*) => { $crate::cli::out::stdout(format_args!($($t)*), true) };
}

/// `print!` that returns the write's error.
macro_rules! out {
    ($($t:tt)*) => { $crate::cli::out::stdout(format_args!($($t)*), false) };
}

/// `eprintln!`, made safe.
macro_rules! errln {
    ($($t:tt)*) => { $crate::cli::out::stderr(format_args!($($t)*)) };
}
