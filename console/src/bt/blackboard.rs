//! Blackboards as BT.CPP 4.10 has them: one scope per tree instance, typed
//! entries ([`Value`]) with a sequence number bumped on every write, SubTree
//! remaps and `_autoremap` to the parent, `@key` for the root. Ports read entries
//! as strings (BT.CPP's string conversion on use).

use crate::bt::model::Node;
use crate::bt::schema::EntryType;
use crate::bt::script::value::str_len;
use crate::bt::script::{Bounds, Value, Vars};
use rustc_hash::FxHashMap as HashMap;
use std::borrow::Cow;

/// One entry: empty until written (a port declared it, or `:=` failed).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Entry {
    pub value: Option<Value>,
    /// Writes so far (`WasEntryUpdated`, `SkipUnlessUpdated`).
    pub seq: u64,
    /// Created by a script's `:=` (BT.CPP's `AnyTypeAllowed` entry).
    pub scripted: bool,
    /// Emptied by a SetBlackboard literal: BT.CPP retypes the entry as `BT::Any`,
    /// and every later literal onto it throws.
    pub retyped: bool,
    /// The strong type a built-in's port gave it when the tree was created
    /// (`num_cycles="{n}"` makes `n` an int): a string written to it is converted
    /// to that type. `None` for the untyped ones (`scripted`, `retyped`) and those
    /// of leaf ports or of SubTree literals.
    pub declared: Option<EntryType>,
    /// The value's type is its own, not `declared`: a script wrote a number into
    /// the empty entry (`Any::copyInto` then keeps the number's type).
    pub own_type: bool,
    /// Its key and scope, for the write log (shared: logging a write allocates nothing).
    key: std::sync::Arc<str>,
    scope: usize,
}

#[derive(Debug, Clone, Default)]
struct Scope {
    parent: Option<usize>,
    /// key → index in `Blackboard::arena`
    entries: HashMap<String, u32>,
    /// child key → parent key (`port="{parent_key}"` on the SubTree element)
    remaps: HashMap<String, String>,
    autoremap: bool,
}

/// A write, for the event stream: which scope and key, and the value written.
#[derive(Debug, Clone, PartialEq)]
pub struct Write {
    pub scope: usize,
    pub key: std::sync::Arc<str>,
    pub value: Option<Value>,
}

/// Where a script's names live, resolved once and kept while no entry is
/// created or removed (`Blackboard::epoch`): a script then reads and writes
/// entries by index, with no hashing.
#[derive(Debug, Clone, Default)]
pub struct Site {
    epoch: u64,
    scope: usize,
    /// Per name of the script: its entry's index, or [`MISSING`].
    slots: Vec<u32>,
}

const MISSING: u32 = u32::MAX;

#[derive(Debug, Clone, Default)]
pub struct Blackboard {
    scopes: Vec<Scope>,
    /// Every live entry; an unset one's slot is reused by the next new entry.
    arena: Vec<Entry>,
    free: Vec<u32>,
    /// Bumped whenever an entry is created or removed; starts at 1 so that a
    /// fresh [`Site`] (epoch 0) is resolved on first use.
    epoch: u64,
    /// Writes since the engine last collected them, kept while `logging`
    /// (a plain vector: the engine's test after every leaf is one length).
    pub(crate) log: Vec<Write>,
    pub(crate) logging: bool,
    /// Bytes of the entries' strings.
    bytes: usize,
    /// Bytes the Loop queues read from entries hold ([`Blackboard::hold`]).
    held: usize,
    /// Bytes of value text the write log copied since the engine last drained it.
    logged: usize,
    bounds: Bounds,
}

/// The most of one value the write log copies: the event shows its start and
/// length (the blackboard has it whole). A script that rewrites a long string
/// every tick must not make the stream, the store and every recording carry
/// it every tick.
pub const LOG_VALUE_BYTES: usize = 4 << 10;

/// What the write log keeps of `v`: all of it while it is at most
/// [`LOG_VALUE_BYTES`] and the log's text stays within `budget`, else its start
/// and its length, so that a tick writing a long string many times does not
/// copy it each time.
fn log_copy(v: &Value, logged: &mut usize, budget: usize) -> Value {
    let Value::Str(s) = v else {
        return v.clone();
    };
    let room = budget.saturating_sub(*logged).min(LOG_VALUE_BYTES);
    if s.len() <= room {
        *logged += s.len();
        return v.clone();
    }
    let mut cut = room;
    while !s.is_char_boundary(cut) {
        cut -= 1;
    }
    *logged += cut;
    Value::Str(format!("{}… ({} bytes)", &s[..cut], s.len()))
}

