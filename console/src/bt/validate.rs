//! BT.CPP's load-time rules, and the tick-time ones it would only hit later, checked
//! on a [`Document`] before anything runs. Every finding names file:line:column;
//! all findings of a file are reported, not just the first.

use super::classify::{classify, NodeClass};
use super::diagnostics::{did_you_mean, Diagnostic};
use super::known_leaves::KnownLeaves;
use super::model::{Document, ExplicitTag, Node, NodeForm, TreeDef};
use super::schema::{self, Category, SCRIPT_ATTRS};
use super::Span;
use std::collections::{BTreeMap, HashMap, HashSet};

/// A tree whose SubTrees expand to more nodes than this is refused: a few nested
/// SubTrees used twice each would otherwise build an exponential tree.
pub const MAX_EXPANDED_NODES: usize = 1_000_000;

/// SubTrees chain trees of up to 256 levels each; the engine recurses once per
/// level, so the expanded depth is bounded too.
pub const MAX_EXPANDED_DEPTH: usize = 1024;

/// What building the expanded tree copies, every instance counted: IDs and
/// attributes, and a value per element of a literal Loop queue. Few nodes with
/// long attributes, used many times, would otherwise pass the node bound.
pub const MAX_EXPANDED_BYTES: usize = 64 << 20;

#[derive(Debug, Clone, Default)]
pub struct Options<'a> {
    /// When set, leaf IDs not listed (nor declared in `<TreeNodesModel>`) are errors.
    pub known_leaves: Option<&'a KnownLeaves>,
}

#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct Summary {
    pub trees: usize,
    /// Node elements in all trees (SubTree calls counted once, not expanded).
    pub nodes: usize,
    pub leaves: usize,
    pub main_tree: Option<String>,
    /// Nodes of the main tree with SubTrees expanded: what the engine builds.
    pub expanded_nodes: usize,
}

#[derive(Debug, Clone, Default)]
pub struct Report {
    pub diagnostics: Vec<Diagnostic>,
    pub summary: Summary,
}

impl Report {
    pub fn has_errors(&self) -> bool {
        self.diagnostics.iter().any(Diagnostic::is_error)
    }

    pub fn errors(&self) -> impl Iterator<Item = &Diagnostic> {
        self.diagnostics.iter().filter(|d| d.is_error())
    }
}

pub fn validate(doc: &Document, opts: &Options<'_>) -> Report {
    let mut v = Validator {
        doc,
        opts,
        out: Vec::new(),
        summary: Summary::default(),
        hint_cache: HashMap::new(),
        script_cache: Default::default(),
        known_cache: None,
        hints: 0,
        selectors: Vec::new(),
        in_file: None,
        any_key: false,
    };
    v.document();
    let mut diagnostics = v.out;
    diagnostics.sort_by_key(|d| (d.span, d.severity));
    diagnostics.dedup();
    Report {
        diagnostics,
        summary: v.summary,
    }
}

struct Validator<'a> {
    doc: &'a Document,
    opts: &'a Options<'a>,
    out: Vec<Diagnostic>,
    summary: Summary,
    /// Leaf ID → "did you mean" against built-ins; big flat trees repeat IDs.
    hint_cache: HashMap<String, String>,
    /// Scripts parsed so far and their syntax error, if any (a seeded fast
    /// hash: SipHash of each `_skipIf` was a third of a scripted leaf's check).
    script_cache: foldhash::HashMap<&'a str, Option<crate::bt::script::SyntaxError>>,
    /// Every name a leaf may have, built once for "did you mean" (it used to
    /// be rebuilt for each unknown node).
    known_cache: Option<Vec<&'a str>>,
    /// Unknown nodes given a "did you mean" so far: past `MAX_HINTS` the
    /// errors come without one (each costs a comparison with every name).
    hints: usize,
    /// Uses of the Selector alias, reported once per file.
    selectors: Vec<Span>,
    /// The included file of the tree being walked, if it came from one.
    in_file: Option<&'a str>,
    /// Some attribute of some node is a `{key}`: only then can ports declare
    /// entries of conflicting types.
    any_key: bool,
}

/// Unknown nodes that get a "did you mean" hint; the rest are listed without.
const MAX_HINTS: usize = 200;

