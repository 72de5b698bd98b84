//! The action and condition IDs a session's robot offers the planner, and what
//! the steps planner knows of each action: the condition that verifies it, the
//! one that must hold before it, and the parameters a task may leave open (a
//! count, a port value), each with the question that asks for it.

use crate::bt::known_leaves::KnownLeaves;
use crate::bt::schema::LeafKind;
use serde::Serialize;

/// A parameter's values.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum PortValues {
    /// One of these words.
    Choices { choices: Vec<String> },
    /// A whole number from 1 to 9999.
    Number,
}

/// An input port of an action the plan sets, e.g. `bottle` of `PourFromBottle`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Port {
    pub name: String,
    /// Asks for the value; `{port}` stands for another port's value of the same
    /// step ("How many millilitres of {bottle}?").
    pub question: String,
    pub values: PortValues,
}

#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct Entry {
    pub id: String,
    pub description: String,
    /// The condition that verifies the action right after it.
    pub verify: Option<String>,
    /// The condition that must hold before the action is tried.
    pub precondition: Option<String>,
    /// The action is done a number of times (a `Repeat`); this asks how many.
    pub count: Option<String>,
    /// Time may have to pass after the action (a blender runs); this asks how long.
    pub wait: Option<String>,
    pub ports: Vec<Port>,
}

impl Entry {
    pub fn plain(id: &str, description: &str) -> Entry {
        Entry {
            id: id.into(),
            description: description.into(),
            ..Entry::default()
        }
    }
}

/// The action and condition IDs the session's robot offers, in the order the
/// session lists them (the steps planner shows actions in that order).
#[derive(Debug, Clone, Default)]
pub struct Vocabulary {
    pub actions: Vec<Entry>,
    pub conditions: Vec<Entry>,
    /// The action a failed step falls back to (the paper's InformStaffProblem).
    pub staff: Option<String>,
    /// The planner may write BT.CPP scripts (`Script`, `ScriptCondition`,
    /// `_skipIf`…) over blackboard values (`[vocabulary] scripts = true`).
    pub scripts: bool,
}

impl Vocabulary {
    pub fn known(&self) -> KnownLeaves {
        KnownLeaves::from_ids(
            self.actions
                .iter()
                .map(|e| (e.id.clone(), Some(LeafKind::Action)))
                .chain(
                    self.conditions
                        .iter()
                        .map(|e| (e.id.clone(), Some(LeafKind::Condition))),
                ),
        )
    }

    pub fn action_ids(&self) -> Vec<&str> {
        self.actions.iter().map(|e| e.id.as_str()).collect()
    }

    pub fn condition_ids(&self) -> Vec<&str> {
        self.conditions.iter().map(|e| e.id.as_str()).collect()
    }

    pub fn action(&self, id: &str) -> Option<&Entry> {
        self.actions.iter().find(|e| e.id == id)
    }

    pub fn has_condition(&self, id: &str) -> bool {
        self.conditions.iter().any(|e| e.id == id)
    }

    /// The actions a plan may list as steps (all but the staff fallback).
    pub fn step_actions(&self) -> impl Iterator<Item = &Entry> {
        self.actions
            .iter()
            .filter(move |e| Some(e.id.as_str()) != self.staff.as_deref())
    }

    /// The references between entries, checked: every verify or precondition
    /// names a condition, choices are non-empty words. One line per problem.
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        let conditions = self.condition_ids();
        for a in &self.actions {
            for (what, c) in [("verify", &a.verify), ("precondition", &a.precondition)] {
                if let Some(c) = c {
                    if !self.has_condition(c) {
                        let hint = crate::text::did_you_mean(c, conditions.iter().copied());
                        out.push(format!(
                            "vocabulary.actions.{}.{what}: '{c}' is not in [vocabulary.conditions]{hint}",
                            a.id
                        ));
                    }
                }
            }
            for p in &a.ports {
                if !is_word(&p.name) || matches!(p.name.as_str(), "ID" | "name") {
                    out.push(format!(
                        "vocabulary.actions.{}.ports.{}: a port name is a word of letters, digits and _ (not ID or name)",
                        a.id, p.name
                    ));
                }
                if let PortValues::Choices { choices } = &p.values {
                    if choices.is_empty() || choices.iter().any(|c| !is_word(c)) {
                        out.push(format!(
                            "vocabulary.actions.{}.ports.{}.choices: give one or more words of letters, digits and _",
                            a.id, p.name
                        ));
                    }
                }
            }
        }
        out
    }
}

/// Letters, digits and `_`, starting with a letter: safe in a grammar, a step
/// line and an XML attribute alike.
pub fn is_word(s: &str) -> bool {
    s.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}
