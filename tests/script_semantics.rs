//! Entries whose type a built-in's port fixed when the tree was created, and
//! what SetBlackboard and scripts then do with a string: each case is pinned on
//! our engine, and run on BT.CPP too when the reference is installed
//! (behaviortreepy 0.1.4, which bundles 4.8.2).
//!
//! The release that decides: BehaviorTree.CPP 4.10.0, read in its source, whose
//! code for these is the same as 4.8.2's (checked line by line), so the
//! reference's traces are 4.10's too:
//! - `XMLParser::PImpl::createNodeFromXML` (`src/xml_parsing.cpp`) creates the
//!   entry of every `{key}` port with the port's `PortInfo` (`Repeat`'s
//!   `InputPort<int>("num_cycles")` makes `n` an `int` entry with `int`'s string
//!   converter), and refuses a second port of another strong type on it unless
//!   the first was a string;
//! - `SetBlackboardNode::tick` (`actions/set_blackboard_node.h`) converts a
//!   string with the entry's `TypeInfo::parseString` when the entry's type is
//!   not `std::string`, then `Blackboard::set<Any>` (`blackboard.h`) refuses a
//!   value whose type is not the entry's;
//! - `ExprAssignment::evaluate` (`scripting/operators.hpp`) converts a string
//!   assigned to an entry that is empty or holds no string with the entry's
//!   converter, when it has one.

use moa_e2e_tests::{run_ours, Case, DriverReply, Trace, ACTIONS, CONDITIONS};

fn case(body: &str) -> Case {
    Case {
        xml: format!(
            "<root BTCPP_format=\"4\">\n<BehaviorTree ID=\"Main\">\n{body}\n</BehaviorTree>\n</root>\n"
        ),
        scripts: Default::default(),
        ticks: 10,
        blackboard: true,
    }
}

/// Our trace of `c`; when the reference is installed, BT.CPP's must be the same
/// (leaf calls, roots, where an error is raised, the final root entries).
fn run(c: &Case) -> Trace {
    let ours = run_ours(c);
    if let Some(py) = moa_e2e_tests::reference_python() {
        let request =
            serde_json::json!({"actions": ACTIONS, "conditions": CONDITIONS, "cases": [c]});
        let reply: DriverReply = moa_e2e_tests::run_driver(&py, "btcpp/driver.py", &request);
        if let Some(m) = moa_e2e_tests::mismatch(0, c, &ours, &reply.results[0]) {
            panic!("differs from behaviortreepy {}:\n{m}", reply.version);
        }
    }
    ours
}

fn entry<'t>(t: &'t Trace, key: &str) -> Option<&'t str> {
    t.blackboard.as_ref()?.get(key)?.as_deref()
}

fn root(t: &Trace) -> Option<&str> {
    t.ticks.last()?.root.as_deref()
}

#[test]
fn a_string_set_onto_an_entry_an_int_port_declared_is_an_int() {
    // The held-out trace: "2" becomes the int 2, which a script adds to.
    let t = run(&case(
        r#"<Sequence>
  <SetBlackboard value="2" output_key="n"/>
  <Repeat num_cycles="{n}"><Script code="k := 1"/></Repeat>
  <ScriptCondition code="n + 1 == 3"/>
</Sequence>"#,
    ));
    assert_eq!(t.error, None);
    assert_eq!(root(&t), Some("SUCCESS"));
    assert_eq!(t.ticks.len(), 2, "two cycles, a tick each");
    assert_eq!(entry(&t, "n"), Some("2"));
}

#[test]
fn without_the_typed_port_the_entry_is_a_string_and_arithmetic_on_it_fails() {
    let t = run(&case(
        r#"<Sequence>
  <SetBlackboard value="2" output_key="n"/>
  <ScriptCondition code="n + 1 == 3"/>
</Sequence>"#,
    ));
    let e = t.error.as_deref().unwrap_or_default();
    assert!(
        e.starts_with("tick:") && e.contains("Operation not permitted"),
        "{e}"
    );
}

#[test]
fn a_string_is_read_as_bt_cpp_converts_it_for_the_port_type() {
    // from_chars reads the leading digits: "2.5" is 2 (and `n == 2` holds).
    let t = run(&case(
        r#"<Sequence>
  <SetBlackboard value="2.5" output_key="n"/>
  <ScriptCondition code="n == 2"/>
  <Repeat num_cycles="{n}"><AlwaysSuccess/></Repeat>
</Sequence>"#,
    ));
    assert_eq!((t.error.as_deref(), root(&t)), (None, Some("SUCCESS")));
    assert_eq!(entry(&t, "n"), Some("2"));
}

#[test]
fn a_string_the_port_type_cannot_take_throws_when_set() {
    let t = run(&case(
        r#"<Sequence>
  <SetBlackboard value="x" output_key="n"/>
  <Repeat num_cycles="{n}"><AlwaysSuccess/></Repeat>
</Sequence>"#,
    ));
    let e = t.error.as_deref().unwrap_or_default();
    assert!(
        e.contains("case.xml:4:3:")
            && e.contains(
                "Can't convert string [x] to type [int]: Can't convert string [x] to integer"
            ),
        "{e}"
    );
    let t = run(&case(
        r#"<Sequence>
  <SetBlackboard value="-3" output_key="d"/>
  <Delay delay_msec="{d}"><AlwaysSuccess/></Delay>
</Sequence>"#,
    ));
    let e = t.error.as_deref().unwrap_or_default();
    assert!(
        e.contains("Can't convert string [-3] to type [unsigned int]: Value out of bound"),
        "{e}"
    );
}

