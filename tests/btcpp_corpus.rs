//! Verdicts on real-world trees equal BehaviorTree.CPP's: every tree of
//! `tests/corpus/` (Nav2's navigator trees, BT.CPP's own examples, fuzz corpus
//! and include tests) and mutations of each are loaded by `bt check` and by
//! BT.CPP (behaviortreepy); both must load it, or both must refuse it.
//!
//! behaviortreepy registers leaves without ports, and cannot register custom
//! controls: so on both sides a custom control stands in as `Sequence`, a custom
//! decorator as `Inverter`, and custom nodes keep no ports (names and scripts
//! stay). Built-in nodes, their ports, scripts, SubTrees and includes are
//! compared as written.

use moa_console::bt::known_leaves::KnownLeaves;
use moa_console::bt::model::{Attr, Document, ExplicitTag, Node, NodeForm};
use moa_console::bt::schema::{self, LeafKind, SCRIPT_ATTRS};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kind {
    Action,
    Condition,
    Decorator,
    Control,
}

fn corpus() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("corpus")
}

/// Node kinds from Nav2's model file; other custom nodes are judged by shape.
fn nav2_kinds() -> BTreeMap<String, Kind> {
    let path = corpus().join("nav2/nav2_tree_nodes.model");
    let text = std::fs::read_to_string(path).unwrap();
    let doc = moa_console::bt::parse_document(&text, "nav2_tree_nodes.model").unwrap();
    doc.models
        .iter()
        .flat_map(|m| &m.entries)
        .map(|e| {
            let k = match e.kind {
                ExplicitTag::Condition => Kind::Condition,
                ExplicitTag::Decorator => Kind::Decorator,
                ExplicitTag::Control => Kind::Control,
                _ => Kind::Action,
            };
            (e.id.clone(), k)
        })
        .collect()
}

struct Standin<'k> {
    kinds: &'k BTreeMap<String, Kind>,
    trees: BTreeSet<String>,
    leaves: BTreeMap<String, Kind>,
}

impl Standin<'_> {
    fn node(&mut self, n: &mut Node) {
        let custom = matches!(
            n.form,
            NodeForm::Compact
                | NodeForm::Explicit(
                    ExplicitTag::Action
                        | ExplicitTag::Condition
                        | ExplicitTag::Control
                        | ExplicitTag::Decorator
                )
        ) && schema::builtin(&n.id).is_none()
            && !(n.form == NodeForm::Compact && self.trees.contains(&n.id));
        if custom {
            let kind = self
                .kinds
                .get(&n.id)
                .copied()
                .unwrap_or(match (n.form, n.children.len()) {
                    (NodeForm::Explicit(ExplicitTag::Condition), _) => Kind::Condition,
                    (_, 0) => Kind::Action,
                    (_, 1) => Kind::Decorator,
                    _ => Kind::Control,
                });
            n.attrs
                .retain(|a| a.key == "name" || SCRIPT_ATTRS.contains(&a.key.as_str()));
            match kind {
                Kind::Control => (n.id, n.form) = ("Sequence".into(), NodeForm::Compact),
                Kind::Decorator => (n.id, n.form) = ("Inverter".into(), NodeForm::Compact),
                leaf => {
                    self.leaves.insert(n.id.clone(), leaf);
                }
            }
        }
        for c in &mut n.children {
            self.node(c);
        }
    }
}

/// One tree to judge: its XML (or file, for includes) and its custom leaves.
struct Judged {
    name: String,
    xml: Option<String>,
    path: Option<PathBuf>,
    leaves: BTreeMap<String, Kind>,
}

fn stand_in(doc: &mut Document, kinds: &BTreeMap<String, Kind>) -> BTreeMap<String, Kind> {
    let mut s = Standin {
        kinds,
        trees: doc.trees.iter().filter_map(|t| t.id.clone()).collect(),
        leaves: BTreeMap::new(),
    };
    for t in &mut doc.trees {
        for r in &mut t.children {
            s.node(r);
        }
    }
    s.leaves
}

fn write(doc: &Document) -> String {
    moa_console::bt::xml_write::write_document(doc, Default::default())
}