impl Blackboard {
    pub fn new() -> Self {
        Blackboard {
            scopes: vec![Scope::default()],
            epoch: 1,
            ..Blackboard::default()
        }
    }

    /// A blackboard that logs its writes for the engine's event stream.
    pub(crate) fn recording() -> Self {
        Blackboard {
            logging: true,
            ..Blackboard::new()
        }
    }

    /// What its strings may take (BT.CPP has none: docs/conformance.md).
    pub fn bounds(&self) -> Bounds {
        self.bounds
    }

    /// Sets the bounds; what it holds already stays.
    pub fn set_bounds(&mut self, bounds: Bounds) {
        self.bounds = bounds;
    }

    /// Bytes its entries' strings and the Loop queues read from them take.
    pub fn bytes(&self) -> usize {
        self.bytes.saturating_add(self.held)
    }

    /// Whether `value` may replace what slot `old` holds (`None`: a new entry)
    /// within the bounds; why not, in one line.
    fn check(&self, old: Option<u32>, value: &Value) -> Result<(), String> {
        let new = str_len(Some(value));
        if new > self.bounds.value_bytes {
            return Err(format!(
                "a value of {new} bytes; a blackboard value holds at most {} bytes",
                self.bounds.value_bytes
            ));
        }
        let old = old.map_or(0, |i| str_len(self.arena[i as usize].value.as_ref()));
        let total = self.bytes().saturating_sub(old).saturating_add(new);
        if total > self.bounds.total_bytes {
            return Err(format!(
                "the blackboard would hold {total} bytes of strings; the bound is {} bytes",
                self.bounds.total_bytes
            ));
        }
        Ok(())
    }

    /// [`Blackboard::set`], refused (nothing written) past the bounds.
    pub fn try_set(
        &mut self,
        scope: usize,
        key: &str,
        value: impl Into<Value>,
    ) -> Result<(), String> {
        let value = value.into();
        self.check(self.slot(scope, key), &value)?;
        self.set(scope, key, value);
        Ok(())
    }

    /// Counts `bytes` of a Loop queue parsed from an entry, refused past the total.
    pub(crate) fn hold(&mut self, bytes: usize) -> Result<(), String> {
        let total = self.bytes().saturating_add(bytes);
        if total > self.bounds.total_bytes {
            return Err(format!(
                "the queue would take {bytes} bytes, the blackboard {total} with it; the bound is {} bytes",
                self.bounds.total_bytes
            ));
        }
        self.held += bytes;
        Ok(())
    }

    /// The engine dropped the writes it had collected from the log.
    pub(crate) fn log_drained(&mut self) {
        self.logged = 0;
    }

    /// Gives back what [`Blackboard::hold`] counted.
    pub(crate) fn release(&mut self, bytes: usize) {
        self.held = self.held.saturating_sub(bytes);
    }

    /// A scope for a SubTree instance inside `parent`.
    pub fn add_scope(&mut self, parent: usize, autoremap: bool) -> usize {
        self.scopes.push(Scope {
            parent: Some(parent),
            autoremap,
            ..Scope::default()
        });
        self.scopes.len() - 1
    }

    pub fn remap(&mut self, scope: usize, child_key: &str, parent_key: &str) {
        self.epoch += 1;
        self.scopes[scope]
            .remaps
            .insert(child_key.to_string(), parent_key.to_string());
    }

