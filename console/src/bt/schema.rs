//! What BT.CPP 4.10 registers by default: every built-in node name, its category,
//! its ports with types and defaults, and its child-count rules. Plus the name rules
//! and typed-literal parsing shared by the validator and the engine.
//!
//! [`BUILTINS`] is the one catalogue of the built-ins: the validator, the engine's
//! builder, the Groot2 models, the renderer and the similarity metric all read it.

use super::model::{ExplicitTag, PortDirection};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Category {
    Control,
    Decorator,
    /// An action or a condition (BT.CPP's NodeType: ScriptCondition is a
    /// Condition, every other built-in leaf an Action).
    Leaf(LeafKind),
}

/// What a literal of a port is checked as when the node is created.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PortType {
    Int,
    UInt,
    Bool,
    Str,
}

impl PortType {
    pub fn name(self) -> &'static str {
        match self {
            PortType::Int => "int",
            PortType::UInt => "unsigned int",
            PortType::Bool => "bool",
            PortType::Str => "string",
        }
    }
}

/// One port as the node's `providedPorts()` declares it, in its order.
#[derive(Debug, Clone, Copy)]
pub struct PortSpec {
    pub name: &'static str,
    pub direction: PortDirection,
    /// Its C++ type, which is also the type it gives the entry it names.
    pub cpp: EntryType,
    /// BT.CPP's default, as its models write it. Required ports have none;
    /// BT.CPP fails on the first tick without them.
    pub default: Option<&'static str>,
}

impl PortSpec {
    /// The same, with BT.CPP's default `default`.
    const fn or(self, default: &'static str) -> PortSpec {
        PortSpec {
            default: Some(default),
            ..self
        }
    }

    /// What [`check_literal`] checks a literal of it as: BT.CPP converts the
    /// literal of an input port when it creates the node where the type is
    /// strongly typed and has a converter (numbers, bool; no built-in has a
    /// `double` input, and `NodeStatus` has no converter there). Output ports
    /// are not read then.
    pub fn ty(&self) -> PortType {
        match (self.direction, self.cpp) {
            (PortDirection::Output, _) => PortType::Str,
            (_, EntryType::Int) => PortType::Int,
            (_, EntryType::UInt) => PortType::UInt,
            (_, EntryType::Bool) => PortType::Bool,
            _ => PortType::Str,
        }
    }

    pub fn required(&self) -> bool {
        self.default.is_none() && self.ty() != PortType::Str
    }
}

const fn input(name: &'static str, cpp: EntryType) -> PortSpec {
    PortSpec {
        name,
        direction: PortDirection::Input,
        cpp,
        default: None,
    }
}

const fn output(name: &'static str, cpp: EntryType) -> PortSpec {
    PortSpec {
        direction: PortDirection::Output,
        ..input(name, cpp)
    }
}

const fn inout(name: &'static str, cpp: EntryType) -> PortSpec {
    PortSpec {
        direction: PortDirection::InOut,
        ..input(name, cpp)
    }
}

/// A port's C++ type as BT.CPP's `providedPorts()` declares it, and so the type
/// it gives the entry it names (`port="{key}"`) when the tree is created (4.10
/// `createNodeFromXML`: `blackboard->createEntry(key, port_info)` for each port
/// the XML remaps).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum EntryType {
    /// `AnyTypeAllowed`: an untyped port (SetBlackboard's, ScriptCondition's `code`,
    /// 4.10's Loop `queue`); the first value written decides, as for a script's `:=`.
    Untyped,
    /// `BT::Any` (the entry-updated nodes' `entry`): not strongly typed, and a
    /// string cannot be converted to it.
    Any,
    Int,
    UInt,
    Bool,
    Real,
    Str,
    /// `NodeStatus` (`else`, `if_empty`): strongly typed, no string converter.
    Status,
}

impl EntryType {
    /// BT.CPP's `TypeInfo::isStronglyTyped`.
    pub fn strongly_typed(self) -> bool {
        !matches!(self, EntryType::Untyped | EntryType::Any)
    }

