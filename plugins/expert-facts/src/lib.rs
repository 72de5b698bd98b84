//! expert-facts: an offline expert agent that answers a question only from its
//! facts file (a recipe, a robot's platform spec, as TOML) and forwards the
//! rest, the partition of the paper's cascade without a language model. Each
//! question is embedded with all-MiniLM-L6-v2; it is answered with the fact one
//! of whose question forms has the highest cosine, when that cosine reaches the
//! threshold. The reply is in the #Process form, so the host reads it as it
//! reads an LLM expert's.

mod embed;
pub mod facts;

pub use embed::{cosine, Embedder};
pub use facts::{Fact, Recipe, Verdict};
use moa_plugin_api::*;
use serde::Deserialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The cosine a question needs to be answered. Chosen from the precision/recall
/// table over the labelled questions in `eval/questions.toml`
/// (`cargo test -p moa-plugin-expert-facts -- --nocapture precision` prints it):
/// the lowest threshold with no wrong answer on that set.
pub const DEFAULT_THRESHOLD: f32 = 0.70;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    /// "Robot Expert", "Task Domain Expert", …
    title: String,
    /// The facts file (TOML), relative to the session config.
    facts: PathBuf,
    /// The all-MiniLM-L6-v2 directory; default `MOA_EMBED_MODEL`, else the data
    /// directory's `moa-console/models/all-MiniLM-L6-v2`.
    embeddings: Option<PathBuf>,
    threshold: Option<f32>,
}

/// The fact closest to a question, and how close.
#[derive(Debug, Clone, PartialEq)]
pub struct Match {
    pub fact: usize,
    pub similarity: f32,
}

pub struct FactsExpert {
    title: String,
    facts: Vec<Fact>,
    /// (fact index, embedding) per question form.
    forms: Vec<(usize, Vec<f32>)>,
    embedder: Embedder,
    threshold: f32,
    /// Answers the planner's inclusion questions, where the file has one.
    recipe: Option<Recipe>,
}

fn resolve(base: &str, p: &Path) -> PathBuf {
    if p.is_relative() {
        Path::new(base).join(p)
    } else {
        p.to_path_buf()
    }
}

fn default_model_dir() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("MOA_EMBED_MODEL") {
        return Some(PathBuf::from(p));
    }
    std::env::var_os("XDG_DATA_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/share")))
        .map(|d| d.join("moa-console/models/all-MiniLM-L6-v2"))
        .filter(|d| d.join("model.safetensors").exists())
}

impl FactsExpert {
    pub fn new(setup: &Setup, _host: Host) -> Result<FactsExpert, PluginError> {
        let c: Config = serde_json::from_str(&setup.config_json).map_err(|e| {
            PluginError::invalid_config(format!("[{}] of expert-facts: {e}", setup.instance))
        })?;
        let (facts, recipe) = facts::load_file(&resolve(&setup.base_dir, &c.facts))
            .map_err(PluginError::invalid_config)?;
        let dir = match &c.embeddings {
            Some(p) => resolve(&setup.base_dir, p),
            None => default_model_dir().ok_or_else(|| {
                PluginError::invalid_config(format!(
                    "[{}] of expert-facts: no embedding model: set `embeddings` to the all-MiniLM-L6-v2 directory (`make models` puts it in target/models) or MOA_EMBED_MODEL",
                    setup.instance
                ))
            })?,
        };
        let embedder = Embedder::load(&dir).map_err(|e| {
            PluginError::invalid_config(format!(
                "expert-facts embeddings: {e}; `make models` fetches them"
            ))
        })?;
        let threshold = c.threshold.unwrap_or(DEFAULT_THRESHOLD);
        if !(threshold.is_finite() && (0.0..=1.0).contains(&threshold)) {
            return Err(PluginError::invalid_config(format!(
                "[{}] of expert-facts: threshold = {threshold}: give a cosine from 0 to 1",
                setup.instance
            )));
        }
        Ok(FactsExpert::with(c.title, facts, embedder, threshold)?.with_recipe(recipe))
    }

    /// The expert with a recipe for the inclusion questions.
    pub fn with_recipe(mut self, recipe: Option<Recipe>) -> FactsExpert {
        self.recipe = recipe;
        self
    }

    /// An expert over `facts` (the question forms are embedded now, once).
    pub fn with(
        title: String,
        facts: Vec<Fact>,
        embedder: Embedder,
        threshold: f32,
    ) -> Result<FactsExpert, PluginError> {
        let mut forms = Vec::new();
        for (i, f) in facts.iter().enumerate() {
            for q in f.questions.iter().filter(|q| !q.trim().is_empty()) {
                forms.push((i, embedder.embed(q).map_err(PluginError::backend)?));
            }
        }
        Ok(FactsExpert {
            title,
            facts,
            forms,
            embedder,
            threshold,
            recipe: None,
        })
    }

