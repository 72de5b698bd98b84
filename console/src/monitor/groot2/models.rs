//! The `<TreeNodesModel>` BT.CPP's `WriteTreeToXML(tree, true, true)` lists:
//! every built-in BT.CPP 4.10 registers, with its ports as `providedPorts()`
//! declares them (direction, demangled C++ type, default), then the tree's own
//! leaf types. Port descriptions are left out (Groot2 shows them as tooltips).
//! The built-ins are the schema's catalogue ([`schema::BUILTINS`]).

use crate::bt::engine::{Category, Tree};
use crate::bt::known_leaves::KnownLeaves;
use crate::bt::model::{Document, ExplicitTag, PortDirection};
use crate::bt::schema::{self, LeafKind, PortSpec};
use std::collections::BTreeMap;

/// One node type of the model: `<Control ID="Sequence"/>`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Model {
    /// Action, Condition, Control, Decorator or SubTree.
    pub kind: ExplicitTag,
    pub id: String,
    /// (direction, name, C++ type, default).
    pub ports: Vec<(PortDirection, String, Option<String>, Option<String>)>,
}

fn builtin_model(kind: ExplicitTag, id: &str, ports: &[PortSpec]) -> Model {
    Model {
        kind,
        id: id.to_string(),
        ports: ports
            .iter()
            .map(|p| {
                let ty = Some(p.cpp.name().to_string());
                (
                    p.direction,
                    p.name.to_string(),
                    ty,
                    p.default.map(str::to_string),
                )
            })
            .collect(),
    }
}

/// BT.CPP 4.10's built-ins (bt_factory.cpp's list): the catalogue's, the v3
/// names it still registers as their v4 nodes, and SubTree.
fn builtin_models() -> impl Iterator<Item = Model> {
    let aliases = schema::V3_ALIASES
        .iter()
        .filter_map(|(v3, v4)| schema::builtin(v4).map(|b| builtin_model(b.tag(), v3, b.ports)));
    schema::BUILTINS
        .iter()
        .map(|b| builtin_model(b.tag(), b.name, b.ports))
        .chain(aliases)
        .chain([builtin_model(
            ExplicitTag::SubTree,
            "SubTree",
            schema::SUBTREE_PORTS,
        )])
}

/// The models of a tree: the built-ins, then every leaf type the document
/// declares in its `<TreeNodesModel>`, the tree uses or `registered` knows (BT.CPP
/// lists all its factory's), sorted by ID as BT.CPP's `std::map` orders them.
pub fn tree_models(doc: &Document, tree: &Tree, registered: Option<&KnownLeaves>) -> Vec<Model> {
    let mut out: BTreeMap<String, Model> = builtin_models().map(|m| (m.id.clone(), m)).collect();
    for entry in doc.models.iter().flat_map(|m| &m.entries) {
        // A SubTree's model is the tree itself; BT.CPP lists none.
        if entry.kind == ExplicitTag::SubTree {
            continue;
        }
        let ports = entry
            .ports
            .iter()
            .map(|p| {
                let ty = p.type_name.clone();
                (p.direction, p.name.clone(), ty, p.default.clone())
            })
            .collect();
        out.entry(entry.id.clone()).or_insert(Model {
            kind: entry.kind,
            id: entry.id.clone(),
            ports,
        });
    }
    for info in tree.infos() {
        let kind = match info.category {
            Category::Action => ExplicitTag::Action,
            Category::Condition => ExplicitTag::Condition,
            _ => continue,
        };
        out.entry(info.id.clone()).or_insert_with(|| Model {
            kind,
            id: info.id.clone(),
            ports: info
                .ports
                .iter()
                .filter(|(k, _)| !k.starts_with('_'))
                .map(|(k, _)| (PortDirection::Input, k.clone(), None, None))
                .collect(),
        });
    }
    for id in registered.iter().flat_map(|k| k.names()) {
        let kind = match registered.and_then(|k| k.kind_of(id)).flatten() {
            Some(LeafKind::Condition) => ExplicitTag::Condition,
            _ => ExplicitTag::Action,
        };
        out.entry(id.to_string()).or_insert_with(|| Model {
            kind,
            id: id.to_string(),
            ports: Vec::new(),
        });
    }
    out.into_values().collect()
}

#[cfg(test)]
mod tests {
    use super::builtin_models;
    use crate::bt::model::PortDirection::{self, *};

    const UINT: &str = "unsigned int";
    const STATUS: &str = "BT::NodeStatus";
    const ANY: &str = "BT::AnyTypeAllowed";
    const STR: &str = "std::string";

    type Port = (
        PortDirection,
        &'static str,
        &'static str,
        Option<&'static str>,
    );

    const fn input(name: &'static str, ty: &'static str) -> Port {
        (Input, name, ty, None)
    }

    const LOOP: [Port; 2] = [
        (InOut, "queue", ANY, None),
        (Input, "if_empty", STATUS, Some("SUCCESS")),
    ];

