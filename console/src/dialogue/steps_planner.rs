//! The planner's three steps in steps mode. GenerateBT: a yes-or-no decision of
//! the model per vocabulary action, in the vocabulary's order, with what the
//! instruction states set on it, compiled. AnalyzeUncertainty, without a model
//! call: every unset parameter the instruction does not state is asked, in one
//! turn. UpdateBT: each answer to a parameter question becomes that parameter's
//! value, read by the model under the parameter's grammar; an operator's note
//! has the step list rewritten. Recovery: the failed step is enabled by the step
//! that brings its unmet precondition about, or replaced by the first other
//! step the model chooses among the closest ones.

use super::lark::lark_str;
use super::planner::{check_tree, Failure, Planner, PlannerError, Scope};
use super::questions::{included, Allowed, Answered, Question};
use super::steps::{self, Candidate, Param, Step, Target};
use super::vocabulary::{Entry, Vocabulary};
use crate::bt::model::Node;
use minijinja::context;
use std::collections::BTreeSet;

/// A one-word decision. The reply opens the assistant's turn, where SmolLM2
/// writes "yes", not " yes": under `" yes" | " no"` it answered " no" to "Is
/// Paris the capital of France?", under this grammar "yes" (docs/benchmarks.md).
const YES_NO: &str = "start: \"yes\" | \"no\"\n";

/// Other steps a repair offers the model to choose from, closest first.
const REPAIR_ALTERNATIVES: usize = 3;

/// The lower-case words of a description.
fn word_set(s: &str) -> BTreeSet<String> {
    s.split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
        .collect()
}

/// Shared words over all words of two descriptions (Jaccard), 0 to 1.
fn closeness(a: &str, b: &str) -> f64 {
    let (a, b) = (word_set(a), word_set(b));
    let all = a.union(&b).count();
    if all == 0 {
        return 0.0;
    }
    a.intersection(&b).count() as f64 / all as f64
}

/// The first leaf of `node` (depth first) whose ID `step` accepts.
fn step_leaf<'n>(node: &'n Node, step: &dyn Fn(&str) -> bool) -> Option<&'n Node> {
    if node.children.is_empty() && step(&node.id) {
        return Some(node);
    }
    node.children.iter().find_map(|c| step_leaf(c, step))
}

/// One run of `a` with the port values of `from` it shares.
fn once(a: &Entry, from: &[(String, String)]) -> Step {
    Step::Action {
        id: a.id.clone(),
        count: None,
        ports: a
            .ports
            .iter()
            .filter_map(|p| {
                from.iter()
                    .find(|(k, _)| *k == p.name)
                    .map(|(k, v)| (k.clone(), v.clone()))
            })
            .collect(),
    }
}

