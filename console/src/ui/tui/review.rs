//! A recorded session replayed through the same views, read-only: step through
//! its events one by one, or play them.

use super::state::App;
use super::update::{self, Command};
use super::{views, Restore, TuiOptions, TICK};
use crate::session::Event;
use crossterm::event::{Event as TermEvent, EventStream, KeyCode, KeyEventKind};
use futures_util::StreamExt;

/// Events applied per tick while playing (100 a second).
const PLAY: usize = 10;

/// Shows `events` until the operator quits.
pub fn review(events: Vec<Event>, title: &str, ui: TuiOptions) -> std::io::Result<()> {
    let mut app = App::new(title, ui.colour, false);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        let mut terminal = ratatui::try_init()?;
        let _restore = Restore;
        let mut keys = EventStream::new();
        let mut tick = tokio::time::interval(TICK);
        let (mut at, mut playing) = (0usize, false);
        loop {
            app.review = Some((at, events.len(), playing));
            if app.dirty {
                terminal.draw(|f| views::draw(f, &app))?;
                app.dirty = false;
            }
            let mut step = 0;
            tokio::select! {
                ev = keys.next() => match ev {
                    Some(Ok(TermEvent::Key(k))) if k.kind == KeyEventKind::Press => match k.code {
                        KeyCode::Char('q') | KeyCode::Esc => break,
                        KeyCode::Char(' ') | KeyCode::Char('n') => step = 1,
                        KeyCode::Char('p') => {
                            playing = !playing;
                            app.dirty = true;
                        }
                        KeyCode::Char('G') => step = events.len(),
                        _ => {
                            // Views, folds, scrolling: as in a live session; never a reply.
                            let cmds = update::key(&mut app, k);
                            if cmds.contains(&Command::Quit) {
                                break;
                            }
                            app.confirm_quit = false;
                        }
                    },
                    Some(Ok(TermEvent::Resize(..))) => app.dirty = true,
                    Some(Ok(_)) => {}
                    Some(Err(_)) | None => break,
                },
                _ = tick.tick() => {
                    if playing {
                        step = PLAY;
                    }
                }
            }
            for e in events.iter().skip(at).take(step) {
                update::apply(&mut app, e);
                at += 1;
            }
            if at == events.len() && playing {
                playing = false;
                app.dirty = true;
            }
        }
        Ok::<(), std::io::Error>(())
    })
}
