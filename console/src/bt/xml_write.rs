//! [`Document`] → XML that BehaviorTree.CPP 4 loads. Reading what this writes gives
//! the same document back (spans aside); `btcpp` mode also turns the `Selector`
//! alias into `Fallback` and adds `BTCPP_format="4"` when missing.

use super::model::*;
use super::schema::SELECTOR_ALIAS;
use std::fmt::Write;

#[derive(Debug, Clone, Copy, Default)]
pub struct WriteOptions {
    /// Strict BT.CPP output: no extensions.
    pub btcpp: bool,
    /// Write the trees of included files in place of their `<include>`s.
    pub inline_includes: bool,
}

pub fn write_document(doc: &Document, opts: WriteOptions) -> String {
    let mut out = String::with_capacity(
        256 + 48
            * doc
                .trees
                .iter()
                .flat_map(|t| &t.children)
                .map(Node::count)
                .sum::<usize>(),
    );
    out.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<root");
    if opts.btcpp && doc.root_attr("BTCPP_format").is_none() {
        out.push_str(" BTCPP_format=\"4\"");
    }
    attrs(&mut out, &doc.root_attrs);
    out.push_str(">\n");
    for inc in &doc.includes {
        if opts.inline_includes && inc.resolved {
            continue;
        }
        out.push_str("  <include");
        if let Some(p) = &inc.path {
            attr(&mut out, "path", p);
        }
        attrs(&mut out, &inc.attrs);
        out.push_str("/>\n");
    }
    // An included tree is written by its own file, unless includes are inlined.
    for tree in doc
        .trees
        .iter()
        .filter(|t| opts.inline_includes || t.file.is_none())
    {
        out.push_str("  <BehaviorTree");
        if let Some(id) = &tree.id {
            attr(&mut out, "ID", id);
        }
        attrs(&mut out, &tree.attrs);
        if tree.children.is_empty() {
            out.push_str("/>\n");
            continue;
        }
        out.push_str(">\n");
        for n in &tree.children {
            node(&mut out, n, 2, opts);
        }
        out.push_str("  </BehaviorTree>\n");
    }
    // One <TreeNodesModel> per file: inlined includes bring their entries into it.
    let models: Vec<&NodesModel> = doc
        .models
        .iter()
        .filter(|m| opts.inline_includes || m.file.is_none())
        .collect();
    let groups: Vec<Vec<&ModelEntry>> = if opts.inline_includes && !models.is_empty() {
        vec![models.iter().flat_map(|m| &m.entries).collect()]
    } else {
        models.iter().map(|m| m.entries.iter().collect()).collect()
    };
    for entries in groups {
        out.push_str("  <TreeNodesModel>\n");
        for e in entries {
            let _ = write!(out, "    <{}", e.kind.as_str());
            attr(&mut out, "ID", &e.id);
            attrs(&mut out, &e.attrs);
            if e.ports.is_empty() {
                out.push_str("/>\n");
                continue;
            }
            out.push_str(">\n");
            for p in &e.ports {
                let _ = write!(out, "      <{}", p.direction.tag());
                attr(&mut out, "name", &p.name);
                if let Some(t) = &p.type_name {
                    attr(&mut out, "type", t);
                }
                if let Some(d) = &p.default {
                    attr(&mut out, "default", d);
                }
                if p.description.is_empty() {
                    out.push_str("/>\n");
                } else {
                    let _ = writeln!(out, ">{}</{}>", escape(&p.description), p.direction.tag());
                }
            }
            let _ = writeln!(out, "    </{}>", e.kind.as_str());
        }
        out.push_str("  </TreeNodesModel>\n");
    }
    out.push_str("</root>\n");
    out
}

fn node(out: &mut String, n: &Node, depth: usize, opts: WriteOptions) {
    let id = if opts.btcpp && n.id == SELECTOR_ALIAS {
        "Fallback"
    } else {
        n.id.as_str()
    };
    for _ in 0..depth {
        out.push_str("  ");
    }
    let tag = match n.form {
        NodeForm::Compact => id,
        NodeForm::Explicit(t) => t.as_str(),
    };
    out.push('<');
    out.push_str(tag);
    if let NodeForm::Explicit(_) = n.form {
        attr(out, "ID", id);
    }
    attrs(out, &n.attrs);
    if n.children.is_empty() {
        out.push_str("/>\n");
        return;
    }
    out.push_str(">\n");
    for c in &n.children {
        node(out, c, depth + 1, opts);
    }
    for _ in 0..depth {
        out.push_str("  ");
    }
    let _ = writeln!(out, "</{tag}>");
}

fn attrs(out: &mut String, a: &[Attr]) {
    for a in a {
        attr(out, &a.key, &a.value);
    }
}

fn attr(out: &mut String, key: &str, value: &str) {
    out.push(' ');
    out.push_str(key);
    out.push_str("=\"");
    out.push_str(&escape(value));
    out.push('"');
}

/// XML escaping, plus character references for whitespace that attribute-value
/// normalisation would otherwise turn into spaces.
fn escape(s: &str) -> std::borrow::Cow<'_, str> {
    if !s.contains(['&', '<', '>', '"', '\'', '\n', '\r', '\t']) {
        return std::borrow::Cow::Borrowed(s);
    }
    let mut o = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            '\n' => o.push_str("&#10;"),
            '\r' => o.push_str("&#13;"),
            '\t' => o.push_str("&#9;"),
            c => o.push(c),
        }
    }
    std::borrow::Cow::Owned(o)
}
