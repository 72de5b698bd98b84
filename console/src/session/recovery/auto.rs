//! What `[recovery] mode = "auto"` keeps without asking.
//!
//! The principle: a repair is kept without the operator only if the step can
//! succeed in it only where the failed step's own actions and conditions
//! succeeded. Every path from the repair's root to each of them passes only
//! through nodes whose SUCCESS needs their child's SUCCESS (a Sequence, a
//! RetryUntilSuccessful or Repeat of at least one, a Delay, a Timeout, the
//! paper's staff fallback); none of those nodes, nor the leaf, gains a script
//! that decides its result; and nothing is added that makes a result without
//! the robot.

use crate::bt::model::Node;

/// The pre-condition attributes that decide a node's result without ticking it.
const DECIDING: [&str; 4] = ["_successIf", "_failureIf", "_skipIf", "_while"];

/// Why `mode = "auto"` does not keep `repair` of `failed` without the
/// operator, if it does not: it would drop an action or a condition of the
/// failed step (the one that failed, or the check that verifies it), let the
/// step succeed without one of them (a wrapper that skips, inverts or replaces
/// its result, a Fallback with another way to succeed), or make a result
/// constant (a node that always succeeds or fails, forces a result, or decides
/// by a script).
pub fn auto_refusal(
    failed: &Node,
    repair: &Node,
    vocabulary: &crate::dialogue::planner::Vocabulary,
) -> Option<String> {
    fn walk<'n>(n: &'n Node, out: &mut Vec<&'n Node>) {
        // The planner's trees are shallow; the validator bounds their depth.
        out.push(n);
        for c in &n.children {
            walk(c, out);
        }
    }
    let (mut old, mut new) = (Vec::new(), Vec::new());
    walk(failed, &mut old);
    walk(repair, &mut new);
    let leaf = |n: &Node| vocabulary.action(&n.id).is_some() || vocabulary.has_condition(&n.id);
    let mut dropped: Vec<&str> = old
        .iter()
        .filter(|n| leaf(n) && !new.iter().any(|m| m.id == n.id))
        .map(|n| n.id.as_str())
        .collect();
    dropped.dedup();
    if !dropped.is_empty() {
        return Some(format!(
            "it drops {} of the failed step",
            dropped.join(", ")
        ));
    }
    if let Some(why) = constant(&old, &new) {
        return Some(why);
    }
    let staff = |n: &Node| {
        n.children.is_empty()
            && (n.id == crate::exec::INFORM_STAFF || vocabulary.staff.as_deref() == Some(&n.id))
    };
    let kept: Vec<&str> = old
        .iter()
        .filter(|n| leaf(n) && !staff(n))
        .map(|n| n.id.as_str())
        .collect();
    let guards = Guards {
        old: &old,
        kept: &kept,
        staff: &staff,
    };
    guards.unguarded(repair, None)
}

/// A node added that makes a result without the robot, or a deciding script
/// of a kind the failed step did not have.
fn constant(old: &[&Node], new: &[&Node]) -> Option<String> {
    const CONSTANT: [&str; 7] = [
        "AlwaysSuccess",
        "AlwaysFailure",
        "ForceSuccess",
        "ForceFailure",
        "ScriptCondition",
        "Script",
        "SetBlackboard",
    ];
    for n in new {
        let had = |f: &dyn Fn(&&Node) -> bool| old.iter().any(f);
        if CONSTANT.contains(&n.id.as_str()) && !had(&|m| m.id == n.id) {
            return Some(format!(
                "it adds a {} (a result not made by the robot)",
                n.id
            ));
        }
        if let Some(a) = n.attrs.iter().find(|a| DECIDING.contains(&a.key.as_str())) {
            if !had(&|m| m.attr(&a.key).is_some()) {
                return Some(format!(
                    "it gives {} a {} script (a result not made by the robot)",
                    n.id, a.key
                ));
            }
        }
    }
    None
}

/// The walk down the repair that finds a kept leaf behind a node that lets
/// the step succeed without it.
struct Guards<'a, 'n> {
    old: &'a [&'n Node],
    /// The failed step's actions and conditions, its staff fallback aside.
    kept: &'a [&'a str],
    staff: &'a dyn Fn(&Node) -> bool,
}

impl Guards<'_, '_> {
    /// The refusal for the first kept leaf under `n` that a node on its path
    /// (`guard`: the first such node above `n`, and why) lets the step
    /// succeed without.
    fn unguarded(&self, n: &Node, guard: Option<String>) -> Option<String> {
        let guard = guard.or_else(|| self.script(n));
        if n.children.is_empty() && self.kept.contains(&n.id.as_str()) {
            return guard.map(|why| {
                format!(
                    "it puts {} under {why}, so the step could succeed without it (auto keeps only Sequences, RetryUntilSuccessful and Repeat of at least 1, Delay, Timeout and the staff fallback on the way to the step's actions and conditions)",
                    n.id
                )
            });
        }
        // The planner's trees are shallow; the validator bounds their depth.
        n.children.iter().enumerate().find_map(|(i, c)| {
            let below = guard.clone().or_else(|| self.passes(n, i).err());
            self.unguarded(c, below)
        })
    }

    /// A deciding script on `n` that the same node of the failed step did not
    /// have as it is (`_skipIf="true"` on the action, `_successIf` on its
    /// Sequence).
    fn script(&self, n: &Node) -> Option<String> {
        n.attrs
            .iter()
            .filter(|a| DECIDING.contains(&a.key.as_str()))
            .find(|a| {
                !self
                    .old
                    .iter()
                    .any(|m| m.id == n.id && m.attr_value(&a.key) == Some(a.value.as_str()))
            })
            .map(|a| format!("{}=\"{}\" on {}", a.key, a.value, n.id))
    }

    /// Whether `n`'s SUCCESS needs the SUCCESS of its child `i`: `Err` says
    /// why not.
    fn passes(&self, n: &Node, i: usize) -> Result<(), String> {
        let at_least_one = |port: &str| match n.attr_value(port).map(str::parse::<i64>) {
            Some(Ok(k)) if k >= 1 => Ok(()),
            _ => Err(format!(
                "{} {} with {port}=\"{}\" (not a number of at least 1)",
                article(&n.id),
                n.id,
                n.attr_value(port).unwrap_or_default()
            )),
        };
        match n.id.as_str() {
            "Sequence" | "SequenceWithMemory" | "ReactiveSequence" | "Delay" | "Timeout" => Ok(()),
            "RetryUntilSuccessful" => at_least_one("num_attempts"),
            "Repeat" => at_least_one("num_cycles"),
            // The paper's staff fallback: the step first, then only the staff
            // (where the run holds for a repair).
            "Fallback" | "ReactiveFallback" | "Selector"
                if i == 0 && n.children.len() > 1 && n.children[1..].iter().all(self.staff) =>
            {
                Ok(())
            }
            "Fallback" | "ReactiveFallback" | "Selector" => Err(format!(
                "{} {} with another child that can succeed in its place",
                article(&n.id),
                n.id
            )),
            id => Err(format!("{} {id}", article(id))),
        }
    }
}

fn article(id: &str) -> &'static str {
    if id.starts_with(['A', 'E', 'I', 'O', 'U']) {
        "an"
    } else {
        "a"
    }
}