/// The first node (pre-order) for which `pick` holds, mutably.
fn find<'a>(n: &'a mut Node, pick: &dyn Fn(&Node) -> bool) -> Option<&'a mut Node> {
    if pick(n) {
        return Some(n);
    }
    n.children.iter_mut().find_map(|c| find(c, pick))
}

fn first_in_doc<'a>(doc: &'a mut Document, pick: &dyn Fn(&Node) -> bool) -> Option<&'a mut Node> {
    doc.trees
        .iter_mut()
        .flat_map(|t| t.children.iter_mut())
        .find_map(|r| find(r, pick))
}

fn attr(key: &str, value: &str) -> Attr {
    Attr {
        key: key.into(),
        value: value.into(),
        span: Default::default(),
    }
}

/// A compact-form element.
fn element(id: &str, attrs: &[(&str, &str)], children: Vec<Node>) -> Node {
    Node {
        form: NodeForm::Compact,
        id: id.into(),
        id_span: Default::default(),
        attrs: attrs.iter().map(|(k, v)| attr(k, v)).collect(),
        children,
        span: Default::default(),
    }
}

/// Mutations whose verdict both sides must share.
fn mutations(doc: &Document) -> Vec<(&'static str, Document)> {
    let mut out = Vec::new();
    let control = |n: &Node| {
        matches!(
            n.id.as_str(),
            "Sequence" | "Fallback" | "ReactiveSequence" | "ReactiveFallback"
        )
    };
    let mut m = |what: &'static str, f: &dyn Fn(&mut Document) -> bool| {
        let mut d = doc.clone();
        if f(&mut d) {
            out.push((what, d));
        }
    };
    m("a built-in's name misspelt", &|d| {
        first_in_doc(d, &control)
            .map(|n| n.id = format!("{}x", n.id))
            .is_some()
    });
    m("an unknown attribute on a built-in", &|d| {
        first_in_doc(d, &control)
            .map(|n| n.attrs.push(attr("speed", "1")))
            .is_some()
    });
    m("a valid _skipIf", &|d| {
        first_in_doc(d, &control)
            .map(|n| n.attrs.push(attr("_skipIf", "false")))
            .is_some()
    });
    m("a _skipIf that does not parse", &|d| {
        first_in_doc(d, &control)
            .map(|n| n.attrs.push(attr("_skipIf", "x ==")))
            .is_some()
    });
    m("a Script first", &|d| {
        first_in_doc(d, &control)
            .map(|n| {
                let mut s = n.children[0].clone();
                s.id = "Script".into();
                s.form = NodeForm::Compact;
                s.attrs = vec![attr("code", "n := 1; m := n + 2")];
                s.children.clear();
                n.children.insert(0, s);
            })
            .is_some()
    });
    m("a Script that does not parse", &|d| {
        first_in_doc(d, &control)
            .map(|n| {
                let mut s = n.children[0].clone();
                s.id = "Script".into();
                s.form = NodeForm::Compact;
                s.attrs = vec![attr("code", "n := (1 +")];
                s.children.clear();
                n.children.insert(0, s);
            })
            .is_some()
    });
    // Numbers beyond their type: BT.CPP 4.8.2 refuses them when the Script is
    // created ("integer overflow", `stod`), as `bt check` does; the largest load.
    let script = |d: &mut Document, code: &str| {
        first_in_doc(d, &control)
            .map(|n| {
                n.children
                    .insert(0, element("Script", &[("code", code)], vec![]))
            })
            .is_some()
    };
    m("a Script with an integer beyond int64", &|d| {
        script(d, "n := 99999999999999999999")
    });
    m("a Script with a hex integer beyond int64", &|d| {
        script(d, "n := 0x8000000000000000")
    });
    m("a Script with int64's largest", &|d| {
        script(d, "n := 9223372036854775807; m := 0x7FFFFFFFFFFFFFFF")
    });
    m("a Script with a real beyond a double", &|d| {
        script(d, "x := 1e999")
    });
    m("a Script with a real near a double's largest", &|d| {
        script(d, "x := 1.5e308")
    });
    m("a decorator with two children", &|d| {
        first_in_doc(d, &|n| n.id == "Inverter" || n.id == "RetryUntilSuccessful")
            .map(|n| {
                let c = n.children[0].clone();
                n.children.push(c);
            })
            .is_some()
    });
    // What BT.CPP refuses when it creates the tree (a node constructor reads a
    // port, a typed port converts its literal, an entry gets one type), and the
    // near misses it loads.
    let first = |d: &mut Document, node: Node| {
        first_in_doc(d, &control)
            .map(|n| n.children.insert(0, node))
            .is_some()
    };
    let around = |d: &mut Document, id: &str, attrs: &[(&str, &str)]| {
        first_in_doc(d, &control)
            .map(|n| {
                let c = n.children.remove(0);
                n.children.insert(0, element(id, attrs, vec![c]));
            })
            .is_some()
    };
    m("a Script without code", &|d| {
        first(d, element("Script", &[], vec![]))
    });
    m("a ScriptCondition with an empty code", &|d| {
        first(d, element("ScriptCondition", &[("code", "")], vec![]))
    });
    m("a WasEntryUpdated without entry", &|d| {
        first(d, element("WasEntryUpdated", &[], vec![]))
    });
    m("a Precondition without if", &|d| {
        around(d, "Precondition", &[("else", "FAILURE")])
    });
    m("a SkipUnlessUpdated with an empty entry", &|d| {
        around(d, "SkipUnlessUpdated", &[("entry", "")])
    });
    m("a LoopInt over a queue that is not ints", &|d| {
        around(d, "LoopInt", &[("queue", "1;x;3"), ("value", "{moa_v}")])
    });
    m("a LoopDouble over a queue of numbers", &|d| {
        around(
            d,
            "LoopDouble",
            &[("queue", "1.5;2x;-3e1"), ("value", "{moa_v}")],
        )
    });
    m("a LoopString without queue", &|d| {
        around(d, "LoopString", &[("value", "{moa_v}")])
    });
    m("a num_cycles that is not a number", &|d| {
        around(d, "Repeat", &[("num_cycles", "abc")])
    });
    m("a num_cycles from_chars reads as 3", &|d| {
        around(d, "Repeat", &[("num_cycles", "3.5")])
    });
    m("a then_skip that is not a bool", &|d| {
        around(d, "RunOnce", &[("then_skip", "yes")])
    });
    m("a negative delay_msec", &|d| {
        around(d, "Delay", &[("delay_msec", "-1")])
    });
    m("an int entry later used as unsigned", &|d| {
        let n = |id: &str, port: &str| {
            element(
                id,
                &[(port, "{moa_n}")],
                vec![element("AlwaysSuccess", &[], vec![])],
            )
        };
        first(
            d,
            element(
                "Sequence",
                &[],
                vec![n("Repeat", "num_cycles"), n("Delay", "delay_msec")],
            ),
        )
    });
    m("a SubTree of a missing tree", &|d| {
        first_in_doc(d, &|n| n.form == NodeForm::Explicit(ExplicitTag::SubTree))
            .map(|n| n.id = "NoSuchTree".into())
            .is_some()
    });
    out
}

