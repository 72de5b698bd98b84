//! A repair of the running tree while the robot holds: the failure, the
//! estimates, the diff; k keeps it, e opens a note for another round (Enter
//! sends it, Esc closes it), s stops the run, t folds the diff away and back.
//! A risky one says why from the start, and only K keeps it.

use super::super::editor::Editor;
use super::super::operator::Reply;
use super::super::state::App;
use super::super::views::tree::{no_room_for_panel, TREE_ROWS};
use super::super::views::{accent, fit};
use super::{bounded, keys_line, note_key, note_lines, Component, KeyOut};
use crate::session::operators::{RepairChoice, RepairReview};
use crate::session::recovery::diff::{Side, TreeDiff};
use crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;
use ratatui::style::{Color, Modifier};
use ratatui::text::Line;

#[derive(Debug, Clone)]
pub struct Repair {
    pub review: RepairReview,
    /// The note for another round, while it is written.
    pub note: Option<Editor>,
    /// The diff folded away (`t`), so the tree has the screen.
    pub folded: bool,
    /// The failed step and its repair, node by node (boxed: the prompt's
    /// other kinds are far smaller).
    pub diff: Box<TreeDiff>,
    /// `k` was pressed on a risky repair: the reason is said again.
    pub warned: bool,
}

/// Rows the failure of a repair prompt takes at most.
const FAILURE_ROWS: usize = 2;

impl Repair {
    pub fn new(review: RepairReview) -> Repair {
        let diff = Box::new(crate::session::recovery::diff::diff(
            &review.old,
            &review.new,
        ));
        Repair {
            review,
            note: None,
            folded: false,
            diff,
            warned: false,
        }
    }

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
                "tree v{}: +{} / −{} nodes, estimate {} → {}",
                r.version,
                self.diff.added,
                self.diff.removed,
                est(r.estimate_old),
                est(r.estimate_new)
            ),
            w,
        )));
        lines
    }

    /// The failed step's ancestors in the running tree (as the tree view
    /// names them), root first: where the diff sits.
    fn ancestors(app: &App, path: &str) -> Vec<String> {
        let Some(shown) = app.tree.before_repair.as_ref() else {
            return Vec::new();
        };
        let labels = crate::ui::nodes::labels(&shown.nodes);
        let Some((&uid, _)) = labels.iter().find(|(_, l)| l.path == path) else {
            return Vec::new();
        };
        let mut up = Vec::new();
        let mut at = shown.nodes.get(uid as usize - 1).and_then(|n| n.parent);
        while let Some(p) = at.filter(|_| up.len() < shown.nodes.len()) {
            let Some(n) = shown.nodes.get(p as usize - 1) else {
                break;
            };
            up.push(format!(
                "{} {}",
                crate::bt::render::glyph(n),
                crate::bt::render::label(n)
            ));
            at = n.parent;
        }
        up.reverse();
        up
    }

    /// The diff in `room` rows: the ancestors, then the step's lines (the last
    /// row says how many more when they are cut).
    fn diff_lines(&self, app: &App, room: usize, w: usize) -> Vec<Line<'static>> {
        let up = Repair::ancestors(app, &self.review.path);
        // The ancestors give way to the diff itself when rows are short.
        let up = &up[up.len().saturating_sub(room / 3)..];
        let mut lines: Vec<Line> = up
            .iter()
            .enumerate()
            .map(|(d, l)| Line::from(fit(&format!("  {}{l}", "  ".repeat(d)), w)))
            .collect();
        let base = up.len();
        let all = &self.diff.lines;
        let room = room.saturating_sub(lines.len());
        let cut = all.len() > room;
        let keep = if cut {
            room.saturating_sub(1)
        } else {
            all.len()
        };
        for l in &all[..keep] {
            let (sign, c) = match l.side {
                Side::Kept => (" ", None),
                Side::Removed => ("−", Some(Color::Red)),
                Side::Added => ("+", Some(Color::Green)),
            };
            let text = fit(
                &format!("{sign} {}{}", "  ".repeat(base + l.depth), l.text),
                w,
            );
            lines.push(match c {
                Some(c) => Line::styled(text, accent(app, c)),
                None => Line::from(text),
            });
        }
        if cut && room > 0 {
            let more = format!("  … {} more lines (t shows the tree)", all.len() - keep);
            lines.push(Line::from(fit(&more, w)));
        }
        lines
    }
}

