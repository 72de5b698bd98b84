//! The facts file: each fact an answer and the questions it answers.
//!
//! ```toml
//! [[facts]]
//! id = "strawberries"
//! answer = "Two strawberries."
//! questions = ["How many strawberries go into the smoothie?"]
//! about = ["strawberr"]
//! ```
//!
//! `about` names the fact's subject: a question matches the fact only if one of
//! its words starts with one of these. Sentence embeddings place sibling
//! entities close together ("how many blueberries" is 0.88 from "how many
//! strawberries"); similarity says what kind of question it is, `about` which
//! thing it asks of.

use moa_plugin_api::diagnostics::error_at;
use serde::Deserialize;
use std::path::Path;

/// A file past this is refused before it is parsed.
pub const MAX_BYTES: u64 = 1 << 20;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fact {
    pub id: String,
    pub answer: String,
    pub questions: Vec<String>,
    /// Word beginnings naming the subject; empty: any question may match.
    #[serde(default)]
    pub about: Vec<String>,
}

impl Fact {
    /// Whether `question` names the fact's subject (always, without `about`).
    pub fn is_about(&self, question: &str) -> bool {
        if self.about.is_empty() {
            return true;
        }
        let q = question.to_lowercase();
        q.split(|c: char| !c.is_alphanumeric())
            .any(|w| self.about.iter().any(|a| w.starts_with(&a.to_lowercase())))
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    facts: Vec<Fact>,
}

pub fn parse(text: &str, name: &str) -> Result<Vec<Fact>, String> {
    let f: File = toml::from_str(text).map_err(|e| error_at(text, name, e.span(), e.message()))?;
    for (i, fact) in f.facts.iter().enumerate() {
        if fact.questions.iter().all(|q| q.trim().is_empty()) {
            return Err(format!(
                "{name}: fact {} ('{}') has no question",
                i + 1,
                fact.id
            ));
        }
        if fact.answer.trim().is_empty() || fact.answer.contains('\n') {
            return Err(format!(
                "{name}: fact '{}': the answer is one non-empty line",
                fact.id
            ));
        }
    }
    if f.facts.is_empty() {
        return Err(format!("{name}: no [[facts]]"));
    }
    Ok(f.facts)
}

pub fn load(path: &Path) -> Result<Vec<Fact>, String> {
    let name = path.display().to_string();
    let meta = std::fs::metadata(path).map_err(|e| format!("{name}: {e}"))?;
    if !meta.is_file() || meta.len() > MAX_BYTES {
        return Err(format!(
            "{name}: not a regular file of at most {MAX_BYTES} bytes"
        ));
    }
    let text = std::fs::read_to_string(path).map_err(|e| format!("{name}: {e}"))?;
    parse(&text, &name)
}
