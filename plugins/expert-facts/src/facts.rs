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
//! An optional `[recipe]` answers the planner's inclusion questions ("Is this
//! step needed: …?", `moa_plugin_api::inclusion`) from what the recipe lists:
//!
//! ```toml
//! [recipe]
//! name = "the smoothie"
//! uses = ["strawberr", "banana", "lid", "blender"]  # a step naming one: yes
//! without = ["milk"]      # a step naming one: no
//! optional = ["lemon"]    # the guest's choice: forwarded
//! ```
//!
//! Each entry is a word beginning (or a phrase) matched against the words of
//! the step's description; `without`, then `optional`, then `uses`; a step that
//! names none of them is forwarded (the recipe does not say).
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

/// What a recipe lists: the things its steps handle, what it is made without,
/// what it leaves to the guest.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recipe {
    /// How answers name it ("the smoothie"); default "the recipe".
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default)]
    pub uses: Vec<String>,
    #[serde(default)]
    pub without: Vec<String>,
    #[serde(default)]
    pub optional: Vec<String>,
}

/// What the recipe says of a step described as `description`.
#[derive(Debug, Clone, PartialEq, Eq)]
/// What a recipe says of a step, with the step's own words for the thing it
/// names ("strawberry" for the entry `strawberr`).
pub enum Verdict {
    Uses(String),
    Without(String),
    Optional(String),
    Silent,
}

impl Recipe {
    pub fn name(&self) -> &str {
        self.name.as_deref().unwrap_or("the recipe")
    }

    /// The first entry of `without`, `optional`, `uses` that the description names.
    pub fn verdict(&self, description: &str) -> Verdict {
        let words: Vec<String> = description
            .to_lowercase()
            .split(|c: char| !c.is_alphanumeric())
            .filter(|w| !w.is_empty())
            .map(str::to_string)
            .collect();
        // The description's words an entry names, its last word a prefix.
        let names = |entry: &str| -> Option<String> {
            let e: Vec<String> = entry
                .to_lowercase()
                .split_whitespace()
                .map(str::to_string)
                .collect();
            let (last, first) = e.split_last()?;
            words
                .windows(e.len())
                .find(|w| w[..first.len()] == *first && w[first.len()].starts_with(last.as_str()))
                .map(|w| w.join(" "))
        };
        let find = |list: &[String]| list.iter().find_map(|x| names(x));
        if let Some(x) = find(&self.without) {
            Verdict::Without(x)
        } else if let Some(x) = find(&self.optional) {
            Verdict::Optional(x)
        } else if let Some(x) = find(&self.uses) {
            Verdict::Uses(x)
        } else {
            Verdict::Silent
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    facts: Vec<Fact>,
    recipe: Option<Recipe>,
}

pub fn parse(text: &str, name: &str) -> Result<Vec<Fact>, String> {
    parse_file(text, name).map(|(facts, _)| facts)
}

/// The facts and the recipe, if the file has one.
pub fn parse_file(text: &str, name: &str) -> Result<(Vec<Fact>, Option<Recipe>), String> {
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
    if f.facts.is_empty() && f.recipe.is_none() {
        return Err(format!("{name}: no [[facts]] and no [recipe]"));
    }
    Ok((f.facts, f.recipe))
}

pub fn load(path: &Path) -> Result<Vec<Fact>, String> {
    load_file(path).map(|(facts, _)| facts)
}

/// The facts file with its recipe.
pub fn load_file(path: &Path) -> Result<(Vec<Fact>, Option<Recipe>), String> {
    let name = path.display().to_string();
    let meta = std::fs::metadata(path).map_err(|e| format!("{name}: {e}"))?;
    if !meta.is_file() || meta.len() > MAX_BYTES {
        return Err(format!(
            "{name}: not a regular file of at most {MAX_BYTES} bytes"
        ));
    }
    let text = std::fs::read_to_string(path).map_err(|e| format!("{name}: {e}"))?;
    parse_file(&text, &name)
}
