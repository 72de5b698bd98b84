//! The watch screen on the real terminal: its keys, the live events and the
//! tick, the screen redrawn each tick (ratatui sends only changed cells).

use super::Screen;
use crate::session::Event;
use crate::ui::tui::terminal;
use crossterm::event::{Event as TermEvent, KeyEventKind};
use std::time::{Duration, Instant};

/// The tick: events applied, play advanced and the screen drawn this often.
pub const TICK: Duration = Duration::from_millis(100);

/// Live events applied per tick at most: a flood cannot stall the keys.
const PER_TICK: usize = 20_000;

pub fn run(
    screen: &mut Screen,
    events: Option<std::sync::mpsc::Receiver<Event>>,
) -> std::io::Result<()> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        let _restore = terminal::Restore;
        let mut term = terminal::take_terminal()?;
        let mut keys = terminal::Keyboard::start();
        let mut signals = terminal::signal_feed();
        let mut tick = tokio::time::interval(TICK);
        let mut last = Instant::now();
        loop {
            term.draw(|f| screen.draw(f))?;
            tokio::select! {
                ev = keys.events.recv() => match ev {
                    Some(Ok(TermEvent::Key(k))) if k.kind == KeyEventKind::Press => {
                        if screen.key(k) {
                            return Ok(());
                        }
                    }
                    Some(Ok(_)) => {}
                    Some(Err(_)) | None => {
                        screen.leave();
                        return Ok(());
                    }
                },
                _ = tick.tick() => {
                    let now = Instant::now();
                    if let Some(rx) = &events {
                        for e in rx.try_iter().take(PER_TICK) {
                            screen.event(&e, now);
                        }
                    }
                    screen.tick(now.duration_since(last).as_secs_f64(), now);
                    last = now;
                }
                Some(_) = signals.recv() => {
                    screen.leave();
                    return Ok(());
                }
            }
        }
    })
}