impl<'a> Validator<'a> {
    /// The file a finding is in: an included tree's own while it is walked.
    fn file(&self) -> &'a str {
        self.in_file.unwrap_or(&self.doc.file)
    }

    fn error(&mut self, span: Span, msg: impl Into<String>) {
        self.out.push(Diagnostic::error(self.file(), span, msg));
    }

    fn warn(&mut self, span: Span, msg: impl Into<String>) {
        self.out.push(Diagnostic::warning(self.file(), span, msg));
    }

    fn known_names(&self) -> Vec<&'a str> {
        let mut known: Vec<&str> = schema::builtin_names().collect();
        known.push(schema::SELECTOR_ALIAS);
        if let Some(k) = self.opts.known_leaves {
            known.extend(k.names());
        }
        known.extend(
            self.doc
                .models
                .iter()
                .flat_map(|m| m.entries.iter().map(|e| e.id.as_str())),
        );
        known
    }

    fn builtin_hint(&mut self, id: &str) -> String {
        // Most leaf IDs are nowhere near a built-in name: skip them without hashing.
        if !schema::may_be_near_builtin(id) {
            return String::new();
        }
        if let Some(h) = self.hint_cache.get(id) {
            return h.clone();
        }
        let h = did_you_mean(id, schema::builtin_names().chain([schema::SELECTOR_ALIAS]));
        self.hint_cache.insert(id.to_string(), h.clone());
        h
    }

    fn document(&mut self) {
        let doc = self.doc;
        match doc.root_attr("BTCPP_format") {
            None => self.warn(
                doc.root_span,
                "<root> has no BTCPP_format attribute: BT.CPP 4 loads it with the warning \"Please check if your XML is compatible with version 4.x of BT.CPP\" (bt fmt --upgrade rewrites a v3 tree)",
            ),
            Some(a) if a.value != "4" => self.warn(
                a.span,
                format!(
                    "BTCPP_format is \"{}\"; this console reads version 4 trees",
                    a.value
                ),
            ),
            Some(_) => {}
        }
        for a in &doc.root_attrs {
            if a.key != "BTCPP_format" && a.key != "main_tree_to_execute" {
                self.warn(a.span, format!("attribute {} of <root> is ignored", a.key));
            }
        }
        for inc in doc.includes.iter().filter(|i| !i.resolved) {
            self.error(
                inc.span,
                "<include> is read relative to its file: load this tree from a file (bt check FILE)",
            );
        }
        let own: Vec<_> = doc.models.iter().filter(|m| m.file.is_none()).collect();
        if own.len() > 1 {
            self.error(own[1].span, "only one <TreeNodesModel> is allowed per file");
        }
        self.models();
        self.trees();
        if let Some(&first) = self.selectors.first() {
            let n = self.selectors.len();
            self.warn(
                first,
                format!(
                    "Selector ({n} use{}) is accepted as an alias of Fallback; BT.CPP 4 itself rejects it (`bt fmt --btcpp` writes Fallback)",
                    if n == 1 { "" } else { "s" }
                ),
            );
        }
        self.main_tree();
        self.recursion_and_size();
        if self.any_key && !self.out.iter().any(Diagnostic::is_error) {
            self.port_entry_types();
        }
    }

    /// The entries `{key}` ports declare when BT.CPP creates the main tree, typed
    /// as the ports are: a port that would give an entry a second strong type
    /// fails the creation. Walked as the engine builds it (SubTrees expanded, each
    /// with its blackboard scope), after the other checks passed (so the walk is
    /// bounded).
    fn port_entry_types(&mut self) {
        let doc = self.doc;
        let Some(main) = doc.main_tree() else { return };
        let mut bb = crate::bt::blackboard::Blackboard::new();
        let file = main.file.as_deref().unwrap_or(&doc.file);
        for root in &main.children {
            if let Err(d) = self.entry_types_in(root, &mut bb, 0, file) {
                self.out.push(d);
                return;
            }
        }
    }

    fn entry_types_in(
        &self,
        node: &'a Node,
        bb: &mut crate::bt::blackboard::Blackboard,
        scope: usize,
        file: &'a str,
    ) -> Result<(), Diagnostic> {
        use crate::bt::blackboard::{declare_port_entries, subtree_scope};
        let class = classify(self.doc, node, self.opts.known_leaves);
        declare_port_entries(bb, node, &class, scope)
            .map_err(|(span, msg)| Diagnostic::error(file, span, msg))?;
        if let NodeClass::SubTree = class {
            let Some(tree) = self.doc.tree(&node.id) else {
                return Ok(());
            };
            let inner = subtree_scope(bb, self.doc, node, scope);
            let tree_file = tree.file.as_deref().unwrap_or(&self.doc.file);
            for root in &tree.children {
                self.entry_types_in(root, bb, inner, tree_file)?;
            }
            return Ok(());
        }
        for c in &node.children {
            self.entry_types_in(c, bb, scope, file)?;
        }
        Ok(())
    }

    fn models(&mut self) {
        let mut seen: HashMap<&str, Span> = HashMap::new();
        for entry in self.doc.models.iter().flat_map(|m| m.entries.iter()) {
            if let Some(first) = seen.insert(&entry.id, entry.span) {
                self.error(
                    entry.span,
                    format!(
                        "{} is declared twice in <TreeNodesModel> (first at {first})",
                        entry.id
                    ),
                );
            }
            if let Some(problem) = schema::name_problem(&entry.id, false) {
                self.error(
                    entry.span,
                    format!("invalid node ID \"{}\": {problem}", entry.id),
                );
            }
            if let Some(b) = schema::builtin(&entry.id) {
                self.error(
                    entry.span,
                    format!(
                        "{} is a built-in node and cannot be redeclared in <TreeNodesModel>",
                        b.name
                    ),
                );
            }
            for port in &entry.ports {
                if let Some(problem) = schema::name_problem(&port.name, true) {
                    self.error(
                        port.span,
                        format!(
                            "invalid port name \"{}\" of {}: {problem}",
                            port.name, entry.id
                        ),
                    );
                }
            }
        }
    }

    fn trees(&mut self) {
        let doc = self.doc;
        let several = doc.trees.len() > 1;
        let mut seen: HashMap<&str, Span> = HashMap::new();
        self.summary.trees = doc.trees.len();
        if doc.trees.is_empty() {
            self.error(doc.root_span, "the file has no <BehaviorTree>");
        }
        for tree in &doc.trees {
            self.in_file = tree.file.as_deref();
            match &tree.id {
                None if several => self.error(
                    tree.span,
                    "<BehaviorTree> needs an ID when the file holds several trees",
                ),
                None => {}
                Some(id) => {
                    if let Some(first) = seen.insert(id, tree.id_span) {
                        self.error(
                            tree.id_span,
                            format!("a tree with ID '{id}' is already defined at {first}"),
                        );
                    }
                    if let Some(problem) = schema::name_problem(id, false) {
                        self.error(tree.id_span, format!("invalid tree ID \"{id}\": {problem}"));
                    } else if id == "Root" || id == "root" {
                        self.error(tree.id_span, format!("the tree ID '{id}' is reserved"));
                    } else if schema::builtin(id).is_some() {
                        self.error(
                            tree.id_span,
                            format!("the tree ID '{id}' is the name of a built-in node"),
                        );
                    }
                }
            }
            if tree.children.len() != 1 {
                let id = tree.id.as_deref().unwrap_or("");
                self.error(
                    tree.span,
                    format!("the tag <BehaviorTree> with ID '{id}' must have exactly 1 child"),
                );
            }
            self.in_file = tree.file.as_deref();
            for root in &tree.children {
                self.node(root);
            }
            self.in_file = None;
        }
    }

    fn main_tree(&mut self) {
        let doc = self.doc;
        match doc.root_attr("main_tree_to_execute") {
            Some(a) if doc.tree(&a.value).is_none() => {
                let ids = doc.trees.iter().filter_map(|t| t.id.as_deref());
                let hint = did_you_mean(&a.value, ids);
                let msg = format!("main_tree_to_execute names '{}', which is not a tree of this file{hint}", a.value);
                self.error(a.span, msg);
            }
            Some(_) => {}
            None if doc.trees.len() > 1 => self.error(
                doc.root_span,
                "[main_tree_to_execute] was not specified correctly: the file holds several trees, name the one to run",
            ),
            None => {}
        }
        self.summary.main_tree = doc.main_tree().and_then(|t| t.id.clone());
    }

    fn node(&mut self, node: &'a Node) {
        self.summary.nodes += 1;
        let class = classify(self.doc, node, self.opts.known_leaves);
        if node.form != NodeForm::Compact && node.id.is_empty() {
            self.error(node.span, format!("<{}> needs an ID attribute", node.tag()));
        } else {
            match class {
                NodeClass::Builtin(b) => self.builtin(node, b),
                NodeClass::SubTree => self.subtree(node),
                NodeClass::Leaf { kind, declared } => self.leaf(node, kind, declared),
            }
        }
        // A SubTree's literal ports and SetBlackboard's value become blackboard values.
        let stored = match class {
            NodeClass::SubTree => true,
            NodeClass::Builtin(b) => b.name == "SetBlackboard",
            NodeClass::Leaf { .. } => false,
        };
        for a in node.attrs.iter().filter(|_| stored) {
            let max = crate::bt::script::MAX_VALUE_BYTES;
            if a.value.len() > max && schema::blackboard_key(&a.value).is_none() {
                self.error(
                    a.span,
                    format!(
                        "{} is {} bytes; a blackboard value holds at most {max} bytes (16 MiB)",
                        a.key,
                        a.value.len()
                    ),
                );
            }
        }
        if node.form == NodeForm::Compact {
            if let Some(a) = node.attr("ID") {
                let hint = schema::v3_hint(&node.id)
                    .map(|h| format!(" ({h})"))
                    .unwrap_or_default();
                self.error(
                    a.span,
                    format!("an ID attribute on the compact form <{}>: write <Action ID=\"..\"/> or drop it{hint}", node.id),
                );
            }
        }
        for a in &node.attrs {
            self.any_key |= schema::blackboard_key(&a.value).is_some();
            if SCRIPT_ATTRS.contains(&a.key.as_str()) {
                self.script(a);
            } else if a.key == "__shared_blackboard" {
                self.error(
                    a.span,
                    "__shared_blackboard is BT.CPP v3 syntax: use _autoremap=\"true\" on <SubTree>",
                );
            }
        }
        if let NodeClass::Builtin(b) = class {
            self.parallel_thresholds(node, b);
            if b.name == "ReactiveSequence" {
                self.reactive_async_children(node);
            }
        }
        self.duplicate_subtree_names(node);
        for child in &node.children {
            self.node(child);
        }
    }

    /// A script attribute must parse (BT.CPP parses them when it builds the tree).
    /// Each distinct script is parsed once (a tree repeats its conditions).
    fn script(&mut self, a: &'a super::Attr) {
        let result = match self.script_cache.get(a.value.as_str()) {
            Some(r) => r.clone(),
            None => {
                let r = crate::bt::script::Script::parse(&a.value).err();
                self.script_cache.insert(&a.value, r.clone());
                r
            }
        };
        if let Some(e) = result {
            let span = a.span_at(e.offset);
            self.error(span, format!("{}: {}", a.key, e.message));
        }
    }

    /// `code` and `if` are parsed when the tree is built. An empty one loads, as in
    /// BT.CPP: a no-op for Script, an error when ScriptCondition or Precondition ticks.
    fn script_port(&mut self, node: &'a Node, b: &schema::Builtin) {
        let port = match b.name {
            "Script" | "ScriptCondition" => "code",
            "Precondition" => "if",
            _ => return,
        };
        let Some(a) = node.attr(port) else { return };
        if schema::blackboard_key(&a.value).is_some() {
            self.error(
                a.span,
                format!("{port} must be written in the attribute: moa-console parses scripts when it loads the tree, not from the blackboard"),
            );
        } else if !a.value.is_empty() {
            self.script(a);
        }
    }

    /// What BT.CPP's node constructors read, so that a tree without it is refused
    /// when it is created, with BT.CPP's messages (4.10: `ScriptNode` and
    /// `ScriptCondition::loadExecutor`, `PreconditionNode::loadExecutor`,
    /// `EntryUpdatedAction` / `EntryUpdatedDecorator`, and `LoopNode`, which reads
    /// `queue` raw and converts a literal one there and then).
    fn constructor_ports(&mut self, node: &'a Node, b: &schema::Builtin) {
        let missing = match b.name {
            "Script" | "ScriptCondition" if node.attr("code").is_none() => {
                format!("Missing port [code] in {}", b.name)
            }
            "Precondition" if node.attr("if").is_none() => {
                "Missing parameter [if] in Precondition".to_string()
            }
            "WasEntryUpdated" | "SkipUnlessUpdated" | "WaitValueUpdate"
                if node.attr_value("entry").is_none_or(str::is_empty) =>
            {
                // BT.CPP names the instance.
                let name = node.attr_value("name").unwrap_or(&node.id);
                format!("Missing port 'entry' in {name}")
            }
            "LoopInt" | "LoopBool" | "LoopDouble" | "LoopString" => {
                let Some(a) = node.attr("queue") else {
                    let msg = format!("[queue] not found: {} needs its port queue", b.name);
                    self.error(node.span, msg);
                    return;
                };
                if schema::blackboard_pointer(&a.value).is_none() {
                    let t = b.entry_type("value");
                    if let Err(e) = schema::check_queue(t, &a.value) {
                        self.error(
                            a.span,
                            format!(
                                "the port with name \"queue\" and value \"{}\" can not be converted to a queue of {}: {e}",
                                a.value,
                                t.name()
                            ),
                        );
                    }
                }
                return;
            }
            _ => return,
        };
        self.error(node.span, missing);
    }

    fn builtin(&mut self, node: &'a Node, b: &'static schema::Builtin) {
        self.script_port(node, b);
        self.constructor_ports(node, b);
        if node.id == schema::SELECTOR_ALIAS {
            self.selectors.push(node.id_span);
        }
        if let Some((v3, v4)) = schema::V3_ALIASES.iter().find(|(v3, _)| *v3 == node.id) {
            self.warn(
                node.id_span,
                format!("{v3} is BT.CPP v3's name of {v4}; BT.CPP 4 still accepts it (bt fmt --upgrade renames it)"),
            );
        }
        if let NodeForm::Explicit(tag) = node.form {
            let expected = match b.category {
                Category::Control => ExplicitTag::Control,
                Category::Decorator => ExplicitTag::Decorator,
                Category::Leaf(_) => ExplicitTag::Action,
            };
            if tag != expected
                && !(tag == ExplicitTag::Condition && matches!(b.category, Category::Leaf(_)))
            {
                self.warn(
                    node.span,
                    format!(
                        "<{}> with the built-in {} ID: BT.CPP builds a {} by ID",
                        tag.as_str(),
                        b.name,
                        b.name
                    ),
                );
            }
        }
        let n = node.children.len();
        if !b.load_children.accepts(n) {
            if matches!(b.category, Category::Leaf(_)) {
                self.error(
                    node.span,
                    format!("the node '{}' must not have any child", node.id),
                );
            } else {
                self.error(
                    node.span,
                    format!("the node '{}' {}", node.id, b.load_children.describe()),
                );
            }
        } else if let Some(rule) = b.tick_children {
            if !rule.accepts(n) {
                self.error(
                    node.span,
                    format!(
                        "the node '{}' {} (BT.CPP only reports this when it is ticked)",
                        node.id,
                        rule.describe()
                    ),
                );
            }
        }
        for a in &node.attrs {
            if self.reserved_attr(node, a) {
                continue;
            }
            match b.port(&a.key) {
                Some(port) => {
                    if let Err(e) = schema::check_literal(&a.key, &a.value, port.ty()) {
                        self.error(a.span, e);
                    }
                }
                None => {
                    let hint = did_you_mean(&a.key, b.ports.iter().map(|p| p.name));
                    self.error(
                        a.span,
                        format!(
                            "a port with name [{}] is found in the XML (<{}>) but not in the providedPorts() of its registered node type{hint}",
                            a.key,
                            node.tag()
                        ),
                    );
                }
            }
        }
        for port in b.ports.iter().filter(|p| p.required()) {
            if node.attr(port.name).is_none() {
                self.error(
                    node.span,
                    format!("the node '{}' needs the port {} (BT.CPP: \"Missing parameter [{}]\" on the first tick)", node.id, port.name, port.name),
                );
            }
        }
    }

    /// Attributes that are not ports (reported elsewhere when misused); `_autoremap`
    /// outside a SubTree is reported here.
    fn reserved_attr(&mut self, node: &Node, a: &super::Attr) -> bool {
        let key = a.key.as_str();
        let reserved = schema::RESERVED.contains(&key) || SCRIPT_ATTRS.contains(&key);
        if key == "_autoremap" {
            self.error(
                a.span,
                format!(
                    "_autoremap only applies to <SubTree>, not to <{}>",
                    node.tag()
                ),
            );
        }
        reserved
    }

    /// BT.CPP's load-time rule: two AsyncSequence children of one ReactiveSequence
    /// would both stay RUNNING and fight over the ticks.
    fn reactive_async_children(&mut self, node: &Node) {
        if node
            .children
            .iter()
            .filter(|c| c.id == "AsyncSequence")
            .count()
            > 1
        {
            self.error(
                node.span,
                "a ReactiveSequence cannot have more than one async child (AsyncSequence)",
            );
        }
    }

    fn parallel_thresholds(&mut self, node: &Node, b: &schema::Builtin) {
        let n = node.children.len() as i64;
        if n == 0 {
            return;
        }
        let lit = |k: &str, default: i64| match node.attr_value(k) {
            None => Some(default),
            Some(v) => schema::convert_int(v, false).ok(),
        };
        let resolve = |t: i64| if t < 0 { (n + t + 1).max(0) } else { t };
        match b.name {
            "Parallel" => {
                if let Some(s) = lit("success_count", -1) {
                    if resolve(s) > n {
                        self.error(node.span, format!("Parallel needs {} successes but has {n} children: it can never succeed", resolve(s)));
                    }
                }
                if let Some(f) = lit("failure_count", 1) {
                    if resolve(f) > n {
                        self.error(node.span, format!("Parallel needs {} failures but has {n} children: it can never fail", resolve(f)));
                    }
                }
            }
            "ParallelAll" => {
                if let Some(f) = lit("max_failures", 1) {
                    if resolve(f) > n {
                        self.error(node.span, format!("ParallelAll max_failures is {} but it has {n} children: it can never fail", resolve(f)));
                    }
                }
            }
            _ => {}
        }
    }

    fn duplicate_subtree_names(&mut self, node: &Node) {
        let mut names: HashMap<&str, Span> = HashMap::new();
        for c in &node.children {
            if c.form != NodeForm::Explicit(ExplicitTag::SubTree) {
                continue;
            }
            if let Some(name) = c.attr_value("name") {
                if let Some(first) = names.insert(name, c.span) {
                    self.error(c.span, format!("two SubTrees named '{name}' under the same parent (the first at {first})"));
                }
            }
        }
    }

    fn subtree(&mut self, node: &Node) {
        if !node.children.is_empty() {
            self.error(node.span, "the node 'SubTree' must not have any child");
        }
        let Some(target) = self.doc.tree(&node.id) else {
            let hint = did_you_mean(
                &node.id,
                self.doc.trees.iter().filter_map(|t| t.id.as_deref()),
            );
            self.error(
                node.id_span,
                format!("SubTree '{}' is not a tree of this file{hint}", node.id),
            );
            return;
        };
        let _ = target;
        let mut autoremap = false;
        for a in &node.attrs {
            match a.key.as_str() {
                "_autoremap" => match schema::parse_bool(&a.value) {
                    Some(v) => autoremap = v,
                    None => self.error(
                        a.span,
                        format!("_autoremap must be true or false, not \"{}\"", a.value),
                    ),
                },
                "name" | "_description" => {}
                k if SCRIPT_ATTRS.contains(&k) => {}
                k => {
                    if let Some(problem) = schema::name_problem(k, true) {
                        self.error(a.span, format!("invalid port name \"{k}\": {problem}"));
                    }
                }
            }
        }
        if let Some(model) = self
            .doc
            .model_entry(&node.id)
            .filter(|m| m.kind == ExplicitTag::SubTree)
        {
            for port in &model.ports {
                if port.default.is_none() && node.attr(&port.name).is_none() && !autoremap {
                    self.error(
                        node.span,
                        format!("SubTree '{}' needs its port '{}' (declared without default in <TreeNodesModel>)", node.id, port.name),
                    );
                }
            }
        }
    }

    fn leaf(&mut self, node: &Node, kind: schema::LeafKind, declared: bool) {
        self.summary.leaves += 1;
        if let Some(problem) = schema::name_problem(&node.id, false) {
            self.error(
                node.id_span,
                format!("invalid node ID \"{}\": {problem}", node.id),
            );
        }
        if !node.children.is_empty() || (self.opts.known_leaves.is_some() && !declared) {
            let hint = if let Some(h) = schema::v3_hint(&node.id) {
                format!(": {h}")
            } else if self.hints < MAX_HINTS {
                self.hints += 1;
                if self.known_cache.is_none() {
                    self.known_cache = Some(self.known_names());
                }
                did_you_mean(&node.id, self.known_cache.iter().flatten().copied())
            } else {
                String::new()
            };
            self.error(
                node.id_span,
                format!("Node not recognized: {}{hint}", node.id),
            );
            if !node.children.is_empty() {
                return;
            }
        } else if !declared {
            let hint = self.builtin_hint(&node.id);
            if !hint.is_empty() {
                self.warn(
                    node.id_span,
                    format!("{} is taken as a leaf to bind later{hint}", node.id),
                );
            }
        }
        if let NodeForm::Explicit(tag) = node.form {
            let tag_kind = match tag {
                ExplicitTag::Condition => Some(schema::LeafKind::Condition),
                ExplicitTag::Action => Some(schema::LeafKind::Action),
                _ => None,
            };
            if tag_kind.is_some_and(|t| t != kind) {
                self.warn(
                    node.span,
                    format!(
                        "<{}> of {}, which is declared as {:?}: the declaration wins",
                        tag.as_str(),
                        node.id,
                        kind
                    ),
                );
            }
        }
        let model = self.doc.model_entry(&node.id);
        for a in &node.attrs {
            if self.reserved_attr(node, a) {
                continue;
            }
            if let Some(problem) = schema::name_problem(&a.key, true) {
                self.error(
                    a.span,
                    format!("invalid port name \"{}\": {problem}", a.key),
                );
            }
            if let Some(m) = model {
                if !m.ports.iter().any(|p| p.name == a.key) {
                    let hint = did_you_mean(&a.key, m.ports.iter().map(|p| p.name.as_str()));
                    self.error(
                        a.span,
                        format!("a port with name [{}] is found in the XML (<{}>) but not in the <TreeNodesModel> of {}{hint}", a.key, node.tag(), node.id),
                    );
                }
            }
        }
    }

    /// SubTree cycles, and the size of the main tree once SubTrees are expanded.
    fn recursion_and_size(&mut self) {
        let doc = self.doc;
        // tree id → SubTree calls inside it (target id, span)
        let mut calls: BTreeMap<&str, Vec<(&str, Span)>> = BTreeMap::new();
        for tree in &doc.trees {
            let Some(id) = tree.id.as_deref() else {
                continue;
            };
            let mut v = Vec::new();
            for root in &tree.children {
                collect_calls(root, &mut v);
            }
            calls.insert(id, v);
        }
        // Iterative DFS with colours; each cycle is reported once at the call closing it.
        let mut state: HashMap<&str, u8> = HashMap::new(); // 1 = on stack, 2 = done
        let mut reported = HashSet::new();
        for &start in calls.keys() {
            if state.contains_key(start) {
                continue;
            }
            let mut stack: Vec<(&str, usize)> = vec![(start, 0)];
            state.insert(start, 1);
            while let Some(&mut (tree, ref mut i)) = stack.last_mut() {
                let edges = calls.get(tree).map(Vec::as_slice).unwrap_or(&[]);
                if *i >= edges.len() {
                    state.insert(tree, 2);
                    stack.pop();
                    continue;
                }
                let (target, span) = edges[*i];
                *i += 1;
                match state.get(target) {
                    Some(1) if reported.insert((tree, target)) => {
                        let pos = stack.iter().position(|(t, _)| *t == target).unwrap_or(0);
                        let mut path: Vec<&str> = stack[pos..].iter().map(|(t, _)| *t).collect();
                        path.push(target);
                        self.error(span, format!("recursive SubTree: {}", path.join(" → ")));
                    }
                    Some(_) => {}
                    None if calls.contains_key(target) => {
                        state.insert(target, 1);
                        stack.push((target, 0));
                    }
                    None => {}
                }
            }
        }
        if self
            .out
            .iter()
            .any(|d| d.is_error() && d.message.starts_with("recursive SubTree"))
        {
            return;
        }
        if let Some(main) = doc.main_tree() {
            let per_tree = expanded_per_tree(doc);
            let Expanded {
                nodes: size,
                depth,
                bytes,
            } = expanded_roots(doc, &main.children, &per_tree);
            self.summary.expanded_nodes = size;
            if depth > MAX_EXPANDED_DEPTH {
                self.error(
                    main.span,
                    format!("the main tree nests {depth} levels deep through its SubTrees; the limit is {MAX_EXPANDED_DEPTH}"),
                );
            }
            if size > MAX_EXPANDED_NODES {
                self.error(
                    main.span,
                    format!("the main tree expands to {size} nodes through its SubTrees; the limit is {MAX_EXPANDED_NODES}"),
                );
            }
            if bytes > MAX_EXPANDED_BYTES {
                self.error(
                    main.span,
                    format!("building the main tree, its SubTrees expanded, copies {bytes} bytes of attributes and Loop queue elements; the limit is {MAX_EXPANDED_BYTES} (64 MiB)"),
                );
            }
        }
    }
}

