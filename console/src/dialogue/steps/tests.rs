use super::*;
use crate::dialogue::lark::accepts;
use crate::dialogue::vocabulary::Port;
use proptest::prelude::*;

fn smoothie() -> Vocabulary {
    let fruit = |id: &str, f: &str| Entry {
        id: id.into(),
        description: format!("put one {f} in"),
        precondition: Some(format!("Is{}Available", &id[6..id.len() - 9])),
        verify: Some(format!("Is{}InBlender", &id[6..id.len() - 9])),
        count: Some(format!("How many {f} pieces?")),
        wait: None,
        ports: vec![],
    };
    let verified = |id: &str, c: &str| Entry {
        verify: Some(c.into()),
        wait: (id == "CloseBlenderLid").then(|| "How long to wait after the lid?".into()),
        ..Entry::plain(id, "do it")
    };
    let conds = [
        "IsStrawberryAvailable",
        "IsStrawberryInBlender",
        "IsKiwiAvailable",
        "IsKiwiInBlender",
        "IsBlenderLidClosed",
        "IsGlassOnTable",
        "IsBottleAvailable",
    ];
    Vocabulary {
        actions: vec![
            Entry::plain("InformStaffProblem", "tell the staff"),
            fruit("PutOneStrawberryInBlender", "strawberry"),
            fruit("PutOneKiwiInBlender", "kiwi"),
            verified("CloseBlenderLid", "IsBlenderLidClosed"),
            Entry {
                precondition: Some("IsBottleAvailable".into()),
                ports: vec![
                    Port {
                        name: "bottle".into(),
                        question: "Which bottle?".into(),
                        values: PortValues::Choices {
                            choices: vec!["tequila".into(), "lime_juice".into()],
                        },
                    },
                    Port {
                        name: "amount_ml".into(),
                        question: "How many millilitres of {bottle}?".into(),
                        values: PortValues::Number,
                    },
                ],
                ..verified("PourFromBottle", "IsBottleAvailable")
            },
            Entry {
                count: Some("How many shakes?".into()),
                ..Entry::plain("ShakeShaker", "shake once")
            },
            Entry::plain("ServeGlass", "serve"),
        ],
        conditions: conds.iter().map(|c| Entry::plain(c, "")).collect(),
        staff: Some("InformStaffProblem".into()),
        scripts: false,
    }
}

fn step(id: &str, count: Option<u32>) -> Step {
    Step::Action {
        id: id.into(),
        count,
        ports: vec![],
    }
}

#[test]
fn the_compiled_idiom_matches_the_papers_smoothie_shape() {
    let v = smoothie();
    let steps = vec![
        step("PutOneStrawberryInBlender", Some(2)),
        step("CloseBlenderLid", None),
        Step::Wait { seconds: 10 },
        Step::Check {
            condition: "IsGlassOnTable".into(),
        },
        step("ServeGlass", None),
    ];
    let xml = compile(&steps, &v, "Make a smoothie").unwrap();
    assert!(
        crate::dialogue::planner::check_tree(&xml, &v).is_empty(),
        "{xml}"
    );
    let doc = crate::bt::parse_document(&xml, "t.xml").unwrap();
    let t = crate::metrics::tree::executable_tree(&doc, None, Default::default()).unwrap();
    assert_eq!(
        t.to_bracket(),
        "{Sequence\
{Repeat(2){Fallback{Sequence{Condition:IsStrawberryAvailable}{RetryUntilSuccessful(3){Sequence{Action:PutOneStrawberryInBlender}{Condition:IsStrawberryInBlender}}}}{Action:InformStaffProblem}}}\
{Fallback{RetryUntilSuccessful(3){Sequence{Action:CloseBlenderLid}{Condition:IsBlenderLidClosed}}}{Action:InformStaffProblem}}\
{Delay(10000){Action:AlwaysSuccess}}\
{Fallback{Condition:IsGlassOnTable}{Action:InformStaffProblem}}\
{Action:ServeGlass}}"
    );
    assert_eq!(decompile(&xml, &v).unwrap(), steps);
}

