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
    /// Line of the last lookup: the reader asks in document order, so a short
    /// forward scan beats a binary search.
    last: std::cell::Cell<usize>,
}

impl<'a> LineIndex<'a> {
    pub fn new(text: &'a str) -> Self {
        let mut line_starts = vec![0];
        line_starts.extend(text.match_indices('\n').map(|(i, _)| i + 1));
        LineIndex {
            text,
            line_starts,
            last: std::cell::Cell::new(0),
        }
    }

    pub fn span(&self, offset: usize) -> Span {
        let offset = offset.min(self.text.len());
        let mut line = self.last.get();
        if self.line_starts[line] > offset {
            line = match self.line_starts.binary_search(&offset) {
                Ok(i) => i,
                Err(i) => i - 1,
            };
        }
        while line + 1 < self.line_starts.len() && self.line_starts[line + 1] <= offset {
            line += 1;
        }
        self.last.set(line);
        let start = self.line_starts[line];
        // Columns count characters, so a multi-byte name does not shift the caret.
        let col = match self.text.get(start..offset) {
            Some(s) if s.is_ascii() => s.len(),
            Some(s) => s.chars().count(),
            None => offset - start,
        };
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
    }
}