    /// Where `key` of `scope` lives or would be created (BT.CPP `getEntry` and
    /// `createEntryImpl`): this scope if it holds it, else through a remap or
    /// autoremap to the parent. The hops are bounded by the number of scopes.
    fn place<'k>(&'k self, scope: usize, key: &'k str) -> (usize, &'k str) {
        let (mut scope, mut key) = match key.strip_prefix('@') {
            Some(k) => (0, k),
            None => (scope, key),
        };
        for _ in 0..=self.scopes.len() {
            let s = &self.scopes[scope];
            let Some(parent) = s.parent else { break };
            if s.entries.contains_key(key) {
                break;
            }
            if let Some(pk) = s.remaps.get(key) {
                scope = parent;
                key = pk;
            } else if s.autoremap && !key.starts_with('_') {
                scope = parent;
            } else {
                break;
            }
        }
        (scope, key)
    }

    fn slot(&self, scope: usize, key: &str) -> Option<u32> {
        let (s, k) = self.place(scope, key);
        self.scopes[s].entries.get(k).copied()
    }

    /// BT.CPP `getEntry`: this scope, then a remap or autoremap to the parent.
    pub fn entry(&self, scope: usize, key: &str) -> Option<&Entry> {
        self.slot(scope, key).map(|i| &self.arena[i as usize])
    }

    /// The value of an entry; `None` when it is missing or empty.
    pub fn value(&self, scope: usize, key: &str) -> Option<&Value> {
        self.entry(scope, key).and_then(|e| e.value.as_ref())
    }

    /// An entry as a port reads it: its string form.
    pub fn get(&self, scope: usize, key: &str) -> Option<Cow<'_, str>> {
        self.value(scope, key).map(|v| match v {
            Value::Str(s) => Cow::Borrowed(s.as_str()),
            other => Cow::Owned(other.to_string()),
        })
    }

    /// Writes an entry (creating it where BT.CPP would) and bumps its sequence.
    pub fn set(&mut self, scope: usize, key: &str, value: impl Into<Value>) {
        let slot = self.create(scope, key, false);
        self.write(slot, Some(value.into()));
    }

    /// Sets an entry in this very scope (SubTree literal ports).
    pub fn set_local(&mut self, scope: usize, key: &str, value: impl Into<Value>) {
        let slot = match self.scopes[scope].entries.get(key) {
            Some(&i) => i,
            None => self.insert(scope, key.to_string(), false),
        };
        self.write(slot, Some(value.into()));
    }

    fn write(&mut self, slot: u32, value: Option<Value>) {
        let old = str_len(self.arena[slot as usize].value.as_ref());
        self.bytes = self.bytes.saturating_sub(old) + str_len(value.as_ref());
        let e = &mut self.arena[slot as usize];
        if self.logging {
            let log = &mut self.log;
            let budget = self.bounds.total_bytes;
            log.push(Write {
                scope: e.scope,
                key: e.key.clone(),
                value: value
                    .as_ref()
                    .map(|v| log_copy(v, &mut self.logged, budget)),
            });
        }
        e.seq += 1;
        e.value = value;
    }

    fn insert(&mut self, scope: usize, key: String, scripted: bool) -> u32 {
        let entry = Entry {
            scripted,
            key: key.as_str().into(),
            scope,
            ..Entry::default()
        };
        let slot = match self.free.pop() {
            Some(i) => {
                self.arena[i as usize] = entry;
                i
            }
            None => {
                self.arena.push(entry);
                self.arena.len() as u32 - 1
            }
        };
        self.scopes[scope].entries.insert(key, slot);
        self.epoch += 1;
        slot
    }

    /// Declares the entry a `{key}` port names when the tree is created (4.10
    /// `createNodeFromXML`): a new one empty, with the port's type (`None`: a leaf's
    /// port, untyped here); an existing one keeps its type. Two strong types on one
    /// entry are refused, the first and the second returned, unless the first is a
    /// string (BT.CPP's "special case related to convertFromString").
    pub fn declare(
        &mut self,
        scope: usize,
        key: &str,
        ty: Option<EntryType>,
    ) -> Result<(), (EntryType, EntryType)> {
        let (s, k) = self.place(scope, key);
        if let Some(&i) = self.scopes[s].entries.get(k) {
            let prev = self.arena[i as usize].declared;
            return match (prev, ty) {
                (Some(p), Some(t)) if t.strongly_typed() && p != t && p != EntryType::Str => {
                    Err((p, t))
                }
                _ => Ok(()),
            };
        }
        let k = k.to_string();
        let slot = self.insert(s, k, ty == Some(EntryType::Untyped));
        let e = &mut self.arena[slot as usize];
        e.retyped = ty == Some(EntryType::Any);
        e.declared = ty.filter(|t| t.strongly_typed());
        Ok(())
    }

    /// BT.CPP's `SetBlackboard` (4.10 `set_blackboard_node.h`, then
    /// `Blackboard::set<Any>`): the value (a literal string, or a copy of entry
    /// `src`, whose type a missing `key` then takes) is converted to the type of
    /// `key`'s entry when it is a string and that type is not (an untyped entry
    /// is emptied and becomes `BT::Any`), and a value of another type than a
    /// strongly typed entry's is refused. `Ok(false)`: nothing to write (the node
    /// fails).
    pub(crate) fn set_blackboard(
        &mut self,
        scope: usize,
        key: &str,
        value: SetValue<'_>,
    ) -> Result<bool, String> {
        let (mut out, mut out_ty) = match value {
            SetValue::Literal(s) => (Some(Value::Str(s.to_string())), ValueType::Str),
            SetValue::Entry(src) => {
                let Some(si) = self.slot(scope, src) else {
                    return Err("Can't find the port referred by [value]".into());
                };
                let e = &self.arena[si as usize];
                let (out, ty) = (e.value.clone(), e.value_type());
                if self.slot(scope, key).is_none() {
                    let (scripted, retyped, declared) = (e.scripted, e.retyped, e.declared);
                    let d = self.create(scope, key, scripted);
                    let d = &mut self.arena[d as usize];
                    (d.retyped, d.declared) = (retyped, declared);
                }
                (out, ty)
            }
        };
        if out.is_none() {
            return Ok(false);
        }
        let dst = self.slot(scope, key);
        if let Some(v) = &out {
            self.check(dst, v)?;
        }
        if let (Some(d), Some(Value::Str(s))) = (dst, &out) {
            let e = &self.arena[d as usize];
            if e.scripted {
                // AnyTypeAllowed has no converter: the value parses to nothing.
                (out, out_ty) = (None, ValueType::Empty);
            } else if e.retyped {
                return Err(format!(
                    "Can't convert string [{s}] to type [BT::Any]: {NO_ANY}"
                ));
            } else if let Some(t) = e.declared.filter(|t| *t != EntryType::Str) {
                if t == EntryType::Status {
                    (out, out_ty) = (None, ValueType::Empty);
                } else {
                    let v = convert(t, s).map_err(|m| {
                        format!("Can't convert string [{s}] to type [{}]: {m}", t.name())
                    })?;
                    (out, out_ty) = (Some(v), ValueType::Declared(t));
                }
            }
        }
        let Some(d) = dst else {
            self.set(scope, key, out.expect("a value"));
            return Ok(true);
        };
        let e = &self.arena[d as usize];
        if e.scripted || e.retyped {
            // Not strongly typed: the entry becomes `BT::Any`, holding the value.
            let e = &mut self.arena[d as usize];
            (e.scripted, e.retyped) = (false, true);
        } else {
            let prev = match e.declared {
                Some(t) => ValueType::Declared(t),
                // A plain entry (a literal's, a leaf's) has its first value's type.
                None => e.value_type(),
            };
            if prev != ValueType::Empty && !prev.same(out_ty) {
                return Err(format!(
                    "Blackboard::set({key}): once declared, the type of a port shall not change. Previously declared type [{}], current type [BT::Any]",
                    prev.name()
                ));
            }
            self.arena[d as usize].own_type = false;
        }
        self.write(d, out);
        Ok(true)
    }

    /// Declares an empty entry where BT.CPP would create it (`scripted` for a
    /// script's `:=`, else a `{key}` port), unless it exists; its index.
    pub fn create(&mut self, scope: usize, key: &str, scripted: bool) -> u32 {
        let (s, k) = self.place(scope, key);
        match self.scopes[s].entries.get(k) {
            Some(&i) => i,
            None => {
                let k = k.to_string();
                self.insert(s, k, scripted)
            }
        }
    }

    /// BT.CPP `unset`: removes the entry of this scope only (a remapped key is not
    /// followed to the parent).
    pub fn unset(&mut self, scope: usize, key: &str) {
        let (scope, key) = match key.strip_prefix('@') {
            Some(k) => (0, k),
            None => (scope, key),
        };
        if let Some(slot) = self.scopes[scope].entries.remove(key) {
            self.drop_slot(slot);
            if self.logging {
                self.log.push(Write {
                    scope,
                    key: key.into(),
                    value: None,
                });
            }
        }
    }

    /// The entries of one scope, sorted by key.
    pub fn entries(&self, scope: usize) -> Vec<(&str, &Entry)> {
        let mut v: Vec<_> = self
            .scopes
            .get(scope)
            .map(|s| {
                s.entries
                    .iter()
                    .map(|(k, &i)| (k.as_str(), &self.arena[i as usize]))
                    .collect()
            })
            .unwrap_or_default();
        v.sort_by(|a, b| a.0.cmp(b.0));
        v
    }

    /// A scope as a script sees it, its names resolved through `site`, with the
    /// registered scripting enums.
    #[inline]
    pub fn vars<'a>(
        &'a mut self,
        scope: usize,
        names: &[String],
        site: &'a mut Site,
        enums: &'a HashMap<String, i64>,
    ) -> ScopeVars<'a> {
        if site.epoch != self.epoch || site.scope != scope || site.slots.len() != names.len() {
            site.slots.clear();
            site.slots
                .extend(names.iter().map(|n| self.slot(scope, n).unwrap_or(MISSING)));
            site.epoch = self.epoch;
            site.scope = scope;
        }
        ScopeVars {
            bb: self,
            scope,
            site,
            enums,
        }
    }
}