#[test]
fn ports_reach_the_action_and_its_conditions_and_read_back() {
    let v = smoothie();
    let steps = vec![Step::Action {
        id: "PourFromBottle".into(),
        count: None,
        ports: vec![
            ("bottle".into(), "tequila".into()),
            ("amount_ml".into(), "45".into()),
        ],
    }];
    let xml = compile(&steps, &v, "pour").unwrap();
    assert!(
        xml.contains("<Condition ID=\"IsBottleAvailable\" bottle=\"tequila\" amount_ml=\"45\"/>"),
        "{xml}"
    );
    assert!(xml.contains("<input_port name=\"bottle\"/>"), "{xml}");
    assert!(
        crate::dialogue::planner::check_tree(&xml, &v).is_empty(),
        "{xml}"
    );
    assert_eq!(decompile(&xml, &v).unwrap(), steps);
    // Every port is asked, with the step's other values filled in.
    let c = candidates(&steps, &v);
    let texts: Vec<&str> = c.iter().map(|c| c.text.as_str()).collect();
    assert_eq!(
        texts,
        [
            "How many strawberry pieces?",
            "How many kiwi pieces?",
            "Which bottle?",
            "How many millilitres of tequila?",
            "How many shakes?"
        ]
    );
    let half = vec![Step::Action {
        id: "PourFromBottle".into(),
        count: None,
        ports: vec![("bottle".into(), "lime_juice".into())],
    }];
    let c = candidates(&half, &v);
    assert_eq!(c[3].text, "How many millilitres of lime juice?");
    assert_eq!(c[3].param, Param::Port("amount_ml".into()));
}

#[test]
fn a_tree_not_in_the_idiom_is_refused_with_its_line() {
    let v = smoothie();
    let xml = r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M"><Sequence>
<Parallel success_count="1" failure_count="1"><Action ID="ServeGlass"/></Parallel>
</Sequence></BehaviorTree></root>"#;
    let e = decompile(xml, &v).unwrap_err().to_string();
    assert!(
        e.contains("line 2") && e.contains("<Parallel> is not a step"),
        "{e}"
    );
}

#[test]
fn the_step_grammar_admits_vocabulary_steps_in_any_order_only() {
    let v = smoothie();
    let free = grammar(&v).unwrap();
    assert!(
        !accepts(&free, "1. InformStaffProblem\n"),
        "not the staff action"
    );
    assert!(!accepts(&free, "1. Fly\n"));
    assert!(accepts(
        &free,
        "1. CloseBlenderLid\n2. PutOneStrawberryInBlender x3\n"
    ));
    assert!(
        !accepts(&free, "1. ServeGlass x2\n"),
        "no count on ServeGlass"
    );
}

#[test]
fn answers_set_counts_add_absent_actions_in_order_and_zero_drops() {
    let v = smoothie();
    let mut steps = vec![
        step("PutOneStrawberryInBlender", Some(1)),
        step("ServeGlass", None),
    ];
    let c = candidates(&steps, &v);
    assert_eq!(c[1].target, Target::Absent("PutOneKiwiInBlender".into()));
    apply(&mut steps, &c[1].target, &c[1].param, "Two", &v).unwrap();
    apply(&mut steps, &c[0].target, &c[0].param, "3", &v).unwrap();
    assert_eq!(
        steps,
        [
            step("PutOneStrawberryInBlender", Some(3)),
            step("PutOneKiwiInBlender", Some(2)),
            step("ServeGlass", None)
        ]
    );
    // A wait after a step: inserted, then changed in place.
    let mut lid = vec![step("CloseBlenderLid", None), step("ServeGlass", None)];
    let c = candidates(&lid, &v);
    let w = c.iter().find(|c| c.param == Param::Wait).unwrap();
    apply(&mut lid, &w.target, &w.param, "10", &v).unwrap();
    apply(&mut lid, &w.target, &w.param, "twelve", &v).unwrap();
    assert_eq!(lid[1], Step::Wait { seconds: 12 });
    assert_eq!(lid.len(), 3);
    apply(&mut steps, &Target::Step(0), &Param::Count, "no", &v).unwrap();
    assert_eq!(steps.len(), 2);
    assert!(apply(&mut steps, &Target::Step(0), &Param::Count, "lots", &v).is_err());
}

