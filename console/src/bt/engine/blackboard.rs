//! Blackboards as BT.CPP 4.10 has them: one scope per tree instance, typed
//! entries ([`Value`]) with a sequence number bumped on every write, SubTree
//! remaps and `_autoremap` to the parent, `@key` for the root. Ports read entries
//! as strings (BT.CPP's string conversion on use).

use crate::bt::script::{Value, Vars};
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
    /// Writes since the engine last collected them, when recording.
    pub(crate) log: Option<Vec<Write>>,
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
            log: Some(Vec::new()),
            ..Blackboard::new()
        }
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
        let e = &mut self.arena[slot as usize];
        if let Some(log) = &mut self.log {
            log.push(Write {
                scope: e.scope,
                key: e.key.clone(),
                value: value.clone(),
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

    /// Empties an entry (it stays declared) and marks it retyped (see [`Entry::retyped`]).
    pub fn clear_retyped(&mut self, scope: usize, key: &str) {
        let slot = self.create(scope, key, false);
        self.write(slot, None);
        self.arena[slot as usize].retyped = true;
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
            self.arena[slot as usize] = Entry::default();
            self.free.push(slot);
            self.epoch += 1;
            if let Some(log) = &mut self.log {
                log.push(Write {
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
    fn put(&mut self, name: usize, names: &[String], value: Value) {
        match self.site.slots[name] {
            MISSING => self.bb.set(self.scope, &names[name], value),
            i => self.bb.write(i, Some(value)),
        }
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