/// What a checkpoint's restore needs (`checkpoint.rs`): entries put back as
/// they were, without logging them as writes of this run.
impl Blackboard {
    pub fn scope_count(&self) -> usize {
        self.scopes.len()
    }

    /// Removes an entry of this very scope, logging nothing.
    pub(crate) fn unset_quietly(&mut self, scope: usize, key: &str) {
        if let Some(slot) = self.scopes[scope].entries.remove(key) {
            self.drop_slot(slot);
        }
    }

    fn drop_slot(&mut self, slot: u32) {
        let e = std::mem::take(&mut self.arena[slot as usize]);
        self.bytes = self.bytes.saturating_sub(str_len(e.value.as_ref()));
        self.free.push(slot);
        self.epoch += 1;
    }

    /// Sets an entry of this very scope as a checkpoint had it (its flags:
    /// scripted, retyped, own type), logging nothing; the type a port declared
    /// stays as the tree was built.
    pub(crate) fn put_back(
        &mut self,
        scope: usize,
        key: &str,
        value: Option<Value>,
        seq: u64,
        (scripted, retyped, own_type): (bool, bool, bool),
    ) {
        let slot = match self.scopes[scope].entries.get(key) {
            Some(&i) => i,
            None => self.insert(scope, key.to_string(), scripted),
        };
        let old = str_len(self.arena[slot as usize].value.as_ref());
        self.bytes = self.bytes.saturating_sub(old) + str_len(value.as_ref());
        let e = &mut self.arena[slot as usize];
        e.value = value;
        e.seq = seq;
        e.scripted = scripted;
        e.retyped = retyped;
        e.own_type = own_type;
    }
}