impl Component for Repair {
    fn typing(&self) -> bool {
        self.note.is_some()
    }

    fn height(&self, app: &App, area: Rect) -> u16 {
        // A risky repair's warning takes a row of its own.
        let warning = usize::from(self.review.caution.is_some() && self.note.is_none());
        if self.folded && self.note.is_none() {
            return bounded((FAILURE_ROWS + 2 + warning) as u16, area);
        }
        let note = self
            .note
            .as_ref()
            .map_or(warning, |e| 1 + e.text.matches('\n').count());
        let up = Repair::ancestors(app, &self.review.path).len();
        // Borders, the failure, the counts, the diff, the key line.
        let want = 2 + FAILURE_ROWS + 1 + up + self.diff.lines.len() + note + 1;
        let want = u16::try_from(want).unwrap_or(u16::MAX);
        // The tree and the held robot stay in view above a long diff; where
        // what is left could not hold the execution panel under the tree
        // (80×24), the panel goes and the diff takes its rows.
        let mut most = area.height * 2 / 3;
        if no_room_for_panel(area.width, area.height - most) {
            most = area.height.saturating_sub(TREE_ROWS);
        }
        want.min(most).max(6)
    }

    fn title(&self, _width: u16) -> String {
        format!(" repair round {}: the robot holds ", self.review.round)
    }

    fn lines(&self, app: &App, area: Rect) -> Vec<Line<'static>> {
        let w = area.width.saturating_sub(2) as usize;
        let mut lines = self.head(w);
        let tail = self
            .note
            .as_ref()
            .map_or(1 + usize::from(self.review.caution.is_some()), |e| {
                1 + e.text.split('\n').count()
            });
        let room = (area.height as usize).saturating_sub(2 + lines.len() + tail);
        if !self.folded || self.note.is_some() {
            lines.extend(self.diff_lines(app, room, w));
        }
        // A risky repair (the session's judgement, `diff::caution`) says so
        // from the start; after a k it says again that k does not keep it.
        if let (Some(why), None) = (&self.review.caution, &self.note) {
            let why = match self.warned {
                false => format!("⚠ keeping it needs K: {why}"),
                true => format!("⚠ only K keeps it: {why}"),
            };
            let style = match self.warned {
                false => accent(app, Color::Yellow),
                true => accent(app, Color::Yellow).add_modifier(Modifier::REVERSED),
            };
            lines.push(Line::styled(fit(&why, w), style));
            let (long, short) = match self.folded {
                true => (
                    "K keep it anyway · e another round with a note · s stop · t the diff",
                    "K keep anyway · e note · s stop · t diff",
                ),
                false => (
                    "K keep it anyway · e another round with a note · s stop · t tree",
                    "K keep anyway · e note · s stop · t tree",
                ),
            };
            lines.push(keys_line(app, long, short, w));
            return lines;
        }
        match &self.note {
            Some(e) => lines.extend(note_lines(
                e,
                "your note for another round (Enter sends, Esc back):",
                w,
            )),
            None if self.folded => lines.push(keys_line(
                app,
                "k keep it and go on · e another round with a note · s stop · t the diff",
                "k keep · e note · s stop · t diff",
                w,
            )),
            None => lines.push(keys_line(
                app,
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
        let risky = self.review.caution.is_some();
        match k.code {
            // The session's judgement (`diff::caution`), as headless has it:
            // a risky repair is kept with K only; k says why again.
            KeyCode::Char('k') if risky => {
                self.warned = true;
                KeyOut::Taken
            }
            KeyCode::Char('k') | KeyCode::Char('K') => {
                KeyOut::Reply(Reply::Repair(RepairChoice::Keep))
            }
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
        if self.review.caution.is_some() && self.note.is_none() {
            return match self.folded {
                true => "K keep anyway · e note · s stop · t diff",
                false => "K keep anyway · e note · s stop · t tree",
            };
        }
        match (&self.note, self.folded) {
            (None, true) => "k keep · e note · s stop · t diff",
            (None, false) => "k keep · e note · s stop · t tree",
            (Some(_), _) => "Enter send the note · Esc back",
        }
    }
}