    /// The name BT.CPP's messages and models give the type (`BT::demangle`).
    pub fn name(self) -> &'static str {
        match self {
            EntryType::Untyped => "BT::AnyTypeAllowed",
            EntryType::Any => "BT::Any",
            EntryType::Int => "int",
            EntryType::UInt => "unsigned int",
            EntryType::Bool => "bool",
            EntryType::Real => "double",
            EntryType::Str => "std::string",
            EntryType::Status => "BT::NodeStatus",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChildRule {
    NoChildren,
    Exactly(usize),
    AtLeast(usize),
    Between(usize, usize),
}

impl ChildRule {
    pub fn accepts(self, n: usize) -> bool {
        match self {
            ChildRule::NoChildren => n == 0,
            ChildRule::Exactly(k) => n == k,
            ChildRule::AtLeast(k) => n >= k,
            ChildRule::Between(a, b) => (a..=b).contains(&n),
        }
    }

    pub fn describe(self) -> String {
        match self {
            ChildRule::NoChildren => "must not have any child".into(),
            ChildRule::Exactly(1) => "must have exactly 1 child".into(),
            ChildRule::Exactly(k) => format!("must have exactly {k} children"),
            ChildRule::AtLeast(1) => "must have 1 or more children".into(),
            ChildRule::AtLeast(k) => format!("must have {k} or more children"),
            ChildRule::Between(a, b) => format!("must have either {a} or {b} children"),
        }
    }
}

#[derive(Debug)]
pub struct Builtin {
    pub name: &'static str,
    pub category: Category,
    pub ports: &'static [PortSpec],
    /// Checked by BT.CPP when the tree is created.
    pub load_children: ChildRule,
    /// Checked by BT.CPP only when the node is ticked; we report it at load time too.
    pub tick_children: Option<ChildRule>,
    /// How the tree drawings show it (`bt render`, the TUI, SVG).
    pub glyph: &'static str,
    /// What it does in words, for the similarity metric: a template with `{}`
    /// for its parameter (the value of its first port) and the word used when
    /// none is written; empty where the ID split into words says it.
    pub phrase: (&'static str, &'static str),
}

impl Builtin {
    /// The element BT.CPP's `<TreeNodesModel>` writes it as (its NodeType).
    pub fn tag(&self) -> ExplicitTag {
        match self.category {
            Control => ExplicitTag::Control,
            Decorator => ExplicitTag::Decorator,
            Leaf(LeafKind::Action) => ExplicitTag::Action,
            Leaf(LeafKind::Condition) => ExplicitTag::Condition,
        }
    }

    pub fn port(&self, name: &str) -> Option<&'static PortSpec> {
        self.ports.iter().find(|p| p.name == name)
    }

    /// The [`EntryType`] its port `port` gives the entry it names: the port's
    /// C++ type; untyped where it has no such port.
    pub fn entry_type(&self, port: &str) -> EntryType {
        self.port(port).map_or(EntryType::Untyped, |p| p.cpp)
    }

    /// The port whose value its phrase says (`{}`): its first.
    pub fn phrase_port(&self) -> Option<&'static str> {
        match self.ports.first() {
            Some(p) if self.phrase.0.contains("{}") => Some(p.name),
            _ => None,
        }
    }

    /// The same, drawn as `glyph` and said as `phrase`.
    const fn looks(self, glyph: &'static str, phrase: &'static str) -> Builtin {
        Builtin {
            glyph,
            phrase: (phrase, self.phrase.1),
            ..self
        }
    }

    /// The word a phrase uses for an unwritten parameter.
    const fn unwritten(self, word: &'static str) -> Builtin {
        Builtin {
            phrase: (self.phrase.0, word),
            ..self
        }
    }

    /// The same, a condition (BT.CPP's ConditionNode).
    const fn condition(self) -> Builtin {
        Builtin {
            category: Leaf(LeafKind::Condition),
            ..self
        }
    }
}

use Category::*;
use ChildRule::*;
use EntryType::*;

