//! `[vocabulary]`: the action and condition IDs the planner may use, as the
//! session file writes them, and the planner's `Vocabulary` they make.

use crate::dialogue::vocabulary::{Entry, Port, PortValues, Vocabulary};
use indexmap::IndexMap;
use serde::Deserialize;

/// A port an action's step sets: a question and the values it takes.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PortSpec {
    pub question: String,
    /// The words it may be; without them, a whole number.
    pub choices: Option<Vec<String>>,
}

/// `Id = "description"`, or a table for the steps planner.
#[derive(Debug, Clone, Deserialize)]
#[serde(try_from = "toml::Value")]
pub enum ActionSpec {
    Described(String),
    Full(ActionTable),
}

/// An action of the vocabulary in the table form.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionTable {
    pub description: String,
    /// The condition that verifies the action.
    #[serde(default)]
    pub verify: Option<String>,
    /// The condition that must hold before it.
    #[serde(default)]
    pub precondition: Option<String>,
    /// It is done a number of times; the question that asks how many.
    #[serde(default)]
    pub count: Option<String>,
    /// Time may have to pass after it; the question that asks how long (seconds).
    #[serde(default)]
    pub wait: Option<String>,
    #[serde(default)]
    pub ports: IndexMap<String, PortSpec>,
}

// By hand rather than `untagged`, so that a typo in a table is named ("unknown
// field `verfy`") instead of "did not match any variant".
impl TryFrom<toml::Value> for ActionSpec {
    type Error = String;

    fn try_from(v: toml::Value) -> Result<ActionSpec, String> {
        match v {
            toml::Value::String(d) => Ok(ActionSpec::Described(d)),
            toml::Value::Table(t) => ActionTable::deserialize(t)
                .map(ActionSpec::Full)
                .map_err(|e| e.message().to_string()),
            other => Err(format!(
                "an action is a description (a string) or a table, not a {}",
                other.type_str()
            )),
        }
    }
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VocabularyTable {
    #[serde(default)]
    pub actions: IndexMap<String, ActionSpec>,
    #[serde(default)]
    pub conditions: IndexMap<String, String>,
    /// Let the planner write BT.CPP scripts (Script, ScriptCondition, _skipIf…).
    #[serde(default)]
    pub scripts: bool,
}

impl VocabularyTable {
    /// The planner's vocabulary, in the file's order; `staff` is the fallback action.
    pub fn to_vocabulary(&self, staff: Option<String>) -> Vocabulary {
        let actions = self
            .actions
            .iter()
            .map(|(id, spec)| match spec {
                ActionSpec::Described(d) => Entry::plain(id, d),
                ActionSpec::Full(a) => Entry {
                    id: id.clone(),
                    description: a.description.clone(),
                    verify: a.verify.clone(),
                    precondition: a.precondition.clone(),
                    count: a.count.clone(),
                    wait: a.wait.clone(),
                    ports: a
                        .ports
                        .iter()
                        .map(|(name, p)| Port {
                            name: name.clone(),
                            question: p.question.clone(),
                            values: match &p.choices {
                                Some(c) => PortValues::Choices { choices: c.clone() },
                                None => PortValues::Number,
                            },
                        })
                        .collect(),
                },
            })
            .collect();
        let conditions = self
            .conditions
            .iter()
            .map(|(id, d)| Entry::plain(id, d))
            .collect();
        Vocabulary {
            actions,
            conditions,
            staff,
            scripts: self.scripts,
        }
    }
}