/// Declares in `bb` the entry of every `{key}` port of `node` as BT.CPP does
/// when it creates the node (4.10 `createNodeFromXML`), with the port's type
/// ([`crate::bt::schema::Builtin::entry_type`]; a leaf's ports are untyped here); a SubTree's remaps
/// are links, not entries. The first port that would give an entry a second
/// strong type is refused with BT.CPP's message.
pub(crate) fn declare_port_entries(
    bb: &mut Blackboard,
    node: &Node,
    class: &crate::bt::classify::NodeClass,
    scope: usize,
) -> Result<(), (crate::bt::Span, String)> {
    let builtin = match class {
        crate::bt::classify::NodeClass::SubTree => return Ok(()),
        crate::bt::classify::NodeClass::Builtin(b) => Some(b),
        crate::bt::classify::NodeClass::Leaf { .. } => None,
    };
    for a in &node.attrs {
        if crate::bt::schema::RESERVED.contains(&a.key.as_str())
            || crate::bt::schema::SCRIPT_ATTRS.contains(&a.key.as_str())
        {
            continue;
        }
        let key = match crate::bt::schema::blackboard_key(&a.value) {
            Some("=") => a.key.as_str(),
            Some(k) => k,
            None => continue,
        };
        let ty = builtin.map(|b| b.entry_type(&a.key));
        bb.declare(scope, key, ty).map_err(|(first, then)| {
            (
                a.span,
                format!(
                    "The creation of the tree failed because the port [{key}] was initially created with type [{}] and, later type [{}] was used somewhere else.",
                    first.name(),
                    then.name()
                ),
            )
        })?;
    }
    Ok(())
}