const fn control(name: &'static str) -> Builtin {
    Builtin {
        name,
        category: Control,
        ports: &[],
        load_children: AtLeast(1),
        tick_children: None,
        glyph: "⋔",
        phrase: ("", ""),
    }
}
const fn decorator(name: &'static str, ports: &'static [PortSpec]) -> Builtin {
    Builtin {
        name,
        category: Decorator,
        ports,
        load_children: Exactly(1),
        tick_children: None,
        glyph: "◷",
        phrase: ("", ""),
    }
}
const fn leaf(name: &'static str, ports: &'static [PortSpec]) -> Builtin {
    Builtin {
        name,
        category: Leaf(LeafKind::Action),
        ports,
        load_children: NoChildren,
        tick_children: None,
        glyph: "■",
        phrase: ("", ""),
    }
}
const fn switch(name: &'static str, ports: &'static [PortSpec], cases: usize) -> Builtin {
    Builtin {
        name,
        category: Control,
        ports,
        load_children: AtLeast(1),
        tick_children: Some(Exactly(cases + 1)),
        glyph: "⋔",
        phrase: ("", ""),
    }
}

const SW: PortSpec = input("variable", Str);
const fn case(n: &'static str) -> PortSpec {
    input(n, Str)
}

/// A Loop's `queue` and `if_empty`; its `value` is typed as the queue's elements.
const QUEUE: PortSpec = inout("queue", Untyped);
const IF_EMPTY: PortSpec = input("if_empty", Status).or("SUCCESS");

/// BT.CPP's built-ins but SubTree (see [`SUBTREE_PORTS`]) and the v3 names
/// ([`V3_ALIASES`]), each port as its `providedPorts()` declares it.
pub static BUILTINS: &[Builtin] = &[
    control("Sequence").looks("→", "do in sequence"),
    control("SequenceWithMemory").looks("⇢", "do in sequence, resuming where it failed"),
    control("ReactiveSequence").looks("⟳", "do in sequence while rechecking conditions"),
    control("AsyncSequence").looks("→", ""),
    control("Fallback").looks("?", "try alternatives until one succeeds"),
    control("AsyncFallback").looks("?", ""),
    control("ReactiveFallback").looks("⁇", "try alternatives while rechecking conditions"),
    Builtin {
        name: "Parallel",
        category: Control,
        ports: &[
            input("success_count", Int).or("-1"),
            input("failure_count", Int).or("1"),
        ],
        load_children: AtLeast(1),
        tick_children: None,
        glyph: "⇉",
        phrase: ("do in parallel", ""),
    },
    Builtin {
        name: "ParallelAll",
        category: Control,
        ports: &[input("max_failures", Int).or("1")],
        load_children: AtLeast(1),
        tick_children: None,
        glyph: "⇉",
        phrase: ("do in parallel", ""),
    },
    Builtin {
        name: "IfThenElse",
        category: Control,
        ports: &[],
        load_children: AtLeast(1),
        tick_children: Some(Between(2, 3)),
        glyph: "◇",
        phrase: ("if then else", ""),
    },
    Builtin {
        name: "WhileDoElse",
        category: Control,
        ports: &[],
        load_children: AtLeast(1),
        tick_children: Some(Between(2, 3)),
        glyph: "◇",
        phrase: ("while do else", ""),
    },
    switch("Switch2", &[SW, case("case_1"), case("case_2")], 2),
    switch(
        "Switch3",
        &[SW, case("case_1"), case("case_2"), case("case_3")],
        3,
    ),
    switch(
        "Switch4",
        &[
            SW,
            case("case_1"),
            case("case_2"),
            case("case_3"),
            case("case_4"),
        ],
        4,
    ),
    switch(
        "Switch5",
        &[
            SW,
            case("case_1"),
            case("case_2"),
            case("case_3"),
            case("case_4"),
            case("case_5"),
        ],
        5,
    ),
    switch(
        "Switch6",
        &[
            SW,
            case("case_1"),
            case("case_2"),
            case("case_3"),
            case("case_4"),
            case("case_5"),
            case("case_6"),
        ],
        6,
    ),
    Builtin {
        name: "TryCatch",
        category: Control,
        ports: &[input("catch_on_halt", Bool).or("false")],
        load_children: AtLeast(1),
        tick_children: Some(AtLeast(2)),
        glyph: "⚑",
        phrase: ("", ""),
    },
    decorator("Inverter", &[]).looks("¬", "invert the result"),
    decorator("ForceSuccess", &[]).looks("⊤", "always succeed"),
    decorator("ForceFailure", &[]).looks("⊥", "always fail"),
    decorator("Repeat", &[input("num_cycles", Int)])
        .looks("↻", "repeat {} times")
        .unwritten("several"),
    decorator("RetryUntilSuccessful", &[input("num_attempts", Int)])
        .looks("⟲", "retry up to {} times until it succeeds")
        .unwritten("several"),
    decorator("KeepRunningUntilFailure", &[]).looks("∞", "keep running until it fails"),
    decorator("RunOnce", &[input("then_skip", Bool).or("true")]).looks("1", "run only once"),
    decorator("Delay", &[input("delay_msec", UInt)])
        .looks("◷", "wait {} milliseconds first")
        .unwritten("some"),
    decorator("Timeout", &[input("msec", UInt)])
        .looks("◷", "give up after {} milliseconds")
        .unwritten("some"),
    decorator(
        "Precondition",
        &[input("if", Str), input("else", Status).or("FAILURE")],
    )
    .looks("⊢", ""),
    decorator("SkipUnlessUpdated", &[input("entry", Any)]).looks("Δ", ""),
    decorator("WaitValueUpdate", &[input("entry", Any)]).looks("Δ", ""),
    decorator("LoopInt", &[QUEUE, IF_EMPTY, output("value", Int)]).looks("∀", ""),
    decorator("LoopBool", &[QUEUE, IF_EMPTY, output("value", Bool)]).looks("∀", ""),
    decorator("LoopDouble", &[QUEUE, IF_EMPTY, output("value", Real)]).looks("∀", ""),
    decorator("LoopString", &[QUEUE, IF_EMPTY, output("value", Str)]).looks("∀", ""),
    leaf("AlwaysSuccess", &[]),
    leaf("AlwaysFailure", &[]),
    leaf("Sleep", &[input("msec", UInt)]),
    leaf("Script", &[input("code", Str)]),
    leaf("ScriptCondition", &[input("code", Untyped)]).condition(),
    leaf(
        "SetBlackboard",
        &[input("value", Untyped), inout("output_key", Untyped)],
    ),
    leaf("UnsetBlackboard", &[input("key", Str)]),
    leaf("WasEntryUpdated", &[input("entry", Any)]),
];

