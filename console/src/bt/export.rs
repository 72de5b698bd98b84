//! A tree for other tools and for reports: Graphviz DOT, Mermaid (GitHub
//! renders it in an issue), nested JSON, and an SVG picture. With marks, each
//! node carries the status and counter a recorded run left at that moment.

use super::engine::{Category, NodeInfo, Status};
use super::render::{counter_text, label, Mark, Marks};
use crate::text::printable;
use std::fmt::Write;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Dot,
    Mermaid,
    Json,
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Format, String> {
        match s {
            "dot" => Ok(Format::Dot),
            "mermaid" => Ok(Format::Mermaid),
            "json" => Ok(Format::Json),
            _ => Err(format!("'{s}': give dot, mermaid or json")),
        }
    }
}

/// What a node shows besides its label: its status (or "was" status) and
/// counter, as the text render words them.
fn state(m: &Mark) -> (Option<String>, Option<String>) {
    let counter = match (m.status, m.counter, m.reached) {
        (Status::Running, c, _) => c,
        (_, Some(c), Some(r)) if c.done == 0 => Some(r),
        (_, c, _) => c,
    }
    .map(|c| counter_text(c, m.status == Status::Running));
    let status = if m.status != Status::Idle {
        Some(m.status.as_str().to_string())
    } else if m.halted {
        Some("halted".to_string())
    } else {
        m.last.map(|s| format!("was {}", s.as_str()))
    };
    (status, counter)
}

/// The one-line label of a node, printable, with its state after a " · ".
fn text(info: &NodeInfo, marks: Option<&Marks>) -> String {
    let mut s = printable(&label(info)).into_owned();
    if let Some(m) = marks.map(|m| m.get(info.uid)) {
        let (status, counter) = state(&m);
        for part in [counter, status].into_iter().flatten() {
            s.push_str(" · ");
            s.push_str(&part);
        }
    }
    s
}

/// The colour of a status (fill), shared by DOT, Mermaid and SVG.
fn fill(marks: Option<&Marks>, uid: u32) -> &'static str {
    let Some(m) = marks.map(|m| m.get(uid)) else {
        return "#ffffff";
    };
    match (m.status, m.last) {
        (Status::Running, _) => "#fff3bf",
        (Status::Success, _) | (Status::Idle, Some(Status::Success)) => "#d3f9d8",
        (Status::Failure, _) | (Status::Idle, Some(Status::Failure)) => "#ffe3e3",
        (Status::Skipped, _) | (Status::Idle, Some(Status::Skipped)) => "#e9ecef",
        _ => "#ffffff",
    }
}

pub fn export(infos: &[NodeInfo], marks: Option<&Marks>, format: Format) -> String {
    match format {
        Format::Dot => dot(infos, marks),
        Format::Mermaid => mermaid(infos, marks),
        Format::Json => {
            let root = infos.first().map(|i| json(infos, i.uid, marks));
            serde_json::to_string_pretty(&root).unwrap_or_default() + "\n"
        }
    }
}

fn dot(infos: &[NodeInfo], marks: Option<&Marks>) -> String {
    let mut x = String::from("digraph tree {\n  node [fontname=\"Helvetica\", style=filled];\n");
    for i in infos {
        let shape = match i.category {
            Category::Control => "box",
            Category::Decorator => "hexagon",
            Category::Condition => "ellipse",
            Category::Action => "box, style=\"rounded,filled\"",
            Category::SubTree => "box3d",
        };
        let label = text(i, marks).replace('\\', "\\\\").replace('"', "\\\"");
        let _ = writeln!(
            x,
            "  n{} [label=\"{label}\", shape={shape}, fillcolor=\"{}\"];",
            i.uid,
            fill(marks, i.uid)
        );
    }
    for i in infos {
        for c in &i.children {
            let _ = writeln!(x, "  n{} -> n{c};", i.uid);
        }
    }
    x.push_str("}\n");
    x
}