/// A new blackboard scope in `bb` for a SubTree element, with its remaps and
/// literals and the defaults of its `<TreeNodesModel>` ports.
pub(crate) fn subtree_scope(
    bb: &mut Blackboard,
    doc: &crate::bt::model::Document,
    node: &Node,
    parent: usize,
) -> usize {
    let autoremap = node
        .attr_value("_autoremap")
        .and_then(crate::bt::schema::parse_bool)
        .unwrap_or(false);
    let scope = bb.add_scope(parent, autoremap);
    for a in &node.attrs {
        if matches!(a.key.as_str(), "name" | "_autoremap" | "_description") {
            continue;
        }
        match crate::bt::schema::blackboard_key(&a.value) {
            Some("=") => bb.remap(scope, &a.key, &a.key),
            Some(parent_key) => bb.remap(scope, &a.key, parent_key),
            None => bb.set_local(scope, &a.key, a.value.clone()),
        }
    }
    if let Some(model) = doc.model_entry(&node.id) {
        for port in &model.ports {
            if node.attr(&port.name).is_some() {
                continue;
            }
            if let Some(default) = &port.default {
                match crate::bt::schema::blackboard_key(default) {
                    Some("=") => bb.remap(scope, &port.name, &port.name),
                    Some(k) => bb.remap(scope, &port.name, k),
                    None => bb.set_local(scope, &port.name, default.clone()),
                }
            }
        }
    }
    scope
}

/// What a `SetBlackboard` writes: its `value` as written, or the entry it names.
#[derive(Debug, Clone, Copy)]
pub(crate) enum SetValue<'a> {
    Literal(&'a str),
    Entry(&'a str),
}

/// What BT.CPP's message says when a string is converted to `BT::Any`.
const NO_ANY: &str =
    "You didn't implement the template specialization of convertFromString for this type: BT::Any";

/// A value's type as BT.CPP's `Any::type()` gives it: the entry's declared type
/// when it was converted to it, else its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ValueType {
    Declared(EntryType),
    Int64,
    Real,
    Str,
    Empty,
}

impl ValueType {
    fn same(self, other: ValueType) -> bool {
        let norm = |t| match t {
            ValueType::Declared(EntryType::Real) => ValueType::Real,
            ValueType::Declared(EntryType::Str) => ValueType::Str,
            t => t,
        };
        norm(self) == norm(other)
    }

    fn name(self) -> &'static str {
        match self {
            ValueType::Declared(t) => t.name(),
            ValueType::Int64 => "long",
            ValueType::Real => "double",
            ValueType::Str => "std::string",
            ValueType::Empty => "",
        }
    }
}

impl Entry {
    fn value_type(&self) -> ValueType {
        match (&self.value, self.declared) {
            (None, _) => ValueType::Empty,
            (Some(_), Some(t)) if !self.own_type => ValueType::Declared(t),
            (Some(Value::Int(_)), _) => ValueType::Int64,
            (Some(Value::Real(_)), _) => ValueType::Real,
            (Some(Value::Str(_)), _) => ValueType::Str,
        }
    }
}

/// A string converted to a declared type, as that type's `convertFromString` does.
fn convert(t: EntryType, s: &str) -> Result<Value, String> {
    use crate::bt::schema::{convert_bool, convert_int};
    match t {
        EntryType::Int => convert_int(s, false).map(Value::Int),
        EntryType::UInt => convert_int(s, true).map(Value::Int),
        EntryType::Bool => convert_bool(s).map(|b| Value::Int(i64::from(b))),
        EntryType::Real => crate::bt::script::value::real_prefix(s)
            .map(Value::Real)
            .ok_or_else(|| format!("Can't convert string [{s}] to double")),
        EntryType::Str => Ok(Value::Str(s.to_string())),
        EntryType::Status => Err(format!(
            "The right operand is a string, can't convert to {}",
            t.name()
        )),
        EntryType::Untyped | EntryType::Any => Err(NO_ANY.to_string()),
    }
}

impl From<String> for Value {
    fn from(s: String) -> Self {
        Value::Str(s)
    }
}

impl From<&str> for Value {
    fn from(s: &str) -> Self {
        Value::Str(s.to_string())
    }
}

