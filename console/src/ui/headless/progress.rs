//! The headless trace's progress line: on a terminal (stderr), the model calls
//! under way, redrawn in place while they last and cleared when they end. Never
//! in `--json`, never into a file or pipe.

use crate::calls::InFlight;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;

pub struct CallLine {
    calls: InFlight,
    bar: Option<ProgressBar>,
}

impl CallLine {
    /// A progress line when stderr is a terminal; None otherwise.
    pub fn on_terminal(calls: InFlight) -> Option<CallLine> {
        std::io::stderr()
            .is_terminal()
            .then_some(CallLine { calls, bar: None })
    }

    /// Redraws the line from the calls in flight now (or clears it).
    pub fn refresh(&mut self) {
        let views = self.calls.snapshot();
        let Some(first) = views.first() else {
            if let Some(bar) = self.bar.take() {
                bar.finish_and_clear();
            }
            return;
        };
        let mut text = first.line();
        if views.len() > 1 {
            text += &format!(" (+{} more)", views.len() - 1);
        }
        let bar = self.bar.get_or_insert_with(|| {
            let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
            if let Ok(style) = ProgressStyle::with_template("{spinner} {msg}") {
                bar.set_style(style);
            }
            bar
        });
        bar.set_message(crate::secrets::for_terminal(&text).into_owned());
        bar.tick();
    }

    /// Runs `f` (a printed line) with the progress line out of its way.
    pub fn suspend<R>(&self, f: impl FnOnce() -> R) -> R {
        match &self.bar {
            Some(bar) => bar.suspend(f),
            None => f(),
        }
    }

    pub fn clear(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
    }
}
