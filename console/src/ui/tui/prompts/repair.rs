//! A repair of the running tree while the robot holds: the failure, the
//! estimates, the diff; k keeps it, e opens a note for another round (Enter
//! sends it, Esc closes it), s stops the run, t folds the diff away and back.

use super::super::editor::Editor;
use super::super::operator::Reply;
use super::super::state::App;
use super::super::views::{accent, fit};
use super::{bounded, keys_line, note_key, note_lines, Component, KeyOut};
use crate::session::operators::{RepairChoice, RepairReview};
use crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;
use ratatui::style::Color;
use ratatui::text::Line;

#[derive(Debug, Clone)]
pub struct Repair {
    pub review: RepairReview,
    /// The note for another round, while it is written.
    pub note: Option<Editor>,
    /// The diff folded away (`t`), so the tree has the screen.
    pub folded: bool,
}

/// Rows the failure of a repair prompt takes at most.
const FAILURE_ROWS: usize = 2;

/// How many of a diff's removed and added lines fit in `room` rows: all when
/// they fit, else each side at least one and the added side (the proposal)
/// the larger share.
fn diff_rows(old: usize, new: usize, room: usize) -> (usize, usize) {
    if old + new <= room {
        return (old, new);
    }
    let o = old.min((room / 3).max(1));
    (o, new.min(room.saturating_sub(o)))
}

impl Repair {
    /// The failure whole where it fits in two rows (its reason is last), and
    /// the estimates before and after.
    fn head(&self, w: usize) -> Vec<Line<'static>> {
        let r = &self.review;
        let est = |p: Option<f64>| p.map_or("–".to_string(), |p| format!("{p:.3}"));
        let what = format!("{} at {}", r.failure, r.path);
        let wrapped = textwrap::wrap(&what, w.max(1));
        let mut lines: Vec<Line> = wrapped
            .iter()
            .take(FAILURE_ROWS)
            .enumerate()
            .map(|(k, l)| {
                if k + 1 == FAILURE_ROWS && wrapped.len() > FAILURE_ROWS {
                    Line::from(fit(&format!("{l} {}", wrapped[k + 1..].join(" ")), w))
                } else {
                    Line::from(l.to_string())
                }
            })
            .collect();
        lines.push(Line::from(fit(
            &format!(
                "tree v{}: estimate {} → {}",
                r.version,
                est(r.estimate_old),
                est(r.estimate_new)
            ),
            w,
        )));
        lines
    }

    /// One side of the diff, `shown` of its lines (the last says how many
    /// more when they are cut).
    fn side(
        app: &App,
        all: &[String],
        shown: usize,
        sign: &str,
        c: Color,
        w: usize,
    ) -> Vec<Line<'static>> {
        let cut = shown < all.len();
        let keep = if cut { shown.saturating_sub(1) } else { shown };
        let mut lines: Vec<Line> = all[..keep]
            .iter()
            .map(|l| Line::styled(fit(&format!("{sign} {l}"), w), accent(app, c)))
            .collect();
        if cut && shown > 0 {
            let more = format!(
                "{sign} … {} more lines (t shows the tree)",
                all.len() - keep
            );
            lines.push(Line::styled(fit(&more, w), accent(app, c)));
        }
        lines
    }
}

impl Component for Repair {
    fn height(&self, _app: &App, area: Rect) -> u16 {
        if self.folded && self.note.is_none() {
            return bounded((FAILURE_ROWS + 2) as u16, area);
        }
        let r = &self.review;
        let want = (2 + FAILURE_ROWS + r.old.len() + r.new.len()) as u16
            + self
                .note
                .as_ref()
                .map_or(0, |e| 1 + e.text.matches('\n').count() as u16)
            + 2;
        // The tree and the held robot stay in view above a long diff.
        want.min(area.height * 2 / 3).max(6)
    }

    fn title(&self, _width: u16) -> String {
        format!(" repair round {}: the robot holds ", self.review.round + 1)
    }

    fn lines(&self, app: &App, area: Rect) -> Vec<Line<'static>> {
        let w = area.width.saturating_sub(2) as usize;
        let r = &self.review;
        let mut lines = self.head(w);
        let tail = self
            .note
            .as_ref()
            .map_or(1, |e| 1 + e.text.split('\n').count());
        let room = (area.height as usize).saturating_sub(2 + lines.len() + tail);
        let (old, new) = diff_rows(r.old.len(), r.new.len(), room);
        if !self.folded || self.note.is_some() {
            lines.extend(Repair::side(app, &r.old, old, "-", Color::Red, w));
            lines.extend(Repair::side(app, &r.new, new, "+", Color::Green, w));
        }
        match &self.note {
            Some(e) => lines.extend(note_lines(
                e,
                "your note for another round (Enter sends, Esc back):",
                w,
            )),
            None if self.folded => lines.push(keys_line(
                "k keep it and go on · e another round with a note · s stop · t the diff",
                "k keep · e note · s stop · t diff",
                w,
            )),
            None => lines.push(keys_line(
                "k keep it and go on · e another round with a note · s stop · t tree",
                "k keep · e note · s stop · t tree",
                w,
            )),
        }
        lines
    }

    fn key(&mut self, k: &KeyEvent, history: &[String]) -> KeyOut {
        if self.note.is_some() {
            return match note_key(&mut self.note, k, history) {
                KeyOut::Reply(Reply::Note(Some(t))) => {
                    KeyOut::Reply(Reply::Repair(RepairChoice::Note(t)))
                }
                other => other,
            };
        }
        match k.code {
            KeyCode::Char('k') => KeyOut::Reply(Reply::Repair(RepairChoice::Keep)),
            KeyCode::Char('s') => KeyOut::Reply(Reply::Repair(RepairChoice::Stop)),
            KeyCode::Char('e') => {
                self.note = Some(Editor::default());
                KeyOut::Taken
            }
            // The tree in full while the robot holds, and back to the diff.
            KeyCode::Char('t') => {
                self.folded = !self.folded;
                KeyOut::ShowTree
            }
            _ => KeyOut::Unhandled,
        }
    }

    fn hint(&self) -> &'static str {
        match (&self.note, self.folded) {
            (None, true) => "k keep · e note · s stop · t diff",
            (None, false) => "k keep · e note · s stop · t tree",
            (Some(_), _) => "Enter send the note · Esc back",
        }
    }
}