/// The paper's planner writes `<Selector>`; BT.CPP 4 only knows `Fallback`.
pub const SELECTOR_ALIAS: &str = "Selector";

/// The ports BT.CPP's `SubTree` model declares (a `<SubTree>` element's other
/// attributes are the called tree's ports, from its own model).
pub static SUBTREE_PORTS: &[PortSpec] = &[input("_autoremap", Bool).or("false")];

/// v3 names BT.CPP 4.10 still registers, with their v4 names (and models).
pub const V3_ALIASES: &[(&str, &str)] = &[("SequenceStar", "SequenceWithMemory")];

/// What to write instead of a v3 node BT.CPP 4 no longer knows.
pub fn v3_hint(id: &str) -> Option<&'static str> {
    Some(match id {
        "BlackboardCheckInt" | "BlackboardCheckDouble" | "BlackboardCheckString"
        | "BlackboardCheckBool" => {
            "a BT.CPP v3 node: in v4 write <Precondition if=\"key == value\" else=\"FAILURE\"> around the child, or a _skipIf / _failureIf script"
        }
        "SubTreePlus" => "v3's SubTreePlus is v4's <SubTree> (bt fmt --upgrade rewrites it)",
        "SequenceStar" => "v3's SequenceStar is v4's SequenceWithMemory",
        _ => return None,
    })
}

