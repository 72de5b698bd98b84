//! Load-time rules: every error with file:line:col, all errors of a file at once.

use moa_console::bt::known_leaves::KnownLeaves;
use moa_console::bt::parse_document;
use moa_console::bt::validate::{validate, Options};

fn errors(xml: &str, known: Option<&KnownLeaves>) -> Vec<String> {
    let doc = parse_document(xml, "t.xml").expect("parses");
    validate(
        &doc,
        &Options {
            known_leaves: known,
        },
    )
    .errors()
    .map(|d| d.to_string())
    .collect()
}

#[test]
fn reports_every_error_of_a_file_with_positions_and_suggestions() {
    let xml = r#"<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence foo="1">
      <RetryUntilSuccesful num_attempts="3"><DoA/></RetryUntilSuccesful>
      <Repeat num_cycles="abc"><DoB/></Repeat>
      <Repeat><DoC/></Repeat>
      <Inverter/>
      <DoD _skipIf="x == 1 +"/>
      <Switch3 variable="{v}"><DoE/></Switch3>
    </Sequence>
  </BehaviorTree>
</root>"#;
    let e = errors(xml, None);
    let expect = [
        "t.xml:3:15: a port with name [foo] is found in the XML (<Sequence>) but not in the providedPorts() of its registered node type",
        "t.xml:4:7: Node not recognized: RetryUntilSuccesful (did you mean RetryUntilSuccessful?)",
        "t.xml:5:15: the port with name \"num_cycles\" and value \"abc\" can not be converted to int",
        "t.xml:6:7: the node 'Repeat' needs the port num_cycles",
        "t.xml:7:7: the node 'Inverter' must have exactly 1 child",
        // The column points into the attribute, at the missing operand.
        "t.xml:8:29: _skipIf: Expected operand at position 8",
        "t.xml:9:7: the node 'Switch3' must have exactly 4 children (BT.CPP only reports this when it is ticked)",
    ];
    for x in expect {
        assert!(
            e.iter().any(|got| got.starts_with(x)),
            "missing {x:?} in\n{}",
            e.join("\n")
        );
    }
    assert_eq!(e.len(), expect.len(), "{}", e.join("\n"));
}

#[test]
fn unknown_leaves_pass_by_default_and_fail_against_a_leaves_list() {
    let xml = r#"<root BTCPP_format="4"><BehaviorTree ID="M"><Sequence><PutOneStrawberyInBlender/><IsStrawberryInBlender/></Sequence></BehaviorTree></root>"#;
    assert!(errors(xml, None).is_empty());
    let known = KnownLeaves::parse_lines(
        "PutOneStrawberryInBlender\ncondition: IsStrawberryInBlender\n",
        "l.txt",
    )
    .unwrap();
    let e = errors(xml, Some(&known));
    assert_eq!(
        e,
        ["t.xml:1:55: Node not recognized: PutOneStrawberyInBlender (did you mean PutOneStrawberryInBlender?)"],
        "{e:?}"
    );
}

