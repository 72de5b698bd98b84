//! The planner's three steps in steps mode. GenerateBT: a yes-or-no decision of
//! the model per vocabulary action, in the vocabulary's order, with what the
//! instruction states set on it, compiled. AnalyzeUncertainty, without a model
//! call: every unset parameter the instruction does not state is asked, in one
//! turn. UpdateBT: each answer to a parameter question becomes that parameter's
//! value, read by the model under the parameter's grammar; an operator's note
//! has the step list rewritten.

use super::cascade::Answered;
use super::planner::{check_tree, Planner, PlannerError};
use super::questions::Question;
use super::steps::{self, Candidate, Step};
use minijinja::context;

/// A one-word decision.
const YES_NO: &str = "start: \" yes\" | \" no\"\n";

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
    /// steps gets them all, and the log says so.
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
        if list.is_empty() {
            tracing::warn!("the planner needed none of the steps: the draft takes them all");
            list = self.vocabulary.step_actions().map(step).collect();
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
        let candidates = self.open_candidates(&list, answers);
        let settled: Vec<usize> = self
            .stated(instruction, &list, &candidates, answers)
            .into_iter()
            .map(|(i, _)| i)
            .collect();
        let mut open: Vec<Question> = Vec::new();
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
        open.truncate(self.max_questions);
        Ok((open, asked))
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
        for a in answers {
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
}
