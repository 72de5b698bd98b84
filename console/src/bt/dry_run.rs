//! Scripted leaves for `bt run`: each leaf instance plays a sequence like
//! `S,F*2,R*3` (SUCCESS, FAILURE twice, RUNNING three times), the last value
//! repeating forever.

use super::engine::{Leaf, LeafCtx, LeafError, LeafFactory, LeafSpec, Status};
use std::collections::BTreeSet;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Script {
    steps: Vec<(Status, u32)>,
}

impl Default for Script {
    /// `S`: succeed every time.
    fn default() -> Self {
        Script {
            steps: vec![(Status::Success, 1)],
        }
    }
}

impl std::str::FromStr for Script {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut steps = Vec::new();
        for part in s.split(',') {
            let part = part.trim();
            let (code, count) = match part.split_once('*') {
                Some((c, n)) => {
                    let n: u32 = n.trim().parse().map_err(|_| {
                        format!("`{part}`: the count after * must be a positive whole number")
                    })?;
                    if n == 0 {
                        return Err(format!("`{part}`: the count after * must be at least 1"));
                    }
                    (c.trim(), n)
                }
                None => (part, 1),
            };
            let status = match code {
                "S" | "s" => Status::Success,
                "F" | "f" => Status::Failure,
                "R" | "r" => Status::Running,
                "" => return Err(format!("empty step in `{s}`")),
                other => {
                    return Err(format!(
                        "`{other}` is not a status: use S, F or R (optionally *N)"
                    ))
                }
            };
            steps.push((status, count));
        }
        Ok(Script { steps })
    }
}

impl Script {
    /// The value of the `n`-th call (0-based).
    pub fn at(&self, mut n: u64) -> Status {
        for &(s, count) in &self.steps {
            if n < count as u64 {
                return s;
            }
            n -= count as u64;
        }
        self.steps.last().map(|s| s.0).unwrap_or(Status::Success)
    }
}

/// `KEY=SEQ`, as given to `--behave`.
pub fn parse_behave(arg: &str) -> Result<(String, Script), String> {
    let (key, seq) = arg.split_once('=').ok_or_else(|| {
        format!("`{arg}`: expected KEY=SEQ, e.g. PutOneStrawberryInBlender=F,F,S")
    })?;
    let key = key.trim();
    if key.is_empty() {
        return Err(format!("`{arg}`: the key before = is empty"));
    }
    Ok((
        key.to_string(),
        seq.parse().map_err(|e| format!("--behave {key}: {e}"))?,
    ))
}

/// One leaf instance playing its script; every start() and tick() takes one value.
/// Without a script it always succeeds (and allocates nothing, for big trees).
pub struct ScriptedLeaf {
    script: Option<Script>,
    calls: u64,
}

impl ScriptedLeaf {
    pub fn new(script: Script) -> Self {
        ScriptedLeaf {
            script: Some(script),
            calls: 0,
        }
    }

    pub fn always_success() -> Self {
        ScriptedLeaf {
            script: None,
            calls: 0,
        }
    }

    fn next(&mut self) -> Status {
        let s = self
            .script
            .as_ref()
            .map_or(Status::Success, |s| s.at(self.calls));
        self.calls += 1;
        s
    }
}

impl Leaf for ScriptedLeaf {
    fn start(&mut self, _: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        Ok(self.next())
    }

    fn tick(&mut self, _: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        Ok(self.next())
    }

    fn halt(&mut self, _: &mut LeafCtx<'_>) {}
}

/// The leaf without a script: SUCCESS on every call. A zero-sized type, so its
/// box allocates nothing.
struct AlwaysSucceeds;

impl Leaf for AlwaysSucceeds {
    fn start(&mut self, _: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        Ok(Status::Success)
    }

    fn tick(&mut self, _: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        Ok(Status::Success)
    }

    fn halt(&mut self, _: &mut LeafCtx<'_>) {}
}

/// Gives each leaf the script of the `--behave` entry matching its `name`
/// attribute, else its ID, else `S`.
#[derive(Default)]
pub struct ScriptedFactory {
    behaves: Vec<(String, Script)>,
    used: BTreeSet<String>,
}

impl ScriptedFactory {
    pub fn new(behaves: Vec<(String, Script)>) -> Self {
        ScriptedFactory {
            behaves,
            used: BTreeSet::new(),
        }
    }

    /// Keys that matched no leaf: most likely typos.
    pub fn unused_keys(&self) -> Vec<&str> {
        self.behaves
            .iter()
            .map(|(k, _)| k.as_str())
            .filter(|k| !self.used.contains(*k))
            .collect()
    }

    fn find(&self, key: &str) -> Option<&Script> {
        // The last entry for a key wins, as with repeated command-line options.
        self.behaves
            .iter()
            .rev()
            .find(|(k, _)| k == key)
            .map(|(_, s)| s)
    }
}

impl LeafFactory for ScriptedFactory {
    fn create(&mut self, spec: &LeafSpec<'_>) -> Result<Box<dyn Leaf>, LeafError> {
        let by_name = spec
            .name
            .and_then(|n| self.find(n).map(|s| (n.to_string(), s.clone())));
        let chosen =
            by_name.or_else(|| self.find(spec.id).map(|s| (spec.id.to_string(), s.clone())));
        Ok(match chosen {
            Some((key, script)) => {
                self.used.insert(key);
                Box::new(ScriptedLeaf::new(script))
            }
            // Keeps no count (it has nothing to play), so a big tree's leaves
            // take no memory at all.
            None => Box::new(AlwaysSucceeds),
        })
    }
}

/// `doc` built with inert leaves (each answers no status of its own), for
/// its shape and its horizon estimate; None when it does not build.
pub fn inert_tree(doc: &super::Document) -> Option<super::engine::Tree> {
    let mut f = ScriptedFactory::new(Vec::new());
    super::engine::build_tree(doc, &mut f, super::engine::BuildOptions::default())
        .ok()
        .map(|(t, _)| t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scripts_repeat_their_last_value() {
        let s: Script = "F*2,R,S".parse().unwrap();
        let got: Vec<Status> = (0..6).map(|n| s.at(n)).collect();
        use Status::*;
        assert_eq!(got, [Failure, Failure, Running, Success, Success, Success]);
        assert!("X".parse::<Script>().is_err());
        assert!("S*0".parse::<Script>().is_err());
        assert!("S,,F".parse::<Script>().is_err());
        assert!(parse_behave("noequals").is_err());
        assert_eq!(parse_behave("A = F").unwrap().0, "A");
    }
}
