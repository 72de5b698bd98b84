//! Algorithm 1 without HTTP or SQLite: a scripted planner model, scripted
//! experts and operator, and the in-memory journal; everything asserted on the
//! events the dialogue records.

use super::events::{AnswerStatus, DialogueEvent};
use super::journal::{Journal, MemoryJournal};
use super::planner::{Entry, Planner, Vocabulary};
use super::ports::{Decision, DialogueError, Experts, Operator};
use super::prompts::Prompts;
use super::run::{Dialogue, Limits, Outcome};
use super::{Answered, Question};
use crate::cancel::CancelToken;
use crate::llm::{LlmError, LlmService, Reply, Request};
use std::collections::BTreeMap;
use std::sync::Mutex;

const TREE: &str = r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M"><Sequence><Action ID="Go"/><Condition ID="IsThere"/></Sequence></BehaviorTree></root>"#;

/// The planner's model, answering by the call's purpose; the first analysis
/// asks `questions`, later ones nothing.
struct Model {
    questions: &'static str,
    analyses: Mutex<u32>,
}

impl LlmService for Model {
    fn complete(&self, _model: &str, r: &Request) -> Result<Reply, LlmError> {
        let text = match r.purpose.as_deref() {
            Some("generate" | "update") => TREE.to_string(),
            Some("analyze") => {
                let mut n = self.analyses.lock().unwrap();
                *n += 1;
                if *n == 1 { self.questions } else { "NONE" }.to_string()
            }
            other => return Err(LlmError::Config(format!("unexpected call {other:?}"))),
        };
        Ok(Reply {
            text,
            model: "scripted".into(),
            prompt_tokens: None,
            completion_tokens: None,
            latency_ms: 0.0,
            attempts: 1,
            first_token_ms: None,
        })
    }
}

type Reply1 = Box<dyn FnMut(&[Question]) -> Result<String, String>>;

struct ScriptedExperts {
    names: Vec<String>,
    replies: Vec<Reply1>,
    /// (expert, labels of the residual it was given)
    asked: Vec<(usize, Vec<String>)>,
}

impl Experts for ScriptedExperts {
    fn names(&self) -> Vec<String> {
        self.names.clone()
    }

    fn ask(&mut self, k: usize, residual: &[Question], _ctx: &str) -> Result<String, String> {
        self.asked
            .push((k, residual.iter().map(|q| q.label.clone()).collect()));
        (self.replies[k])(residual)
    }
}

fn process(answers: &[(&str, &str)]) -> String {
    let mut s = "a) Analysis of answerability\nscripted\nb) Answer\n".to_string();
    for (l, t) in answers {
        s += &format!("{l}: {t}\n");
    }
    s + "c) Output of questions not answered\n"
}

#[derive(Default)]
struct ScriptedOperator {
    answers: BTreeMap<String, String>,
    decisions: BTreeMap<String, Decision>,
    batches: Vec<Vec<String>>,
    confirms: Vec<Vec<String>>,
    cancel_on_confirm: Option<CancelToken>,
}

impl Operator for ScriptedOperator {
    fn answer(&mut self, _turn: u32, q: &Question) -> Result<Option<String>, String> {
        Ok(self.answers.get(&q.label).cloned())
    }

    fn answer_batch(
        &mut self,
        turn: u32,
        questions: &[Question],
    ) -> Result<Vec<Option<String>>, String> {
        self.batches
            .push(questions.iter().map(|q| q.label.clone()).collect());
        questions.iter().map(|q| self.answer(turn, q)).collect()
    }

    fn confirm(&mut self, _turn: u32, proxies: &[Answered]) -> Result<Vec<Decision>, String> {
        self.confirms
            .push(proxies.iter().map(|p| p.question.label.clone()).collect());
        if let Some(c) = &self.cancel_on_confirm {
            c.cancel();
        }
        Ok(proxies
            .iter()
            .map(|p| {
                self.decisions
                    .get(&p.question.label)
                    .cloned()
                    .unwrap_or(Decision::Accept)
            })
            .collect())
    }
}

const THREE: &str = "Q1: How many strawberries?\nQ2: Can the robot close the lid?\nQ3: Which cup?";