impl Planner<'_> {
    fn step_prompt_vars(&self) -> (Vec<&super::vocabulary::Entry>, Vec<&str>) {
        (
            self.vocabulary.step_actions().collect(),
            self.vocabulary.condition_ids(),
        )
    }

    /// Asks for a step list until one parses (a model without the grammar may
    /// write anything), then compiles and checks it.
    fn steps_from(
        &self,
        purpose: &str,
        instruction: &str,
        prompt: String,
        on_repair: &mut dyn FnMut(u32, &[String]),
    ) -> Result<(String, u32), PlannerError> {
        let grammar = Some(steps::grammar(self.vocabulary)?);
        let mut prompt = prompt;
        for repairs in 0..=self.max_repairs {
            let reply = self.ask(purpose, prompt.clone(), grammar.clone())?;
            let errors = match steps::parse(&reply, self.vocabulary) {
                Ok(list) => {
                    let xml = steps::compile(&list, self.vocabulary, instruction)?;
                    let errors = check_tree(&xml, self.vocabulary);
                    if errors.is_empty() {
                        return Ok((xml, repairs));
                    }
                    errors
                }
                Err(e) => vec![e.to_string()],
            };
            if repairs == self.max_repairs {
                return Err(PlannerError::Invalid {
                    repairs,
                    errors: errors.join("\n"),
                });
            }
            tracing::warn!(repairs, "planner steps invalid: {}", errors.join("; "));
            on_repair(repairs + 1, &errors);
            prompt = format!(
                "{prompt}\n\nYour plan\n{reply}\nwas refused: {}\nWrite it again, one step per line.",
                errors.join("; ")
            );
        }
        unreachable!("the loop returns")
    }

    /// GenerateBT in steps mode: the model decides on each step action of the
    /// vocabulary on its own, yes or no, in the vocabulary's order (a 135M
    /// model writing the list itself copied its first decision down the list,
    /// or stopped after one step of a task it had not seen). Counts start at 1
    /// and every parameter is then a question; a model that wants none of the
    /// steps gets them all, and the log says so; with `inclusion`, each of
    /// them is then an inclusion question of the first turn.
    pub(super) fn generate_steps(&self, instruction: &str) -> Result<(String, u32), PlannerError> {
        let step = |a: &super::vocabulary::Entry| Step::Action {
            id: a.id.clone(),
            count: a.count.as_ref().map(|_| 1),
            ports: Vec::new(),
        };
        let mut list = Vec::new();
        for a in self.vocabulary.step_actions() {
            let prompt = self.prompts.render(
                "include_step.j2",
                context! { instruction => instruction, id => a.id, description => a.description },
            )?;
            if self.ask("generate", prompt, Some(YES_NO.into()))?.trim() == "yes" {
                list.push(step(a));
            }
        }
        if let Some(inclusion) = self.inclusion {
            inclusion.set(Vec::new());
        }
        if list.is_empty() {
            list = self.vocabulary.step_actions().map(step).collect();
            match self.inclusion {
                // No signal: each step is the dialogue's to decide (an
                // inclusion question each, with the encoder's guess).
                Some(inclusion) => {
                    tracing::info!("the planner decided on none of the steps: each is asked whether the task needs it");
                    let steps: Vec<(&str, &str)> = self
                        .vocabulary
                        .step_actions()
                        .map(|a| (a.id.as_str(), a.description.as_str()))
                        .collect();
                    let guesses = inclusion.guess(instruction, &steps);
                    for u in &guesses {
                        tracing::info!(step = %u.action, cosine = ?u.cosine, guess = u.guess, "the planner's guess");
                    }
                    inclusion.set(guesses);
                }
                None => {
                    tracing::warn!("the planner needed none of the steps: the draft takes them all")
                }
            }
        }
        // What the instruction states ("three bananas", "no kiwi") is set on
        // the draft, not asked.
        let candidates = steps::candidates(&list, self.vocabulary);
        let edits = self
            .stated(instruction, &list, &candidates, &[])
            .into_iter()
            .map(|(i, value)| (&candidates[i], value))
            .collect();
        steps::apply_values(&mut list, edits, self.vocabulary);
        // No repairs: the draft is compiled, never written by the model.
        Ok((self.compiled(&list, instruction)?, 0))
    }

    /// The tree of a step list the console edited (not the model), checked.
    fn compiled(&self, list: &[Step], instruction: &str) -> Result<String, PlannerError> {
        if list.is_empty() {
            return Err(PlannerError::Steps(steps::StepsError::Empty));
        }
        let xml = steps::compile(list, self.vocabulary, instruction)?;
        let errors = check_tree(&xml, self.vocabulary);
        if !errors.is_empty() {
            return Err(PlannerError::Invalid {
                repairs: 0,
                errors: errors.join("\n"),
            });
        }
        Ok(xml)
    }

    /// The plan's parameter questions no answer has set yet.
    fn open_candidates(&self, list: &[Step], answers: &[Answered]) -> Vec<Candidate> {
        steps::candidates(list, self.vocabulary)
            .into_iter()
            .filter(|c| !answers.iter().any(|a| a.question.text == c.text))
            .collect()
    }

    /// The values the instruction and the operator's notes state, by candidate.
    fn stated(
        &self,
        instruction: &str,
        list: &[Step],
        candidates: &[Candidate],
        answers: &[Answered],
    ) -> Vec<(usize, String)> {
        let given = std::iter::once(instruction)
            .chain(
                answers
                    .iter()
                    .filter(|a| a.question.label == super::run::REVISE_LABEL)
                    .map(|a| a.text.as_str()),
            )
            .collect::<Vec<_>>()
            .join(" ");
        steps::stated(&given, candidates, list, self.vocabulary)
    }

    /// The open parameters of the plan, all asked in this turn (at most
    /// `max_questions`): every candidate the instruction (or an operator's
    /// note) does not state a value for. No model call: a 135M model asked
    /// which were open copied one line per turn.
    pub(super) fn analyze_steps(
        &self,
        instruction: &str,
        tree: &str,
        answers: &[Answered],
    ) -> Result<(Vec<Question>, usize), PlannerError> {
        let list = steps::decompile(tree, self.vocabulary)?;
        let (mut open, waiting) = self.inclusion_questions(&list, answers);
        let asked_first = open.len();
        let candidates: Vec<Candidate> = self
            .open_candidates(&list, answers)
            .into_iter()
            .filter(|c| self.scope == Scope::Task || unset_port(&list, c))
            .filter(|c| !candidate_action(&list, c).is_some_and(|a| waiting.contains(a)))
            .collect();
        let settled: Vec<usize> = self
            .stated(instruction, &list, &candidates, answers)
            .into_iter()
            .map(|(i, _)| i)
            .collect();
        for (i, c) in candidates.iter().enumerate() {
            if !settled.contains(&i) {
                open.push(Question {
                    label: format!("Q{}", open.len() + 1),
                    text: c.text.clone(),
                    allowed: Some(steps::allowed(&list, c, self.vocabulary)),
                });
            }
        }
        let asked = open.len();
        // The inclusion questions are one batch, outside the cap.
        open.truncate(asked_first + self.max_questions);
        Ok((open, asked))
    }

    /// The draft's undecided steps still in `list` and not answered yet, as
    /// inclusion questions (Q1..), and every action whose parameters wait: those
    /// asked now and those answered "no".
    fn inclusion_questions(
        &self,
        list: &[Step],
        answers: &[Answered],
    ) -> (Vec<Question>, BTreeSet<String>) {
        let Some(inclusion) = self.inclusion.filter(|_| self.scope == Scope::Task) else {
            return (Vec::new(), BTreeSet::new());
        };
        let answered = |action: &str| {
            answers.iter().find_map(|a| match &a.question.allowed {
                Some(Allowed::Include { action: x, guess }) if x == action => {
                    Some(included(&a.text).unwrap_or(*guess))
                }
                _ => None,
            })
        };
        let listed = |action: &str| {
            list.iter()
                .any(|s| matches!(s, Step::Action { id, .. } if id == action))
        };
        let mut waiting = BTreeSet::new();
        let mut open = Vec::new();
        for u in inclusion.undecided() {
            match answered(&u.action) {
                Some(true) => continue,
                Some(false) => {}
                None if listed(&u.action) => {
                    let description = self
                        .vocabulary
                        .step_actions()
                        .find(|a| a.id == u.action)
                        .map_or("", |a| a.description.as_str());
                    open.push(Question {
                        label: format!("Q{}", open.len() + 1),
                        text: moa_plugin_api::inclusion::question(description, &u.action),
                        allowed: Some(Allowed::Include {
                            action: u.action.clone(),
                            guess: u.guess,
                        }),
                    });
                }
                None => continue,
            }
            waiting.insert(u.action);
        }
        (open, waiting)
    }

    pub(super) fn update_steps(
        &self,
        instruction: &str,
        tree: &str,
        answers: &[Answered],
        on_repair: &mut dyn FnMut(u32, &[String]),
    ) -> Result<(String, u32), PlannerError> {
        let mut list = steps::decompile(tree, self.vocabulary)?;
        let candidates = steps::candidates(&list, self.vocabulary);
        let mut edits: Vec<(&Candidate, &Answered)> = Vec::new();
        let mut notes: Vec<&Answered> = Vec::new();
        let mut excluded: BTreeSet<&str> = BTreeSet::new();
        for a in answers {
            if let Some(Allowed::Include { action, guess }) = &a.question.allowed {
                let keep = included(&a.text).unwrap_or_else(|| {
                    tracing::warn!(question = %a.question.text, answer = %a.text, "neither yes nor no: the planner's guess stands");
                    *guess
                });
                if !keep {
                    excluded.insert(action);
                }
                continue;
            }
            match candidates.iter().find(|c| c.text == a.question.text) {
                Some(c) => edits.push((c, a)),
                None => notes.push(a),
            }
        }
        edits.sort_by_key(|(c, _)| steps::edit_order(c));
        for (c, a) in edits {
            let choices = steps::choices(&list, c, self.vocabulary);
            let grammar = steps::value_grammar(choices.as_deref(), &c.param, &a.text);
            let prompt = self.prompts.render(
                "extract_value.j2",
                context! { question => c.text, answer => a.text, choices => choices },
            )?;
            let value = self.ask("update", prompt, Some(grammar))?;
            let value = value.trim();
            if let Err(e) = steps::apply(&mut list, &c.target, &c.param, value, self.vocabulary) {
                // A model without the grammar may answer anything: the parameter
                // keeps its value, and the log says why.
                tracing::warn!(question = %c.text, "answer not applied: {e}");
            }
        }
        // The steps the task does not need leave, each with a wait of its own.
        if !excluded.is_empty() {
            leave_out(&mut list, &excluded);
        }
        if list.is_empty() {
            return Err(PlannerError::Steps(steps::StepsError::Empty));
        }
        if notes.is_empty() {
            return Ok((self.compiled(&list, instruction)?, 0));
        }
        let (actions, conditions) = self.step_prompt_vars();
        let note: Vec<&str> = notes.iter().map(|a| a.text.as_str()).collect();
        let prompt = self.prompts.render(
            "update_steps.j2",
            context! {
                instruction => instruction,
                actions => actions,
                conditions => conditions,
                steps => steps::render(&list),
                note => note.join(" "),
            },
        )?;
        self.steps_from("update", instruction, prompt, on_repair)
    }

    /// Recovery in steps mode. When a precondition of the failed step did not
    /// hold and a step of the vocabulary verifies exactly that condition, that
    /// step goes first and the failed one runs again ("open the lid, then
    /// pour"), with no model call. When none does, the model chooses among
    /// the other step actions about as close in description as the closest
    /// (a kiwi for a banana), closest first, or none. Either takes the failed
    /// step's place once a cycle: inside its `Repeat`, for the cycle that
    /// failed and the ones after it, with the failed step's port values where
    /// it has the same ports. A step that failed its
    /// attempts is not repaired here: its staff fallback runs.
    pub(super) fn repair_steps(
        &self,
        instruction: &str,
        failed_xml: &str,
        failure: &Failure<'_>,
    ) -> Result<(String, u32), PlannerError> {
        let v = self.vocabulary;
        let (failed, ports) = failed_step(v, failed_xml, failure)?;
        for cond in &failure.unmet {
            let enabler = v
                .step_actions()
                .find(|e| e.id != failed.id && e.verify.as_deref() == Some(cond.as_str()));
            if let Some(e) = enabler {
                tracing::info!(failed = %failed.id, step = %e.id, "repair: {cond} first");
                let list = [once(e, &[]), once(failed, &ports)];
                let title = format!("{} first, then {}", e.id, failed.id);
                return Ok((self.compiled(&list, &title)?, 0));
            }
        }
        // A step that can be done but failed its attempts is no case for
        // another step (a lid for a banana): the staff is told, as before.
        let Some(cond) = failure.unmet.first() else {
            let n = failure.attempts.len();
            return Err(PlannerError::NoRepair {
                failed: failed.id.clone(),
                why: format!(
                    "it failed {n} attempt{}, and steps mode replaces only a step whose precondition did not hold",
                    if n == 1 { "" } else { "s" }
                ),
            });
        };
        self.replace_step(instruction, failed, &ports, cond)
    }

    /// The model chooses the step to take the failed one's place (its
    /// precondition `cond` did not hold) among the closest others, or none.
    fn replace_step(
        &self,
        instruction: &str,
        failed: &Entry,
        ports: &[(String, String)],
        cond: &str,
    ) -> Result<(String, u32), PlannerError> {
        let v = self.vocabulary;
        let why = format!(
            "this did not hold: {}",
            v.conditions
                .iter()
                .find(|c| c.id == cond)
                .map_or(cond, |c| c.description.as_str())
        );
        let options = alternatives(v, failed);
        if options.is_empty() {
            return Err(PlannerError::NoRepair {
                failed: failed.id.clone(),
                why: "no other step action is like it".into(),
            });
        }
        let prompt = self.prompts.render(
            "replace_step.j2",
            context! {
                instruction => instruction,
                failed => failed.id,
                failed_description => failed.description,
                why => why,
                options => options,
            },
        )?;
        let grammar = options
            .iter()
            .map(|e| lark_str(&e.id))
            .chain(std::iter::once("\"none\"".to_string()))
            .collect::<Vec<_>>()
            .join(" | ");
        let reply = self.ask("recovery", prompt, Some(format!("start: {grammar}\n")))?;
        let chosen = options.iter().find(|e| e.id == reply.trim());
        tracing::info!(failed = %failed.id, reply = %reply.trim(), "repair: the step to take its place");
        match chosen {
            Some(e) => {
                let title = format!("{} for {}", e.id, failed.id);
                Ok((self.compiled(&[once(e, ports)], &title)?, 0))
            }
            None => Err(PlannerError::NoRepair {
                failed: failed.id.clone(),
                why: format!(
                    "the planner took none of {}",
                    options
                        .iter()
                        .map(|e| e.id.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            }),
        }
    }
}

/// Port values of a step: name, value.
type Ports = Vec<(String, String)>;

/// The step action that failed in `failed_xml` (the action that failed, else,
/// nothing tried, the step's action) and the port values it ran with.
fn failed_step<'v>(
    v: &'v Vocabulary,
    failed_xml: &str,
    failure: &Failure<'_>,
) -> Result<(&'v Entry, Ports), PlannerError> {
    let doc = crate::bt::parse_document(failed_xml, "failed.xml").map_err(|e| {
        PlannerError::Steps(steps::StepsError::NotSteps {
            at: failure.path.to_string(),
            message: e.to_string(),
        })
    })?;
    let root = doc.main_tree().and_then(|t| t.root());
    let leaf = failure
        .action
        .and_then(|want| root.and_then(|r| step_leaf(r, &|id| id == want)))
        .or_else(|| root.and_then(|r| step_leaf(r, &|id| v.step_actions().any(|a| a.id == id))));
    let no_step = || PlannerError::NoRepair {
        failed: failure.path.to_string(),
        why: "it holds no step action of the vocabulary".into(),
    };
    let leaf = leaf.ok_or_else(no_step)?;
    let failed = v
        .step_actions()
        .find(|a| a.id == leaf.id)
        .ok_or_else(no_step)?;
    let ports: Ports = failed
        .ports
        .iter()
        .filter_map(|p| {
            leaf.attr_value(&p.name)
                .map(|val| (p.name.clone(), val.to_string()))
        })
        .collect();
    Ok((failed, ports))
}

