//! XML → [`Document`] with line:column for every element and attribute.
//!
//! quick-xml does the tokenizing, unescaping and well-formedness checks; this module
//! adds positions, the nesting limit and the mapping onto the BT.CPP document shape.
//! Semantic problems (unknown nodes, child counts, ports) are left to `validate`.

use super::model::*;
use super::span::LineIndex;
use super::Span;
use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;

/// BT.CPP rejects deeper XML; so do we, before anything recurses over it.
pub const MAX_DEPTH: usize = 256;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ReadError {
    #[error("{file}: {message}")]
    Io { file: String, message: String },
    #[error("{file}:{span}: {message}")]
    Syntax {
        file: String,
        span: Span,
        message: String,
    },
}

impl ReadError {
    pub fn span(&self) -> Option<Span> {
        match self {
            ReadError::Io { .. } => None,
            ReadError::Syntax { span, .. } => Some(*span),
        }
    }
}

/// A generic element, before it is given a BT meaning.
struct Elem {
    name: String,
    attrs: Vec<Attr>,
    children: Vec<Elem>,
    text: String,
    span: Span,
}

pub fn parse_document(text: &str, file: &str) -> Result<Document, ReadError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let root = parse_elements(text, file)?;
    build_document(root, file)
}

fn syntax(file: &str, span: Span, message: impl Into<String>) -> ReadError {
    ReadError::Syntax {
        file: file.to_string(),
        span,
        message: message.into(),
    }
}

fn parse_elements(text: &str, file: &str) -> Result<Elem, ReadError> {
    let index = LineIndex::new(text);
    let mut reader = Reader::from_str(text);
    reader.config_mut().check_end_names = true;
    let mut stack: Vec<Elem> = Vec::new();
    let mut root: Option<Elem> = None;

    loop {
        let start = reader.buffer_position() as usize;
        let event = reader.read_event().map_err(|e| {
            let at = index.span(reader.error_position() as usize);
            syntax(file, at, format!("malformed XML: {e}"))
        })?;
        let end = reader.buffer_position() as usize;
        match event {
            Event::Start(e) | Event::Empty(e) if root.is_some() => {
                let _ = e;
                return Err(syntax(
                    file,
                    index.span(start),
                    "content after the root element: a file has exactly one <root>",
                ));
            }
            Event::Start(e) => {
                if stack.len() >= MAX_DEPTH {
                    return Err(syntax(
                        file,
                        index.span(start),
                        format!(
                            "XML nesting deeper than {MAX_DEPTH} levels is rejected (as in BT.CPP)"
                        ),
                    ));
                }
                stack.push(element(&e, &text[start..end], start, &index, file)?);
            }
            Event::Empty(e) => {
                if stack.len() >= MAX_DEPTH {
                    return Err(syntax(
                        file,
                        index.span(start),
                        format!(
                            "XML nesting deeper than {MAX_DEPTH} levels is rejected (as in BT.CPP)"
                        ),
                    ));
                }
                let el = element(&e, &text[start..end], start, &index, file)?;
                match stack.last_mut() {
                    Some(parent) => parent.children.push(el),
                    None => root = Some(el),
                }
            }
            Event::End(_) => {
                // check_end_names guarantees a matching open element.
                let Some(el) = stack.pop() else {
                    return Err(syntax(
                        file,
                        index.span(start),
                        "closing tag without an opening tag",
                    ));
                };
                match stack.last_mut() {
                    Some(parent) => parent.children.push(el),
                    None => root = Some(el),
                }
            }
            Event::Text(t) => {
                let s = t
                    .unescape()
                    .map_err(|e| syntax(file, index.span(start), format!("malformed text: {e}")))?;
                match stack.last_mut() {
                    Some(parent) => parent.text.push_str(&s),
                    None if s.trim().is_empty() => {}
                    None => {
                        return Err(syntax(
                            file,
                            index.span(start),
                            "text outside the root element",
                        ))
                    }
                }
            }
            Event::CData(c) => {
                if let Some(parent) = stack.last_mut() {
                    parent.text.push_str(&String::from_utf8_lossy(&c));
                }
            }
            Event::Eof => break,
            Event::Decl(_) | Event::PI(_) | Event::Comment(_) | Event::DocType(_) => {}
        }
    }
    if let Some(open) = stack.last() {
        return Err(syntax(
            file,
            open.span,
            format!("element <{}> is never closed", open.name),
        ));
    }
    root.ok_or_else(|| {
        syntax(
            file,
            Span::new(1, 1),
            "the file holds no XML element (expected <root BTCPP_format=\"4\">)",
        )
    })
}

