//! The `<TreeNodesModel>` BT.CPP's `WriteTreeToXML(tree, true, true)` lists:
//! every built-in BT.CPP 4.10 registers, with its ports as `providedPorts()`
//! declares them (direction, demangled C++ type, default), then the tree's own
//! leaf types. Port descriptions are left out (Groot2 shows them as tooltips).

use crate::bt::engine::{Category, Tree};
use crate::bt::known_leaves::KnownLeaves;
use crate::bt::model::{Document, ExplicitTag, PortDirection};
use crate::bt::schema::LeafKind;
use std::collections::BTreeMap;

/// input / output / inout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    In,
    Out,
    InOut,
}

impl Direction {
    pub fn element(self) -> &'static str {
        match self {
            Direction::In => "input_port",
            Direction::Out => "output_port",
            Direction::InOut => "inout_port",
        }
    }
}

/// (direction, name, C++ type, default).
pub type Port = (Direction, &'static str, &'static str, Option<&'static str>);

/// One node type of the model: `<Control ID="Sequence"/>`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Model {
    /// Action, Condition, Control, Decorator or SubTree.
    pub kind: &'static str,
    pub id: String,
    pub ports: Vec<(Direction, String, Option<String>, Option<String>)>,
}

use Direction::*;

const UINT: &str = "unsigned int";
const STATUS: &str = "BT::NodeStatus";
const ANY: &str = "BT::AnyTypeAllowed";

const fn input(name: &'static str, ty: &'static str) -> Port {
    (In, name, ty, None)
}

const LOOP: &[Port] = &[
    (InOut, "queue", ANY, None),
    (In, "if_empty", STATUS, Some("SUCCESS")),
];

const SWITCH: [Port; 7] = [
    input("variable", "std::string"),
    input("case_1", "std::string"),
    input("case_2", "std::string"),
    input("case_3", "std::string"),
    input("case_4", "std::string"),
    input("case_5", "std::string"),
    input("case_6", "std::string"),
];

/// BT.CPP 4.10's built-ins, by registration ID (bt_factory.cpp's list).
pub static BUILTIN_MODELS: &[(&str, &str, &[Port])] = &[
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
    (
        "LoopBool",
        "Decorator",
        &[LOOP[0], LOOP[1], (Out, "value", "bool", None)],
    ),
    (
        "LoopDouble",
        "Decorator",
        &[LOOP[0], LOOP[1], (Out, "value", "double", None)],
    ),
    (
        "LoopInt",
        "Decorator",
        &[LOOP[0], LOOP[1], (Out, "value", "int", None)],
    ),
    (
        "LoopString",
        "Decorator",
        &[LOOP[0], LOOP[1], (Out, "value", "std::string", None)],
    ),
    (
        "Parallel",
        "Control",
        &[
            (In, "failure_count", "int", Some("1")),
            (In, "success_count", "int", Some("-1")),
        ],
    ),
    (
        "ParallelAll",
        "Control",
        &[(In, "max_failures", "int", Some("1"))],
    ),
    (
        "Precondition",
        "Decorator",
        &[
            (In, "else", STATUS, Some("FAILURE")),
            input("if", "std::string"),
        ],
    ),
    ("ReactiveFallback", "Control", &[]),
    ("ReactiveSequence", "Control", &[]),
    ("Repeat", "Decorator", &[input("num_cycles", "int")]),
    (
        "RetryUntilSuccessful",
        "Decorator",
        &[input("num_attempts", "int")],
    ),
    (
        "RunOnce",
        "Decorator",
        &[(In, "then_skip", "bool", Some("true"))],
    ),
    ("Script", "Action", &[input("code", "std::string")]),
    ("ScriptCondition", "Condition", &[input("code", ANY)]),
    ("Sequence", "Control", &[]),
    ("SequenceStar", "Control", &[]),
    ("SequenceWithMemory", "Control", &[]),
    (
        "SetBlackboard",
        "Action",
        &[(InOut, "output_key", ANY, None), input("value", ANY)],
    ),
    (
        "SkipUnlessUpdated",
        "Decorator",
        &[input("entry", "BT::Any")],
    ),
    ("Sleep", "Action", &[input("msec", UINT)]),
    (
        "SubTree",
        "SubTree",
        &[(In, "_autoremap", "bool", Some("false"))],
    ),
    ("Switch2", "Control", &[SWITCH[0], SWITCH[1], SWITCH[2]]),
    (
        "Switch3",
        "Control",
        &[SWITCH[0], SWITCH[1], SWITCH[2], SWITCH[3]],
    ),
    (
        "Switch4",
        "Control",
        &[SWITCH[0], SWITCH[1], SWITCH[2], SWITCH[3], SWITCH[4]],
    ),
    (
        "Switch5",
        "Control",
        &[
            SWITCH[0], SWITCH[1], SWITCH[2], SWITCH[3], SWITCH[4], SWITCH[5],
        ],
    ),
    ("Switch6", "Control", &SWITCH),
    ("Timeout", "Decorator", &[input("msec", UINT)]),
    (
        "TryCatch",
        "Control",
        &[(In, "catch_on_halt", "bool", Some("false"))],
    ),
    ("UnsetBlackboard", "Action", &[input("key", "std::string")]),
    ("WaitValueUpdate", "Decorator", &[input("entry", "BT::Any")]),
    ("WasEntryUpdated", "Action", &[input("entry", "BT::Any")]),
    ("WhileDoElse", "Control", &[]),
];