fn collect_calls<'d>(node: &'d Node, out: &mut Vec<(&'d str, Span)>) {
    if node.form == NodeForm::Explicit(ExplicitTag::SubTree) {
        out.push((&node.id, node.id_span));
    }
    for c in &node.children {
        collect_calls(c, out);
    }
}

/// A tree with its SubTrees expanded (saturating sums).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Expanded {
    pub nodes: usize,
    pub depth: usize,
    /// What building it copies ([`MAX_EXPANDED_BYTES`]).
    pub bytes: usize,
}

/// Per tree, by ID: its node count with SubTrees expanded, its depth and what
/// building it copies, the children of its `<BehaviorTree>` counted. Trees are done callees
/// first, with an explicit stack over the call graph, so that a long chain of
/// SubTrees costs no stack (recursion stays within one tree, whose nesting the
/// reader bounds); a call back into a tree being done (a cycle, reported
/// elsewhere) counts as empty.
pub fn expanded_per_tree(doc: &Document) -> HashMap<&str, Expanded> {
    let index: HashMap<&str, &TreeDef> = doc
        .trees
        .iter()
        .filter_map(|t| t.id.as_deref().map(|id| (id, t)))
        .collect();
    let mut done: HashMap<&str, Expanded> = HashMap::with_capacity(index.len());
    let mut open: std::collections::HashSet<&str> = std::collections::HashSet::new();
    for &root in index.keys() {
        let mut stack: Vec<(&str, bool)> = vec![(root, false)];
        while let Some((t, callees_done)) = stack.pop() {
            if done.contains_key(t) {
                continue;
            }
            let Some(def) = index.get(t) else {
                done.insert(t, Expanded::default());
                continue;
            };
            if !callees_done {
                if !open.insert(t) {
                    continue;
                }
                stack.push((t, true));
                let mut calls = Vec::new();
                for r in &def.children {
                    collect_calls(r, &mut calls);
                }
                for (c, _) in calls {
                    if !done.contains_key(c) && !open.contains(c) {
                        stack.push((c, false));
                    }
                }
                continue;
            }
            let e = expanded_roots(doc, &def.children, &done);
            open.remove(t);
            done.insert(t, e);
        }
    }
    done
}