fn element(
    e: &BytesStart<'_>,
    raw: &str,
    offset: usize,
    index: &LineIndex<'_>,
    file: &str,
) -> Result<Elem, ReadError> {
    let span = index.span(offset);
    let name = std::str::from_utf8(e.name().as_ref())
        .map_err(|_| syntax(file, span, "element name is not UTF-8"))?
        .to_string();
    let offsets = attr_offsets(raw);
    let mut attrs = Vec::new();
    for (i, a) in e.attributes().enumerate() {
        let a = a.map_err(|err| {
            syntax(
                file,
                span,
                format!("malformed attribute in <{name}>: {err}"),
            )
        })?;
        let key = std::str::from_utf8(a.key.as_ref())
            .map_err(|_| syntax(file, span, "attribute name is not UTF-8"))?
            .to_string();
        let value = a
            .unescape_value()
            .map_err(|err| {
                syntax(
                    file,
                    span,
                    format!("malformed value of attribute {key}: {err}"),
                )
            })?
            .into_owned();
        let at = offsets
            .get(i)
            .map(|o| index.span(offset + o))
            .unwrap_or(span);
        attrs.push(Attr {
            key,
            value,
            span: at,
        });
    }
    Ok(Elem {
        name,
        attrs,
        children: Vec::new(),
        text: String::new(),
        span,
    })
}

/// Byte offsets of attribute names inside a raw start tag, in order. quick-xml does
/// not report attribute positions, so they are re-found here; the tag is already
/// known to be well formed.
fn attr_offsets(raw: &str) -> Vec<usize> {
    let b = raw.as_bytes();
    let mut out = Vec::new();
    let mut i = 1; // past '<'
    while i < b.len() && !b[i].is_ascii_whitespace() && b[i] != b'/' && b[i] != b'>' {
        i += 1;
    }
    loop {
        while i < b.len() && b[i].is_ascii_whitespace() {
            i += 1;
        }
        if i >= b.len() || b[i] == b'/' || b[i] == b'>' {
            break;
        }
        out.push(i);
        while i < b.len() && b[i] != b'=' && !b[i].is_ascii_whitespace() {
            i += 1;
        }
        while i < b.len() && (b[i].is_ascii_whitespace() || b[i] == b'=') {
            i += 1;
        }
        let Some(&quote) = b.get(i) else { break };
        if quote != b'"' && quote != b'\'' {
            break;
        }
        i += 1;
        while i < b.len() && b[i] != quote {
            i += 1;
        }
        i += 1;
    }
    out
}

fn build_document(root: Elem, file: &str) -> Result<Document, ReadError> {
    if root.name != "root" {
        return Err(syntax(
            file,
            root.span,
            format!(
                "the XML must have a root node called <root> (found <{}>)",
                root.name
            ),
        ));
    }
    let mut doc = Document {
        file: file.to_string(),
        root_attrs: root.attrs,
        root_span: root.span,
        trees: Vec::new(),
        models: Vec::new(),
        includes: Vec::new(),
    };
    for child in root.children {
        match child.name.as_str() {
            "BehaviorTree" => {
                let (id, id_span, attrs) = split_id(child.attrs, child.span);
                let children = child.children.into_iter().map(|c| build_node(c, file)).collect::<Result<_, _>>()?;
                doc.trees.push(TreeDef { id, id_span, attrs, children, span: child.span });
            }
            "TreeNodesModel" => doc.models.push(build_model(child, file)?),
            "include" => {
                let path = child.attrs.iter().find(|a| a.key == "path").map(|a| a.value.clone());
                let attrs = child.attrs.into_iter().filter(|a| a.key != "path").collect();
                doc.includes.push(Include { path, attrs, span: child.span });
            }
            other => {
                return Err(syntax(
                    file,
                    child.span,
                    format!("unexpected element <{other}> under <root> (expected <BehaviorTree>, <TreeNodesModel> or <include>)"),
                ))
            }
        }
    }
    Ok(doc)
}

fn split_id(attrs: Vec<Attr>, fallback: Span) -> (Option<String>, Span, Vec<Attr>) {
    let mut id = None;
    let mut id_span = fallback;
    let mut rest = Vec::with_capacity(attrs.len());
    for a in attrs {
        if a.key == "ID" && id.is_none() {
            id_span = a.span;
            id = Some(a.value);
        } else {
            rest.push(a);
        }
    }
    (id, id_span, rest)
}

fn build_node(el: Elem, file: &str) -> Result<Node, ReadError> {
    let children = el
        .children
        .into_iter()
        .map(|c| build_node(c, file))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(match ExplicitTag::from_tag(&el.name) {
        Some(tag) => {
            let (id, id_span, attrs) = split_id(el.attrs, el.span);
            // A missing ID stays empty here; the validator reports it with the place.
            Node {
                form: NodeForm::Explicit(tag),
                id: id.unwrap_or_default(),
                id_span,
                attrs,
                children,
                span: el.span,
            }
        }
        None => Node {
            form: NodeForm::Compact,
            id: el.name,
            id_span: el.span,
            attrs: el.attrs,
            children,
            span: el.span,
        },
    })
}