pub fn builtin(name: &str) -> Option<&'static Builtin> {
    // Every node of every tree is looked up here, more than once: an open
    // addressed table of the fixed names (and the aliases, keys of their own),
    // with a hash of the length and three bytes, settles it in one or two
    // comparisons. Its keys are ours, so no input makes a chain long.
    const SLOTS: usize = 256;
    fn slot(b: &[u8]) -> usize {
        let n = b.len();
        let x = (n as u32 & 0xff)
            | (b[0] as u32) << 8
            | (b[n / 2] as u32) << 16
            | (b[n - 1] as u32) << 24;
        (x.wrapping_mul(0x9E37_79B1) >> 24) as usize
    }
    type Table = ([u8; SLOTS], Vec<(&'static str, &'static Builtin)>);
    static TABLE: std::sync::OnceLock<Table> = std::sync::OnceLock::new();
    let (slots, entries) = TABLE.get_or_init(|| {
        let find = |v4: &str| BUILTINS.iter().find(|b| b.name == v4);
        let mut entries: Vec<(&'static str, &'static Builtin)> =
            BUILTINS.iter().map(|b| (b.name, b)).collect();
        entries.extend(find("Fallback").map(|b| (SELECTOR_ALIAS, b)));
        for (v3, v4) in V3_ALIASES {
            entries.extend(find(v4).map(|b| (*v3, b)));
        }
        let mut slots = [0u8; SLOTS];
        for (k, (name, _)) in entries.iter().enumerate() {
            let mut s = slot(name.as_bytes());
            while slots[s] != 0 {
                s = (s + 1) % SLOTS;
            }
            slots[s] = k as u8 + 1;
        }
        (slots, entries)
    });
    if name.is_empty() {
        return None;
    }
    let mut s = slot(name.as_bytes());
    // The table is never full: an empty slot ends every probe.
    for _ in 0..SLOTS {
        match slots[s] {
            0 => return None,
            k => {
                let (key, b) = entries[k as usize - 1];
                if key == name {
                    return Some(b);
                }
            }
        }
        s = (s + 1) % SLOTS;
    }
    None
}

/// Whether `name` could be within suggestion distance of a built-in name: same
/// first letter (any case) and a length within a third. Cheap, for big trees.
pub fn may_be_near_builtin(name: &str) -> bool {
    // For each ASCII first letter: (shortest, longest) built-in name starting with it.
    static RANGES: std::sync::OnceLock<[(usize, usize); 128]> = std::sync::OnceLock::new();
    let ranges = RANGES.get_or_init(|| {
        let mut r = [(usize::MAX, 0usize); 128];
        for n in builtin_names().chain([SELECTOR_ALIAS]) {
            let c = n.as_bytes()[0].to_ascii_lowercase() as usize;
            r[c] = (r[c].0.min(n.len()), r[c].1.max(n.len()));
        }
        r
    });
    let Some(&first) = name.as_bytes().first() else {
        return false;
    };
    if !first.is_ascii() {
        return false;
    }
    let (lo, hi) = ranges[first.to_ascii_lowercase() as usize];
    let limit = (name.len() / 3).max(2);
    lo != usize::MAX && name.len() + limit >= lo && name.len() <= hi + limit
}

pub fn builtin_names() -> impl Iterator<Item = &'static str> {
    BUILTINS.iter().map(|b| b.name)
}

/// Attributes that are never ports.
pub const RESERVED: &[&str] = &["name", "ID", "_autoremap", "_description"];

/// Pre/post-condition scripts, in the order BT.CPP's XML schema lists them.
pub const SCRIPT_ATTRS: &[&str] = &[
    "_skipIf",
    "_successIf",
    "_failureIf",
    "_while",
    "_onSuccess",
    "_onFailure",
    "_post",
    "_onHalted",
];

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LeafKind {
    Action,
    Condition,
}

/// BT.CPP's rule for model (node type) names and port names.
pub fn name_problem(name: &str, is_port: bool) -> Option<String> {
    // Fast path for the common identifier shape: one table lookup a byte, and
    // no early exit (a name is short; the loop stays branch-free).
    const IDENT: [bool; 256] = {
        let mut t = [false; 256];
        let mut b = 0;
        while b < 256 {
            let c = b as u8;
            t[b] = c.is_ascii_alphanumeric() || c == b'_' || c == b'-';
            b += 1;
        }
        t
    };
    if !name.is_empty()
        && name.bytes().fold(true, |ok, b| ok & IDENT[b as usize])
        && !(is_port && name.as_bytes()[0].is_ascii_digit())
    {
        return None;
    }
    if name.is_empty() {
        return Some("the name is empty".into());
    }
    if let Some(c) = name.chars().find(|c| {
        matches!(
            c,
            ' ' | '\t'
                | '\r'
                | '\n'
                | '<'
                | '>'
                | '&'
                | '"'
                | '\''
                | '/'
                | '\\'
                | ':'
                | '*'
                | '?'
                | '|'
                | '.'
        ) || c.is_ascii_control()
    }) {
        return Some(format!("it contains the forbidden character {c:?}"));
    }
    if is_port && name.starts_with(|c: char| c.is_ascii_digit()) {
        return Some("a port name may not start with a digit".into());
    }
    None
}

