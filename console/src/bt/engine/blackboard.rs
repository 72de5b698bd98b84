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
}

#[derive(Debug, Clone, Default)]
struct Scope {
    parent: Option<usize>,
    entries: HashMap<String, Entry>,
    /// child key → parent key (`port="{parent_key}"` on the SubTree element)
    remaps: HashMap<String, String>,
    autoremap: bool,
}

/// A write, for the event stream: which scope and key, and the value written.
#[derive(Debug, Clone, PartialEq)]
pub struct Write {
    pub scope: usize,
    pub key: String,
    pub value: Option<Value>,
}

#[derive(Debug, Clone, Default)]
pub struct Blackboard {
    scopes: Vec<Scope>,
    /// Writes since the engine last collected them, when recording.
    pub(crate) log: Option<Vec<Write>>,
}

impl Blackboard {
    pub fn new() -> Self {
        Blackboard {
            scopes: vec![Scope::default()],
            log: None,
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
        self.scopes[scope]
            .remaps
            .insert(child_key.to_string(), parent_key.to_string());
    }

    /// Where `key` of `scope` lives or would be created (BT.CPP `createEntryImpl`):
    /// this scope if it holds it, else through a remap or autoremap to the parent.
    /// The hops are bounded by the number of scopes.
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

    /// BT.CPP `getEntry`: this scope, then a remap or autoremap to the parent.
    pub fn entry(&self, scope: usize, key: &str) -> Option<&Entry> {
        let (s, k) = self.place(scope, key);
        self.scopes[s].entries.get(k)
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
        let (s, k) = self.place(scope, key);
        // `place` borrows self: copy the key out only when it is not the caller's.
        if std::ptr::eq(k, key) {
            self.write(s, key, Some(value.into()));
        } else {
            let k = k.to_string();
            self.write(s, &k, Some(value.into()));
        }
    }

    /// Sets an entry in this very scope (SubTree literal ports).
    pub fn set_local(&mut self, scope: usize, key: &str, value: impl Into<Value>) {
        self.write(scope, key, Some(value.into()));
    }

    /// Stores a value; allocates only for a new entry (and for the log).
    fn write(&mut self, scope: usize, key: &str, value: Option<Value>) {
        if let Some(log) = &mut self.log {
            log.push(Write {
                scope,
                key: key.to_string(),
                value: value.clone(),
            });
        }
        let entries = &mut self.scopes[scope].entries;
        let e = match entries.get_mut(key) {
            Some(e) => e,
            None => entries.entry(key.to_string()).or_default(),
        };
        e.seq += 1;
        e.value = value;
    }

    /// Empties an entry (it stays declared) and marks it retyped (see [`Entry::retyped`]).
    pub fn clear_retyped(&mut self, scope: usize, key: &str) {
        let (s, k) = self.place(scope, key);
        let k = k.to_string();
        self.write(s, &k, None);
        if let Some(e) = self.scopes[s].entries.get_mut(&k) {
            e.retyped = true;
        }
    }

    /// Declares an empty entry where BT.CPP would create it: `scripted` for a
    /// script's `:=`, else a `{key}` port.
    pub fn create(&mut self, scope: usize, key: &str, scripted: bool) {
        let (s, k) = self.place(scope, key);
        if !self.scopes[s].entries.contains_key(k) {
            let k = k.to_string();
            self.scopes[s].entries.insert(
                k,
                Entry {
                    scripted,
                    ..Entry::default()
                },
            );
        }
    }

    /// BT.CPP `unset`: removes the entry of this scope only (a remapped key is not
    /// followed to the parent).
    pub fn unset(&mut self, scope: usize, key: &str) {
        let (scope, key) = match key.strip_prefix('@') {
            Some(k) => (0, k),
            None => (scope, key),
        };
        if self.scopes[scope].entries.remove(key).is_some() {
            if let Some(log) = &mut self.log {
                log.push(Write {
                    scope,
                    key: key.to_string(),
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
            .map(|s| s.entries.iter().map(|(k, e)| (k.as_str(), e)).collect())
            .unwrap_or_default();
        v.sort_by(|a, b| a.0.cmp(b.0));
        v
    }

    /// A scope as a script sees it.
    pub fn vars(&mut self, scope: usize) -> ScopeVars<'_> {
        ScopeVars { bb: self, scope }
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

/// One scope of a blackboard, for a script.
pub struct ScopeVars<'a> {
    bb: &'a mut Blackboard,
    scope: usize,
}

impl Vars for ScopeVars<'_> {
    fn get(&self, key: &str) -> Option<Option<&Value>> {
        self.bb.entry(self.scope, key).map(|e| e.value.as_ref())
    }

    fn create(&mut self, key: &str) {
        self.bb.create(self.scope, key, true);
    }

    fn put(&mut self, key: &str, value: Value) {
        self.bb.set(self.scope, key, value);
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