fn build_model(el: Elem, file: &str) -> Result<NodesModel, ReadError> {
    let mut entries = Vec::new();
    for entry in el.children {
        let Some(kind) = ExplicitTag::from_tag(&entry.name) else {
            return Err(syntax(
                file,
                entry.span,
                format!(
                    "unexpected element <{}> in <TreeNodesModel> (expected Action, Condition, Control, Decorator or SubTree)",
                    entry.name
                ),
            ));
        };
        let (id, _, attrs) = split_id(entry.attrs, entry.span);
        let Some(id) = id else {
            return Err(syntax(
                file,
                entry.span,
                format!("<{}> in <TreeNodesModel> has no ID", entry.name),
            ));
        };
        let mut ports = Vec::new();
        for p in entry.children {
            let direction = match p.name.as_str() {
                "input_port" => PortDirection::Input,
                "output_port" => PortDirection::Output,
                "inout_port" => PortDirection::InOut,
                other => {
                    return Err(syntax(
                        file,
                        p.span,
                        format!("unexpected element <{other}> in the model of {id} (expected input_port, output_port or inout_port)"),
                    ))
                }
            };
            let get = |k: &str| p.attrs.iter().find(|a| a.key == k).map(|a| a.value.clone());
            let Some(name) = get("name") else {
                return Err(syntax(
                    file,
                    p.span,
                    format!("<{}> of {id} has no name", p.name),
                ));
            };
            ports.push(PortModel {
                direction,
                name,
                type_name: get("type"),
                default: get("default"),
                description: p.text.trim().to_string(),
                span: p.span,
            });
        }
        entries.push(ModelEntry {
            kind,
            id,
            ports,
            attrs,
            span: entry.span,
        });
    }
    Ok(NodesModel {
        entries,
        span: el.span,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const XML: &str = r#"<?xml version="1.0"?>
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="top">
      <Action ID="Pick" name="pick &amp; place" obj="{cup}"/>
      <IsThere/>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel>
    <Action ID="Pick"><input_port name="obj" type="std::string">what to pick</input_port></Action>
  </TreeNodesModel>
</root>"#;

    #[test]
    fn reads_both_leaf_forms_with_positions() {
        let doc = parse_document(XML, "t.xml").unwrap();
        assert_eq!(doc.trees.len(), 1);
        let seq = doc.trees[0].root().unwrap();
        assert_eq!(seq.id, "Sequence");
        assert_eq!(seq.span, Span::new(4, 5));
        let pick = &seq.children[0];
        assert_eq!(pick.form, NodeForm::Explicit(ExplicitTag::Action));
        assert_eq!(pick.id, "Pick");
        assert_eq!(pick.id_span, Span::new(5, 15));
        assert_eq!(pick.attr_value("name"), Some("pick & place"));
        assert_eq!(pick.attr("obj").unwrap().span, Span::new(5, 49));
        assert_eq!(seq.children[1].form, NodeForm::Compact);
        let model = doc.model_entry("Pick").unwrap();
        assert_eq!(model.ports[0].description, "what to pick");
        assert_eq!(doc.main_tree().unwrap().id.as_deref(), Some("Main"));
    }

    #[test]
    fn rejects_a_wrong_root_and_unclosed_elements_with_positions() {
        let e = parse_document("<tree/>", "a.xml").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("a.xml:1:1: the XML must have a root node called <root>"),
            "{e}"
        );
        let e = parse_document("<root>\n  <BehaviorTree>\n", "a.xml").unwrap_err();
        assert!(e.to_string().contains("never closed"), "{e}");
        let e = parse_document("<root><A></B></root>", "a.xml").unwrap_err();
        assert!(e.to_string().starts_with("a.xml:1:"), "{e}");
        assert!(parse_document("", "a.xml").is_err());
    }

    #[test]
    fn rejects_nesting_deeper_than_the_limit() {
        let deep = format!(
            "<root>{}{}</root>",
            "<Inverter>".repeat(MAX_DEPTH),
            "</Inverter>".repeat(MAX_DEPTH)
        );
        let e = parse_document(&deep, "d.xml").unwrap_err();
        assert!(e.to_string().contains("nesting deeper than 256"), "{e}");
    }

    #[test]
    fn attribute_offsets_survive_tricky_values() {
        let raw = r#"<A x="a=b 'c'" y='"q"'   z="">"#;
        let o = attr_offsets(raw);
        assert_eq!(
            o.iter().map(|&i| &raw[i..i + 1]).collect::<Vec<_>>(),
            ["x", "y", "z"]
        );
    }
}
