//! The planner's three steps (GenerateBT, AnalyzeUncertainty, UpdateBT), each tree
//! checked by the bt validator against the session's vocabulary and sent back
//! with the validator's errors for a bounded number of repairs.

use super::lark::lark_str;
use super::prompts::{PromptError, Prompts};
use super::questions::{parse_questions, Answered, Question};
pub use super::vocabulary::{Entry, Vocabulary};
use crate::bt::validate;
use crate::llm::{LlmError, LlmService, Request};
use minijinja::context;
use serde::Serialize;

/// How the planner writes trees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PlanMode {
    /// Free-form BT.CPP XML (for capable models).
    #[default]
    Xml,
    /// A step list over the vocabulary, compiled into the paper's idiom (the
    /// default for the embedded model; see `steps`).
    Steps,
}

/// What the planner plans: a whole task, or the repair of a step that failed
/// during a run (steps mode then asks only the repair's own unset ports, not
/// the task's counts again, so nothing done is redone).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Scope {
    #[default]
    Task,
    Repair,
}

#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    #[error(transparent)]
    Llm(#[from] LlmError),
    #[error(transparent)]
    Prompt(#[from] PromptError),
    #[error("the planner's tree is still invalid after {repairs} repairs:\n{errors}")]
    Invalid { repairs: u32, errors: String },
    #[error(transparent)]
    Steps(#[from] super::steps::StepsError),
    #[error("no step of the vocabulary can replace {failed}: {why}")]
    NoRepair { failed: String, why: String },
}

/// Every field is a reference or a small choice: a copy shares the model
/// and prompts, for a round that changes only its scope.
#[derive(Clone, Copy)]
pub struct Planner<'a> {
    pub llm: &'a dyn LlmService,
    pub model: &'a str,
    pub prompts: &'a Prompts,
    pub vocabulary: &'a Vocabulary,
    pub max_repairs: u32,
    pub max_questions: usize,
    pub mode: PlanMode,
    pub scope: Scope,
    /// Steps mode: the steps the model could not decide on, for the dialogue
    /// (None: the model's word decides, as before).
    pub inclusion: Option<&'a super::inclusion::Inclusion>,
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

/// Control nesting the tree grammar allows, and children per control (more at the
/// root). Small enough that the longest tree it admits (5 × 3 × 3 leaves, about
/// 500 tokens) fits the embedded model's token budget, so decoding always finishes.
const GRAMMAR_DEPTH: usize = 4;
const ROOT_WIDTH: usize = 5;
const WIDTH: usize = 3;

/// A Lark grammar of BT.CPP trees over the vocabulary, bounded in depth and width
/// (unbounded, a small model nests forever). Enforced by the embedded model; the
/// validator still checks every tree whoever wrote it.
pub fn tree_grammar(v: &Vocabulary) -> String {
    let alts = |ids: Vec<&str>| {
        ids.iter()
            .map(|i| lark_str(i))
            .collect::<Vec<_>>()
            .join(" | ")
    };
    let mut g = format!(
        "start: \"<root BTCPP_format=\\\"4\\\" main_tree_to_execute=\\\"MainTree\\\">\\n<BehaviorTree ID=\\\"MainTree\\\">\\n\" n{GRAMMAR_DEPTH} \"</BehaviorTree>\\n</root>\\n\"\n",
    );
    let mut leaf = vec!["action"];
    g += &format!(
        "action: \"<Action ID=\\\"\" ACTION \"\\\"/>\\n\"\nACTION: {}\n",
        alts(v.action_ids())
    );
    if !v.conditions.is_empty() {
        leaf.push("condition");
        g += &format!(
            "condition: \"<Condition ID=\\\"\" CONDITION \"\\\"/>\\n\"\nCONDITION: {}\n",
            alts(v.condition_ids())
        );
    }
    if v.scripts {
        // A small, always-valid part of BT.CPP's scripting: set or step a
        // number, test one against a number.
        leaf.extend(["script", "scriptcond"]);
        g += "script: \"<Script code=\\\"\" VAR (\" := \" | \" += \" | \" -= \") NUM \"\\\"/>\\n\"\n";
        g += "scriptcond: \"<ScriptCondition code=\\\"\" VAR (\" == \" | \" != \" | \" &lt; \" | \" &gt; \" | \" &lt;= \" | \" &gt;= \") NUM \"\\\"/>\\n\"\n";
        g += "VAR: /[a-z][a-z_]{0,15}/\nNUM: /[0-9]{1,3}/\n";
    }
    g += &format!("leaf: {}\n", leaf.join(" | "));
    g += "n1: leaf\n";
    for d in 2..=GRAMMAR_DEPTH {
        let c = format!("n{}", d - 1);
        let width = if d == GRAMMAR_DEPTH {
            ROOT_WIDTH
        } else {
            WIDTH
        };
        let more = format!(" {c}?").repeat(width - 1);
        g += &format!("n{d}: leaf | seq{d} | sel{d} | rep{d} | retry{d}\n");
        g += &format!("seq{d}: \"<Sequence>\\n\" {c}{more} \"</Sequence>\\n\"\n");
        g += &format!(
            "sel{d}: \"<Selector>\\n\" {c} {c}{} \"</Selector>\\n\"\n",
            " {c}?".replace("{c}", &c)
        );
        g += &format!(
            "rep{d}: \"<Repeat num_cycles=\\\"\" DIGIT \"\\\">\\n\" {c} \"</Repeat>\\n\"\n"
        );
        g += &format!(
            "retry{d}: \"<RetryUntilSuccessful num_attempts=\\\"3\\\">\\n\" {c} \"</RetryUntilSuccessful>\\n\"\n"
        );
    }
    g += "DIGIT: /[1-5]/\n";
    g
}

/// NONE, or up to `max` labelled questions, one per line.
pub fn questions_grammar(max: usize) -> String {
    let max = max.clamp(1, 9);
    let mut alts = vec!["\"NONE\"".to_string()];
    for n in 1..=max {
        alts.push(
            (1..=n)
                .map(|i| format!("q{i}"))
                .collect::<Vec<_>>()
                .join(" "),
        );
    }
    let mut g = format!("start: {}\n", alts.join(" | "));
    for i in 1..=max {
        g += &format!("q{i}: \"Q{i}: \" TEXT \"?\\n\"\n");
    }
    g += "TEXT: /[A-Za-z][A-Za-z ,']{4,80}/\n";
    g
}

/// A step that failed for good during the run, as the planner is told it.
#[derive(Debug, Clone, Serialize)]
pub struct Failure<'a> {
    /// Where it is in the running tree (BT.CPP's path).
    pub path: &'a str,
    /// One line: what failed, how often, why.
    pub summary: &'a str,
    /// Each attempt with its verdicts, one line each.
    pub attempts: Vec<String>,
    /// Actions already done in the run.
    pub succeeded: &'a [String],
    /// The root blackboard: key, value.
    pub blackboard: Vec<(String, String)>,
    /// The camera frames the checkers judged the last attempt on, sent with
    /// the prompt (`[recovery] images`); none for a text-only model.
    pub images: Vec<crate::llm::Part>,
    /// The action that failed last, if one was tried.
    pub action: Option<&'a str>,
    /// The step's conditions judged not to hold before any attempt.
    pub unmet: Vec<String>,
}

#[derive(Serialize)]
pub(super) struct AnswerCtx<'a> {
    label: &'a str,
    question: &'a str,
    text: &'a str,
}