fn vocab() -> Vocabulary {
    Vocabulary {
        actions: vec![Entry {
            id: "Go".into(),
            description: "go".into(),
            ..Entry::default()
        }],
        conditions: vec![Entry {
            id: "IsThere".into(),
            description: "there".into(),
            ..Entry::default()
        }],
        staff: None,
        scripts: false,
    }
}

fn run(
    model: &Model,
    experts: &mut ScriptedExperts,
    operator: &mut dyn Operator,
    journal: &mut MemoryJournal,
    cancel: CancelToken,
) -> Result<Outcome, DialogueError> {
    let prompts = Prompts::load(None).unwrap();
    let v = vocab();
    Dialogue {
        planner: Planner {
            llm: model,
            model: "planner",
            prompts: &prompts,
            vocabulary: &v,
            max_repairs: 1,
            max_questions: 8,
            mode: super::planner::PlanMode::Xml,
            scope: super::planner::Scope::Task,
            inclusion: None,
        },
        experts,
        operator,
        journal,
        instruction: "Make a smoothie",
        limits: Limits { max_turns: 3 },
        cancel,
        start: Default::default(),
    }
    .run()
}

fn model() -> Model {
    Model {
        questions: THREE,
        analyses: Mutex::new(0),
    }
}

fn experts(replies: Vec<Reply1>) -> ScriptedExperts {
    ScriptedExperts {
        names: (0..replies.len()).map(|k| format!("e{}", k + 1)).collect(),
        replies,
        asked: Vec::new(),
    }
}

fn answers(j: &MemoryJournal) -> Vec<(String, String, AnswerStatus)> {
    j.events
        .iter()
        .filter_map(|e| match e {
            DialogueEvent::Answer {
                label, by, status, ..
            } => Some((label.clone(), by.clone(), *status)),
            _ => None,
        })
        .collect()
}

#[test]
fn the_cascade_partitions_exits_early_and_confirms_in_one_batch() {
    let mut ex = experts(vec![
        // Answers Q1, and Q9, which is not in its residual: dropped by the host.
        Box::new(|_| Ok(process(&[("Q1", "Two."), ("Q9", "Made up.")]))),
        Box::new(|_| Ok(process(&[("Q2", "Yes."), ("Q3", "The blue one.")]))),
        Box::new(|_| panic!("the residual was empty: the third expert must not be asked")),
    ]);
    let mut op = ScriptedOperator::default();
    let mut j = MemoryJournal::default();
    let out = run(&model(), &mut ex, &mut op, &mut j, CancelToken::new()).unwrap();
    assert!(
        matches!(out, Outcome::Done { rho: Some(r), turns: 1, .. } if r == 1.0),
        "{out:?}"
    );
    assert_eq!(
        ex.asked,
        vec![
            (0, vec!["Q1".into(), "Q2".into(), "Q3".into()]),
            (1, vec!["Q2".into(), "Q3".into()])
        ]
    );
    let replied: Vec<_> = j
        .events
        .iter()
        .filter_map(|e| match e {
            DialogueEvent::ExpertReplied {
                expert,
                answered,
                abstained,
                dropped,
                ..
            } => Some((
                expert.clone(),
                answered.clone(),
                abstained.clone(),
                dropped.clone(),
            )),
            _ => None,
        })
        .collect();
    assert_eq!(replied.len(), 2, "{replied:?}");
    assert_eq!(replied[0].1, vec!["Q1"]);
    assert_eq!(replied[0].2, vec!["Q2", "Q3"]);
    assert_eq!(replied[0].3.len(), 1);
    assert_eq!(replied[0].3[0].label, "Q9");
    assert_eq!(replied[0].3[0].why, "not in its residual");
    assert_eq!(replied[1].2, Vec::<String>::new());
    // One batch with all three proxy answers; no operator questions.
    assert_eq!(op.confirms, vec![vec!["Q1", "Q2", "Q3"]]);
    assert!(op.batches.is_empty());
    assert!(j
        .events
        .iter()
        .any(|e| matches!(e, DialogueEvent::Proposed { answers, .. } if answers.len() == 3)));
    let turn = j
        .events
        .iter()
        .find_map(|e| match e {
            DialogueEvent::Turn {
                rho,
                expert_calls,
                proxy,
                ..
            } => Some((*rho, *expert_calls, *proxy)),
            _ => None,
        })
        .unwrap();
    assert_eq!(turn, (1.0, 2, 3));
    assert!(answers(&j)
        .iter()
        .all(|(_, _, s)| *s == AnswerStatus::Confirmed));
}