fn ours(j: &Judged) -> Result<(), String> {
    let doc = match (&j.path, &j.xml) {
        (Some(p), _) => moa_console::bt::load_file(p).map_err(|e| e.to_string())?,
        (None, Some(x)) => {
            moa_console::bt::parse_document(x, &j.name).map_err(|e| e.to_string())?
        }
        _ => unreachable!(),
    };
    let known = KnownLeaves::from_ids(j.leaves.iter().map(|(id, k)| {
        let kind = if *k == Kind::Condition {
            LeafKind::Condition
        } else {
            LeafKind::Action
        };
        (id.clone(), Some(kind))
    }));
    let mut factory = |_: &moa_console::bt::engine::LeafSpec<'_>| -> Result<
        Box<dyn moa_console::bt::engine::Leaf>,
        moa_console::bt::engine::LeafError,
    > { Ok(Box::new(moa_e2e_tests::Succeeds)) };
    let opts = moa_console::bt::engine::BuildOptions {
        known_leaves: Some(&known),
        clock: Box::new(moa_console::bt::engine::ManualClock::new()),
    };
    moa_console::bt::engine::build_tree(&doc, &mut factory, opts)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

#[test]
fn verdicts_on_public_trees_equal_btcpps() {
    let Some(py) = moa_e2e_tests::reference_python() else {
        return;
    };
    let kinds = nav2_kinds();
    let mut judged = Vec::new();
    let mut files: Vec<PathBuf> = Vec::new();
    // Every folder of tests/corpus is a source (its README names each).
    collect(&corpus(), &mut files);
    files.sort();
    for f in &files {
        let name = f.strip_prefix(corpus()).unwrap().display().to_string();
        if name.contains("includes/") || name.contains("subtree_test") {
            // Includes are read from disk, relative to the file, on both sides.
            judged.push(Judged {
                name,
                xml: None,
                path: Some(f.clone()),
                leaves: BTreeMap::new(),
            });
            continue;
        }
        let text = std::fs::read_to_string(f).unwrap();
        let Ok(mut doc) = moa_console::bt::parse_document(&text, &name) else {
            judged.push(Judged {
                name,
                xml: Some(text),
                path: None,
                leaves: BTreeMap::new(),
            });
            continue;
        };
        let leaves = stand_in(&mut doc, &kinds);
        for (what, m) in mutations(&doc) {
            judged.push(Judged {
                name: format!("{name} ({what})"),
                xml: Some(write(&m)),
                path: None,
                leaves: leaves.clone(),
            });
        }
        judged.push(Judged {
            name,
            xml: Some(write(&doc)),
            path: None,
            leaves,
        });
    }
    // Standing in leaves needs their kinds for the include and subtree tests too.
    let talk = [
        "CheckStatus",
        "OpenGripper",
        "CloseGripper",
        "SayStuff",
        "SayHello",
        "SayGoodbye",
        "SayHi",
        "Talk",
    ];
    let cases: Vec<serde_json::Value> = judged
        .iter()
        .map(|j| {
            let leaves: Vec<&str> = j
                .leaves
                .iter()
                .filter(|(_, k)| **k != Kind::Condition)
                .map(|(id, _)| id.as_str())
                .chain(if j.path.is_some() {
                    talk.to_vec()
                } else {
                    vec![]
                })
                .collect();
            let conds: Vec<&str> = j
                .leaves
                .iter()
                .filter(|(_, k)| **k == Kind::Condition)
                .map(|(id, _)| id.as_str())
                .collect();
            serde_json::json!({
                "xml": j.xml, "path": j.path, "actions": leaves, "conditions": conds,
                "scripts": {}, "ticks": 0,
            })
        })
        .collect();
    let request = serde_json::json!({"actions": [], "conditions": [], "cases": cases});
    let reply: moa_e2e_tests::DriverReply =
        moa_e2e_tests::run_driver(&py, "btcpp/driver.py", &request);
    let mut differ = Vec::new();
    let (mut loads, mut refusals) = (0, 0);
    for (j, theirs) in judged.iter().zip(&reply.results) {
        let mine = ours(j);
        match &theirs.error {
            None => loads += 1,
            Some(_) => refusals += 1,
        }
        if !j.name.ends_with(')') {
            let v = if theirs.error.is_none() {
                "loads"
            } else {
                "refused"
            };
            eprintln!("{:<70} {v} on both", j.name);
        }
        if mine.is_ok() != theirs.error.is_none() {
            differ.push(format!(
                "{}:\n  BT.CPP: {:?}\n  ours:   {:?}",
                j.name,
                theirs.error,
                mine.err()
            ));
        }
    }
    eprintln!(
        "{} verdicts ({loads} loads, {refusals} refusals by BT.CPP) on {} files",
        judged.len(),
        files.len()
    );
    assert!(
        differ.is_empty(),
        "{} of {} verdicts differ:\n{}",
        differ.len(),
        judged.len(),
        differ.join("\n")
    );
    assert!(
        loads > 30 && refusals > 30,
        "both verdicts must be exercised"
    );
}

fn collect(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            collect(&p, out);
        } else if p.extension().is_some_and(|x| x == "xml") {
            out.push(p);
        }
    }
}
