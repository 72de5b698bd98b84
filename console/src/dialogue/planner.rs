//! The planner's three steps (GenerateBT, AnalyzeUncertainty, UpdateBT), each tree
//! checked by the bt validator against the session's vocabulary and sent back
//! with the validator's errors for a bounded number of repairs.

use super::prompts::{PromptError, Prompts};
use super::questions::{parse_questions, Question};
use super::Answered;
use crate::bt::known_leaves::KnownLeaves;
use crate::bt::schema::LeafKind;
use crate::bt::validate;
use crate::llm::{LlmError, LlmService, Request};
use minijinja::context;
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct Entry {
    pub id: String,
    pub description: String,
}

/// The action and condition IDs the session's robot offers.
#[derive(Debug, Clone, Default)]
pub struct Vocabulary {
    pub actions: Vec<Entry>,
    pub conditions: Vec<Entry>,
}

impl Vocabulary {
    fn known(&self) -> KnownLeaves {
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

    fn action_ids(&self) -> Vec<&str> {
        self.actions.iter().map(|e| e.id.as_str()).collect()
    }

    fn condition_ids(&self) -> Vec<&str> {
        self.conditions.iter().map(|e| e.id.as_str()).collect()
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    #[error(transparent)]
    Llm(#[from] LlmError),
    #[error(transparent)]
    Prompt(#[from] PromptError),
    #[error("the planner's tree is still invalid after {repairs} repairs:\n{errors}")]
    Invalid { repairs: u32, errors: String },
}

pub struct Planner<'a> {
    pub llm: &'a dyn LlmService,
    pub model: &'a str,
    pub prompts: &'a Prompts,
    pub vocabulary: &'a Vocabulary,
    pub max_repairs: u32,
    pub max_questions: usize,
}

/// The XML in a reply: a ```xml block, else from `<root` to `</root>`.
pub fn extract_xml(reply: &str) -> String {
    if let Some(start) = reply.find("```") {
        let after = &reply[start + 3..];
        let body = after.split_once('\n').map(|(_, b)| b).unwrap_or(after);
        if let Some(end) = body.find("```") {
            return body[..end].trim().to_string();
        }
    }
    match (reply.find("<root"), reply.rfind("</root>")) {
        (Some(a), Some(b)) if b > a => reply[a..b + "</root>".len()].to_string(),
        _ => reply.trim().to_string(),
    }
}

/// The validator's errors for `xml` (empty when it loads).
pub fn check_tree(xml: &str, vocabulary: &Vocabulary) -> Vec<String> {
    let doc = match crate::bt::parse_document(xml, "planned.xml") {
        Ok(d) => d,
        Err(e) => return vec![e.to_diagnostic().to_string()],
    };
    let known = vocabulary.known();
    let report = validate::validate(
        &doc,
        &validate::Options {
            known_leaves: Some(&known),
        },
    );
    report
        .diagnostics
        .iter()
        .filter(|d| d.is_error())
        .map(|d| d.to_string())
        .collect()
}

#[derive(Serialize)]
struct AnswerCtx<'a> {
    label: &'a str,
    question: &'a str,
    text: &'a str,
}

fn answer_ctx(answers: &[Answered]) -> Vec<AnswerCtx<'_>> {
    answers
        .iter()
        .map(|a| AnswerCtx {
            label: &a.question.label,
            question: &a.question.text,
            text: &a.text,
        })
        .collect()
}

impl Planner<'_> {
    fn ask(&self, prompt: String) -> Result<String, PlannerError> {
        Ok(self.llm.complete(self.model, &Request::user(prompt))?.text)
    }

    /// Asks for a tree and repairs it until it validates. Returns the XML and
    /// how many repairs it took.
    fn tree_from(&self, prompt: String) -> Result<(String, u32), PlannerError> {
        let mut xml = extract_xml(&self.ask(prompt)?);
        for repairs in 0..=self.max_repairs {
            let errors = check_tree(&xml, self.vocabulary);
            if errors.is_empty() {
                return Ok((xml, repairs));
            }
            if repairs == self.max_repairs {
                return Err(PlannerError::Invalid {
                    repairs,
                    errors: errors.join("\n"),
                });
            }
            tracing::warn!(repairs, "planner tree invalid: {}", errors.join("; "));
            let prompt = self.prompts.render(
                "repair_bt.j2",
                context! {
                    tree => xml,
                    errors => errors,
                    action_ids => self.vocabulary.action_ids(),
                    condition_ids => self.vocabulary.condition_ids(),
                },
            )?;
            xml = extract_xml(&self.ask(prompt)?);
        }
        unreachable!("the loop returns")
    }

    pub fn generate(&self, instruction: &str) -> Result<(String, u32), PlannerError> {
        let prompt = self.prompts.render(
            "generate_bt.j2",
            context! {
                instruction => instruction,
                actions => self.vocabulary.actions,
                conditions => self.vocabulary.conditions,
            },
        )?;
        self.tree_from(prompt)
    }

    pub fn analyze(
        &self,
        instruction: &str,
        tree: &str,
        known: &[Answered],
    ) -> Result<Vec<Question>, PlannerError> {
        let prompt = self.prompts.render(
            "analyze_uncertainty.j2",
            context! {
                instruction => instruction,
                tree => tree,
                answers => answer_ctx(known),
                max_questions => self.max_questions,
            },
        )?;
        let mut qs = parse_questions(&self.ask(prompt)?);
        qs.truncate(self.max_questions);
        Ok(qs)
    }

    pub fn update(
        &self,
        instruction: &str,
        tree: &str,
        answers: &[Answered],
    ) -> Result<(String, u32), PlannerError> {
        let prompt = self.prompts.render(
            "update_bt.j2",
            context! {
                instruction => instruction,
                tree => tree,
                answers => answer_ctx(answers),
                action_ids => self.vocabulary.action_ids(),
                condition_ids => self.vocabulary.condition_ids(),
            },
        )?;
        self.tree_from(prompt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xml_comes_out_of_fences_or_prose() {
        assert_eq!(extract_xml("Here:\n```xml\n<root/>\n```\nDone"), "<root/>");
        assert_eq!(
            extract_xml("tree: <root a=\"1\"></root> ok"),
            "<root a=\"1\"></root>"
        );
    }

    #[test]
    fn unknown_ids_are_validator_errors() {
        let v = Vocabulary {
            actions: vec![Entry {
                id: "Go".into(),
                description: "".into(),
            }],
            conditions: vec![],
        };
        let ok = r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M"><Action ID="Go"/></BehaviorTree></root>"#;
        assert!(check_tree(ok, &v).is_empty());
        let bad = ok.replace("\"Go\"", "\"Fly\"");
        let e = check_tree(&bad, &v);
        assert_eq!(e.len(), 1, "{e:?}");
        assert!(e[0].contains("Fly"), "{e:?}");
    }
}