#[test]
fn document_level_rules() {
    // several trees, no main tree
    let e = errors(
        r#"<root BTCPP_format="4"><BehaviorTree ID="A"><DoX/></BehaviorTree><BehaviorTree ID="B"><DoY/></BehaviorTree></root>"#,
        None,
    );
    assert!(
        e[0].contains("[main_tree_to_execute] was not specified correctly"),
        "{e:?}"
    );
    // a BehaviorTree with two children, and an unknown main tree
    let e = errors(
        r#"<root main_tree_to_execute="Mian"><BehaviorTree ID="Main"><DoX/><DoY/></BehaviorTree></root>"#,
        None,
    );
    assert!(
        e.iter().any(|x| x.contains("must have exactly 1 child")),
        "{e:?}"
    );
    assert!(
        e.iter()
            .any(|x| x.contains("'Mian'") && x.contains("did you mean Main?")),
        "{e:?}"
    );
    // recursion through SubTrees
    let e = errors(
        r#"<root main_tree_to_execute="A"><BehaviorTree ID="A"><SubTree ID="B"/></BehaviorTree><BehaviorTree ID="B"><Sequence><SubTree ID="A"/></Sequence></BehaviorTree></root>"#,
        None,
    );
    assert!(
        e.iter().any(|x| x.contains("recursive SubTree: A → B → A")),
        "{e:?}"
    );
    // an unknown SubTree, a compact node with ID, a bad tree ID
    let e = errors(
        r#"<root><BehaviorTree ID="has space"><Sequence><SubTree ID="Nope"/><DoX ID="y"/></Sequence></BehaviorTree></root>"#,
        None,
    );
    assert!(
        e.iter().any(|x| x.contains("SubTree 'Nope' is not a tree")),
        "{e:?}"
    );
    assert!(
        e.iter()
            .any(|x| x.contains("ID attribute on the compact form")),
        "{e:?}"
    );
    assert!(e.iter().any(|x| x.contains("invalid tree ID")), "{e:?}");
}

#[test]
fn parallel_thresholds_beyond_the_children_are_errors() {
    let e = errors(
        r#"<root><BehaviorTree ID="M"><Parallel success_count="3"><DoA/><DoB/></Parallel></BehaviorTree></root>"#,
        None,
    );
    assert!(e[0].contains("can never succeed"), "{e:?}");
}

#[test]
fn selector_is_an_accepted_alias_with_one_warning() {
    let doc = parse_document(
        r#"<root BTCPP_format="4"><BehaviorTree ID="M"><Selector><DoA/><Selector><DoB/></Selector></Selector></BehaviorTree></root>"#,
        "t.xml",
    )
    .unwrap();
    let r = validate(&doc, &Options::default());
    assert!(!r.has_errors());
    let warnings: Vec<_> = r.diagnostics.iter().filter(|d| !d.is_error()).collect();
    assert_eq!(warnings.len(), 1);
    assert!(warnings[0].to_string().contains("Selector (2 uses)"));
}

