//! Source positions: 1-based line and column (in characters), as editors show them.

use serde::Serialize;

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
pub struct Span {
    pub line: u32,
    pub col: u32,
}

impl Span {
    pub const fn new(line: u32, col: u32) -> Self {
        Span { line, col }
    }
}

impl std::fmt::Display for Span {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.line, self.col)
    }
}

/// Maps byte offsets of one text to line:column.
pub struct LineIndex<'a> {
    text: &'a str,
    line_starts: Vec<usize>,
    /// The last lookup (line, offset, column): the reader asks in document
    /// order, so a short forward scan beats a binary search, and a column is
    /// counted on from the last one rather than from the line's start (a
    /// one-line 500 KB file made that quadratic).
    last: std::cell::Cell<(usize, usize, usize)>,
}

impl<'a> LineIndex<'a> {
    pub fn new(text: &'a str) -> Self {
        let mut line_starts = vec![0];
        line_starts.extend(memchr::memchr_iter(b'\n', text.as_bytes()).map(|i| i + 1));
        LineIndex {
            text,
            line_starts,
            last: std::cell::Cell::new((0, 0, 0)),
        }
    }

    pub fn span(&self, offset: usize) -> Span {
        let mut offset = offset.min(self.text.len());
        while !self.text.is_char_boundary(offset) {
            offset -= 1;
        }
        let (last_line, last_offset, last_col) = self.last.get();
        let mut line = last_line;
        if self.line_starts[line] > offset {
            line = match self.line_starts.binary_search(&offset) {
                Ok(i) => i,
                Err(i) => i - 1,
            };
        }
        while line + 1 < self.line_starts.len() && self.line_starts[line + 1] <= offset {
            line += 1;
        }
        let start = self.line_starts[line];
        // Columns count characters, so a multi-byte name does not shift the caret.
        let (from, col0) = if line == last_line && offset >= last_offset && last_offset >= start {
            (last_offset, last_col)
        } else {
            (start, 0)
        };
        let between = &self.text[from..offset];
        // ASCII (nearly every file) has a character per byte: no count needed.
        let col = col0
            + if between.is_ascii() {
                between.len()
            } else {
                between.chars().count()
            };
        self.last.set((line, offset, col));
        Span::new(line as u32 + 1, col as u32 + 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_map_to_one_based_line_and_char_column() {
        let text = "ab\ncdé\nf";
        let idx = LineIndex::new(text);
        assert_eq!(idx.span(0), Span::new(1, 1));
        assert_eq!(idx.span(3), Span::new(2, 1));
        assert_eq!(idx.span(text.find('f').unwrap()), Span::new(3, 1));
        // 'é' is two bytes but one column.
        assert_eq!(idx.span(text.find("\nf").unwrap()), Span::new(2, 4));
        // Backwards, within a line and across lines, and into a character.
        assert_eq!(idx.span(4), Span::new(2, 2));
        assert_eq!(idx.span(1), Span::new(1, 2));
        assert_eq!(idx.span(text.find('é').unwrap() + 1), Span::new(2, 3));
    }
}
