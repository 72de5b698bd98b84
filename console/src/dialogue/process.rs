//! Reading an expert's #Process reply: a) analysis of answerability, b) answers
//! prefixed by question labels, c) questions not answered. The parser is
//! forgiving about layout (markdown headers, bold, numbering) and strict about one
//! thing: without a recognisable section b there are no answers.

use super::questions::split_labelled;

#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Parsed {
    pub analysis: String,
    /// (label, answer) in the order given, duplicates included (the cascade decides).
    pub answers: Vec<(String, String)>,
    pub not_answered: Vec<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Section {
    A,
    B,
    C,
}

/// `a) …`, `## b. Answer`, `**c)** Output…`, `Section b:` → the section.
fn section_header(line: &str) -> Option<Section> {
    let t = line
        .trim()
        .trim_start_matches(['#', '*', ' ', '\t', '-'])
        .trim_start();
    let t = t
        .strip_prefix("Section ")
        .or_else(|| t.strip_prefix("section "))
        .unwrap_or(t);
    let mut chars = t.chars();
    let letter = chars.next()?.to_ascii_lowercase();
    let sep = chars.next()?;
    if !matches!(sep, ')' | '.' | ':') {
        return None;
    }
    match letter {
        'a' => Some(Section::A),
        'b' => Some(Section::B),
        'c' => Some(Section::C),
        _ => None,
    }
}

/// The sections of `reply`; `None` when there is no section b (unparseable).
pub fn parse(reply: &str) -> Option<Parsed> {
    let mut p = Parsed::default();
    let mut section = None;
    let mut saw_b = false;
    let mut current: Option<usize> = None;
    for line in reply.lines() {
        if let Some(s) = section_header(line) {
            section = Some(s);
            saw_b |= s == Section::B;
            current = None;
            continue;
        }
        match section {
            Some(Section::A) => {
                p.analysis.push_str(line.trim());
                p.analysis.push('\n');
            }
            Some(Section::B) => {
                if let Some((label, text)) = split_labelled(line) {
                    p.answers.push((label, text));
                    current = Some(p.answers.len() - 1);
                } else if let (Some(i), false) = (current, line.trim().is_empty()) {
                    // A continuation line of the answer above.
                    let a = &mut p.answers[i].1;
                    if !a.is_empty() {
                        a.push(' ');
                    }
                    a.push_str(line.trim());
                }
            }
            Some(Section::C) => {
                let t = line.trim();
                if !t.is_empty() {
                    p.not_answered.push(t.to_string());
                }
            }
            None => {}
        }
    }
    saw_b.then_some(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_three_sections_in_markdown_dress() {
        let reply = "## a) Analysis of answerability\nQ1 is answerable from the manual; Q2 is not.\n\n## **b)** Answer\n**Q1:** Two strawberries,\nwashed.\n\n## c) Output of questions not answered\nQ2: Which glass?\n";
        let p = parse(reply).unwrap();
        assert!(p.analysis.contains("Q2 is not"));
        assert_eq!(
            p.answers,
            [("Q1".to_string(), "Two strawberries, washed.".to_string())]
        );
        assert_eq!(p.not_answered, ["Q2: Which glass?"]);
    }

    #[test]
    fn without_section_b_nothing_is_an_answer() {
        assert!(parse("Q1: yes\nQ2: no").is_none());
        assert!(parse("").is_none());
        let p = parse("b) Answer\nNone.\nc) Not answered\nQ1: x").unwrap();
        assert!(p.answers.is_empty());
    }
}
