//! The watch screen's keys: what each changes in the state, and what it asks
//! of the executor or the replay's timeline (carried out by the screen).

use super::state::{Confirm, Pane, Watch};
use crate::bt::engine::Status;
use crate::monitor::remote::{HookMode, HookPosition};
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

/// What a key asks beyond the state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    Quit,
    /// Fetch the blackboard of the selected node's tree instance.
    Blackboard,
    SetHook(u16, HookPosition, HookMode),
    /// Take off the node's hooks.
    RemoveHooks(u16),
    Resume(u16),
    ResumeAll,
    /// List the executor's hooks.
    Hooks,
    /// The timeline: by transitions, by seconds, to the start or end.
    Step(i64),
    Jump(f64),
    Start,
    End,
    Play,
    Speed,
}

/// Rows a page key moves.
const PAGE: usize = 10;

impl Watch {
    /// One key press: the state changed, the commands to carry out.
    pub fn key(&mut self, k: KeyEvent) -> Vec<Command> {
        if self.help {
            self.help = false;
            return match k.code {
                KeyCode::Char('q') => vec![Command::Quit],
                _ => Vec::new(),
            };
        }
        if let Some(c) = self.confirm {
            return self.confirm_key(c, k);
        }
        if let Some(q) = &mut self.search.typing {
            match k.code {
                KeyCode::Esc => self.search.typing = None,
                KeyCode::Enter => {
                    self.search.query = std::mem::take(q);
                    self.search.typing = None;
                    if !self.search.query.is_empty() {
                        self.find(true, true);
                    }
                }
                KeyCode::Backspace => {
                    q.pop();
                }
                KeyCode::Char(c) if !k.modifiers.contains(KeyModifiers::CONTROL) => q.push(c),
                _ => {}
            }
            return Vec::new();
        }
        if k.modifiers.contains(KeyModifiers::CONTROL) && k.code == KeyCode::Char('c') {
            return vec![Command::Quit];
        }
        self.note = None;
        if let Some(c) = self.move_key(k.code) {
            return c;
        }
        if self.remote {
            if let Some(c) = self.remote_key(k.code) {
                return c;
            }
        }
        if self.place.is_some() {
            if let Some(c) = timeline_key(k.code) {
                return vec![c];
            }
        }
        Vec::new()
    }

    /// The tree's, the search's and the panes' keys.
    fn move_key(&mut self, code: KeyCode) -> Option<Vec<Command>> {
        let n = self.visible().len();
        let last = n.saturating_sub(1);
        match code {
            KeyCode::Char('q') => return Some(vec![Command::Quit]),
            KeyCode::Char('?') => self.help = true,
            KeyCode::Up | KeyCode::Char('k') => self.selected = self.selected.saturating_sub(1),
            KeyCode::Down | KeyCode::Char('j') => self.selected = (self.selected + 1).min(last),
            KeyCode::PageUp => self.selected = self.selected.saturating_sub(PAGE),
            KeyCode::PageDown => self.selected = (self.selected + PAGE).min(last),
            KeyCode::Char('g') => self.selected = 0,
            KeyCode::Char('G') => self.selected = last,
            KeyCode::Char('z') => self.fold(),
            KeyCode::Char('Z') => self.fold_all(),
            KeyCode::Char('/') => self.search.typing = Some(String::new()),
            KeyCode::Char('n') if !self.search.query.is_empty() => self.find(true, false),
            KeyCode::Char('N') if !self.search.query.is_empty() => self.find(false, false),
            KeyCode::Esc => self.search.query.clear(),
            KeyCode::Tab => return Some(self.next_pane()),
            KeyCode::Char('J') => self.scroll = self.scroll.saturating_sub(1),
            KeyCode::Char('K') => {
                self.scroll = self.scroll.saturating_add(1).min(super::state::RECENT)
            }
            KeyCode::Char('f') => {
                self.filter = !self.filter;
                self.scroll = 0;
            }
            _ => return None,
        }
        Some(self.refetch())
    }

    /// The blackboard follows the selection to another tree instance.
    fn refetch(&self) -> Vec<Command> {
        let want = self.selected_uid().and_then(|u| self.live.tree.instance(u));
        let shown = self.board.as_ref().map(|b| &b.instance);
        if self.remote && self.pane_shown() == Pane::Blackboard && want.as_ref() != shown {
            vec![Command::Blackboard]
        } else {
            Vec::new()
        }
    }

    fn next_pane(&mut self) -> Vec<Command> {
        let panes = self.panes();
        let at = panes.iter().position(|p| *p == self.pane_shown());
        self.pane = panes[at.map_or(0, |a| (a + 1) % panes.len())];
        self.scroll = 0;
        match self.pane {
            Pane::Blackboard => vec![Command::Blackboard],
            Pane::Hooks => vec![Command::Hooks],
            _ => Vec::new(),
        }
    }

    /// The executor's keys, on the selected node.
    fn remote_key(&mut self, code: KeyCode) -> Option<Vec<Command>> {
        let uid = self.selected_uid()?;
        let u = u16::try_from(uid).ok()?;
        let c = match code {
            KeyCode::Char('e') => {
                self.board_open = !self.board_open;
                return Some(Vec::new());
            }
            KeyCode::Char('r') => Command::Blackboard,
            KeyCode::Char('b') => Command::SetHook(u, HookPosition::Before, HookMode::Breakpoint),
            KeyCode::Char('a') => Command::SetHook(u, HookPosition::After, HookMode::Breakpoint),
            KeyCode::Char('c') => Command::Resume(self.held.unwrap_or(u)),
            KeyCode::Char('C') => Command::ResumeAll,
            KeyCode::Char('x') => Command::RemoveHooks(u),
            KeyCode::Char('R') => {
                self.confirm = Some(Confirm::Choose(uid));
                return Some(Vec::new());
            }
            _ => return None,
        };
        Some(vec![c])
    }

    /// The replace hook's two steps: the result, then y.
    fn confirm_key(&mut self, c: Confirm, k: KeyEvent) -> Vec<Command> {
        self.confirm = None;
        match (c, k.code) {
            (Confirm::Choose(uid), code) => {
                let to = match code {
                    KeyCode::Char('s') => Status::Success,
                    KeyCode::Char('f') => Status::Failure,
                    KeyCode::Char('k') => Status::Skipped,
                    _ => return Vec::new(),
                };
                self.confirm = Some(Confirm::Replace(uid, to));
                Vec::new()
            }
            (Confirm::Replace(uid, to), KeyCode::Char('y')) => match u16::try_from(uid) {
                Ok(u) => vec![Command::SetHook(
                    u,
                    HookPosition::Before,
                    HookMode::Replace(to),
                )],
                Err(_) => Vec::new(),
            },
            _ => {
                self.note = Some("not replaced".into());
                Vec::new()
            }
        }
    }
}

/// A replay's timeline keys.
fn timeline_key(code: KeyCode) -> Option<Command> {
    Some(match code {
        KeyCode::Right => Command::Step(1),
        KeyCode::Left => Command::Step(-1),
        KeyCode::Char(']') => Command::Jump(1.0),
        KeyCode::Char('[') => Command::Jump(-1.0),
        KeyCode::Char('}') => Command::Jump(10.0),
        KeyCode::Char('{') => Command::Jump(-10.0),
        KeyCode::Home => Command::Start,
        KeyCode::End => Command::End,
        KeyCode::Char(' ') => Command::Play,
        KeyCode::Char('p') => Command::Speed,
        _ => return None,
    })
}