    pub fn facts(&self) -> &[Fact] {
        &self.facts
    }

    /// The fact about `question`'s subject whose question form is closest to it
    /// (similarity -1 when no fact is about it).
    pub fn closest(&self, question: &str) -> Result<Match, PluginError> {
        let e = self
            .embedder
            .embed(question)
            .map_err(PluginError::backend)?;
        let mut best = Match {
            fact: 0,
            similarity: -1.0,
        };
        for (i, v) in &self.forms {
            if !self.facts[*i].is_about(question) {
                continue;
            }
            let s = cosine(&e, v);
            if s > best.similarity {
                best = Match {
                    fact: *i,
                    similarity: s,
                };
            }
        }
        Ok(best)
    }

    /// The #Process reply: a) each question's closest fact and cosine, b) the
    /// answers, c) the questions forwarded, as given.
    pub fn reply(&self, questions: &[Question]) -> Result<String, PluginError> {
        let (mut a, mut b, mut c) = (String::new(), String::new(), String::new());
        for q in questions {
            if let Some((description, _)) = inclusion::step_of(&q.text) {
                match self.include(description) {
                    Ok((why, answer)) => {
                        let _ = writeln!(a, "{}: {why}", q.label);
                        let _ = writeln!(b, "{}: {answer}", q.label);
                    }
                    Err(why) => {
                        let _ = writeln!(a, "{}: {why}", q.label);
                        let _ = writeln!(c, "{}: {}", q.label, q.text);
                    }
                }
                continue;
            }
            let m = self.closest(&q.text)?;
            // No fact about it (or none at all: a file of a recipe only).
            let fact = self.facts.get(m.fact).filter(|_| m.similarity >= -0.5);
            match fact {
                Some(fact) if m.similarity >= self.threshold => {
                    let _ = writeln!(
                        a,
                        "{}: answerable from the {} fact '{}' (cosine {:.2} ≥ {:.2})",
                        q.label, self.title, fact.id, m.similarity, self.threshold
                    );
                    let _ = writeln!(b, "{}: {}", q.label, fact.answer);
                }
                Some(fact) => {
                    let _ = writeln!(
                        a,
                        "{}: not in my facts (closest '{}', cosine {:.2} < {:.2})",
                        q.label, fact.id, m.similarity, self.threshold
                    );
                    let _ = writeln!(c, "{}: {}", q.label, q.text);
                }
                None => {
                    let _ = writeln!(a, "{}: no fact of mine is about this", q.label);
                    let _ = writeln!(c, "{}: {}", q.label, q.text);
                }
            }
        }
        Ok(format!(
            "a) Analysis of answerability\n{a}b) Answer\n{b}c) Output of questions not answered\n{c}"
        ))
    }
}

impl FactsExpert {
    /// An inclusion question's step, described: what the recipe says (the
    /// analysis and the answer), or why it is forwarded.
    fn include(&self, description: &str) -> Result<(String, String), String> {
        let Some(r) = &self.recipe else {
            return Err("an inclusion question, and I hold no recipe".into());
        };
        let name = r.name();
        match r.verdict(description) {
            Verdict::Uses(x) => Ok((
                format!("{name} uses '{x}' ({} recipe)", self.title),
                format!("Yes: {name} uses {x}."),
            )),
            Verdict::Without(x) => Ok((
                format!("{name} is made without '{x}' ({} recipe)", self.title),
                format!("No: {name} is made without {x}."),
            )),
            Verdict::Optional(x) => Err(format!(
                "{name} leaves '{x}' to the guest: not mine to answer"
            )),
            Verdict::Silent => Err(format!("{name} names nothing this step handles")),
        }
    }
}

impl Expert for FactsExpert {
    fn answer(&mut self, req: &ExpertRequest) -> Result<ExpertReply, PluginError> {
        Ok(ExpertReply {
            process: self.reply(&req.questions)?.into(),
        })
    }
}

moa_plugin_api::export_plugin! {
    name: "expert-facts",
    description: "an offline expert answering only from its facts file (sentence-embedding match), forwarding the rest",
    config_example: r#"[[experts]]
name = "recipe"
plugin = "expert-facts"
config = { title = "Task Domain Expert", facts = "examples/facts/smoothie-recipe.toml", embeddings = "target/models/all-MiniLM-L6-v2" }"#,
    expert: FactsExpert::new,
}

#[cfg(test)]
mod tests;