/// The children of a `<BehaviorTree>` expanded: their sizes and bytes summed,
/// the deepest's depth.
fn expanded_roots(doc: &Document, roots: &[Node], per_tree: &HashMap<&str, Expanded>) -> Expanded {
    roots
        .iter()
        .map(|r| expanded_within(doc, r, per_tree))
        .fold(Expanded::default(), |a, e| Expanded {
            nodes: a.nodes.saturating_add(e.nodes),
            depth: a.depth.max(e.depth),
            bytes: a.bytes.saturating_add(e.bytes),
        })
}

/// `node` expanded (its size, depth and what building it copies), its
/// SubTrees' from `per_tree`: one walk for the three.
fn expanded_within(doc: &Document, node: &Node, per_tree: &HashMap<&str, Expanded>) -> Expanded {
    let own = own_bytes(node);
    if node.form == NodeForm::Explicit(ExplicitTag::SubTree) {
        let callee = per_tree.get(node.id.as_str()).copied().unwrap_or_default();
        // The model's defaults of ports it does not set are copied into its scope.
        let defaults = doc.model_entry(&node.id).map_or(0, |m| {
            m.ports
                .iter()
                .filter(|p| node.attr(&p.name).is_none())
                .filter_map(|p| p.default.as_ref().map(|d| p.name.len() + d.len()))
                .fold(0, usize::saturating_add)
        });
        return Expanded {
            nodes: 1usize.saturating_add(callee.nodes),
            depth: 1usize.saturating_add(callee.depth),
            bytes: own.saturating_add(defaults).saturating_add(callee.bytes),
        };
    }
    let mut e = Expanded {
        nodes: 1,
        depth: 0,
        bytes: own,
    };
    for c in &node.children {
        let x = expanded_within(doc, c, per_tree);
        e.nodes = e.nodes.saturating_add(x.nodes);
        e.depth = e.depth.max(x.depth);
        e.bytes = e.bytes.saturating_add(x.bytes);
    }
    e.depth += 1;
    e
}

/// What building one instance of `node` copies: its ID and attributes, and a
/// value per element of a literal Loop queue (parsed for every instance).
fn own_bytes(node: &Node) -> usize {
    let attrs = node
        .attrs
        .iter()
        .map(|a| a.key.len() + a.value.len())
        .fold(node.id.len(), usize::saturating_add);
    let queue = match node
        .id
        .starts_with("Loop")
        .then(|| node.attr_value("queue"))
    {
        Some(Some(q)) if schema::blackboard_key(q).is_none() => {
            let elements = q.strip_suffix(';').unwrap_or(q).matches(';').count() + 1;
            elements.saturating_mul(std::mem::size_of::<crate::bt::script::Value>())
        }
        _ => 0,
    };
    attrs.saturating_add(queue)
}
