//! The steps the planner could not decide on, and its guess for each: where the
//! model's yes-or-no carries no signal (SmolLM2-135M says "no" to every step),
//! each step of the draft becomes an inclusion question for the cascade and the
//! operator, preselected with the sentence encoder's guess: the cosine of the
//! instruction and the step's description (all-MiniLM-L6-v2) at or above
//! `GUESS_THRESHOLD` (docs/benchmarks.md, issue 41).

use super::questions::{Allowed, Question};
use crate::metrics::similarity::{Embedder, BATCH};
use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

/// The cosine of instruction and description from which the guess is "yes".
/// Measured over the steps-mode examples (docs/benchmarks.md): the actions of
/// other tasks score 0.11 to 0.19 against an instruction, the steps a task
/// needs 0.20 and up (but for the smoothie's lid, 0.196, which the recipe's
/// facts answer). Only a preselection: the operator sees and toggles it.
pub const GUESS_THRESHOLD: f32 = 0.20;

/// One step left to the dialogue: its action and the planner's guess.
#[derive(Debug, Clone, PartialEq)]
pub struct Undecided {
    pub action: String,
    pub guess: bool,
    pub cosine: Option<f32>,
}

/// The planner's undecided steps of this session's draft, and the encoder of
/// its guesses (loaded when first needed: a model that decides needs none).
pub struct Inclusion {
    model_dir: Option<PathBuf>,
    embedder: OnceLock<Option<Embedder>>,
    threshold: f32,
    undecided: Mutex<Vec<Undecided>>,
    /// Cosines by action instead of the encoder's (tests).
    fixed: Option<Vec<(String, f32)>>,
}

impl Inclusion {
    /// Guesses from the encoder in `model_dir`; without one (or where it does
    /// not load, said in the log) every guess is "yes", the draft as it was.
    pub fn new(model_dir: Option<PathBuf>) -> Inclusion {
        Inclusion {
            model_dir,
            embedder: OnceLock::new(),
            threshold: GUESS_THRESHOLD,
            undecided: Mutex::new(Vec::new()),
            fixed: None,
        }
    }

    /// Guesses from these cosines by action, no encoder (tests).
    pub fn with_cosines(cosines: &[(&str, f32)]) -> Inclusion {
        Inclusion {
            fixed: Some(cosines.iter().map(|(a, c)| (a.to_string(), *c)).collect()),
            ..Inclusion::new(None)
        }
    }

    /// As `new`, with the encoder given (tests).
    pub fn with_embedder(embedder: Option<Embedder>) -> Inclusion {
        let i = Inclusion::new(None);
        let _ = i.embedder.set(embedder);
        i
    }

    fn embedder(&self) -> Option<&Embedder> {
        self.embedder
            .get_or_init(|| {
                let dir = self.model_dir.as_ref()?;
                match Embedder::load(dir) {
                    Ok(e) => Some(e),
                    Err(e) => {
                        tracing::warn!("the planner's guesses: {e}; every step is guessed needed");
                        None
                    }
                }
            })
            .as_ref()
    }

    /// The guess for each `(action, description)`: the cosine with the
    /// instruction against the threshold.
    pub fn guess(&self, instruction: &str, steps: &[(&str, &str)]) -> Vec<Undecided> {
        if let Some(fixed) = &self.fixed {
            let of = |a: &str| fixed.iter().find(|(x, _)| x == a).map(|(_, c)| *c);
            return steps
                .iter()
                .map(|(action, _)| Undecided {
                    action: action.to_string(),
                    guess: of(action).is_none_or(|c| c >= self.threshold),
                    cosine: of(action),
                })
                .collect();
        }
        let cosines = self.embedder().and_then(|e| {
            let mut sentences = vec![instruction.to_string()];
            sentences.extend(steps.iter().map(|(_, d)| d.to_string()));
            match e.embed(&sentences, BATCH, |_| {}) {
                Ok(v) => Some(v[1..].iter().map(|d| dot(&v[0], d)).collect::<Vec<f32>>()),
                Err(e) => {
                    tracing::warn!("the planner's guesses: {e}");
                    None
                }
            }
        });
        steps
            .iter()
            .enumerate()
            .map(|(k, (action, _))| {
                let cosine = cosines.as_ref().map(|c| c[k]);
                Undecided {
                    action: action.to_string(),
                    guess: cosine.is_none_or(|c| c >= self.threshold),
                    cosine,
                }
            })
            .collect()
    }

    /// The draft's undecided steps, from now on.
    pub fn set(&self, undecided: Vec<Undecided>) {
        *self.undecided.lock().unwrap_or_else(|e| e.into_inner()) = undecided;
    }

    /// The draft's undecided steps.
    pub fn undecided(&self) -> Vec<Undecided> {
        self.undecided
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }
}

/// The cosine of two unit vectors.
fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The operator's word on a turn's inclusion questions: each keeps its guess
/// but for the actions named in `include` (yes) or `exclude` (no). With
/// `strict`, a name that none of them asks of is refused (a reply to this
/// list); without it, ignored (an answers file written for several turns).
/// "yes" or "no" per question, in order.
pub fn decide(
    questions: &[Question],
    include: &[String],
    exclude: &[String],
    strict: bool,
) -> Result<Vec<String>, String> {
    if let Some(both) = include.iter().find(|a| exclude.contains(a)) {
        return Err(format!("{both} is both included and excluded"));
    }
    let action = |q: &Question| match &q.allowed {
        Some(Allowed::Include { action, guess }) => Some((action.clone(), *guess)),
        _ => None,
    };
    if strict {
        let asked: Vec<String> = questions
            .iter()
            .filter_map(action)
            .map(|(a, _)| a)
            .collect();
        if let Some(other) = include.iter().chain(exclude).find(|a| !asked.contains(a)) {
            return Err(format!(
                "{other} is not among the steps asked: {}",
                asked.join(", ")
            ));
        }
    }
    Ok(questions
        .iter()
        .map(|q| {
            let (a, guess) = action(q).unwrap_or_default();
            let keep = if include.contains(&a) {
                true
            } else if exclude.contains(&a) {
                false
            } else {
                guess
            };
            if keep { "yes" } else { "no" }.to_string()
        })
        .collect())
}

/// An operator's one-line word on the batch: `accept` (every guess), or
/// toggles `+Action` (include) and `-Action` (exclude), space-separated.
/// The actions to include and to exclude.
pub fn toggles(line: &str) -> Result<(Vec<String>, Vec<String>), String> {
    let (mut include, mut exclude) = (Vec::new(), Vec::new());
    let line = line.trim();
    if line.eq_ignore_ascii_case("accept") || line.is_empty() {
        return Ok((include, exclude));
    }
    for word in line.split([' ', ',']).filter(|w| !w.is_empty()) {
        match (word.strip_prefix('+'), word.strip_prefix('-')) {
            (Some(a), _) if !a.is_empty() => include.push(a.to_string()),
            (_, Some(a)) if !a.is_empty() => exclude.push(a.to_string()),
            _ => {
                return Err(format!(
                    "{word:?}: give `accept`, or +Action to include and -Action to leave out"
                ))
            }
        }
    }
    Ok((include, exclude))
}
