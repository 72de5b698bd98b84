//! What `[recovery] mode = "auto"` keeps without asking.

/// Why `mode = "auto"` does not keep `repair` of `failed` without the
/// operator, if it does not: it would drop an action or a condition of the
/// failed step (the one that failed, or the check that verifies it), or make a
/// result constant (a node that always succeeds or fails, forces a result, or
/// decides by a script).
pub fn auto_refusal(
    failed: &crate::bt::model::Node,
    repair: &crate::bt::model::Node,
    vocabulary: &crate::dialogue::planner::Vocabulary,
) -> Option<String> {
    use crate::bt::model::Node;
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
    const CONSTANT: [&str; 7] = [
        "AlwaysSuccess",
        "AlwaysFailure",
        "ForceSuccess",
        "ForceFailure",
        "ScriptCondition",
        "Script",
        "SetBlackboard",
    ];
    const DECIDING: [&str; 4] = ["_successIf", "_failureIf", "_skipIf", "_while"];
    for n in &new {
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