#[test]
fn a_script_string_goes_through_the_typed_entrys_converter() {
    // `n := '7'` onto the empty int entry is the int 7, so `n + 1` is a number.
    let t = run(&case(
        r#"<Sequence>
  <Script code="n := '7'"/>
  <ScriptCondition code="n == 7"/>
  <Script code="m := n + 1"/>
  <Repeat num_cycles="{n}"><AlwaysSuccess/></Repeat>
</Sequence>"#,
    ));
    assert_eq!((t.error.as_deref(), root(&t)), (None, Some("SUCCESS")));
    assert_eq!(
        (entry(&t, "n"), entry(&t, "m")),
        (Some("7"), Some("8.000000"))
    );
    let t = run(&case(
        r#"<Sequence>
  <SetBlackboard value="2" output_key="n"/>
  <Repeat num_cycles="{n}"><AlwaysSuccess/></Repeat>
  <Script code="n = 'x7'"/>
</Sequence>"#,
    ));
    let e = t.error.as_deref().unwrap_or_default();
    assert!(e.contains("Can't convert string [x7] to integer"), "{e}");
}

#[test]
fn a_value_of_another_type_than_the_entrys_is_refused() {
    // A script's integer is an int64_t, not the port's int.
    let t = run(&case(
        r#"<Sequence>
  <Script code="a := 2"/>
  <SetBlackboard value="{a}" output_key="n"/>
  <Repeat num_cycles="{n}"><AlwaysSuccess/></Repeat>
</Sequence>"#,
    ));
    let e = t.error.as_deref().unwrap_or_default();
    assert!(
        e.contains("Blackboard::set(n): once declared, the type of a port shall not change. Previously declared type [int]"),
        "{e}"
    );
    // A literal's entry is a string: a number copied onto it is refused too.
    let t = run(&case(
        r#"<Sequence>
  <Script code="a := 1"/>
  <SetBlackboard value="3" output_key="d"/>
  <SetBlackboard value="{a}" output_key="d"/>
</Sequence>"#,
    ));
    let e = t.error.as_deref().unwrap_or_default();
    assert!(e.contains("Previously declared type [std::string]"), "{e}");
}

#[test]
fn a_copy_onto_a_script_entry_makes_it_any_and_a_string_then_throws() {
    let t = run(&case(
        r#"<Sequence>
  <Script code="a := 1; b := 2"/>
  <SetBlackboard value="{b}" output_key="a"/>
  <ScriptCondition code="a == 2"/>
  <SetBlackboard value="3" output_key="a"/>
</Sequence>"#,
    ));
    let e = t.error.as_deref().unwrap_or_default();
    assert!(
        e.contains("case.xml:7:3:") && e.contains("Can't convert string [3] to type [BT::Any]"),
        "{e}"
    );
    let t = run(&case(
        r#"<Sequence>
  <Script code="a := 1"/>
  <SetBlackboard value="{a}" output_key="d"/>
  <Script code="d := 5"/>
  <ScriptCondition code="d == 5"/>
  <Script code="d := 'x'"/>
</Sequence>"#,
    ));
    let e = t.error.as_deref().unwrap_or_default();
    assert!(e.contains("case.xml:8:3:") && e.contains("BT::Any"), "{e}");
}

#[test]
fn two_strong_types_on_one_entry_are_refused_when_the_tree_is_created() {
    // LoopInt's value is an int, Delay's delay_msec an unsigned int.
    let t = run(&case(
        r#"<Sequence>
  <LoopInt queue="1;2" value="{v}"><AlwaysSuccess/></LoopInt>
  <Delay delay_msec="{v}"><AlwaysSuccess/></Delay>
</Sequence>"#,
    ));
    let e = t.error.as_deref().unwrap_or_default();
    assert_eq!(
        e,
        "load: case.xml:5:10: The creation of the tree failed because the port [v] was initially created with type [int] and, later type [unsigned int] was used somewhere else."
    );
    assert!(t.ticks.is_empty());
    // Two ports of one type share the entry.
    let t = run(&case(
        r#"<Sequence>
  <LoopInt queue="1;2" value="{v}"><AlwaysSuccess/></LoopInt>
  <Repeat num_cycles="{v}"><AlwaysSuccess/></Repeat>
</Sequence>"#,
    ));
    assert_eq!((t.error.as_deref(), root(&t)), (None, Some("SUCCESS")));
    // A string port first: the int port after it loads, and the entry stays a
    // string (Repeat converts "2" when it reads it; a script cannot add to it).
    let t = run(&case(
        r#"<Sequence>
  <SetBlackboard value="2" output_key="v"/>
  <Switch2 variable="{v}" case_1="1" case_2="2"><AlwaysFailure/><AlwaysSuccess/><AlwaysFailure/></Switch2>
  <Repeat num_cycles="{v}"><AlwaysSuccess/></Repeat>
  <Script code="m := v + 1"/>
</Sequence>"#,
    ));
    assert_eq!(
        t.ticks.len(),
        2,
        "the second cycle, then the script, in tick 2"
    );
    let e = t.error.as_deref().unwrap_or_default();
    assert!(e.contains("Operation not permitted"), "{e}");
}