#[test]
fn the_value_grammar_admits_the_counts_the_answer_names() {
    assert_eq!(
        counts_in("Two strawberries and 3 bananas, no kiwi"),
        ["Two", "3", "no"]
    );
    let g = value_grammar(None, &Param::Count, "Two strawberries and 3 bananas");
    assert!(accepts(&g, "Two") && accepts(&g, "3"));
    assert!(!accepts(&g, "Seven"));
    let any = value_grammar(None, &Param::Count, "the usual");
    assert!(accepts(&any, "7") && accepts(&any, "seven"));
    let c = vec!["tequila".to_string(), "lime_juice".to_string()];
    let g = value_grammar(Some(&c), &Param::Port("bottle".into()), "");
    assert!(accepts(&g, "lime_juice") && !accepts(&g, "rum"));
    // As the answer writes them.
    let g = value_grammar(Some(&c), &Param::Port("bottle".into()), "Tequila, please");
    assert!(accepts(&g, "Tequila") && !accepts(&g, "lime_juice"));
    // Several named: the answer's list in its order, or one of them.
    let g = value_grammar(
        Some(&c),
        &Param::Port("bottle".into()),
        "Lime juice, then tequila.",
    );
    assert!(accepts(&g, "Lime juice, tequila") && accepts(&g, "tequila"));
    assert!(!accepts(&g, "tequila, Lime juice"));
    assert_eq!(choice_of(&c, "Lime juice"), Some("lime_juice"));
    let g = value_grammar(
        None,
        &Param::Port("amount_ml".into()),
        "45 ml, or 50 at most",
    );
    assert!(accepts(&g, "45") && accepts(&g, "50") && !accepts(&g, "1000"));
    let mut pours = vec![step("PourFromBottle", None), step("ServeGlass", None)];
    let bottle = Param::Port("bottle".into());
    apply(
        &mut pours,
        &Target::Step(0),
        &bottle,
        "Lime juice, tequila",
        &smoothie(),
    )
    .unwrap();
    let bottles: Vec<_> = pours
        .iter()
        .filter_map(|s| match s {
            Step::Action { ports, .. } => ports.first().map(|p| p.1.as_str()),
            _ => None,
        })
        .collect();
    assert_eq!(bottles, ["lime_juice", "tequila"]);
    assert_eq!(pours.len(), 3);
}

#[test]
fn what_the_instruction_states_is_settled_and_the_rest_stays_open() {
    let v = smoothie();
    let list = vec![
        step("PutOneStrawberryInBlender", Some(1)),
        step("CloseBlenderLid", None),
        Step::Action {
            id: "PourFromBottle".into(),
            count: None,
            ports: vec![("bottle".into(), "tequila".into())],
        },
    ];
    let cs = candidates(&list, &v);
    let texts: Vec<&str> = cs.iter().map(|c| c.text.as_str()).collect();
    let stated_for = |given: &str| -> Vec<(&str, String)> {
        stated(given, &cs, &list, &v)
            .into_iter()
            .map(|(i, val)| (texts[i], val))
            .collect()
    };
    assert!(
        stated_for("Make a drink").is_empty(),
        "nothing stated, all open"
    );
    assert_eq!(
        stated_for("three strawberries and no kiwi, wait 20 s"),
        [
            ("How many strawberry pieces?", "three".to_string()),
            ("How many kiwi pieces?", "no".to_string()),
            ("How long to wait after the lid?", "20".to_string()),
        ]
    );
    // "pieces" is in both fruit questions: it names neither.
    assert!(stated_for("two pieces").is_empty());
    assert_eq!(
        stated_for("pour lime juice"),
        [("Which bottle?", "lime_juice".to_string())]
    );
    // Applied to the list: the count set, the absent kiwi left out (0).
    let mut l = list.clone();
    let edits = stated("three strawberries, no kiwi", &cs, &list, &v)
        .into_iter()
        .map(|(i, val)| (&cs[i], val))
        .collect();
    apply_values(&mut l, edits, &v);
    assert_eq!(l[0], step("PutOneStrawberryInBlender", Some(3)));
    assert_eq!(l.len(), list.len());
}

