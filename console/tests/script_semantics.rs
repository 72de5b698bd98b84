//! Scripting behaviours of BT.CPP 4.10 that the 4.8.2 reference of the
//! differential test does not have, pinned from 4.10's sources and tests.

mod common;
use common::*;
use moa_console::bt::engine::{build_tree, BuildError, BuildOptions, ManualClock, Status, Tree};

fn entry(t: &Tree, key: &str) -> Option<String> {
    t.blackboard().get(0, key).map(|v| v.into_owned())
}

#[test]
fn a_loop_takes_its_queue_from_a_string_entry_when_it_starts() {
    // 4.10's LoopNode parses a string entry into its own queue (4.8.2 threw).
    let xml = wrap(
        r#"<Sequence>
             <Script code="q := '4;5;6'; sum := 0"/>
             <LoopInt queue="{q}" value="{v}"><Script code="sum += v"/></LoopInt>
           </Sequence>"#,
    );
    let mut t = tree(&xml, &[], ManualClock::new());
    let (ticks, root) = run(&mut t, 10);
    assert_eq!(root, Status::Success);
    assert_eq!(ticks.len(), 4, "a tick per element, then if_empty");
    assert_eq!(entry(&t, "sum").as_deref(), Some("15"));
    assert_eq!(
        entry(&t, "q").as_deref(),
        Some("4;5;6"),
        "the entry is not consumed"
    );
}

#[test]
fn a_loop_splits_on_semicolons_only_and_an_empty_queue_gives_if_empty() {
    let xml = wrap(
        r#"<LoopString queue="a,b;c" value="{v}" if_empty="FAILURE"><AlwaysSuccess/></LoopString>"#,
    );
    let mut t = tree(&xml, &[], ManualClock::new());
    let (ticks, root) = run(&mut t, 10);
    assert_eq!((ticks.len(), root), (3, Status::Failure));
    assert_eq!(entry(&t, "v").as_deref(), Some("c"));
    let xml = wrap(r#"<LoopInt queue="1;x" value="{v}"><AlwaysSuccess/></LoopInt>"#);
    let doc = moa_console::bt::parse_document(&xml, "t.xml").unwrap();
    let mut f = |_: &moa_console::bt::engine::LeafSpec<'_>| -> Result<Box<dyn moa_console::bt::engine::Leaf>, _> {
        unreachable!("no leaves")
    };
    // Refused by the validator (so by `bt check` too), at the attribute.
    match build_tree(&doc, &mut f, BuildOptions::default()) {
        Err(e @ BuildError::Invalid(_)) => {
            let message = e.to_string();
            assert!(
                message.contains("Can't convert string [x] to integer")
                    && message.starts_with("t.xml:1:"),
                "{message}"
            )
        }
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("a literal queue is parsed at load"),
    }
}

#[test]
fn skip_unless_updated_halts_its_running_child_when_halted() {
    // BT.CPP #1112 (4.10): the decorator's halt reaches the child.
    let xml = wrap(
        r#"<Sequence>
             <Script code="s := 'x'"/>
             <ReactiveSequence>
               <ScriptCondition code="s == 'x'"/>
               <SkipUnlessUpdated entry="s"><DoLong _onHalted="halted := 1"/></SkipUnlessUpdated>
             </ReactiveSequence>
           </Sequence>"#,
    );
    let mut t = tree(&xml, &[("DoLong", "R")], ManualClock::new());
    tick(&mut t);
    t.blackboard_mut().set(0, "s", "y");
    let (_, root) = tick(&mut t);
    assert_eq!(root, Status::Failure);
    assert_eq!(entry(&t, "halted").as_deref(), Some("1"));
}

#[test]
fn bool_literals_are_reals_and_types_stick() {
    let xml = wrap(r#"<Script code="c := true; n := 1; n = '7'"/>"#);
    let mut t = tree(&xml, &[], ManualClock::new());
    run(&mut t, 1);
    assert_eq!(entry(&t, "c").as_deref(), Some("1.000000"));
    assert_eq!(
        entry(&t, "n").as_deref(),
        Some("7.000000"),
        "a string into a number is read as a real"
    );
}

#[test]
fn a_syntax_error_is_a_load_error_at_its_column() {
    let xml = "<root BTCPP_format=\"4\"><BehaviorTree ID=\"Main\">\n  <Script code=\"a := (1 + \"/>\n</BehaviorTree></root>";
    let doc = moa_console::bt::parse_document(xml, "t.xml").unwrap();
    let report = moa_console::bt::validate::validate(&doc, &Default::default());
    let e: Vec<String> = report.diagnostics.iter().map(|d| d.to_string()).collect();
    assert!(
        e.iter()
            .any(|d| d.starts_with("t.xml:2:27: code: Expected operand at position 10")),
        "{e:?}"
    );
}

#[test]
fn try_catch_runs_the_catch_after_a_failure_and_then_fails() {
    let xml = wrap(r#"<TryCatch><DoA/><DoB/><DoCleanup/></TryCatch>"#);
    let mut t = tree(
        &xml,
        &[("DoA", "S"), ("DoB", "R,F"), ("DoCleanup", "R,S")],
        ManualClock::new(),
    );
    let (ticks, root) = run(&mut t, 10);
    assert_eq!(
        ticks,
        vec![
            vec!["DoA:start=S".to_string(), "DoB:start=R".into()],
            vec!["DoB:tick=F".into(), "DoCleanup:start=R".into()],
            vec!["DoCleanup:tick=S".into()],
        ]
    );
    assert_eq!(root, Status::Failure);
    let mut t = tree(&xml, &[], ManualClock::new());
    let (ticks, root) = run(&mut t, 10);
    assert_eq!(
        ticks,
        vec![vec!["DoA:start=S".to_string(), "DoB:start=S".into()]]
    );
    assert_eq!(root, Status::Success, "no failure: the catch never runs");
}

#[test]
fn try_catch_with_catch_on_halt_cleans_up_when_halted_in_the_try_block() {
    let xml = wrap(r#"<TryCatch catch_on_halt="true"><DoLong/><DoCleanup/></TryCatch>"#);
    let mut t = tree(&xml, &[("DoLong", "R")], ManualClock::new());
    tick(&mut t);
    t.drain_events().for_each(drop);
    t.halt_tree();
    let events: Vec<_> = t.drain_events().collect();
    let calls: Vec<String> = events
        .into_iter()
        .filter_map(|e| match e {
            moa_console::bt::engine::Event::LeafTick { uid, .. } => Some(t.path(uid)),
            _ => None,
        })
        .collect();
    assert_eq!(
        calls,
        vec!["DoCleanup::3".to_string()],
        "the catch ran once during the halt"
    );
}

#[test]
fn registered_enums_read_as_numbers_before_entries() {
    let xml = wrap(
        r#"<Sequence>
             <Script code="color := BLUE; name := 'RED'"/>
             <ScriptCondition code="color == 2 &amp;&amp; name == RED"/>
           </Sequence>"#,
    );
    let mut t = tree(&xml, &[], ManualClock::new());
    t.set_enums([("RED".to_string(), 1), ("BLUE".to_string(), 2)]);
    let (_, root) = run(&mut t, 2);
    assert_eq!(
        root,
        Status::Success,
        "an enum is a number; a string naming one converts"
    );
    let mut t = tree(&xml, &[], ManualClock::new());
    let e = t.tick_exactly_once().unwrap_err();
    assert!(
        e.message.contains("Variable not found: BLUE"),
        "without the enums BLUE is an unknown variable: {e}"
    );
}