#[test]
fn rejected_and_edited_proxies_and_the_operators_batch_give_rho() {
    let mut ex = experts(vec![Box::new(|_| {
        Ok(process(&[("Q1", "Two."), ("Q2", "Yes.")]))
    })]);
    let mut op = ScriptedOperator::default();
    op.decisions.insert("Q1".into(), Decision::Reject);
    op.decisions.insert(
        "Q2".into(),
        Decision::Edit("Yes, with the left arm.".into()),
    );
    op.answers.insert("Q1".into(), "Three.".into());
    op.answers.insert("Q3".into(), "The red cup.".into());
    let mut j = MemoryJournal::default();
    let out = run(&model(), &mut ex, &mut op, &mut j, CancelToken::new()).unwrap();
    let Outcome::Done { rho, .. } = out else {
        panic!("{out:?}")
    };
    // Q1 (rejected) and Q3 went to the operator: ρ = 1 − 2/3.
    let rho = rho.expect("questions were asked");
    assert!((rho - 1.0 / 3.0).abs() < 1e-12, "{rho}");
    assert_eq!(
        op.batches,
        vec![vec!["Q1", "Q3"]],
        "one batch, question order"
    );
    assert_eq!(
        answers(&j),
        vec![
            ("Q1".into(), "e1".into(), AnswerStatus::Rejected),
            ("Q2".into(), "e1".into(), AnswerStatus::Edited),
            ("Q1".into(), "operator".into(), AnswerStatus::Given),
            ("Q3".into(), "operator".into(), AnswerStatus::Given),
        ]
    );
    assert!(j.events.iter().any(|e| matches!(e,
        DialogueEvent::OperatorPending { questions, .. } if questions.len() == 2)));
    assert!(j.events.iter().any(|e| matches!(e,
        DialogueEvent::Answer { label, text, .. } if label == "Q2" && text == "Yes, with the left arm.")));
}

#[test]
fn a_resumed_dialogue_asks_nothing_it_has_recorded() {
    let reply = || -> Reply1 { Box::new(|_| Ok(process(&[("Q2", "Yes.")]))) };
    // First run: nobody answers Q1 and Q3.
    let mut ex = experts(vec![reply()]);
    let mut op = ScriptedOperator::default();
    op.answers.insert("Q1".into(), "Two.".into());
    let mut j = MemoryJournal::default();
    let out = run(&model(), &mut ex, &mut op, &mut j, CancelToken::new()).unwrap();
    assert!(
        matches!(&out, Outcome::NeedOperator { turn: 1, questions } if questions.len() == 1 && questions[0].label == "Q3"),
        "{out:?}"
    );
    assert_eq!(op.confirms.len(), 1);
    // Resumed with the record: the decision and Q1's answer are not asked again.
    let mut ex = experts(vec![reply()]);
    let mut op2 = ScriptedOperator::default();
    op2.answers.insert("Q3".into(), "The red cup.".into());
    let mut j2 = MemoryJournal::with(j.events.clone());
    let out = run(&model(), &mut ex, &mut op2, &mut j2, CancelToken::new()).unwrap();
    assert!(matches!(out, Outcome::Done { .. }), "{out:?}");
    assert!(op2.confirms.is_empty(), "{:?}", op2.confirms);
    assert_eq!(op2.batches, vec![vec!["Q3"]]);
    // The tree of turn 0 keeps its version.
    assert_eq!(j2.tree_version(0, TREE).unwrap(), 1);
}

#[test]
fn a_cancel_during_confirmation_stops_the_dialogue_with_what_was_recorded() {
    let cancel = CancelToken::new();
    let mut ex = experts(vec![Box::new(|_| Ok(process(&[("Q1", "Two.")])))]);
    let mut op = ScriptedOperator {
        cancel_on_confirm: Some(cancel.clone()),
        ..ScriptedOperator::default()
    };
    let mut j = MemoryJournal::default();
    let e = run(&model(), &mut ex, &mut op, &mut j, cancel).unwrap_err();
    assert!(matches!(e, DialogueError::Cancelled), "{e}");
    // The questions and the proposal were recorded; no decision was.
    assert_eq!(
        j.events
            .iter()
            .filter(|e| matches!(e, DialogueEvent::Question { .. }))
            .count(),
        3
    );
    assert!(answers(&j).is_empty());
}