    /// What BT.CPP 4.10's factory lists (the models behaviortreepy's
    /// `Groot2Publisher` sends, tests/groot2_interop.rs, plus what 4.10 adds:
    /// TryCatch, SequenceStar, untyped Loop queues), each port as its
    /// `providedPorts()` declares it, ports sorted by name (BT.CPP writes them in
    /// hash order).
    #[rustfmt::skip]
    const BTCPP: &[(&str, &str, &[Port])] = &[
        ("AlwaysFailure", "Action", &[]),
        ("AlwaysSuccess", "Action", &[]),
        ("AsyncFallback", "Control", &[]),
        ("AsyncSequence", "Control", &[]),
        ("Delay", "Decorator", &[input("delay_msec", UINT)]),
        ("Fallback", "Control", &[]),
        ("ForceFailure", "Decorator", &[]),
        ("ForceSuccess", "Decorator", &[]),
        ("IfThenElse", "Control", &[]),
        ("Inverter", "Decorator", &[]),
        ("KeepRunningUntilFailure", "Decorator", &[]),
        ("LoopBool", "Decorator", &[LOOP[1], LOOP[0], (Output, "value", "bool", None)]),
        ("LoopDouble", "Decorator", &[LOOP[1], LOOP[0], (Output, "value", "double", None)]),
        ("LoopInt", "Decorator", &[LOOP[1], LOOP[0], (Output, "value", "int", None)]),
        ("LoopString", "Decorator", &[LOOP[1], LOOP[0], (Output, "value", STR, None)]),
        ("Parallel", "Control", &[
            (Input, "failure_count", "int", Some("1")),
            (Input, "success_count", "int", Some("-1")),
        ]),
        ("ParallelAll", "Control", &[(Input, "max_failures", "int", Some("1"))]),
        ("Precondition", "Decorator", &[(Input, "else", STATUS, Some("FAILURE")), input("if", STR)]),
        ("ReactiveFallback", "Control", &[]),
        ("ReactiveSequence", "Control", &[]),
        ("Repeat", "Decorator", &[input("num_cycles", "int")]),
        ("RetryUntilSuccessful", "Decorator", &[input("num_attempts", "int")]),
        ("RunOnce", "Decorator", &[(Input, "then_skip", "bool", Some("true"))]),
        ("Script", "Action", &[input("code", STR)]),
        ("ScriptCondition", "Condition", &[input("code", ANY)]),
        ("Sequence", "Control", &[]),
        ("SequenceStar", "Control", &[]),
        ("SequenceWithMemory", "Control", &[]),
        ("SetBlackboard", "Action", &[(InOut, "output_key", ANY, None), input("value", ANY)]),
        ("SkipUnlessUpdated", "Decorator", &[input("entry", "BT::Any")]),
        ("Sleep", "Action", &[input("msec", UINT)]),
        ("SubTree", "SubTree", &[(Input, "_autoremap", "bool", Some("false"))]),
        ("Switch2", "Control", &[input("case_1", STR), input("case_2", STR), input("variable", STR)]),
        ("Switch3", "Control", &[
            input("case_1", STR), input("case_2", STR), input("case_3", STR), input("variable", STR),
        ]),
        ("Switch4", "Control", &[
            input("case_1", STR), input("case_2", STR), input("case_3", STR), input("case_4", STR),
            input("variable", STR),
        ]),
        ("Switch5", "Control", &[
            input("case_1", STR), input("case_2", STR), input("case_3", STR), input("case_4", STR),
            input("case_5", STR), input("variable", STR),
        ]),
        ("Switch6", "Control", &[
            input("case_1", STR), input("case_2", STR), input("case_3", STR), input("case_4", STR),
            input("case_5", STR), input("case_6", STR), input("variable", STR),
        ]),
        ("Timeout", "Decorator", &[input("msec", UINT)]),
        ("TryCatch", "Control", &[(Input, "catch_on_halt", "bool", Some("false"))]),
        ("UnsetBlackboard", "Action", &[input("key", STR)]),
        ("WaitValueUpdate", "Decorator", &[input("entry", "BT::Any")]),
        ("WasEntryUpdated", "Action", &[input("entry", "BT::Any")]),
        ("WhileDoElse", "Control", &[]),
    ];

    /// The models built from the schema's catalogue are BT.CPP's: the same
    /// built-ins, each of the same kind, with the same ports (direction, C++
    /// type, default).
    #[test]
    fn the_builtin_models_are_btcpps() {
        type Owned = (PortDirection, String, Option<String>, Option<String>);
        let mut ours: Vec<(String, &str, Vec<Owned>)> = builtin_models()
            .map(|mut m| {
                m.ports.sort_by(|a, b| a.1.cmp(&b.1));
                (m.id, m.kind.as_str(), m.ports)
            })
            .collect();
        ours.sort_by(|a, b| a.0.cmp(&b.0));
        let theirs: Vec<(String, &str, Vec<Owned>)> = BTCPP
            .iter()
            .map(|(id, kind, ports)| {
                let ports = ports
                    .iter()
                    .map(|(d, n, t, def)| {
                        let def = def.map(str::to_string);
                        (*d, n.to_string(), Some(t.to_string()), def)
                    })
                    .collect();
                (id.to_string(), *kind, ports)
            })
            .collect();
        assert_eq!(ours, theirs);
    }
}