#[test]
fn an_answer_must_name_what_its_question_allows() {
    use crate::dialogue::questions::Allowed;
    let speed = Allowed::Choice {
        choices: vec!["low".into(), "medium".into(), "high".into()],
    };
    assert!(speed.check("High speed, please.").is_ok());
    let why = speed.check("as fast as it goes").unwrap_err();
    assert_eq!(why, "the answer names none of low, medium, high");
    let juice = Allowed::Choice {
        choices: vec!["lime_juice".into()],
    };
    assert!(juice.check("Lime juice").is_ok());
    assert!(juice.check("lime_juice").is_ok(), "as the choices list it");
    let count = Allowed::Count { max: MAX_COUNT };
    assert!(count.check("Two, please").is_ok());
    assert!(count.check("no kiwi").is_ok(), "no is a count of 0");
    assert_eq!(count.check("120").unwrap_err(), "120 is outside 0 to 99");
    assert_eq!(
        count.check("Use the defaults").unwrap_err(),
        "the answer names no number; give a count from 0 to 99"
    );
    assert_eq!(count.hint(), "a count from 0 to 99");
}

fn arb_step() -> impl Strategy<Value = Step> {
    prop_oneof![
        (1u32..=MAX_COUNT).prop_map(|n| step("PutOneStrawberryInBlender", Some(n))),
        (1u32..=MAX_COUNT).prop_map(|n| step("PutOneKiwiInBlender", Some(n))),
        Just(step("CloseBlenderLid", None)),
        (1u32..=MAX_COUNT).prop_map(|n| step("ShakeShaker", Some(n))),
        Just(step("ServeGlass", None)),
        (1u32..=MAX_WAIT_S).prop_map(|seconds| Step::Wait { seconds }),
        prop::sample::select(vec!["IsGlassOnTable", "IsKiwiAvailable"]).prop_map(|c| Step::Check {
            condition: c.into()
        }),
        (
            proptest::option::of(prop::sample::select(vec!["tequila", "lime_juice"])),
            proptest::option::of(1u32..=MAX_NUMBER)
        )
            .prop_map(|(b, ml)| Step::Action {
                id: "PourFromBottle".into(),
                count: None,
                ports: b
                    .map(|b| ("bottle".to_string(), b.to_string()))
                    .into_iter()
                    .chain(ml.map(|m| ("amount_ml".to_string(), m.to_string())))
                    .collect(),
            }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Every step list compiles to a tree that validates, reads back to the same
    /// steps, and prints as lines that parse to them again.
    #[test]
    fn any_step_list_compiles_validates_and_round_trips(steps in prop::collection::vec(arb_step(), 1..MAX_STEPS)) {
        let v = smoothie();
        let xml = compile(&steps, &v, "a task").unwrap();
        let errors = crate::dialogue::planner::check_tree(&xml, &v);
        prop_assert!(errors.is_empty(), "{errors:?}\n{xml}");
        prop_assert_eq!(&decompile(&xml, &v).unwrap(), &steps);
        prop_assert_eq!(&parse(&render(&steps), &v).unwrap(), &steps);
        prop_assert!(accepts(&grammar(&v).unwrap(), &render(&steps)), "{}", render(&steps));
    }
}