/// One scope of a blackboard, for a script: names by the indices its [`Site`] holds.
pub struct ScopeVars<'a> {
    bb: &'a mut Blackboard,
    scope: usize,
    site: &'a mut Site,
    enums: &'a HashMap<String, i64>,
}

impl Vars for ScopeVars<'_> {
    #[inline]
    fn has_enums(&self) -> bool {
        !self.enums.is_empty()
    }

    fn enum_value(&self, name: &str) -> Option<i64> {
        self.enums.get(name).copied()
    }

    #[inline]
    fn get(&self, name: usize, _: &[String]) -> Option<Option<&Value>> {
        match self.site.slots[name] {
            MISSING => None,
            i => Some(self.bb.arena[i as usize].value.as_ref()),
        }
    }

    fn create(&mut self, name: usize, names: &[String]) {
        let current = self.site.epoch == self.bb.epoch;
        let slot = self.bb.create(self.scope, &names[name], true);
        self.site.slots[name] = slot;
        // Only this name's place changed: the rest of the site stays valid.
        if current {
            self.site.epoch = self.bb.epoch;
        }
    }

    #[inline]
    fn put(&mut self, name: usize, names: &[String], value: Value) -> Result<(), String> {
        match self.site.slots[name] {
            MISSING => self.bb.try_set(self.scope, &names[name], value),
            i => {
                self.bb.check(Some(i), &value)?;
                let e = &mut self.bb.arena[i as usize];
                if e.value.is_none() && e.declared.is_some() {
                    // `Any::copyInto` an empty entry: the value keeps its own type.
                    e.own_type = true;
                }
                self.bb.write(i, Some(value));
                Ok(())
            }
        }
    }

    fn bounds(&self) -> Bounds {
        self.bb.bounds
    }

    fn convert(&self, name: usize, _: &[String], s: &str) -> Option<Result<Value, String>> {
        let e = &self.bb.arena[*self.site.slots.get(name).filter(|&&i| i != MISSING)? as usize];
        if e.retyped {
            return Some(Err(NO_ANY.to_string()));
        }
        e.declared.map(|t| convert(t, s))
    }

    fn put_converted(&mut self, name: usize, names: &[String], value: Value) -> Result<(), String> {
        self.put(name, names, value)?;
        if let Some(&i) = self.site.slots.get(name).filter(|&&i| i != MISSING) {
            self.bb.arena[i as usize].own_type = false;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn remaps_and_autoremap_reach_the_parent() {
        let mut bb = Blackboard::new();
        bb.set(0, "goal", "kitchen");
        let sub = bb.add_scope(0, false);
        bb.remap(sub, "target", "goal");
        assert_eq!(bb.get(sub, "target").as_deref(), Some("kitchen"));
        assert_eq!(
            bb.get(sub, "goal"),
            None,
            "no autoremap: parent keys are invisible"
        );
        bb.set(sub, "target", "lab");
        assert_eq!(bb.get(0, "goal").as_deref(), Some("lab"));
        let auto = bb.add_scope(0, true);
        assert_eq!(bb.get(auto, "goal").as_deref(), Some("lab"));
        bb.set(auto, "new", "x");
        assert_eq!(bb.get(0, "new").as_deref(), Some("x"));
        bb.set(auto, "_private", "p");
        assert_eq!(bb.get(0, "_private"), None);
        assert_eq!(bb.get(auto, "_private").as_deref(), Some("p"));
        bb.set(sub, "@root_only", Value::Int(3));
        assert_eq!(bb.get(0, "root_only").as_deref(), Some("3"));
    }

    #[test]
    fn writes_count_and_unset_stays_local() {
        let mut bb = Blackboard::new();
        bb.set(0, "n", Value::Real(1.5));
        bb.set(0, "n", Value::Real(2.0));
        assert_eq!(bb.entry(0, "n").map(|e| e.seq), Some(2));
        assert_eq!(bb.get(0, "n").as_deref(), Some("2.000000"));
        let sub = bb.add_scope(0, false);
        bb.remap(sub, "m", "n");
        bb.unset(sub, "m");
        assert!(bb.entry(0, "n").is_some(), "unset does not follow a remap");
        bb.unset(0, "n");
        assert!(bb.entry(0, "n").is_none());
        assert!(bb.entry(sub, "m").is_none());
    }
}