#[test]
fn a_failing_expert_abstains_on_everything_and_is_reported() {
    let mut ex = experts(vec![
        Box::new(|_| Err("connection refused".into())),
        Box::new(|_| Ok(process(&[("Q1", "a"), ("Q2", "b"), ("Q3", "c")]))),
    ]);
    let mut op = ScriptedOperator::default();
    let mut j = MemoryJournal::default();
    run(&model(), &mut ex, &mut op, &mut j, CancelToken::new()).unwrap();
    assert!(j.events.iter().any(|e| matches!(e,
        DialogueEvent::ExpertReplied { expert, failed: Some(f), abstained, .. }
            if expert == "e1" && f.contains("connection refused") && abstained.len() == 3)));
    assert!(j.warnings.iter().any(|(_, w)| w.contains("e1 failed")));
}

/// An operator at a console: answers the first question, then the console dies.
struct DiesAfterOne;

impl Operator for DiesAfterOne {
    fn answer(&mut self, _turn: u32, _q: &Question) -> Result<Option<String>, String> {
        unreachable!("a console answers in a batch")
    }

    fn answer_batch_live(
        &mut self,
        _turn: u32,
        questions: &[Question],
        commit: &mut dyn FnMut(usize, &str) -> Result<(), String>,
    ) -> Result<Vec<Option<String>>, String> {
        assert_eq!(questions.len(), 3);
        commit(0, "Two.")?;
        Err("the console was killed".into())
    }

    fn confirm(&mut self, _turn: u32, p: &[Answered]) -> Result<Vec<Decision>, String> {
        Ok(vec![Decision::Accept; p.len()])
    }
}

