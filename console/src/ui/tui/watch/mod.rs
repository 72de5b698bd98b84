//! The watch screen: a BT.CPP tree's execution events shown as they come
//! (an attached executor) or along a timeline (a replayed log), with no node
//! limit, the running list, search, folds, transitions, and, when an
//! executor answers, its blackboard and hooks.
//!
//! Attach opens it with [`watch_live`] (a receiver of the executor's events
//! and the executor); `replay` with [`watch_replay`] (a file's events).

pub mod bar;
pub mod effects;
pub mod keys;
pub mod model;
pub mod panes;
mod run;
pub mod state;
pub mod timeline;
pub mod view;

#[cfg(test)]
mod tests;

use crate::monitor::remote::RemoteExecutor;
use crate::session::Event;
use crossterm::event::KeyEvent;
use state::Watch;
use timeline::Timeline;

/// The watch screen's state with what it asks things of: the executor (live)
/// or the timeline (a replay). Tests drive it as the loop does.
pub struct Screen {
    pub watch: Watch,
    pub timeline: Option<Timeline>,
    remote: Option<Box<dyn RemoteExecutor>>,
    /// The last event's time and when it came (live: the clock between events).
    seen: Option<(f64, std::time::Instant)>,
}

impl Screen {
    /// Watching events as they come; `remote` when an executor answers.
    pub fn live(title: &str, colour: bool, remote: Option<Box<dyn RemoteExecutor>>) -> Screen {
        Screen {
            watch: Watch::new(title, colour, remote.is_some()),
            timeline: None,
            remote,
            seen: None,
        }
    }

    /// A recording's execution events along a timeline, at its start.
    pub fn replay(events: Vec<Event>, title: &str, colour: bool) -> Screen {
        let mut watch = Watch::new(title, colour, false);
        let exec = events
            .into_iter()
            .filter_map(|e| match e {
                Event::Exec(s) => Some(s),
                _ => None,
            })
            .collect();
        let timeline = Some(Timeline::new(exec, &mut watch));
        Screen {
            watch,
            timeline,
            remote: None,
            seen: None,
        }
    }

    /// A live event: the tree's, or a warning (the executor's notice) for
    /// the bar; other kinds are not the tree's and are left.
    pub fn event(&mut self, e: &Event, now: std::time::Instant) {
        match e {
            Event::Exec(s) => {
                self.watch.apply(s, s.t);
                self.watch.clock = s.t;
                self.seen = Some((s.t, now));
            }
            Event::Warning(w) => self.watch.notice = Some(w.message.clone()),
            _ => {}
        }
    }

    /// One key; true when the screen is left (its hooks taken off).
    pub fn key(&mut self, k: KeyEvent) -> bool {
        for c in self.watch.key(k) {
            let (w, r, t) = (&mut self.watch, &mut self.remote, &mut self.timeline);
            if effects::perform(w, r, t, c) {
                effects::take_off_hooks(w, r);
                return true;
            }
        }
        false
    }

    /// The tick: a replay plays on by `dt` wall seconds; a live clock runs
    /// on from the last event; the executor says where it is held.
    pub fn tick(&mut self, dt: f64, now: std::time::Instant) {
        if let Some(t) = &mut self.timeline {
            t.tick(&mut self.watch, dt);
        }
        if let Some((t, at)) = self.seen {
            self.watch.clock = t + now.saturating_duration_since(at).as_secs_f64();
        }
        if let Some(r) = &mut self.remote {
            self.watch.held = r.held_at();
        }
    }

    /// Leaving without a key (a signal, the terminal gone): hooks off.
    pub fn leave(&mut self) {
        effects::take_off_hooks(&mut self.watch, &mut self.remote);
    }

    pub fn draw(&mut self, f: &mut ratatui::Frame) {
        self.watch.wide = f.area().width >= view::BESIDE;
        view::draw(f, &self.watch);
    }
}

/// Attach's entry: the executor's execution events as they come on `events`
/// (a `RUN_STARTED` with the node table, whose `tree` is the main tree's ID,
/// then `TRANSITION`s; a `WARNING` is the executor's notice, shown on the
/// bar), and the executor for its blackboard and hooks, on
/// this terminal until the operator quits (hooks set here are removed then).
pub fn watch_live(
    events: std::sync::mpsc::Receiver<Event>,
    remote: Option<Box<dyn RemoteExecutor>>,
    title: &str,
    ui: &super::TuiOptions,
) -> std::io::Result<()> {
    let mut screen = Screen::live(title, ui.colour, remote);
    run::run(&mut screen, Some(events))
}

/// Replay's entry: a recording's events (those of its tree) along a
/// timeline, on this terminal until the operator quits.
pub fn watch_replay(
    events: Vec<Event>,
    title: &str,
    ui: &super::TuiOptions,
) -> std::io::Result<()> {
    let mut screen = Screen::replay(events, title, ui.colour);
    run::run(&mut screen, None)
}
