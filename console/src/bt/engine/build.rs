//! Document → [`Tree`]: validation first, then SubTrees expanded in place, uids in
//! depth-first pre-order from 1 (as BT.CPP numbers them), ports parsed once.

use super::blackboard::Blackboard;
use super::clock::{Clock, SystemClock};
use super::leaf::{LeafFactory, LeafSpec};
use super::scripted::{LoopKind, LoopQueue, LoopRt};
use super::{Category, Conditions, NodeInfo, NodeRt, Param, State, Status, Tag, Tree, NO_SCRIPT};
use crate::bt::classify::{classify, NodeClass};
use crate::bt::diagnostics::Diagnostic;
use crate::bt::known_leaves::KnownLeaves;
use crate::bt::model::{Document, Node, NodeForm};
use crate::bt::schema::{self, blackboard_key, Builtin, LeafKind};
use crate::bt::script::Script;
use crate::bt::validate::{self, Report};
use crate::bt::Span;

pub struct BuildOptions<'a> {
    pub known_leaves: Option<&'a KnownLeaves>,
    pub clock: Box<dyn Clock>,
}

impl Default for BuildOptions<'_> {
    fn default() -> Self {
        BuildOptions {
            known_leaves: None,
            clock: Box::new(SystemClock::new()),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error("{}", .0.iter().filter(|d| d.is_error()).map(|d| d.to_string()).collect::<Vec<_>>().join("\n"))]
    Invalid(Vec<Diagnostic>),
    #[error("{file}: no tree to execute (name one with main_tree_to_execute)")]
    NoMainTree { file: String },
    #[error("{file}:{span}: {id} is not supported by this engine yet")]
    Unsupported {
        file: String,
        span: Span,
        id: String,
    },
    #[error("{file}:{span}: {message}")]
    Script {
        file: String,
        span: Span,
        message: String,
    },
    #[error("{file}:{span}: cannot create leaf {id}: {message}")]
    Leaf {
        file: String,
        span: Span,
        id: String,
        message: String,
    },
}

/// Validates `doc` and builds its main tree; leaves come from `factory`.
/// Returns the tree and the validation report (warnings included).
pub fn build_tree(
    doc: &Document,
    factory: &mut dyn LeafFactory,
    opts: BuildOptions<'_>,
) -> Result<(Tree, Report), BuildError> {
    let report = validate::validate(
        doc,
        &validate::Options {
            known_leaves: opts.known_leaves,
        },
    );
    if report.has_errors() {
        return Err(BuildError::Invalid(report.diagnostics));
    }
    let main = doc.main_tree().ok_or_else(|| BuildError::NoMainTree {
        file: doc.file.clone(),
    })?;
    let root = main.root().ok_or_else(|| BuildError::NoMainTree {
        file: doc.file.clone(),
    })?;
    let capacity = report.summary.expanded_nodes.max(1);
    let mut b = Builder {
        doc,
        known: opts.known_leaves,
        factory,
        parsed: Default::default(),
        tree: Tree {
            file: doc.file.clone(),
            nodes: Vec::with_capacity(capacity),
            states: Vec::with_capacity(capacity),
            infos: Vec::with_capacity(capacity),
            child_ids: Vec::with_capacity(capacity),
            completed: Vec::new(),
            // The document's leaves, a hint (SubTrees repeat theirs, models add none).
            leaves: Vec::with_capacity(report.summary.leaves.min(capacity)),
            keys: Vec::new(),
            strings: Vec::new(),
            switch_cases: Vec::new(),
            scripts: Vec::new(),
            sites: Vec::new(),
            enums: Default::default(),
            loops: Vec::new(),
            conditions: Vec::new(),
            written: Vec::new(),
            halt_error: None,
            blackboard: Blackboard::recording(),
            clock: opts.clock,
            events: Vec::new(),
            recording: true,
            wakeup: false,
            ticks: 0,
            hooks: None,
            held: None,
            holding: false,
            parked: Vec::new(),
        },
    };
    b.add(root, None, 0, 0)?;
    b.tree.completed = vec![false; b.tree.child_ids.len()];
    Ok((b.tree, report))
}