/// The other step actions about as close in description to `failed` as the
/// closest (a kiwi or a strawberry for a banana, not the lid), closest first,
/// at most `REPAIR_ALTERNATIVES`.
fn alternatives<'v>(v: &'v Vocabulary, failed: &Entry) -> Vec<&'v Entry> {
    let mut others: Vec<(f64, &Entry)> = v
        .step_actions()
        .filter(|e| e.id != failed.id)
        .map(|e| (closeness(&failed.description, &e.description), e))
        .filter(|(c, _)| *c > 0.0)
        .collect();
    // Stable: ties keep the vocabulary's order.
    others.sort_by(|a, b| b.0.total_cmp(&a.0));
    let best = others.first().map_or(0.0, |(c, _)| *c);
    others
        .into_iter()
        .filter(|(c, _)| *c >= best / 2.0)
        .take(REPAIR_ALTERNATIVES)
        .map(|(_, e)| e)
        .collect()
}

/// The action a candidate's answer edits.
fn candidate_action<'l>(list: &'l [Step], c: &'l Candidate) -> Option<&'l str> {
    match &c.target {
        Target::Step(i) => match list.get(*i) {
            Some(Step::Action { id, .. }) => Some(id),
            _ => None,
        },
        Target::Absent(id) => Some(id),
    }
}

/// `list` without the steps of the `excluded` actions (and the wait right
/// after each: the wait of that step).
fn leave_out(list: &mut Vec<Step>, excluded: &BTreeSet<&str>) {
    let mut out = Vec::with_capacity(list.len());
    let mut dropped = false;
    for s in list.drain(..) {
        match &s {
            Step::Action { id, .. } if excluded.contains(id.as_str()) => dropped = true,
            Step::Wait { .. } if dropped => dropped = false,
            _ => {
                dropped = false;
                out.push(s);
            }
        }
    }
    *list = out;
}

/// In a repair, only a port the repair's own step leaves unset is asked.
fn unset_port(list: &[Step], c: &Candidate) -> bool {
    match (&c.target, &c.param) {
        (Target::Step(i), Param::Port(name)) => matches!(
            list.get(*i),
            Some(Step::Action { ports, .. }) if !ports.iter().any(|(k, _)| k == name)
        ),
        _ => false,
    }
}