#[test]
fn an_answer_given_at_a_console_is_recorded_before_the_next_is_typed() {
    let mut ex = experts(vec![Box::new(|_| Ok(process(&[])))]);
    let mut j = MemoryJournal::default();
    let e = run(
        &model(),
        &mut ex,
        &mut DiesAfterOne,
        &mut j,
        CancelToken::new(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("killed"), "{e}");
    assert_eq!(
        answers(&j),
        vec![("Q1".into(), "operator".into(), AnswerStatus::Given)]
    );
    // Resumed: only Q2 and Q3 are asked, and Q1's answer is recorded once more in
    // the new run's stream (so its views show it), not asked.
    let mut ex = experts(vec![Box::new(|_| Ok(process(&[])))]);
    let mut op = ScriptedOperator::default();
    op.answers.insert("Q2".into(), "Yes.".into());
    op.answers.insert("Q3".into(), "The red cup.".into());
    let mut j2 = MemoryJournal::with(j.events.clone());
    run(&model(), &mut ex, &mut op, &mut j2, CancelToken::new()).unwrap();
    assert_eq!(op.batches, vec![vec!["Q2", "Q3"]]);
}

/// Keeps the planner's tree the first time, asking for another round with a note.
#[derive(Default)]
struct Reviser {
    reviews: u32,
}

impl Operator for Reviser {
    fn answer(&mut self, _turn: u32, _q: &Question) -> Result<Option<String>, String> {
        Ok(Some("an answer".into()))
    }

    fn review_tree(&mut self, _turn: u32, tree: &str) -> Result<Option<String>, String> {
        assert!(tree.contains("<root"), "{tree}");
        self.reviews += 1;
        Ok((self.reviews == 1).then(|| "The kiwi is out: use two bananas.".to_string()))
    }

    fn confirm(&mut self, _turn: u32, p: &[Answered]) -> Result<Vec<Decision>, String> {
        Ok(vec![Decision::Accept; p.len()])
    }
}

#[test]
fn the_operator_can_ask_for_another_round_with_a_note_and_it_is_replayed_on_resume() {
    let mut ex = experts(vec![Box::new(|_| Ok(process(&[])))]);
    let mut op = Reviser::default();
    let mut j = MemoryJournal::default();
    let out = run(&model(), &mut ex, &mut op, &mut j, CancelToken::new()).unwrap();
    assert!(matches!(out, Outcome::Done { .. }), "{out:?}");
    assert_eq!(op.reviews, 2, "asked after each time the planner was done");
    // The note is the operator's answer to R1 in turn 2 and reached UpdateBT.
    let note = j.events.iter().find_map(|e| match e {
        DialogueEvent::Answer {
            turn, label, text, ..
        } if label == "R1" => Some((*turn, text.clone())),
        _ => None,
    });
    assert_eq!(note, Some((2, "The kiwi is out: use two bananas.".into())));
    let trees = j
        .events
        .iter()
        .filter(|e| matches!(e, DialogueEvent::Tree { .. }))
        .count();
    assert_eq!(trees, 3, "draft, after turn 1, after the note");
    // ρ counts the planner's three questions only.
    let Outcome::Done { rho, .. } = out else {
        unreachable!()
    };
    assert_eq!(rho, Some(0.0));
    // Resumed: the note comes from the record; the operator is asked only at the end.
    let mut ex = experts(vec![Box::new(|_| Ok(process(&[])))]);
    let mut op2 = Reviser { reviews: 1 };
    let mut j2 = MemoryJournal::with(j.events.clone());
    run(&model(), &mut ex, &mut op2, &mut j2, CancelToken::new()).unwrap();
    assert_eq!(op2.reviews, 2, "one review, after the replayed round");
}

#[test]
fn a_round_asked_for_with_a_note_does_not_use_up_the_planners_turns() {
    // One turn allowed, no planner questions: the note's round still ends in
    // Done (the planner looks at the new tree once more), not at the turn cap.
    let model = Model {
        questions: "NONE",
        analyses: Mutex::new(0),
    };
    let prompts = Prompts::load(None).unwrap();
    let v = vocab();
    let mut ex = experts(vec![]);
    let mut op = Reviser::default();
    let mut j = MemoryJournal::default();
    let out = Dialogue {
        planner: Planner {
            llm: &model,
            model: "planner",
            prompts: &prompts,
            vocabulary: &v,
            max_repairs: 1,
            max_questions: 8,
            mode: super::planner::PlanMode::Xml,
            scope: super::planner::Scope::Task,
            inclusion: None,
        },
        experts: &mut ex,
        operator: &mut op,
        journal: &mut j,
        instruction: "Make a smoothie",
        limits: Limits { max_turns: 1 },
        cancel: CancelToken::new(),
        start: Default::default(),
    }
    .run()
    .unwrap();
    // No planner question in the whole session: ρ is undefined, not 1.
    assert!(
        matches!(
            out,
            Outcome::Done {
                turns: 0,
                rho: None,
                ..
            }
        ),
        "{out:?}"
    );
    assert_eq!(op.reviews, 2);
    assert_eq!(*model.analyses.lock().unwrap(), 2);
}

/// A steps-mode model that decides on no step ("no" to each) and reads the
/// one count asked as 2.
struct Undeciding;

impl LlmService for Undeciding {
    fn complete(&self, _model: &str, r: &Request) -> Result<Reply, LlmError> {
        let text = match r.purpose.as_deref() {
            Some("generate") => "no",
            Some("update") => "2",
            other => return Err(LlmError::Config(format!("unexpected call {other:?}"))),
        };
        Ok(Reply {
            text: text.into(),
            model: "scripted".into(),
            prompt_tokens: None,
            completion_tokens: None,
            latency_ms: 0.0,
            attempts: 1,
            first_token_ms: None,
        })
    }
}

/// The operator's inclusion batches, and what it toggles in them.
#[derive(Default)]
struct Toggler {
    exclude: Vec<String>,
    include_batches: Vec<Vec<String>>,
    batches: Vec<Vec<String>>,
}

impl Operator for Toggler {
    fn answer(&mut self, _turn: u32, q: &Question) -> Result<Option<String>, String> {
        Ok(Some(format!("two, for {}", q.label)))
    }

    fn answer_batch(&mut self, turn: u32, qs: &[Question]) -> Result<Vec<Option<String>>, String> {
        self.batches
            .push(qs.iter().map(|q| q.label.clone()).collect());
        qs.iter().map(|q| self.answer(turn, q)).collect()
    }

    fn include_batch(
        &mut self,
        _turn: u32,
        qs: &[Question],
    ) -> Result<Vec<Option<String>>, String> {
        self.include_batches.push(
            qs.iter()
                .filter_map(super::events::IncludeStep::of)
                .map(|s| s.action)
                .collect(),
        );
        let picked = super::inclusion::decide(qs, &[], &self.exclude, true)?;
        Ok(picked.into_iter().map(Some).collect())
    }

    fn confirm(&mut self, _turn: u32, proxies: &[Answered]) -> Result<Vec<Decision>, String> {
        Ok(vec![Decision::Accept; proxies.len()])
    }
}

#[test]
fn undecided_steps_reach_the_operator_in_one_batch_after_the_facts_with_the_guess_preselected() {
    use super::inclusion::Inclusion;
    let plain = |id: &str, d: &str| Entry::plain(id, d);
    let v = Vocabulary {
        actions: vec![
            plain("InformStaffProblem", "alert the staff"),
            plain("FillKettle", "fill the kettle with water"),
            Entry {
                count: Some("How many sugar cubes?".into()),
                ..plain("AddSugarCube", "drop one sugar cube into the cup")
            },
            plain("AddMilk", "pour a dash of milk into the cup"),
            plain("AddLemon", "drop one lemon slice into the cup"),
            plain("ToastBread", "put a slice of bread into the toaster"),
        ],
        conditions: vec![],
        staff: Some("InformStaffProblem".into()),
        scripts: false,
    };
    // The recipe knows the kettle and the milk; the rest it forwards.
    let mut ex = experts(vec![Box::new(|qs: &[Question]| {
        let mut said = Vec::new();
        for q in qs {
            match moa_plugin_api::inclusion::step_of(&q.text).map(|(_, id)| id) {
                Some("FillKettle") => {
                    said.push((q.label.as_str(), "Yes: the tea uses the kettle."))
                }
                Some("AddMilk") => {
                    said.push((q.label.as_str(), "No: the tea is made without milk."))
                }
                _ => {}
            }
        }
        Ok(process(&said))
    })]);
    // The encoder's guesses: the toast below the threshold, the rest above.
    let inclusion = Inclusion::with_cosines(&[
        ("FillKettle", 0.5),
        ("AddSugarCube", 0.4),
        ("AddMilk", 0.34),
        ("AddLemon", 0.33),
        ("ToastBread", 0.18),
    ]);
    let prompts = Prompts::load(None).unwrap();
    let mut op = Toggler {
        exclude: vec!["AddLemon".into()],
        ..Toggler::default()
    };
    let mut j = MemoryJournal::default();
    let out = Dialogue {
        planner: Planner {
            llm: &Undeciding,
            model: "planner",
            prompts: &prompts,
            vocabulary: &v,
            max_repairs: 1,
            max_questions: 1,
            mode: super::planner::PlanMode::Steps,
            scope: super::planner::Scope::Task,
            inclusion: Some(&inclusion),
        },
        experts: &mut ex,
        operator: &mut op,
        journal: &mut j,
        instruction: "Make a cup of tea",
        limits: Limits { max_turns: 4 },
        cancel: CancelToken::new(),
        start: Default::default(),
    }
    .run()
    .unwrap();
    let Outcome::Done { tree, turns, .. } = out else {
        panic!("{out:?}")
    };
    // One inclusion prompt in all, without the steps the recipe answered, and
    // all five asked in the first turn despite max_questions = 1.
    assert_eq!(
        op.include_batches,
        [vec!["AddSugarCube", "AddLemon", "ToastBread"]],
        "{:?}",
        j.events
    );
    // The sugar's count waits for its step's inclusion: the second turn.
    assert_eq!(turns, 2);
    assert_eq!(op.batches.len(), 1, "{:?}", op.batches);
    // Accepted guesses: the sugar stays, the toast leaves; the operator's
    // toggle leaves the lemon out, the recipe's "no" the milk.
    let list = super::steps::decompile(&tree, &v).unwrap();
    assert_eq!(
        super::steps::render(&list),
        "1. FillKettle\n2. AddSugarCube x2\n",
        "{tree}"
    );
}