#[test]
fn exponential_subtree_expansion_is_refused() {
    let mut xml = String::from(r#"<root main_tree_to_execute="T0">"#);
    for i in 0..30 {
        xml.push_str(&format!(r#"<BehaviorTree ID="T{i}"><Sequence><SubTree ID="T{n}"/><SubTree ID="T{n}"/></Sequence></BehaviorTree>"#, n = i + 1));
    }
    xml.push_str(r#"<BehaviorTree ID="T30"><DoA/></BehaviorTree></root>"#);
    let e = errors(&xml, None);
    assert!(
        e.iter()
            .any(|x| x.contains("expands to") && x.contains("limit")),
        "{e:?}"
    );
}

#[test]
fn a_reactive_sequence_takes_at_most_one_async_sequence() {
    let e = errors(
        r#"<root><BehaviorTree ID="M"><ReactiveSequence><AsyncSequence><DoA/></AsyncSequence><AsyncSequence><DoB/></AsyncSequence></ReactiveSequence></BehaviorTree></root>"#,
        None,
    );
    assert_eq!(
        e,
        ["t.xml:1:28: a ReactiveSequence cannot have more than one async child (AsyncSequence)"]
    );
}

/// What BT.CPP 4.10 refuses when it creates the tree, with its messages: ports
/// node constructors read, Loop queues and typed literals it converts, an entry
/// given two strong types; and the near misses it loads.
#[test]
fn bt_cpp_refusals_when_the_tree_is_created_are_load_errors() {
    let xml = r#"<root BTCPP_format="4">
  <BehaviorTree ID="Main">
    <Sequence>
      <Script/>
      <ScriptCondition/>
      <Precondition else="FAILURE"><AlwaysSuccess/></Precondition>
      <WasEntryUpdated name="seen"/>
      <SkipUnlessUpdated entry=""><AlwaysSuccess/></SkipUnlessUpdated>
      <LoopInt queue="1;x;3" value="{v}"><AlwaysSuccess/></LoopInt>
      <LoopBool queue="true;2"><AlwaysSuccess/></LoopBool>
      <LoopString><AlwaysSuccess/></LoopString>
      <Repeat num_cycles=" {n}"><AlwaysSuccess/></Repeat>
      <Delay delay_msec="-1"><AlwaysSuccess/></Delay>
      <RunOnce then_skip="yes"><AlwaysSuccess/></RunOnce>
    </Sequence>
  </BehaviorTree>
</root>"#;
    let e = errors(xml, None);
    let expect = [
        "t.xml:4:7: Missing port [code] in Script",
        "t.xml:5:7: Missing port [code] in ScriptCondition",
        "t.xml:6:7: Missing parameter [if] in Precondition",
        "t.xml:7:7: Missing port 'entry' in seen",
        "t.xml:8:7: Missing port 'entry' in SkipUnlessUpdated",
        "t.xml:9:16: the port with name \"queue\" and value \"1;x;3\" can not be converted to a queue of int: Can't convert string [x] to integer",
        "t.xml:10:17: the port with name \"queue\" and value \"true;2\" can not be converted to a queue of bool: convertFromString(): invalid bool conversion",
        "t.xml:11:7: [queue] not found",
        "t.xml:12:15: the port with name \"num_cycles\" and value \" {n}\" can not be converted to int",
        "t.xml:13:14: the port with name \"delay_msec\" and value \"-1\" can not be converted to unsigned int",
        "t.xml:14:16: the port with name \"then_skip\" and value \"yes\" can not be converted to bool",
    ];
    for x in expect {
        assert!(
            e.iter().any(|got| got.starts_with(x)),
            "missing {x:?} in\n{}",
            e.join("\n")
        );
    }
    assert_eq!(e.len(), expect.len(), "{}", e.join("\n"));

    // The near misses load: from_chars reads "3.5" as 3, an empty `code` is a
    // no-op (`if=""` throws only when ticked), an empty literal queue is empty.
    let xml = r#"<root BTCPP_format="4"><BehaviorTree ID="Main"><Sequence>
      <Script code=""/>
      <Precondition if=""><AlwaysSuccess/></Precondition>
      <Repeat num_cycles="3.5"><AlwaysSuccess/></Repeat>
      <Timeout msec="-0"><AlwaysSuccess/></Timeout>
      <LoopInt queue="" value="{v}"><AlwaysSuccess/></LoopInt>
      <LoopDouble queue="1.5;2x;" value="{d}"><AlwaysSuccess/></LoopDouble>
      <LoopString queue=" {q} "><AlwaysSuccess/></LoopString>
      <Precondition if="true" else="BAD"><AlwaysSuccess/></Precondition>
    </Sequence></BehaviorTree></root>"#;
    assert_eq!(errors(xml, None), Vec::<String>::new());

    // One entry, an int then an unsigned int: refused at the second port.
    let xml = r#"<root BTCPP_format="4"><BehaviorTree ID="Main"><Sequence>
      <Repeat num_cycles="{n}"><AlwaysSuccess/></Repeat>
      <SubTree ID="Wait" ms="{n}"/>
    </Sequence></BehaviorTree>
    <BehaviorTree ID="Wait"><Delay delay_msec="{ms}"><AlwaysSuccess/></Delay></BehaviorTree>
    </root>"#;
    let xml = xml.replace(
        "<root BTCPP_format=\"4\">",
        "<root BTCPP_format=\"4\" main_tree_to_execute=\"Main\">",
    );
    assert_eq!(
        errors(&xml, None),
        ["t.xml:5:36: The creation of the tree failed because the port [ms] was initially created with type [int] and, later type [unsigned int] was used somewhere else."]
    );
}
