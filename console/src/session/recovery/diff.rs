//! A repair as a tree diff: the failed step's subtree and its replacement
//! node by node, as the tree view draws them (glyph and label), compared by
//! meaning: the same kind (`Selector` ≡ `Fallback`), name and ports at the
//! same depth are the same node, whatever the XML says; and the risk every
//! frontend judges a repair by (`caution`: a lower estimate, a step grown past
//! its bound), so that keeping such a repair takes a second, explicit word.

use crate::bt::engine::NodeInfo;
use crate::bt::render;

/// What a diff line says of its node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// In both subtrees.
    Kept,
    /// Only in the running tree's step.
    Removed,
    /// Only in the repair.
    Added,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DiffLine {
    pub side: Side,
    /// Depth below the subtree's top (0).
    pub depth: usize,
    /// Glyph and label, as the tree view has them.
    pub text: String,
    /// The node's uid in its own table (the old one's for a removed line).
    pub uid: u32,
}

#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TreeDiff {
    pub lines: Vec<DiffLine>,
    pub added: usize,
    pub removed: usize,
    /// Nodes of the failed step and of its repair.
    pub old_nodes: usize,
    pub new_nodes: usize,
}

/// Above this many comparisons (old × new nodes) the diff is not searched:
/// the old subtree is shown removed and the new one added.
const MAX_CELLS: usize = 250_000;

/// A subtree's nodes from its XML lines (the element and its children, as
/// the review carries them); none when they do not read.
fn nodes(lines: &[String]) -> Vec<NodeInfo> {
    let xml = format!(
        "<root BTCPP_format=\"4\"><BehaviorTree ID=\"T\">{}</BehaviorTree></root>",
        lines.join("\n")
    );
    crate::bt::tree_nodes(&xml, "repair.xml").unwrap_or_default()
}

/// What makes two nodes the same: depth (below `top`), kind, name and ports.
fn meaning(n: &NodeInfo, top: u32) -> (u32, &str, Option<&str>, Vec<(&str, &str)>) {
    let id = if n.id == crate::bt::schema::SELECTOR_ALIAS {
        "Fallback"
    } else {
        n.id.as_str()
    };
    let mut ports: Vec<(&str, &str)> = n
        .ports
        .iter()
        .map(|(k, v)| (k.as_str(), v.as_str()))
        .collect();
    ports.sort_unstable();
    (n.depth.saturating_sub(top), id, n.name.as_deref(), ports)
}

fn line(side: Side, n: &NodeInfo, top: u32) -> DiffLine {
    DiffLine {
        side,
        depth: n.depth.saturating_sub(top) as usize,
        text: format!("{} {}", render::glyph(n), render::label(n)),
        uid: n.uid,
    }
}

/// The diff of the failed step's subtree (`old`, XML lines) and its repair
/// (`new`): the longest run of nodes the same in both (in depth-first order)
/// kept, the rest removed or added.
pub fn diff(old: &[String], new: &[String]) -> TreeDiff {
    diff_nodes(&nodes(old), &nodes(new))
}

/// The same diff of two subtrees already read (each its top node first, its
/// descendants after it depth-first, as a tree's table lists them): what the
/// tree view marks `+` after a swap is what the repair's diff said it added.
pub fn diff_nodes(a: &[NodeInfo], b: &[NodeInfo]) -> TreeDiff {
    // The BehaviorTree's own node is the subtree's top: depth 0 below it.
    let top = |v: &[NodeInfo]| v.first().map_or(0, |n| n.depth);
    let (ta, tb) = (top(a), top(b));
    let (ka, kb): (Vec<_>, Vec<_>) = (
        a.iter().map(|n| meaning(n, ta)).collect(),
        b.iter().map(|n| meaning(n, tb)).collect(),
    );
    let mut lines = Vec::with_capacity(a.len() + b.len());
    if a.len().saturating_mul(b.len()) > MAX_CELLS {
        lines.extend(a.iter().map(|n| line(Side::Removed, n, ta)));
        lines.extend(b.iter().map(|n| line(Side::Added, n, tb)));
    } else {
        // lcs[i][j]: the longest common run of a[i..] and b[j..].
        let w = b.len() + 1;
        let mut lcs = vec![0u32; (a.len() + 1) * w];
        for i in (0..a.len()).rev() {
            for j in (0..b.len()).rev() {
                lcs[i * w + j] = if ka[i] == kb[j] {
                    lcs[(i + 1) * w + j + 1] + 1
                } else {
                    lcs[(i + 1) * w + j].max(lcs[i * w + j + 1])
                };
            }
        }
        let (mut i, mut j) = (0, 0);
        while i < a.len() || j < b.len() {
            if i < a.len() && j < b.len() && ka[i] == kb[j] {
                lines.push(line(Side::Kept, &b[j], tb));
                (i, j) = (i + 1, j + 1);
            } else if i < a.len() && (j == b.len() || lcs[(i + 1) * w + j] >= lcs[i * w + j + 1]) {
                lines.push(line(Side::Removed, &a[i], ta));
                i += 1;
            } else {
                lines.push(line(Side::Added, &b[j], tb));
                j += 1;
            }
        }
    }
    let count = |s: Side| lines.iter().filter(|l| l.side == s).count();
    TreeDiff {
        added: count(Side::Added),
        removed: count(Side::Removed),
        old_nodes: a.len(),
        new_nodes: b.len(),
        lines,
    }
}