pub(super) fn answer_ctx(answers: &[Answered]) -> Vec<AnswerCtx<'_>> {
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
    pub(super) fn ask(
        &self,
        purpose: &str,
        prompt: String,
        grammar: Option<String>,
    ) -> Result<String, PlannerError> {
        self.ask_with(purpose, prompt, &[], grammar)
    }

    /// As `ask`, with `images` after the prompt's text.
    fn ask_with(
        &self,
        purpose: &str,
        prompt: String,
        images: &[crate::llm::Part],
        grammar: Option<String>,
    ) -> Result<String, PlannerError> {
        let mut req = Request::user(prompt);
        req.messages[0].parts.extend(images.iter().cloned());
        req.grammar = grammar;
        req.purpose = Some(purpose.to_string());
        Ok(self.llm.complete(self.model, &req)?.text)
    }

    /// Asks for a tree and repairs it until it validates. Returns the XML and
    /// how many repairs it took.
    fn tree_from(
        &self,
        purpose: &str,
        prompt: String,
        images: &[crate::llm::Part],
        on_repair: &mut dyn FnMut(u32, &[String]),
    ) -> Result<(String, u32), PlannerError> {
        let grammar = Some(tree_grammar(self.vocabulary));
        let mut xml = extract_xml(&self.ask_with(purpose, prompt, images, grammar.clone())?);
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
            on_repair(repairs + 1, &errors);
            let prompt = self.prompts.render(
                "repair_bt.j2",
                context! {
                    tree => xml,
                    errors => errors,
                    action_ids => self.vocabulary.action_ids(),
                    condition_ids => self.vocabulary.condition_ids(),
                },
            )?;
            xml = extract_xml(&self.ask("repair", prompt, grammar.clone())?);
        }
        unreachable!("the loop returns")
    }

    /// The first tree; `on_repair(attempt, errors)` hears of each repair asked for.
    pub fn generate(
        &self,
        instruction: &str,
        on_repair: &mut dyn FnMut(u32, &[String]),
    ) -> Result<(String, u32), PlannerError> {
        if self.mode == PlanMode::Steps {
            return self.generate_steps(instruction);
        }
        let prompt = self.prompts.render(
            "generate_bt.j2",
            context! {
                instruction => instruction,
                actions => self.vocabulary.actions,
                conditions => self.vocabulary.conditions,
                scripts => self.vocabulary.scripts,
            },
        )?;
        self.tree_from("generate", prompt, &[], on_repair)
    }

    pub fn analyze(
        &self,
        instruction: &str,
        tree: &str,
        known: &[Answered],
    ) -> Result<(Vec<Question>, usize), PlannerError> {
        if self.mode == PlanMode::Steps {
            return self.analyze_steps(instruction, tree, known);
        }
        let prompt = self.prompts.render(
            "analyze_uncertainty.j2",
            context! {
                instruction => instruction,
                tree => tree,
                answers => answer_ctx(known),
                max_questions => self.max_questions,
            },
        )?;
        let mut qs = parse_questions(&self.ask(
            "analyze",
            prompt,
            Some(questions_grammar(self.max_questions)),
        )?);
        let asked = qs.len();
        qs.truncate(self.max_questions);
        Ok((qs, asked))
    }

    /// Recovery: the subtree that replaces `failed` (at `failure.path` of the
    /// running `tree`), validated and repaired as every tree is. In steps mode
    /// the failed step is enabled or replaced by another step (see
    /// `repair_steps`).
    pub fn repair_failure(
        &self,
        instruction: &str,
        tree: &str,
        failed: &str,
        failure: &Failure<'_>,
        on_repair: &mut dyn FnMut(u32, &[String]),
    ) -> Result<(String, u32), PlannerError> {
        if self.mode == PlanMode::Steps {
            return self.repair_steps(instruction, failed, failure);
        }
        let prompt = self.prompts.render(
            "repair_failure.j2",
            context! {
                instruction => instruction,
                tree => tree,
                failed => failed,
                path => failure.path,
                summary => failure.summary,
                attempts => failure.attempts,
                succeeded => failure.succeeded,
                blackboard => failure.blackboard,
                action_ids => self.vocabulary.action_ids(),
                condition_ids => self.vocabulary.condition_ids(),
                images => failure.images.len(),
            },
        )?;
        self.tree_from("recovery", prompt, &failure.images, on_repair)
    }

    pub fn update(
        &self,
        instruction: &str,
        tree: &str,
        answers: &[Answered],
        on_repair: &mut dyn FnMut(u32, &[String]),
    ) -> Result<(String, u32), PlannerError> {
        if self.mode == PlanMode::Steps {
            return self.update_steps(instruction, tree, answers, on_repair);
        }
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
        self.tree_from("update", prompt, &[], on_repair)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dialogue::lark::accepts;

    #[test]
    fn xml_comes_out_of_fences_or_prose() {
        assert_eq!(extract_xml("Here:\n```xml\n<root/>\n```\nDone"), "<root/>");
        assert_eq!(
            extract_xml("tree: <root a=\"1\"></root> ok"),
            "<root a=\"1\"></root>"
        );
    }

    fn vocab() -> Vocabulary {
        let e = |id: &str| Entry {
            id: id.into(),
            description: String::new(),
            ..Entry::default()
        };
        Vocabulary {
            actions: vec![e("Go"), e("InformStaffProblem")],
            conditions: vec![e("IsThere")],
            staff: None,
            scripts: false,
        }
    }

    #[test]
    fn the_tree_grammar_accepts_valid_trees_and_only_known_ids() {
        let g = tree_grammar(&vocab());
        let tree = "<root BTCPP_format=\"4\" main_tree_to_execute=\"MainTree\">\n<BehaviorTree ID=\"MainTree\">\n<Selector>\n<RetryUntilSuccessful num_attempts=\"3\">\n<Sequence>\n<Action ID=\"Go\"/>\n<Condition ID=\"IsThere\"/>\n</Sequence>\n</RetryUntilSuccessful>\n<Action ID=\"InformStaffProblem\"/>\n</Selector>\n</BehaviorTree>\n</root>\n";
        assert!(accepts(&g, tree), "{g}");
        assert!(
            check_tree(tree, &vocab()).is_empty(),
            "what the grammar allows loads"
        );
        assert!(!accepts(&g, &tree.replace("\"Go\"", "\"Fly\"")));
        assert!(!accepts(
            &g,
            &tree.replace("<Selector>\n", "<Selector>\n<Bogus/>\n")
        ));
    }

    #[test]
    fn with_scripts_the_grammar_allows_script_nodes_that_load_and_run() {
        let v = Vocabulary {
            scripts: true,
            ..vocab()
        };
        let g = tree_grammar(&v);
        let tree = "<root BTCPP_format=\"4\" main_tree_to_execute=\"MainTree\">\n<BehaviorTree ID=\"MainTree\">\n<Sequence>\n<Script code=\"tries := 0\"/>\n<Repeat num_cycles=\"3\">\n<Sequence>\n<Action ID=\"Go\"/>\n<Script code=\"tries += 1\"/>\n</Sequence>\n</Repeat>\n<ScriptCondition code=\"tries &gt;= 3\"/>\n</Sequence>\n</BehaviorTree>\n</root>\n";
        assert!(accepts(&g, tree), "{g}");
        assert!(
            check_tree(tree, &v).is_empty(),
            "{:?}",
            check_tree(tree, &v)
        );
        assert!(
            !accepts(&tree_grammar(&vocab()), tree),
            "not without the vocabulary allowing scripts"
        );
        assert!(!accepts(&g, &tree.replace("tries += 1", "tries += ")));
    }

    #[test]
    fn the_questions_grammar_is_none_or_labelled_lines() {
        let g = questions_grammar(3);
        assert!(accepts(&g, "NONE"));
        assert!(accepts(&g, "Q1: How many strawberries?\nQ2: Which cup?\n"));
        assert!(!accepts(&g, "Q2: out of order?\n"));
        assert_eq!(
            parse_questions("Q1: How many strawberries?\nQ2: Which cup?\n").len(),
            2
        );
    }

    /// Replies in order, and keeps the prompts it was sent.
    struct Scripted {
        replies: std::sync::Mutex<Vec<String>>,
        prompts: std::sync::Mutex<Vec<String>>,
    }

    impl LlmService for Scripted {
        fn complete(&self, _model: &str, r: &Request) -> Result<crate::llm::Reply, LlmError> {
            let text = match &r.messages[0].parts[0] {
                crate::llm::Part::Text { text } => text.clone(),
                crate::llm::Part::Image { .. } => String::new(),
            };
            self.prompts.lock().unwrap().push(text);
            let mut q = self.replies.lock().unwrap();
            if q.is_empty() {
                return Err(LlmError::Replay("no more scripted replies".into()));
            }
            Ok(crate::llm::Reply {
                text: q.remove(0),
                model: "s".into(),
                prompt_tokens: None,
                completion_tokens: None,
                latency_ms: 0.0,
                attempts: 1,
                first_token_ms: None,
            })
        }
    }

    impl Scripted {
        fn new(replies: Vec<String>) -> Scripted {
            Scripted {
                replies: std::sync::Mutex::new(replies),
                prompts: Default::default(),
            }
        }
    }

    fn planner<'a>(
        llm: &'a Scripted,
        prompts: &'a Prompts,
        vocabulary: &'a Vocabulary,
        mode: PlanMode,
    ) -> Planner<'a> {
        Planner {
            llm,
            model: "m",
            prompts,
            vocabulary,
            max_repairs: 2,
            max_questions: 5,
            mode,
            scope: Scope::Task,
            inclusion: None,
        }
    }

    #[test]
    fn an_invalid_tree_goes_back_with_the_validator_errors_a_bounded_number_of_times() {
        let good = r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M"><Action ID="Go"/></BehaviorTree></root>"#;
        let bad = good.replace("\"Go\"", "\"Fly\"");
        let llm = Scripted::new(vec![bad.clone(), good.to_string()]);
        let prompts = Prompts::load(None).unwrap();
        let v = vocab();
        let p = planner(&llm, &prompts, &v, PlanMode::Xml);
        let mut reported = Vec::new();
        let (xml, repairs) = p
            .generate("go", &mut |k, e| reported.push((k, e.to_vec())))
            .unwrap();
        assert_eq!((xml.as_str(), repairs), (good, 1));
        assert_eq!(reported.len(), 1);
        assert_eq!(reported[0].0, 1);
        assert!(
            reported[0].1.iter().any(|e| e.contains("Fly")),
            "{reported:?}"
        );
        let sent = llm.prompts.lock().unwrap().clone();
        assert!(
            sent[1].contains("does not load") && sent[1].contains("Fly"),
            "{}",
            sent[1]
        );
        // Never valid: a clear failure after max_repairs repairs.
        let llm = Scripted::new(vec![bad.clone(); 3]);
        let p = Planner { llm: &llm, ..p };
        let e = p.generate("go", &mut |_, _| {}).unwrap_err().to_string();
        assert!(
            e.contains("still invalid after 2 repairs") && e.contains("Fly"),
            "{e}"
        );
    }

    /// Tea over a steps vocabulary: three actions, one with a count, the staff.
    fn tea() -> Vocabulary {
        use super::super::vocabulary::Entry;
        Vocabulary {
            actions: vec![
                Entry::plain("InformStaffProblem", "tell the staff"),
                Entry::plain("FillKettle", "fill the kettle"),
                Entry {
                    count: Some("How many sugar cubes go into the tea?".into()),
                    ..Entry::plain("AddSugarCube", "drop one sugar cube in")
                },
                Entry::plain("AddMilk", "pour milk in"),
            ],
            conditions: vec![],
            staff: Some("InformStaffProblem".into()),
            scripts: false,
        }
    }

    #[test]
    fn the_steps_draft_is_one_decision_per_action_with_the_stated_counts_set() {
        let llm = Scripted::new(vec![" yes".into(), " yes".into(), " no".into()]);
        let prompts = Prompts::load(None).unwrap();
        let v = tea();
        let p = planner(&llm, &prompts, &v, PlanMode::Steps);
        let (xml, _) = p
            .generate("Make tea with two sugars", &mut |_, _| {})
            .unwrap();
        let list = super::super::steps::decompile(&xml, &v).unwrap();
        assert_eq!(
            super::super::steps::render(&list),
            "1. FillKettle\n2. AddSugarCube x2\n",
            "milk declined, the stated two sugars set"
        );
        let sent = llm.prompts.lock().unwrap().clone();
        assert_eq!(
            sent.len(),
            3,
            "one call per step action, none for the staff"
        );
        assert!(
            sent[2]
                .trim_end()
                .ends_with("Step: AddMilk (pour milk in). Needed:"),
            "{}",
            sent[2]
        );
        // Nothing needed: every action, and the log says so.
        let llm = Scripted::new(vec![" no".into(); 3]);
        let p = Planner { llm: &llm, ..p };
        let (xml, _) = p.generate("Make tea", &mut |_, _| {}).unwrap();
        let list = super::super::steps::decompile(&xml, &v).unwrap();
        assert_eq!(list.len(), 3);
        // The questions: every parameter the instruction does not state, no call.
        let (qs, asked) = p.analyze("Make tea", &xml, &[]).unwrap();
        assert_eq!(asked, 1);
        assert_eq!(qs[0].text, "How many sugar cubes go into the tea?");
        assert!(
            llm.prompts.lock().unwrap().len() == 3,
            "analysis made no call"
        );
    }

    #[test]
    fn unknown_ids_are_validator_errors() {
        let v = Vocabulary {
            actions: vec![Entry {
                id: "Go".into(),
                description: "".into(),
                ..Entry::default()
            }],
            conditions: vec![],
            staff: None,
            scripts: false,
        };
        let ok = r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M"><Action ID="Go"/></BehaviorTree></root>"#;
        assert!(check_tree(ok, &v).is_empty());
        let bad = ok.replace("\"Go\"", "\"Fly\"");
        let e = check_tree(&bad, &v);
        assert_eq!(e.len(), 1, "{e:?}");
        assert!(e[0].contains("Fly"), "{e:?}");
    }

    /// Fruit that can replace each other, a blender lid a pour needs open.
    fn kitchen() -> Vocabulary {
        let fruit = |f: &str, name: &str| Entry {
            id: format!("PutOne{f}InBlender"),
            description: format!("pick one {name} piece and drop it into the blender jar"),
            precondition: Some(format!("Is{f}Available")),
            verify: Some(format!("Is{f}InBlender")),
            count: Some(format!("How many {name} pieces?")),
            ..Entry::default()
        };
        let cond = |id: &str, d: &str| Entry::plain(id, d);
        Vocabulary {
            actions: vec![
                Entry::plain("InformStaffProblem", "alert the staff"),
                fruit("Banana", "banana"),
                Entry {
                    verify: Some("IsBlenderLidOpen".into()),
                    ..Entry::plain("OpenBlenderLid", "take the lid off the blender jar")
                },
                fruit("Kiwi", "kiwi"),
                Entry {
                    precondition: Some("IsBlenderLidOpen".into()),
                    verify: Some("IsMilkInBlender".into()),
                    ports: vec![crate::dialogue::vocabulary::Port {
                        name: "amount_ml".into(),
                        question: "How much milk?".into(),
                        values: crate::dialogue::vocabulary::PortValues::Number,
                    }],
                    ..Entry::plain("PourMilk", "pour milk into the blender jar")
                },
                Entry::plain("SwitchBlenderOn", "start the blender"),
                fruit("Strawberry", "strawberry"),
            ],
            conditions: vec![
                cond("IsBananaAvailable", "a banana piece is on the counter"),
                cond("IsStrawberryAvailable", "a strawberry is on the counter"),
                cond("IsStrawberryInBlender", "the strawberry is in the jar"),
                cond("IsBananaInBlender", "the banana piece is in the jar"),
                cond("IsKiwiAvailable", "a kiwi piece is on the counter"),
                cond("IsKiwiInBlender", "the kiwi piece is in the jar"),
                cond("IsBlenderLidOpen", "the jar is open"),
                cond("IsMilkInBlender", "milk is in the jar"),
            ],
            staff: Some("InformStaffProblem".into()),
            scripts: false,
        }
    }

    /// The failed step's subtree as recovery hands it over: the step of `id`
    /// compiled, its Selector as a document of its own.
    fn failed_step(v: &Vocabulary, step: &str) -> String {
        let list = super::super::steps::parse(&format!("1. {step}\n"), v).unwrap();
        let xml = super::super::steps::compile(&list, v, "t").unwrap();
        let doc = crate::bt::parse_document(&xml, "t.xml").unwrap();
        let mut node = doc.main_tree().unwrap().root().unwrap();
        while node.tag() != "Selector" {
            node = &node.children[0];
        }
        crate::bt::splice::as_document(node, "Failed")
    }

    fn failure<'a>(unmet: &[&str], action: Option<&'a str>) -> Failure<'a> {
        Failure {
            path: "Make/Repeat/Selector",
            summary: "it failed",
            attempts: vec!["PourMilk with skills (attempt 1 of 3), ended FAILURE".into()],
            succeeded: &[],
            blackboard: vec![],
            images: vec![],
            action,
            unmet: unmet.iter().map(|s| s.to_string()).collect(),
        }
    }

    #[test]
    fn a_step_whose_precondition_another_step_verifies_is_enabled_without_a_call() {
        let (llm, prompts, v) = (
            Scripted::new(vec![]),
            Prompts::load(None).unwrap(),
            kitchen(),
        );
        let p = planner(&llm, &prompts, &v, PlanMode::Steps);
        let failed = failed_step(&v, "PourMilk amount_ml=200");
        let (xml, _) = p
            .repair_failure(
                "Make a shake",
                "",
                &failed,
                &failure(&["IsBlenderLidOpen"], None),
                &mut |_, _| {},
            )
            .unwrap();
        let list = super::super::steps::decompile(&xml, &v).unwrap();
        assert_eq!(
            super::super::steps::render(&list),
            "1. OpenBlenderLid\n2. PourMilk amount_ml=200\n",
            "the lid first, then the pour again with its amount"
        );
        assert!(llm.prompts.lock().unwrap().is_empty(), "no model call");
        assert!(xml.contains("OpenBlenderLid first, then PourMilk"), "{xml}");
    }

    #[test]
    fn a_step_is_replaced_by_the_close_step_the_model_chooses_and_nothing_is_asked_again() {
        let llm = Scripted::new(vec!["PutOneKiwiInBlender".into()]);
        let (prompts, v) = (Prompts::load(None).unwrap(), kitchen());
        let p = Planner {
            scope: Scope::Repair,
            ..planner(&llm, &prompts, &v, PlanMode::Steps)
        };
        let failed = failed_step(&v, "PutOneBananaInBlender x2");
        let why = failure(&["IsBananaAvailable"], None);
        let (xml, _) = p
            .repair_failure("Make a smoothie", "", &failed, &why, &mut |_, _| {})
            .unwrap();
        let list = super::super::steps::decompile(&xml, &v).unwrap();
        // Once a cycle: inside the banana's Repeat, one kiwi for each banana left.
        assert_eq!(
            super::super::steps::render(&list),
            "1. PutOneKiwiInBlender x1\n"
        );
        let sent = llm.prompts.lock().unwrap().clone();
        assert_eq!(sent.len(), 1, "one choice");
        assert!(
            sent[0].contains("PutOneBananaInBlender (pick one banana piece and drop it into the blender jar), because this did not hold: a banana piece is on the counter."),
            "{}",
            sent[0]
        );
        // The closest first, those about as close only (not the lid or the
        // milk), and a way to decline.
        let listed: Vec<&str> = sent[0]
            .lines()
            .filter_map(|l| l.strip_prefix("- "))
            .map(|l| l.split(' ').next().unwrap())
            .collect();
        assert_eq!(
            listed,
            ["PutOneKiwiInBlender", "PutOneStrawberryInBlender", "none"],
            "{}",
            sent[0]
        );
        // A repair asks no count again (a task would: every fruit's).
        let (qs, _) = p.analyze("Make a smoothie", &xml, &[]).unwrap();
        assert!(qs.is_empty(), "{qs:?}");
        let task = Planner {
            scope: Scope::Task,
            ..p
        };
        assert!(!task
            .analyze("Make a smoothie", &xml, &[])
            .unwrap()
            .0
            .is_empty());
    }

    #[test]
    fn a_step_the_model_replaces_by_none_or_that_failed_its_attempts_is_no_repair() {
        let llm = Scripted::new(vec!["none".into()]);
        let (prompts, v) = (Prompts::load(None).unwrap(), kitchen());
        let p = planner(&llm, &prompts, &v, PlanMode::Steps);
        let failed = failed_step(&v, "PutOneBananaInBlender x2");
        let repair = |f: Failure<'_>| {
            p.repair_failure("Make a smoothie", "", &failed, &f, &mut |_, _| {})
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            repair(failure(&["IsBananaAvailable"], None)),
            "no step of the vocabulary can replace PutOneBananaInBlender: the planner took none of PutOneKiwiInBlender, PutOneStrawberryInBlender"
        );
        assert_eq!(
            repair(failure(&[], Some("PutOneBananaInBlender"))),
            "no step of the vocabulary can replace PutOneBananaInBlender: it failed 1 attempt, and steps mode replaces only a step whose precondition did not hold"
        );
        assert_eq!(
            llm.prompts.lock().unwrap().len(),
            1,
            "no call for the second"
        );
    }
}
