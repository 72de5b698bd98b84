//! Blackboards: one scope per tree instance, SubTree remapping between them.
//! Values are strings, as in XML; typed ports parse them when read.

use std::collections::HashMap;

#[derive(Debug, Clone, Default)]
struct Scope {
    parent: Option<usize>,
    entries: HashMap<String, String>,
    /// child key → parent key (`port="{parent_key}"` on the SubTree element)
    remaps: HashMap<String, String>,
    autoremap: bool,
}

#[derive(Debug, Clone, Default)]
pub struct Blackboard {
    scopes: Vec<Scope>,
}

impl Blackboard {
    pub fn new() -> Self {
        Blackboard {
            scopes: vec![Scope::default()],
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

    /// Where `key` of `scope` really lives: (scope, key), following remaps and autoremap.
    fn resolve<'k>(&'k self, mut scope: usize, mut key: &'k str) -> (usize, &'k str) {
        loop {
            let s = &self.scopes[scope];
            if let (Some(pk), Some(parent)) = (s.remaps.get(key), s.parent) {
                scope = parent;
                key = pk;
                continue;
            }
            if s.entries.contains_key(key) {
                return (scope, key);
            }
            match s.parent {
                Some(parent) if s.autoremap && !key.starts_with('_') => scope = parent,
                _ => return (scope, key),
            }
        }
    }

    pub fn get(&self, scope: usize, key: &str) -> Option<&str> {
        let (s, k) = self.resolve(scope, key);
        self.scopes[s].entries.get(k).map(String::as_str)
    }

    pub fn set(&mut self, scope: usize, key: &str, value: impl Into<String>) {
        let (s, k) = self.resolve(scope, key);
        let k = k.to_string();
        self.scopes[s].entries.insert(k, value.into());
    }

    /// Sets an entry in this very scope (SubTree literal ports).
    pub fn set_local(&mut self, scope: usize, key: &str, value: impl Into<String>) {
        self.scopes[scope]
            .entries
            .insert(key.to_string(), value.into());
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
        assert_eq!(bb.get(sub, "target"), Some("kitchen"));
        assert_eq!(
            bb.get(sub, "goal"),
            None,
            "no autoremap: parent keys are invisible"
        );
        bb.set(sub, "target", "lab");
        assert_eq!(bb.get(0, "goal"), Some("lab"));
        let auto = bb.add_scope(0, true);
        assert_eq!(bb.get(auto, "goal"), Some("lab"));
        bb.set(auto, "new", "x");
        assert_eq!(bb.get(0, "new"), Some("x"));
        bb.set(auto, "_private", "p");
        assert_eq!(bb.get(0, "_private"), None);
        assert_eq!(bb.get(auto, "_private"), Some("p"));
    }
}