/// A repair that grows the step past this (× its size, + a few) replans more
/// than the step.
const GROWTH: usize = 3;
const GROWTH_SLACK: usize = 10;

/// Why keeping this repair takes a second, explicit word (the TUI's `K`,
/// `accept_risky` headless): it lowers the estimate, or it grows the step past
/// the bound. None when a plain keep keeps it.
pub fn caution(
    d: &TreeDiff,
    estimate_old: Option<f64>,
    estimate_new: Option<f64>,
) -> Option<String> {
    if let (Some(a), Some(b)) = (estimate_old, estimate_new) {
        if b < a {
            return Some(format!("it lowers the estimate {a:.3} → {b:.3}"));
        }
    }
    let bound = d.old_nodes.saturating_mul(GROWTH) + GROWTH_SLACK;
    (d.new_nodes > bound).then(|| {
        format!(
            "it grows the step from {} to {} nodes (more than {GROWTH}× + {GROWTH_SLACK})",
            d.old_nodes, d.new_nodes
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines(xml: &str) -> Vec<String> {
        xml.lines().map(str::to_string).collect()
    }

    const OLD: &str = r#"<Selector name="banana_or_staff">
  <Sequence>
    <Condition ID="IsBananaAvailable"/>
    <Action ID="PutOneBananaInBlender"/>
  </Sequence>
  <Action ID="InformStaffProblem" name="ask staff: banana"/>
</Selector>"#;

    #[test]
    fn a_selector_written_as_fallback_is_the_same_node_and_only_what_changed_is_marked() {
        let new = OLD
            .replace("<Selector", "<Fallback")
            .replace("</Selector", "</Fallback")
            .replace("Banana", "Kiwi");
        let d = diff(&lines(OLD), &lines(&new));
        assert_eq!((d.added, d.removed), (2, 2), "{d:#?}");
        assert_eq!((d.old_nodes, d.new_nodes), (5, 5));
        let kept: Vec<&str> = d
            .lines
            .iter()
            .filter(|l| l.side == Side::Kept)
            .map(|l| l.text.as_str())
            .collect();
        assert_eq!(kept.len(), 3, "{kept:?}");
        assert!(kept[0].contains("banana_or_staff"), "{kept:?}");
        assert_eq!(d.lines[0].depth, 0);
        // A changed port is a changed node.
        let retried = OLD.replace("<Sequence>", "<Sequence name=\"s\">");
        let d = diff(&lines(OLD), &lines(&retried));
        assert_eq!((d.added, d.removed), (1, 1));
        assert!(caution(&d, Some(0.3), Some(0.4)).is_none());
    }

    #[test]
    fn a_lower_estimate_or_a_step_grown_past_its_bound_needs_a_second_key() {
        let d = diff(&lines(OLD), &lines(OLD));
        assert_eq!((d.added, d.removed), (0, 0));
        let why = caution(&d, Some(0.344), Some(0.0)).unwrap();
        assert!(why.contains("0.344 → 0.000"), "{why}");
        let many: String = (0..30)
            .map(|k| format!("<Action ID=\"Step{k}\"/>"))
            .collect();
        let big = format!("<Sequence>{many}</Sequence>");
        let d = diff(&lines(OLD), &[big]);
        assert_eq!(d.new_nodes, 31);
        let why = caution(&d, None, None).unwrap();
        assert!(why.contains("from 5 to 31 nodes"), "{why}");
    }
}