/// `{key}` names a blackboard entry (`{=}` the entry named like the port).
pub fn blackboard_key(value: &str) -> Option<&str> {
    let v = value.trim();
    v.strip_prefix('{').and_then(|s| s.strip_suffix('}'))
}

/// std::from_chars-style integer: optional '-', digits, nothing else.
pub fn parse_int(s: &str) -> Option<i64> {
    let digits = s.strip_prefix('-').unwrap_or(s);
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    s.parse().ok()
}

pub fn parse_bool(s: &str) -> Option<bool> {
    match s {
        "true" | "True" | "TRUE" | "1" => Some(true),
        "false" | "False" | "FALSE" | "0" => Some(false),
        _ => None,
    }
}

/// BT.CPP's `convertFromString<int>` / `<unsigned>` (4.10 `src/basic_types.cpp`:
/// `ConvertWithBoundCheck`): `std::from_chars` into an `int64_t`, which reads an
/// optional `-` and the digits after it and ignores whatever follows (`"3.5"` is 3,
/// `"0x10"` is 0), then a range check. The error is BT.CPP's.
pub fn convert_int(s: &str, unsigned: bool) -> Result<i64, String> {
    let v = crate::bt::script::value::int_prefix(s)
        .ok_or_else(|| format!("Can't convert string [{s}] to integer"))?;
    let fits = if unsigned {
        u32::try_from(v).is_ok()
    } else {
        i32::try_from(v).is_ok()
    };
    if fits {
        Ok(v)
    } else {
        Err(format!(
            "Value out of bound when converting [{s}] to integer"
        ))
    }
}

/// BT.CPP's `convertFromString<bool>`.
pub fn convert_bool(s: &str) -> Result<bool, String> {
    parse_bool(s).ok_or_else(|| "convertFromString(): invalid bool conversion".to_string())
}

/// Whether XML parsing takes a port value for a blackboard entry before it
/// converts a literal (4.10 `XMLParser::PImpl::createNodeFromXML`): at least three
/// characters, the first `{` and the last `}`, nothing trimmed. `" {n}"` and
/// `"{}"` are literals there, and cannot be numbers.
pub fn is_blackboard_literal(value: &str) -> bool {
    value.len() >= 3 && value.starts_with('{') && value.ends_with('}')
}

/// Checks a literal against a port type as BT.CPP does when it creates the node
/// (a strongly typed port's converter is run on the literal); the error text follows
/// BT.CPP's. `NodeStatus` ports (`else`, `if_empty`) have no converter there and are
/// only read when ticked, so they are `Str` here ([`PortSpec::ty`]).
pub fn check_literal(port: &str, value: &str, ty: PortType) -> Result<(), String> {
    if is_blackboard_literal(value) {
        return Ok(());
    }
    let ok = match ty {
        PortType::Int => convert_int(value, false).is_ok(),
        PortType::UInt => convert_int(value, true).is_ok(),
        PortType::Bool => parse_bool(value).is_some(),
        PortType::Str => true,
    };
    if ok {
        Ok(())
    } else {
        Err(format!(
            "the port with name \"{port}\" and value \"{value}\" can not be converted to {}",
            ty.name()
        ))
    }
}

/// BT.CPP's `isBlackboardPointer` (4.10 `src/tree_node.cpp`), which node
/// constructors use (a Loop's `queue`): spaces around are trimmed, then `{key}`
/// with at least one character inside. The key, trimmed of nothing more.
pub fn blackboard_pointer(value: &str) -> Option<&str> {
    let v = value.trim_matches(' ');
    (v.len() >= 3 && v.starts_with('{') && v.ends_with('}')).then(|| &v[1..v.len() - 1])
}

/// A Loop node's literal `queue` as 4.10's `convertFromString<SharedQueue<T>>`
/// (`decorators/loop_node.h`) converts it when the node is built: split on `;`
/// only (`splitString`, which drops the empty part after a trailing `;`), each
/// part converted as `convertFromString<T>` does; `t` is the type of the `value`
/// port (`Int`, `Real`, `Bool`, `Str`).
pub fn convert_queue(
    t: EntryType,
    s: &str,
) -> Result<std::collections::VecDeque<crate::bt::script::Value>, String> {
    queue_elements(t, s).collect()
}