struct Builder<'d, 'f> {
    doc: &'d Document,
    known: Option<&'d KnownLeaves>,
    factory: &'f mut dyn LeafFactory,
    tree: Tree,
    /// Source → index in `tree.scripts`: a script written many times is parsed
    /// once and shared (scripts are immutable). Hashed with a seeded fast hash:
    /// the keys are the file's, SipHash cost as much as the rest of the lookup.
    parsed: foldhash::HashMap<&'d str, u32>,
}

impl<'d> Builder<'d, '_> {
    /// Adds `node` (and everything below it); returns its index.
    fn add(
        &mut self,
        node: &'d Node,
        parent: Option<u32>,
        depth: u32,
        scope: u32,
    ) -> Result<u32, BuildError> {
        let i = self.tree.nodes.len() as u32;
        let uid = i + 1;
        let name = node.attr_value("name");
        let class = classify(self.doc, node, self.known);
        let ports: Vec<(String, String)> = if node.attrs.is_empty() {
            Vec::new()
        } else {
            node.attrs
                .iter()
                .filter(|a| a.key != "name" && a.key != "_description")
                .map(|a| (a.key.clone(), a.value.clone()))
                .collect()
        };
        // A slice, not a vector: a leaf's is empty, a SubTree's its target's root.
        let (tag, category, children): (Tag, Category, &'d [Node]) = match class {
            NodeClass::Builtin(b) => {
                let category = match b.category {
                    schema::Category::Control => Category::Control,
                    schema::Category::Decorator => Category::Decorator,
                    schema::Category::Leaf(LeafKind::Action) => Category::Action,
                    schema::Category::Leaf(LeafKind::Condition) => Category::Condition,
                };
                let tag = match self.script_tag(node, b)? {
                    Some(tag) => tag,
                    None => self
                        .builtin_tag(node, b)
                        .ok_or_else(|| BuildError::Unsupported {
                            file: self.doc.file.clone(),
                            span: node.span,
                            id: node.id.clone(),
                        })?,
                };
                (tag, category, &node.children[..])
            }
            NodeClass::SubTree => {
                let target = self.doc.tree(&node.id).and_then(|t| t.root());
                (
                    Tag::SubTree,
                    Category::SubTree,
                    target.map_or(&[][..], std::slice::from_ref),
                )
            }
            NodeClass::Leaf { kind, .. } => {
                let (tag, category) = self.leaf(node, uid, name, kind, &ports)?;
                (tag, category, &[][..])
            }
        };
        let cond = self.conditions(node)?;
        self.declare_port_entries(node, &class, scope);
        let first = self.tree.child_ids.len() as u32;
        let len = children.len() as u32;
        self.tree
            .child_ids
            .extend(std::iter::repeat_n(0, children.len()));
        self.tree.nodes.push(NodeRt {
            status: Status::Idle,
            tag,
            first,
            len,
            scope,
            cond,
        });
        self.tree.states.push(State {
            running_child: -1,
            ..State::default()
        });
        self.tree.infos.push(NodeInfo {
            uid,
            id: node.id.clone(),
            tag: match node.form {
                NodeForm::Explicit(t) if t.as_str() != node.id => Some(t.as_str()),
                _ => None,
            },
            name: name.map(str::to_string),
            category,
            parent: parent.map(|p| p + 1),
            children: Vec::with_capacity(children.len()),
            depth,
            span: node.span,
            ports,
        });
        let child_scope = if matches!(tag, Tag::SubTree) {
            self.subtree_scope(node, scope)
        } else {
            scope
        };
        for (k, child) in children.iter().enumerate() {
            let c = self.add(child, Some(i), depth + 1, child_scope)?;
            self.tree.child_ids[first as usize + k] = c;
            self.tree.infos[i as usize].children.push(c + 1);
        }
        Ok(i)
    }

    /// A leaf the factory creates: its slot among the tree's leaves, action or
    /// condition.
    fn leaf(
        &mut self,
        node: &'d Node,
        uid: u32,
        name: Option<&str>,
        kind: LeafKind,
        ports: &[(String, String)],
    ) -> Result<(Tag, Category), BuildError> {
        let leaf_ports: Vec<(String, String)> = ports
            .iter()
            .filter(|(k, _)| !schema::SCRIPT_ATTRS.contains(&k.as_str()))
            .cloned()
            .collect();
        let spec = LeafSpec {
            uid,
            id: &node.id,
            name,
            kind,
            ports: &leaf_ports,
            span: node.span,
        };
        let leaf = self.factory.create(&spec).map_err(|e| BuildError::Leaf {
            file: self.doc.file.clone(),
            span: node.span,
            id: node.id.clone(),
            message: e.message().to_string(),
        })?;
        let slot = self.tree.leaves.len() as u32;
        self.tree.leaves.push(leaf);
        let condition = kind == LeafKind::Condition;
        let category = if condition {
            Category::Condition
        } else {
            Category::Action
        };
        Ok((Tag::Leaf { slot, condition }, category))
    }

    /// BT.CPP creates an empty entry for every `{key}` port when it builds a node,
    /// typed as the port is (see [`declare_port_entries`]); the validator refused
    /// two strong types on one entry already.
    fn declare_port_entries(&mut self, node: &Node, class: &NodeClass, scope: u32) {
        let _ = super::blackboard::declare_port_entries(
            &mut self.tree.blackboard,
            node,
            class,
            scope as usize,
        );
    }

    /// Parses a script attribute once, at load; a syntax error names the place in the file.
    fn script(&mut self, attr: &'d crate::bt::Attr) -> Result<u32, BuildError> {
        if let Some(&k) = self.parsed.get(attr.value.as_str()) {
            return Ok(k);
        }
        let script = Script::parse(&attr.value).map_err(|e| BuildError::Script {
            file: self.doc.file.clone(),
            span: attr.span_at(e.offset),
            message: format!("{}: {}", attr.key, e.message),
        })?;
        self.tree.scripts.push(script);
        self.tree.sites.push(Default::default());
        let k = self.tree.scripts.len() as u32 - 1;
        self.parsed.insert(&attr.value, k);
        Ok(k)
    }

    /// The node's pre/post-condition scripts: 1 + their index, or 0 without any.
    fn conditions(&mut self, node: &'d Node) -> Result<u32, BuildError> {
        let mut c = Conditions::default();
        let mut any = false;
        for a in &node.attrs {
            let slot = match a.key.as_str() {
                "_failureIf" => &mut c.pre[0],
                "_successIf" => &mut c.pre[1],
                "_skipIf" => &mut c.pre[2],
                "_while" => &mut c.pre[3],
                "_onSuccess" => &mut c.post[0],
                "_onFailure" => &mut c.post[1],
                "_post" => &mut c.post[2],
                "_onHalted" => &mut c.post[3],
                _ => continue,
            };
            *slot = Some(self.script(a)?);
            any = true;
        }
        if !any {
            return Ok(0);
        }
        self.tree.conditions.push(c);
        Ok(self.tree.conditions.len() as u32)
    }

    /// `code` / `if`: parsed at load; an empty `code` is BT.CPP's no-op.
    fn code(&mut self, node: &'d Node, port: &str) -> Result<u32, BuildError> {
        match node.attr(port) {
            Some(a) if !a.value.is_empty() => self.script(a),
            _ => Ok(NO_SCRIPT),
        }
    }

    /// A new blackboard scope with the SubTree element's remaps and literals.
    fn subtree_scope(&mut self, node: &Node, parent: u32) -> u32 {
        super::blackboard::subtree_scope(&mut self.tree.blackboard, self.doc, node, parent as usize)
            as u32
    }

    fn key(&mut self, port: &str, value: &str) -> Option<u32> {
        let key = blackboard_key(value)?;
        let key = if key == "=" { port } else { key };
        self.tree.keys.push(key.to_string());
        Some(self.tree.keys.len() as u32 - 1)
    }

    // Literals were checked by the validator and are read as BT.CPP converts them
    // ("3.5" is 3); the catalogue's default stands in only for absent ports (0 or
    // false where it has none: the validator required the port).
    fn int(&mut self, node: &Node, b: &Builtin, port: &str) -> Param<i32> {
        let default = default(b, port).and_then(|d| d.parse().ok()).unwrap_or(0);
        match node.attr_value(port) {
            None => Param::Lit(default),
            Some(v) => match self.key(port, v) {
                Some(k) => Param::Key(k),
                None => Param::Lit(
                    schema::convert_int(v, false)
                        .ok()
                        .and_then(|v| i32::try_from(v).ok())
                        .unwrap_or(default),
                ),
            },
        }
    }

    fn uint(&mut self, node: &Node, port: &str) -> Param<u32> {
        match node.attr_value(port) {
            None => Param::Lit(0),
            Some(v) => match self.key(port, v) {
                Some(k) => Param::Key(k),
                None => Param::Lit(
                    schema::convert_int(v, true)
                        .ok()
                        .and_then(|v| u32::try_from(v).ok())
                        .unwrap_or(0),
                ),
            },
        }
    }

    fn boolean(&mut self, node: &Node, b: &Builtin, port: &str) -> Param<bool> {
        let default = default(b, port)
            .and_then(schema::parse_bool)
            .unwrap_or(false);
        match node.attr_value(port) {
            None => Param::Lit(default),
            Some(v) => match self.key(port, v) {
                Some(k) => Param::Key(k),
                None => Param::Lit(schema::parse_bool(v).unwrap_or(default)),
            },
        }
    }

    fn string(&mut self, node: &Node, port: &str) -> Option<Param<u32>> {
        let v = node.attr_value(port)?;
        Some(match self.key(port, v) {
            Some(k) => Param::Key(k),
            None => {
                self.tree.strings.push(v.to_string());
                Param::Lit(self.tree.strings.len() as u32 - 1)
            }
        })
    }

    /// A `NodeStatus` port, its catalogue default where it is absent.
    fn status(&mut self, node: &Node, b: &Builtin, port: &str) -> Param<u32> {
        self.string(node, port).unwrap_or_else(|| {
            let default = default(b, port).unwrap_or_default();
            self.tree.strings.push(default.to_string());
            Param::Lit(self.tree.strings.len() as u32 - 1)
        })
    }

    /// The built-ins that run scripts or touch the blackboard directly.
    fn script_tag(&mut self, node: &'d Node, b: &Builtin) -> Result<Option<Tag>, BuildError> {
        let entry = |this: &mut Self| {
            let v = node.attr_value("entry").unwrap_or_default();
            let key = blackboard_key(v).unwrap_or(v);
            this.tree.keys.push(key.to_string());
            this.tree.keys.len() as u32 - 1
        };
        Ok(Some(match b.name {
            "Script" => Tag::Script {
                code: self.code(node, "code")?,
            },
            "ScriptCondition" => Tag::ScriptCondition {
                code: self.code(node, "code")?,
            },
            "Precondition" => Tag::Precondition {
                code: self.code(node, "if")?,
                otherwise: self.status(node, b, "else"),
            },
            "SetBlackboard" => {
                let raw = node.attr_value("value").unwrap_or_default().to_string();
                self.tree.strings.push(raw);
                let value = self.tree.strings.len() as u32 - 1;
                let key = self.string(node, "output_key").unwrap_or(Param::Lit(value));
                Tag::SetBlackboard { value, key }
            }
            "UnsetBlackboard" => {
                let Some(key) = self.string(node, "key") else {
                    return Ok(None);
                };
                Tag::UnsetBlackboard { key }
            }
            loop_id if loop_id.starts_with("Loop") => {
                let kind = match loop_id {
                    "LoopInt" => LoopKind::Int,
                    "LoopBool" => LoopKind::Bool,
                    "LoopDouble" => LoopKind::Double,
                    _ => LoopKind::Str,
                };
                let raw = node.attr_value("queue").unwrap_or_default();
                let queue = match blackboard_key(raw) {
                    Some(k) => {
                        let k = if k == "=" { "queue" } else { k };
                        self.tree.keys.push(k.to_string());
                        LoopQueue::Key(self.tree.keys.len() as u32 - 1)
                    }
                    None => LoopQueue::Static(kind.parse(raw).map_err(|message| {
                        BuildError::Script {
                            file: self.doc.file.clone(),
                            span: node.attr("queue").map_or(node.span, |a| a.span),
                            message: format!("queue: {message}"),
                        }
                    })?),
                };
                let if_empty = self.status(node, b, "if_empty");
                let value = self.string(node, "value");
                self.tree.loops.push(LoopRt {
                    kind,
                    queue,
                    if_empty,
                    value,
                    items: Default::default(),
                    held: 0,
                });
                Tag::Loop {
                    slot: self.tree.loops.len() as u32 - 1,
                }
            }
            "TryCatch" => Tag::TryCatch {
                catch_on_halt: self.boolean(node, b, "catch_on_halt"),
            },
            "WasEntryUpdated" => Tag::WasEntryUpdated { entry: entry(self) },
            "SkipUnlessUpdated" => Tag::EntryUpdated {
                entry: entry(self),
                if_not: Status::Skipped,
            },
            "WaitValueUpdate" => Tag::EntryUpdated {
                entry: entry(self),
                if_not: Status::Running,
            },
            _ => return Ok(None),
        }))
    }

    /// The other built-ins; an absent port reads as its default in `b`.
    fn builtin_tag(&mut self, node: &Node, b: &Builtin) -> Option<Tag> {
        Some(match b.name {
            "Sequence" => Tag::Sequence {
                memory: false,
                asynch: false,
            },
            "SequenceWithMemory" => Tag::Sequence {
                memory: true,
                asynch: false,
            },
            "AsyncSequence" => Tag::Sequence {
                memory: false,
                asynch: true,
            },
            "Fallback" => Tag::Fallback { asynch: false },
            "AsyncFallback" => Tag::Fallback { asynch: true },
            "ReactiveSequence" => Tag::ReactiveSequence,
            "ReactiveFallback" => Tag::ReactiveFallback,
            "Parallel" => Tag::Parallel {
                success: self.int(node, b, "success_count"),
                failure: self.int(node, b, "failure_count"),
            },
            "ParallelAll" => Tag::ParallelAll {
                max_failures: self.int(node, b, "max_failures"),
            },
            "IfThenElse" => Tag::IfThenElse,
            "WhileDoElse" => Tag::WhileDoElse,
            "Inverter" => Tag::Inverter,
            "ForceSuccess" => Tag::ForceSuccess,
            "ForceFailure" => Tag::ForceFailure,
            "Repeat" => Tag::Repeat {
                cycles: self.int(node, b, "num_cycles"),
            },
            "RetryUntilSuccessful" => Tag::Retry {
                attempts: self.int(node, b, "num_attempts"),
            },
            "KeepRunningUntilFailure" => Tag::KeepRunningUntilFailure,
            "RunOnce" => Tag::RunOnce {
                then_skip: self.boolean(node, b, "then_skip"),
            },
            "Delay" => Tag::Delay {
                msec: self.uint(node, "delay_msec"),
            },
            "Timeout" => Tag::Timeout {
                msec: self.uint(node, "msec"),
            },
            "AlwaysSuccess" => Tag::AlwaysSuccess,
            "AlwaysFailure" => Tag::AlwaysFailure,
            "Sleep" => Tag::Sleep {
                msec: self.uint(node, "msec"),
            },
            switch if switch.starts_with("Switch") => {
                let cases: u8 = switch[6..].parse().unwrap_or(2);
                let variable = self.string(node, "variable");
                let case_base = self.tree.switch_cases.len() as u32;
                for k in 1..=cases {
                    let c = self.string(node, &format!("case_{k}"));
                    self.tree.switch_cases.push(c);
                }
                Tag::Switch {
                    cases,
                    variable,
                    case_base,
                }
            }
            // The validator refuses unsupported built-ins before we get here.
            _ => return None,
        })
    }
}

/// Port `port`'s default in the catalogue.
fn default(b: &Builtin, port: &str) -> Option<&'static str> {
    b.port(port).and_then(|p| p.default)
}