fn mermaid(infos: &[NodeInfo], marks: Option<&Marks>) -> String {
    let mut x = String::from("flowchart TD\n");
    for i in infos {
        // Mermaid's own entity for a quote; nothing else in a quoted label needs it.
        let label = text(i, marks).replace('"', "#quot;");
        let (open, close) = match i.category {
            Category::Condition => ("([\"", "\"])"),
            Category::Decorator => ("{{\"", "\"}}"),
            Category::SubTree => ("[[\"", "\"]]"),
            _ => ("[\"", "\"]"),
        };
        let _ = writeln!(x, "  n{}{open}{label}{close}", i.uid);
        if marks.is_some() {
            let _ = writeln!(x, "  style n{} fill:{}", i.uid, fill(marks, i.uid));
        }
    }
    for i in infos {
        for c in &i.children {
            let _ = writeln!(x, "  n{} --> n{c}", i.uid);
        }
    }
    x
}

fn json(infos: &[NodeInfo], uid: u32, marks: Option<&Marks>) -> serde_json::Value {
    let Some(i) = infos.get(uid as usize - 1) else {
        return serde_json::Value::Null;
    };
    let mut v = serde_json::json!({
        "uid": i.uid,
        "id": i.id,
        "kind": i.category,
        "line": i.span.line,
    });
    if let Some(n) = &i.name {
        v["name"] = serde_json::json!(n);
    }
    if !i.ports.is_empty() {
        let ports: serde_json::Map<_, _> = i
            .ports
            .iter()
            .map(|(k, val)| (k.clone(), serde_json::json!(val)))
            .collect();
        v["ports"] = serde_json::Value::Object(ports);
    }
    if let Some(m) = marks.map(|m| m.get(uid)) {
        let (status, counter) = state(&m);
        v["status"] = serde_json::json!(status);
        v["counter"] = serde_json::json!(counter);
    }
    if !i.children.is_empty() {
        v["children"] = i.children.iter().map(|c| json(infos, *c, marks)).collect();
    }
    v
}

const ROW: f64 = 64.0;
const BOX_H: f64 = 34.0;
const GAP: f64 = 14.0;
const CHAR_W: f64 = 6.6;