/// Whether [`convert_queue`] would read `s`, without keeping the elements.
pub fn check_queue(t: EntryType, s: &str) -> Result<(), String> {
    queue_elements(t, s).try_for_each(|e| e.map(drop))
}

fn queue_elements(
    t: EntryType,
    s: &str,
) -> impl Iterator<Item = Result<crate::bt::script::Value, String>> + '_ {
    use crate::bt::script::Value;
    let parts = s.strip_suffix(';').unwrap_or(s);
    parts
        .split(';')
        .take(if s.is_empty() { 0 } else { usize::MAX })
        .map(move |part| {
            Ok(match t {
                EntryType::Int => Value::Int(convert_int(part, false)?),
                EntryType::Real => Value::Real(
                    crate::bt::script::value::real_prefix(part)
                        .ok_or_else(|| format!("Can't convert string [{part}] to double"))?,
                ),
                EntryType::Bool => Value::Int(i64::from(convert_bool(part)?)),
                _ => Value::Str(part.to_string()),
            })
        })
}

#[cfg(test)]
mod tests {
    use super::PortType::{Bool, Int, UInt};
    use super::*;

    #[test]
    fn literals_follow_from_chars_rules() {
        assert!(check_literal("n", "3", Int).is_ok());
        assert!(check_literal("n", "-1", Int).is_ok());
        assert!(check_literal("n", "{n}", Int).is_ok());
        assert!(check_literal("n", "abc", Int)
            .unwrap_err()
            .contains("can not be converted to int"));
        assert!(check_literal("n", "+3", Int).is_err());
        assert!(check_literal("n", " 3", Int).is_err());
        assert!(check_literal("n", "", Int).is_err());
        assert!(check_literal("n", "-", Int).is_err());
        assert!(check_literal("n", "-3", UInt).is_err());
        assert!(check_literal("b", "maybe", Bool).is_err());
        // from_chars reads the leading digits and ignores the rest.
        assert!(check_literal("n", "3 ", Int).is_ok());
        assert!(check_literal("n", "3.5", Int).is_ok());
        assert_eq!(convert_int("3.5", false), Ok(3));
        assert_eq!(convert_int("0x10", false), Ok(0));
        assert_eq!(convert_int("-0", true), Ok(0));
        assert!(check_literal("n", "2147483647", Int).is_ok());
        assert_eq!(
            convert_int("2147483648", false),
            Err("Value out of bound when converting [2147483648] to integer".into())
        );
        assert!(check_literal("n", "4294967295x", UInt).is_ok());
        assert!(check_literal("n", "4294967296", UInt).is_err());
        assert!(check_literal("n", "99999999999999999999", Int).is_err());
        // Only `{…}` exactly is an entry: XML parsing trims nothing.
        assert!(check_literal("n", " {n}", Int).is_err());
        assert!(check_literal("n", "{}", Int).is_err());
        assert!(check_literal("n", "{=}", Int).is_ok());
    }

    #[test]
    fn name_rules() {
        assert!(name_problem("PutOneStrawberryInBlender", false).is_none());
        assert!(name_problem("Fraise_à_mettre", false).is_none());
        assert!(name_problem("has space", false).is_some());
        assert!(name_problem("a.b", false).is_some());
        assert!(name_problem("1port", true).is_some());
        assert!(name_problem("1model", false).is_none());
    }

    #[test]
    fn selector_is_an_alias_of_fallback() {
        assert_eq!(builtin("Selector").unwrap().name, "Fallback");
        assert_eq!(builtin("SequenceStar").unwrap().name, "SequenceWithMemory");
        for b in BUILTINS {
            assert!(std::ptr::eq(builtin(b.name).unwrap(), b), "{}", b.name);
        }
        for miss in [
            "",
            "S",
            "Sequence2",
            "sequence",
            "AlwaysSuccesss",
            "Switch7",
        ] {
            assert!(builtin(miss).is_none(), "{miss}");
        }
        assert!(builtin("Switch").is_none());
        assert!(builtin("RetryUntilSuccesful").is_none());
    }
}