/// The models of a tree: the built-ins, then every leaf type the document
/// declares in its `<TreeNodesModel>`, the tree uses or `registered` knows (BT.CPP
/// lists all its factory's), sorted by ID as BT.CPP's `std::map` orders them.
pub fn tree_models(doc: &Document, tree: &Tree, registered: Option<&KnownLeaves>) -> Vec<Model> {
    let mut out: BTreeMap<String, Model> = BUILTIN_MODELS
        .iter()
        .map(|(id, kind, ports)| {
            let ports = ports
                .iter()
                .map(|(d, n, t, def)| {
                    (
                        *d,
                        n.to_string(),
                        Some(t.to_string()),
                        def.map(str::to_string),
                    )
                })
                .collect();
            (
                id.to_string(),
                Model {
                    kind,
                    id: id.to_string(),
                    ports,
                },
            )
        })
        .collect();
    for entry in doc.models.iter().flat_map(|m| &m.entries) {
        let kind = match entry.kind {
            ExplicitTag::Condition => "Condition",
            ExplicitTag::Control => "Control",
            ExplicitTag::Decorator => "Decorator",
            // A SubTree's model is the tree itself; BT.CPP lists none.
            ExplicitTag::SubTree => continue,
            ExplicitTag::Action => "Action",
        };
        let ports = entry
            .ports
            .iter()
            .map(|p| {
                let d = match p.direction {
                    PortDirection::Input => In,
                    PortDirection::Output => Out,
                    PortDirection::InOut => InOut,
                };
                (d, p.name.clone(), p.type_name.clone(), p.default.clone())
            })
            .collect();
        out.entry(entry.id.clone()).or_insert(Model {
            kind,
            id: entry.id.clone(),
            ports,
        });
    }
    for info in tree.infos() {
        let kind = match info.category {
            Category::Action => "Action",
            Category::Condition => "Condition",
            _ => continue,
        };
        out.entry(info.id.clone()).or_insert_with(|| Model {
            kind,
            id: info.id.clone(),
            ports: info
                .ports
                .iter()
                .filter(|(k, _)| !k.starts_with('_'))
                .map(|(k, _)| (In, k.clone(), None, None))
                .collect(),
        });
    }
    for id in registered.iter().flat_map(|k| k.names()) {
        let kind = match registered.and_then(|k| k.kind_of(id)).flatten() {
            Some(LeafKind::Condition) => "Condition",
            _ => "Action",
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
    use super::BUILTIN_MODELS;
    use crate::bt::schema::{self, Category};

    /// The models Groot2 is sent hold the C++ side of each built-in (port
    /// directions and types, in BT.CPP's order); which built-ins there are and
    /// what kind each is, is the schema's: the two lists cannot drift apart.
    #[test]
    fn the_models_are_the_schemas_builtins_with_their_kinds() {
        let mut ours: Vec<(&str, &str)> = schema::BUILTINS
            .iter()
            .map(|b| {
                let kind = match b.category {
                    Category::Control => "Control",
                    Category::Decorator => "Decorator",
                    Category::Leaf if b.name == "ScriptCondition" => "Condition",
                    Category::Leaf => "Action",
                };
                (b.name, kind)
            })
            .chain(schema::V3_ALIASES.iter().map(|(v3, _)| (*v3, "Control")))
            .chain([("SubTree", "SubTree")])
            .collect();
        ours.sort();
        let mut theirs: Vec<(&str, &str)> =
            BUILTIN_MODELS.iter().map(|(id, k, _)| (*id, *k)).collect();
        theirs.sort();
        assert_eq!(ours, theirs);
        for (id, _, ports) in BUILTIN_MODELS {
            let Some(b) = schema::builtin(id) else {
                continue;
            };
            let mut named: Vec<&str> = ports
                .iter()
                .map(|p| p.1)
                .filter(|n| !n.starts_with('_'))
                .collect();
            let mut checked: Vec<&str> = b.ports.iter().map(|p| p.name).collect();
            named.sort();
            checked.sort();
            assert_eq!(named, checked, "{id}'s ports");
        }
    }
}