/// The tree as a picture: a box per node, children below their parent, each
/// box filled by its status.
pub fn svg(infos: &[NodeInfo], marks: Option<&Marks>) -> String {
    let labels: Vec<String> = infos.iter().map(|i| text(i, marks)).collect();
    let own_w: Vec<f64> = labels
        .iter()
        .map(|l| l.chars().count() as f64 * CHAR_W + 20.0)
        .collect();
    // Subtree widths bottom-up (children come after their parent in uid order).
    let mut width = own_w.clone();
    // The width a node's children take side by side.
    let children_span = |i: &NodeInfo, width: &[f64]| {
        i.children
            .iter()
            .map(|c| width[*c as usize - 1])
            .sum::<f64>()
            + GAP * (i.children.len().saturating_sub(1)) as f64
    };
    for i in infos.iter().rev() {
        let kids = children_span(i, &width);
        let k = i.uid as usize - 1;
        width[k] = width[k].max(kids);
    }
    // Positions top-down: each node centred over the span its subtree takes.
    let mut left = vec![0.0; infos.len()];
    let mut centre = vec![0.0; infos.len()];
    for i in infos {
        let k = i.uid as usize - 1;
        centre[k] = left[k] + width[k] / 2.0;
        let kids = children_span(i, &width);
        let mut x = left[k] + (width[k] - kids) / 2.0;
        for c in &i.children {
            left[*c as usize - 1] = x;
            x += width[*c as usize - 1] + GAP;
        }
    }
    let total_w = width.first().copied().unwrap_or(0.0) + 2.0 * GAP;
    let depth = infos.iter().map(|i| i.depth).max().unwrap_or(0) as f64;
    let total_h = (depth + 1.0) * ROW + GAP;
    let esc = |s: &str| quick_xml::escape::escape(s).into_owned();
    let mut x = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{total_w:.0}\" height=\"{total_h:.0}\" font-family=\"Helvetica, Arial, sans-serif\" font-size=\"11\">\n"
    );
    let top = |i: &NodeInfo| GAP + i.depth as f64 * ROW;
    for i in infos {
        if let Some(p) = i.parent.and_then(|p| infos.get(p as usize - 1)) {
            let _ = writeln!(
                x,
                "  <line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"#868e96\"/>",
                GAP + centre[p.uid as usize - 1],
                top(p) + BOX_H,
                GAP + centre[i.uid as usize - 1],
                top(i)
            );
        }
    }
    for i in infos {
        let k = i.uid as usize - 1;
        let (w, cx, y) = (own_w[k], GAP + centre[k], top(i));
        let rx = match i.category {
            Category::Action => 10,
            Category::Condition => 17,
            _ => 2,
        };
        let _ = writeln!(
            x,
            "  <rect x=\"{:.1}\" y=\"{y:.1}\" width=\"{w:.1}\" height=\"{BOX_H}\" rx=\"{rx}\" fill=\"{}\" stroke=\"#495057\"/>",
            cx - w / 2.0,
            fill(marks, i.uid)
        );
        let _ = writeln!(
            x,
            "  <text x=\"{cx:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>",
            y + BOX_H / 2.0 + 4.0,
            esc(&labels[k])
        );
    }
    x.push_str("</svg>\n");
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bt::engine::{NodeEvent, Status};

    fn infos() -> Vec<NodeInfo> {
        let doc = crate::bt::parse_document(
            r#"<root BTCPP_format="4"><BehaviorTree ID="T"><Sequence name="s"><IsReady/><RetryUntilSuccessful num_attempts="2"><Pick name="pick &quot;it&quot;"/></RetryUntilSuccessful></Sequence></BehaviorTree></root>"#,
            "t.xml",
        )
        .unwrap();
        let known = crate::bt::known_leaves::KnownLeaves::from_ids([
            (
                "IsReady".to_string(),
                Some(crate::bt::schema::LeafKind::Condition),
            ),
            (
                "Pick".to_string(),
                Some(crate::bt::schema::LeafKind::Action),
            ),
        ]);
        let mut f = crate::bt::dry_run::ScriptedFactory::default();
        let (t, _) = crate::bt::engine::build_tree(
            &doc,
            &mut f,
            crate::bt::engine::BuildOptions {
                known_leaves: Some(&known),
                ..Default::default()
            },
        )
        .unwrap();
        t.infos().to_vec()
    }

    fn marks() -> Marks {
        let mut m = Marks::new(4);
        let t = |uid, to| NodeEvent::Transition {
            uid,
            id: String::new(),
            from: Status::Idle,
            to,
        };
        m.apply(&t(1, Status::Running));
        m.apply(&t(2, Status::Success));
        m.apply(&t(4, Status::Running));
        m
    }

    #[test]
    fn every_format_names_each_node_and_edge_with_its_state() {
        let (i, m) = (infos(), marks());
        let dot = export(&i, Some(&m), Format::Dot);
        assert!(
            dot.contains("n4 [label=\"pick \\\"it\\\" (Pick) · RUNNING\""),
            "{dot}"
        );
        assert!(dot.contains("n3 -> n4;") && dot.contains("shape=ellipse"));
        let mer = export(&i, Some(&m), Format::Mermaid);
        assert!(mer.contains("n2([\"IsReady · SUCCESS\"])"), "{mer}");
        assert!(
            mer.contains("n4[\"pick #quot;it#quot; (Pick) · RUNNING\"]"),
            "{mer}"
        );
        assert!(mer.contains("n1 --> n3"));
        let json: serde_json::Value =
            serde_json::from_str(&export(&i, Some(&m), Format::Json)).unwrap();
        assert_eq!(json["children"][1]["children"][0]["status"], "RUNNING");
        assert_eq!(json["children"][1]["ports"]["num_attempts"], "2");
        let svg = svg(&i, Some(&m));
        assert_eq!(svg.matches("<rect").count(), 4);
        assert!(
            svg.contains("pick &quot;it&quot; (Pick) · RUNNING"),
            "{svg}"
        );
        assert!(svg.contains("#fff3bf") && svg.contains("#d3f9d8"));
    }
}
