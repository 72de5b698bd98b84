//! A multi-line text input: cursor moves by character and word, word delete,
//! paste, and a history of this session's answers; the keys every input shares.

use super::keys::ctrl;
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Editor {
    pub text: String,
    /// Byte offset of the cursor, always on a char boundary.
    pub cursor: usize,
    /// Where in the history Up/Down is (None: the text being typed).
    history_at: Option<usize>,
}

impl Editor {
    pub fn with(text: &str) -> Editor {
        Editor {
            text: text.to_string(),
            cursor: text.len(),
            history_at: None,
        }
    }

    pub fn insert(&mut self, c: char) {
        self.text.insert(self.cursor, c);
        self.cursor += c.len_utf8();
    }

    /// Bracketed paste: the text as it came, carriage returns as line breaks.
    pub fn paste(&mut self, s: &str) {
        let s = s.replace("\r\n", "\n").replace('\r', "\n");
        self.text.insert_str(self.cursor, &s);
        self.cursor += s.len();
    }

    fn prev_boundary(&self, at: usize) -> usize {
        self.text[..at]
            .char_indices()
            .next_back()
            .map_or(0, |(i, _)| i)
    }

    fn next_boundary(&self, at: usize) -> usize {
        self.text[at..]
            .chars()
            .next()
            .map_or(at, |c| at + c.len_utf8())
    }

    pub fn backspace(&mut self) {
        if self.cursor > 0 {
            let p = self.prev_boundary(self.cursor);
            self.text.replace_range(p..self.cursor, "");
            self.cursor = p;
        }
    }

    pub fn delete(&mut self) {
        if self.cursor < self.text.len() {
            let n = self.next_boundary(self.cursor);
            self.text.replace_range(self.cursor..n, "");
        }
    }

    pub fn left(&mut self) {
        self.cursor = self.prev_boundary(self.cursor);
    }

    pub fn right(&mut self) {
        self.cursor = self.next_boundary(self.cursor);
    }

    fn word_start(&self) -> usize {
        let before = &self.text[..self.cursor];
        let trimmed = before.trim_end_matches(|c: char| !c.is_alphanumeric());
        trimmed
            .char_indices()
            .rev()
            .find(|(_, c)| !c.is_alphanumeric())
            .map_or(0, |(i, c)| i + c.len_utf8())
    }

    pub fn word_left(&mut self) {
        self.cursor = self.word_start();
    }

    pub fn word_right(&mut self) {
        let rest = &self.text[self.cursor..];
        let skip_gap = rest.len()
            - rest
                .trim_start_matches(|c: char| !c.is_alphanumeric())
                .len();
        let after = &rest[skip_gap..];
        let word = after
            .char_indices()
            .find(|(_, c)| !c.is_alphanumeric())
            .map_or(after.len(), |(i, _)| i);
        self.cursor += skip_gap + word;
    }

    /// Ctrl-W: the word before the cursor.
    pub fn delete_word(&mut self) {
        let start = self.word_start();
        self.text.replace_range(start..self.cursor, "");
        self.cursor = start;
    }

    pub fn home(&mut self) {
        self.cursor = self.text[..self.cursor].rfind('\n').map_or(0, |i| i + 1);
    }

    pub fn end(&mut self) {
        self.cursor += self.text[self.cursor..]
            .find('\n')
            .unwrap_or(self.text.len() - self.cursor);
    }

    /// Up/Down through `history` (most recent last); the typed text is lost
    /// only if the operator picks an entry and edits it.
    pub fn history(&mut self, history: &[String], back: bool) {
        if history.is_empty() {
            return;
        }
        let at = match (self.history_at, back) {
            (None, true) => history.len() - 1,
            (None, false) => return,
            (Some(0), true) => 0,
            (Some(i), true) => i - 1,
            (Some(i), false) if i + 1 < history.len() => i + 1,
            (Some(_), false) => {
                self.history_at = None;
                self.text.clear();
                self.cursor = 0;
                return;
            }
        };
        self.history_at = Some(at);
        self.text = history[at].clone();
        self.cursor = self.text.len();
    }

    /// Keys every input shares. False when the key is not an editing key.
    pub fn key(&mut self, k: &KeyEvent, history: &[String]) -> bool {
        let alt = k.modifiers.contains(KeyModifiers::ALT);
        let word = k.modifiers.contains(KeyModifiers::CONTROL) || alt;
        match k.code {
            KeyCode::Char('w') if ctrl(k, 'w') => self.delete_word(),
            KeyCode::Char('a') if ctrl(k, 'a') => self.home(),
            KeyCode::Char('e') if ctrl(k, 'e') => self.end(),
            // A line break: Ctrl-J or Alt-Enter (Shift-Enter needs the kitty protocol).
            KeyCode::Char('j') if ctrl(k, 'j') => self.insert('\n'),
            KeyCode::Enter if alt => self.insert('\n'),
            KeyCode::Char(c) if !k.modifiers.contains(KeyModifiers::CONTROL) => self.insert(c),
            KeyCode::Backspace if alt => self.delete_word(),
            KeyCode::Backspace => self.backspace(),
            KeyCode::Delete => self.delete(),
            KeyCode::Left if word => self.word_left(),
            KeyCode::Right if word => self.word_right(),
            KeyCode::Left => self.left(),
            KeyCode::Right => self.right(),
            KeyCode::Home => self.home(),
            KeyCode::End => self.end(),
            KeyCode::Up => self.history(history, true),
            KeyCode::Down => self.history(history, false),
            _ => return false,
        }
        true
    }

    /// (line, column in chars) of the cursor.
    pub fn cursor_line_col(&self) -> (usize, usize) {
        let before = &self.text[..self.cursor];
        let line = before.matches('\n').count();
        let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count());
        (line, col)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cursor_moves_and_deletes_by_character_and_word() {
        let mut e = Editor::with("two ripe bananas");
        e.delete_word();
        assert_eq!(e.text, "two ripe ");
        e.word_left();
        assert_eq!(e.cursor, 4);
        e.insert('é');
        assert_eq!(e.text, "two éripe ");
        e.left();
        e.backspace();
        assert_eq!(e.text, "twoéripe ");
        e.home();
        e.word_right();
        assert_eq!(e.cursor, "twoéripe".len());
        e.end();
        e.paste("a\r\nb");
        assert_eq!(e.text, "twoéripe a\nb");
        assert_eq!(e.cursor_line_col(), (1, 1));
        e.home();
        e.delete();
        assert_eq!(e.text, "twoéripe a\n");
    }

    #[test]
    fn history_goes_back_and_forth_and_returns_to_an_empty_line() {
        let h = vec!["first".to_string(), "second".to_string()];
        let mut e = Editor::default();
        e.history(&h, true);
        assert_eq!(e.text, "second");
        e.history(&h, true);
        e.history(&h, true);
        assert_eq!(e.text, "first");
        e.history(&h, false);
        assert_eq!(e.text, "second");
        e.history(&h, false);
        assert_eq!(e.text, "");
    }
}
