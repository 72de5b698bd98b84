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
use std::borrow::Cow;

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
    /// The error as a diagnostic, for reports that list it with other findings.
    pub fn to_diagnostic(&self) -> super::Diagnostic {
        match self {
            ReadError::Io { file, message } => {
                super::Diagnostic::error(file, Span::new(1, 1), message.clone())
            }
            ReadError::Syntax {
                file,
                span,
                message,
            } => super::Diagnostic::error(file, *span, message.clone()),
        }
    }

    pub fn span(&self) -> Option<Span> {
        match self {
            ReadError::Io { .. } => None,
            ReadError::Syntax { span, .. } => Some(*span),
        }
    }
}

/// An element's `ID` read apart from its other attributes, with its position.
type Id = (String, Span);

/// What is being read at each open element.
enum Frame {
    Root,
    Tree(TreeDef),
    Node(Node),
    Model(NodesModel),
    Entry(ModelEntry),
    Port(PortModel),
    Include(Include),
}

impl Frame {
    fn tag(&self) -> &str {
        match self {
            Frame::Root => "root",
            Frame::Tree(_) => "BehaviorTree",
            Frame::Node(n) => n.tag(),
            Frame::Model(_) => "TreeNodesModel",
            Frame::Entry(e) => e.kind.as_str(),
            Frame::Port(p) => p.direction.tag(),
            Frame::Include(_) => "include",
        }
    }
}

pub fn parse_document(text: &str, file: &str) -> Result<Document, ReadError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    // quick-xml would skip a second mark itself and shift every position by three bytes.
    if text.starts_with('\u{feff}') {
        return Err(syntax(
            file,
            Span::new(1, 1),
            "more than one byte-order mark at the start of the file",
        ));
    }
    Parser {
        text,
        file,
        index: LineIndex::new(text),
        stack: Vec::new(),
        kids: Vec::new(),
        marks: Vec::new(),
        doc: None,
        closed: false,
    }
    .run()
}

fn syntax(file: &str, span: Span, message: impl Into<String>) -> ReadError {
    ReadError::Syntax {
        file: file.to_string(),
        span,
        message: message.into(),
    }
}

/// A streaming reader: elements become model objects as they open and are attached
/// to their parent as they close, so a big tree is built in one pass.
struct Parser<'t> {
    text: &'t str,
    file: &'t str,
    index: LineIndex<'t>,
    stack: Vec<Frame>,
    /// The nodes read under the open elements, in order: an element's children
    /// are moved into a vector of their exact size when it closes (growing each
    /// parent's vector as its children came copied a big flat tree twice over).
    kids: Vec<Node>,
    /// Where each open frame's children start in `kids`.
    marks: Vec<usize>,
    doc: Option<Document>,
    /// The root element has been closed.
    closed: bool,
}

impl<'t> Parser<'t> {
    fn err(&self, span: Span, message: impl Into<String>) -> ReadError {
        syntax(self.file, span, message)
    }

    fn run(mut self) -> Result<Document, ReadError> {
        let mut reader = Reader::from_str(self.text);
        reader.config_mut().check_end_names = true;
        loop {
            let start = reader.buffer_position() as usize;
            let event = reader.read_event().map_err(|e| {
                let at = self.index.span(reader.error_position() as usize);
                self.err(at, format!("malformed XML: {e}"))
            })?;
            let end = reader.buffer_position() as usize;
            match event {
                Event::Start(e) => self.open(&e, start, end)?,
                Event::Empty(e) => {
                    self.open(&e, start, end)?;
                    self.close(start)?;
                }
                Event::End(_) => self.close(start)?,
                Event::Text(t) => {
                    let in_port = matches!(self.stack.last(), Some(Frame::Port(_)));
                    if in_port || self.stack.is_empty() {
                        let s = t.unescape().map_err(|e| {
                            self.err(self.index.span(start), format!("malformed text: {e}"))
                        })?;
                        match self.stack.last_mut() {
                            Some(Frame::Port(p)) => p.description.push_str(&s),
                            _ if s.trim().is_empty() => {}
                            _ => {
                                return Err(self
                                    .err(self.index.span(start), "text outside the root element"))
                            }
                        }
                    }
                }
                Event::CData(c) => {
                    if let Some(Frame::Port(p)) = self.stack.last_mut() {
                        p.description.push_str(&String::from_utf8_lossy(&c));
                    }
                }
                Event::Eof => break,
                Event::Decl(_) | Event::PI(_) | Event::Comment(_) | Event::DocType(_) => {}
            }
        }
        if let Some(open) = self.stack.last() {
            let span = match open {
                Frame::Node(n) => n.span,
                Frame::Tree(t) => t.span,
                Frame::Model(m) => m.span,
                Frame::Entry(e) => e.span,
                Frame::Port(p) => p.span,
                Frame::Include(i) => i.span,
                Frame::Root => self.doc.as_ref().map(|d| d.root_span).unwrap_or_default(),
            };
            return Err(self.err(span, format!("element <{}> is never closed", open.tag())));
        }
        self.doc.ok_or_else(|| {
            syntax(
                self.file,
                Span::new(1, 1),
                "the file holds no XML element (expected <root BTCPP_format=\"4\">)",
            )
        })
    }

    /// The attributes of a start tag in order; with `split_id` (the elements
    /// whose `ID` selects what they are) the `ID` comes back apart, with its
    /// position, and is not among them. `ascii`: the tag is printable ASCII.
    fn attrs(
        &self,
        e: &BytesStart<'_>,
        raw: &[u8],
        offset: usize,
        span: Span,
        name: &str,
        (split_id, ascii): (bool, bool),
    ) -> Result<(Vec<Attr>, Option<Id>), ReadError> {
        let mut attrs: Vec<Attr> = Vec::new();
        let mut id: Option<Id> = None;
        let mut cursor = skip_tag_name(raw);
        // quick-xml's own duplicate check compares each attribute with every one
        // before it (50,000 attributes took seconds): past a few, a set does it.
        let mut seen: Option<std::collections::HashSet<String>> = None;
        for a in e.attributes().with_checks(false) {
            let a =
                a.map_err(|err| self.err(span, format!("malformed attribute in <{name}>: {err}")))?;
            let raw_key = a.key.into_inner();
            // Where the name and value stand in the tag; the text is UTF-8
            // already, so a slice of it needs no second check.
            let place = next_attr(raw, &mut cursor);
            let key = match place.and_then(|(k, _)| slice_at(self.text, offset + k, raw_key)) {
                Some(k) => k,
                None => std::str::from_utf8(raw_key)
                    .map_err(|_| self.err(span, "attribute name is not UTF-8"))?,
            };
            let is_id = split_id && key == "ID";
            let twice = match &mut seen {
                _ if is_id => id.is_some(),
                Some(set) => !set.insert(key.to_string()),
                None if attrs.len() < 16 => attrs.iter().any(|a| a.key == key),
                None => {
                    let set = seen.insert(attrs.iter().map(|a| a.key.clone()).collect());
                    !set.insert(key.to_string())
                }
            };
            if twice {
                return Err(self.err(
                    span,
                    format!(
                        "malformed attribute in <{name}>: the attribute `{key}` is given twice"
                    ),
                ));
            }
            // Without `&` there is nothing to unescape: the value is its text.
            let plain = match place {
                Some((_, v)) if memchr::memchr(b'&', &a.value).is_none() => {
                    slice_at(self.text, offset + v, &a.value)
                }
                _ => None,
            };
            // A tag of printable ASCII only holds no character the checks
            // below look for, in its names nor in a value without escapes.
            let clean = ascii && plain.is_some();
            let value = match plain {
                Some(v) => v.to_string(),
                None => self
                    .unescaped(&a, place.map(|(_, v)| offset + v))
                    .map_err(|err| {
                        self.err(span, format!("malformed value of attribute {key}: {err}"))
                    })?,
            };
            let at = place
                .map(|(k, _)| self.index.span(offset + k))
                .unwrap_or(span);
            // `&#x1b;` and its kind are no XML 1.0 characters, and printed raw
            // they drive the operator's terminal.
            if let Some(c) = (!clean).then(|| control_char(&value)).flatten() {
                return Err(self.err(
                    at,
                    format!(
                        "attribute {key} of <{name}> holds the control character U+{:04X}; XML 1.0 allows none but tab and line breaks",
                        c as u32
                    ),
                ));
            }
            // A name is echoed in every trace, table and error: an escape or a
            // bidi override in it would drive the terminal, a line break in
            // it (`&#10;`) would forge a line of the trace.
            if let Some(c) = (!ascii).then(|| unsafe_char(key)).flatten() {
                return Err(self.err(
                    at,
                    format!(
                        "an attribute name of <{name}> holds U+{:04X}; names have no control, bidi or zero-width characters",
                        c as u32
                    ),
                ));
            }
            if matches!(key, "name" | "ID") && !clean {
                if let Some(c) = unsafe_char(&value) {
                    return Err(self.err(
                        at,
                        format!(
                            "attribute {key} of <{name}> holds U+{:04X}; names have no control, bidi or zero-width characters (line breaks included)",
                            c as u32
                        ),
                    ));
                }
            }
            if is_id {
                id = Some((value, at));
            } else {
                attrs.push(Attr {
                    key: key.to_string(),
                    value,
                    span: at,
                });
            }
        }
        Ok((attrs, id))
    }

    /// A port of a `<TreeNodesModel>` entry (`entry` its ID).
    fn port_frame(
        &self,
        entry: &str,
        name: &str,
        attrs: &[Attr],
        span: Span,
    ) -> Result<Frame, ReadError> {
        let direction = match name {
            "input_port" => PortDirection::Input,
            "output_port" => PortDirection::Output,
            // Groot 1's name for an in/out port, still in Nav2's model file;
            // BT.CPP skips elements it does not read here.
            "inout_port" | "bidirectional_port" => PortDirection::InOut,
            other => {
                return Err(self.err(
                    span,
                    format!(
                        "unexpected element <{other}> in the model of {} (expected input_port, output_port or inout_port)",
                        entry
                    ),
                ))
            }
        };
        let get = |k: &str| attrs.iter().find(|a| a.key == k).map(|a| a.value.clone());
        let Some(port_name) = get("name") else {
            return Err(self.err(span, format!("<{name}> of {} has no name", entry)));
        };
        Ok(Frame::Port(PortModel {
            direction,
            name: port_name,
            type_name: get("type"),
            default: get("default"),
            description: String::new(),
            span,
        }))
    }

    /// An attribute's value with its escapes decoded. Its own text (from `at`
    /// in the file) is UTF-8 already: unescaped in place, it skips the
    /// decoder's second check (a `&gt;` in every `_skipIf`).
    fn unescaped(
        &self,
        a: &quick_xml::events::attributes::Attribute<'_>,
        at: Option<usize>,
    ) -> Result<String, String> {
        match at.and_then(|at| slice_at(self.text, at, &a.value)) {
            Some(text) => match unescape_predefined(text) {
                Some(v) => Ok(v),
                None => quick_xml::escape::unescape(text)
                    .map(Cow::into_owned)
                    .map_err(|err| err.to_string()),
            },
            None => a
                .unescape_value()
                .map(Cow::into_owned)
                .map_err(|err| err.to_string()),
        }
    }

    fn open(&mut self, e: &BytesStart<'_>, start: usize, end: usize) -> Result<(), ReadError> {
        let span = self.index.span(start);
        if self.stack.len() >= MAX_DEPTH {
            return Err(self.err(
                span,
                format!("XML nesting deeper than {MAX_DEPTH} levels is rejected (as in BT.CPP)"),
            ));
        }
        // The name follows `<` in the text itself: a slice of it is UTF-8 already.
        let raw_name = e.name().into_inner();
        let name = match self.text.get(start + 1..start + 1 + raw_name.len()) {
            Some(n) if n.as_bytes() == raw_name => n,
            _ => std::str::from_utf8(raw_name)
                .map_err(|_| self.err(span, "element name is not UTF-8"))?,
        };
        let raw = self.text.as_bytes().get(start..end).unwrap_or_default();
        let ascii = printable_ascii(raw);
        if let Some(c) = (!ascii).then(|| unsafe_char(name)).flatten() {
            return Err(self.err(
                span,
                format!(
                    "an element name holds U+{:04X}; names have no control, bidi or zero-width characters",
                    c as u32
                ),
            ));
        }
        let split_id = match self.stack.last() {
            Some(Frame::Root) => name == "BehaviorTree",
            Some(Frame::Tree(_) | Frame::Node(_) | Frame::Model(_)) => {
                ExplicitTag::from_tag(name).is_some()
            }
            _ => false,
        };
        let (attrs, id) = self.attrs(e, raw, start, span, name, (split_id, ascii))?;
        let (id, id_span) = match id {
            Some((id, at)) => (Some(id), at),
            None => (None, span),
        };
        let frame = match self.stack.last() {
            None if self.closed => {
                return Err(self.err(span, "content after the root element: a file has exactly one <root>"));
            }
            None if name != "root" => {
                return Err(self.err(span, format!("the XML must have a root node called <root> (found <{name}>)")));
            }
            None => {
                self.doc = Some(Document {
                    file: self.file.to_string(),
                    root_attrs: attrs,
                    root_span: span,
                    trees: Vec::new(),
                    models: Vec::new(),
                    includes: Vec::new(),
                    index: Default::default(),
                });
                Frame::Root
            }
            Some(Frame::Root) => match name {
                "BehaviorTree" => {
                    Frame::Tree(TreeDef { id, id_span, attrs, children: Vec::new(), span, file: None })
                }
                "TreeNodesModel" => Frame::Model(NodesModel { entries: Vec::new(), span, file: None }),
                "include" => {
                    let path = attrs.iter().find(|a| a.key == "path").map(|a| a.value.clone());
                    let attrs = attrs.into_iter().filter(|a| a.key != "path").collect();
                    Frame::Include(Include { path, attrs, span, resolved: false })
                }
                other => {
                    return Err(self.err(
                        span,
                        format!("unexpected element <{other}> under <root> (expected <BehaviorTree>, <TreeNodesModel> or <include>)"),
                    ))
                }
            },
            Some(Frame::Tree(_) | Frame::Node(_)) => Frame::Node(match ExplicitTag::from_tag(name) {
                Some(tag) => {
                    // A missing ID stays empty here; the validator reports it with the place.
                    Node { form: NodeForm::Explicit(tag), id: id.unwrap_or_default(), id_span, attrs, children: Vec::new(), span }
                }
                None => Node { form: NodeForm::Compact, id: name.to_string(), id_span: span, attrs, children: Vec::new(), span },
            }),
            Some(Frame::Model(_)) => {
                let Some(kind) = ExplicitTag::from_tag(name) else {
                    return Err(self.err(
                        span,
                        format!("unexpected element <{name}> in <TreeNodesModel> (expected Action, Condition, Control, Decorator or SubTree)"),
                    ));
                };
                let Some(id) = id else {
                    return Err(self.err(span, format!("<{name}> in <TreeNodesModel> has no ID")));
                };
                Frame::Entry(ModelEntry { kind, id, ports: Vec::new(), attrs, span })
            }
            Some(Frame::Entry(entry)) => self.port_frame(&entry.id, name, &attrs, span)?,
            Some(f @ (Frame::Port(_) | Frame::Include(_))) => {
                return Err(self.err(span, format!("unexpected element <{name}> inside <{}>", f.tag())));
            }
        };
        self.stack.push(frame);
        self.marks.push(self.kids.len());
        Ok(())
    }

    fn document(&mut self, at: usize) -> Result<&mut Document, ReadError> {
        let span = self.index.span(at);
        let file = self.file;
        self.doc
            .as_mut()
            .ok_or_else(|| syntax(file, span, "element outside <root>"))
    }

    fn close(&mut self, at: usize) -> Result<(), ReadError> {
        let Some(mut frame) = self.stack.pop() else {
            return Err(self.err(self.index.span(at), "closing tag without an opening tag"));
        };
        let mark = self.marks.pop().unwrap_or(self.kids.len());
        // A leaf (most elements) has no children to move.
        if mark < self.kids.len() {
            let children = if mark == 0 && self.kids.len() >= 4096 {
                // The outermost element with many children takes the buffer
                // itself, its spare capacity given back (a remap): a flat
                // tree's 10,000 children are not copied again into fresh pages
                // (a third fewer page faults). Short lists are copied: taking
                // their buffer made the allocator trim and fault its heap.
                let mut all = std::mem::take(&mut self.kids);
                all.shrink_to_fit();
                all
            } else {
                self.kids.drain(mark..).collect()
            };
            match &mut frame {
                Frame::Node(n) => n.children = children,
                Frame::Tree(t) => t.children = children,
                _ => {}
            }
        }
        let parent = self.stack.last_mut();
        match (frame, parent) {
            (Frame::Root, None) => self.closed = true,
            (Frame::Node(n), Some(Frame::Node(_) | Frame::Tree(_))) => self.kids.push(n),
            (Frame::Port(mut port), Some(Frame::Entry(e))) => {
                let trimmed = port.description.trim();
                if trimmed.len() != port.description.len() {
                    port.description = trimmed.to_string();
                }
                e.ports.push(port);
            }
            (Frame::Entry(entry), Some(Frame::Model(m))) => m.entries.push(entry),
            (Frame::Tree(t), Some(Frame::Root)) => self.document(at)?.trees.push(t),
            (Frame::Model(m), Some(Frame::Root)) => self.document(at)?.models.push(m),
            (Frame::Include(i), Some(Frame::Root)) => self.document(at)?.includes.push(i),
            // `open` only pushes frames under the parents they belong to.
            _ => return Err(self.err(self.index.span(at), "element closed in an unexpected place")),
        }
        Ok(())
    }
}

/// Where the attributes of a raw start tag begin: past `<` and the name.
fn skip_tag_name(b: &[u8]) -> usize {
    let mut i = 1;
    while i < b.len() && !b[i].is_ascii_whitespace() && b[i] != b'/' && b[i] != b'>' {
        i += 1;
    }
    i
}

/// The byte offsets of the next attribute's name and of its value (past the
/// quote) in a raw start tag, moving `i` past the value. quick-xml does not
/// report attribute positions, so they are re-found here; the tag is already
/// known to be well formed.
fn next_attr(b: &[u8], i: &mut usize) -> Option<(usize, usize)> {
    while *i < b.len() && b[*i].is_ascii_whitespace() {
        *i += 1;
    }
    if *i >= b.len() || b[*i] == b'/' || b[*i] == b'>' {
        return None;
    }
    let at = *i;
    while *i < b.len() && b[*i] != b'=' && !b[*i].is_ascii_whitespace() {
        *i += 1;
    }
    while *i < b.len() && (b[*i].is_ascii_whitespace() || b[*i] == b'=') {
        *i += 1;
    }
    let quote = *b.get(*i)?;
    if quote != b'"' && quote != b'\'' {
        return None;
    }
    *i += 1;
    let value = *i;
    *i += memchr::memchr(quote, &b[*i..]).unwrap_or(b.len() - *i);
    *i += 1;
    Some((at, value))
}

/// `text` with XML's five predefined entities replaced, the escapes a script
/// needs (`&gt;`, `&lt;`, `&amp;&amp;`); `None` at any other `&` (a character
/// reference, an unknown or unterminated entity), which quick-xml's
/// `unescape` then decodes or refuses. quick-xml's general path cost about 400
/// instructions on `n &gt; 5`, more than the rest of the element.
fn unescape_predefined(text: &str) -> Option<String> {
    const ENTITIES: [(&str, char); 5] = [
        ("&gt;", '>'),
        ("&lt;", '<'),
        ("&amp;", '&'),
        ("&quot;", '"'),
        ("&apos;", '\''),
    ];
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(at) = memchr::memchr(b'&', rest.as_bytes()) {
        out.push_str(&rest[..at]);
        let tail = &rest[at..];
        let (entity, c) = ENTITIES.iter().find(|(e, _)| tail.starts_with(e))?;
        out.push(*c);
        rest = &tail[entity.len()..];
    }
    out.push_str(rest);
    Some(out)
}

/// `text[at..]` as a `&str` when it starts with exactly `bytes`: a slice of
/// the text, so no UTF-8 check of its own.
fn slice_at<'t>(text: &'t str, at: usize, bytes: &[u8]) -> Option<&'t str> {
    text.get(at..at.checked_add(bytes.len())?)
        .filter(|s| s.as_bytes() == bytes)
}

/// Every byte is printable ASCII (no tab nor line break): such a tag holds no
/// character `unsafe_char` or `control_char` look for.
fn printable_ascii(b: &[u8]) -> bool {
    b.iter().fold(true, |ok, &b| ok & (0x20..0x7f).contains(&b))
}

/// The first character of `s` that may not stand in a name: what a terminal
/// would act on. Printable ASCII (nearly every name) is settled a byte at a time.
fn unsafe_char(s: &str) -> Option<char> {
    if s.bytes().fold(true, |ok, b| ok & (0x20..0x7f).contains(&b)) {
        return None;
    }
    s.chars().find(|&c| crate::text::is_unsafe_char(c))
}

/// The first control character of an attribute value other than tab and line
/// breaks (XML 1.0 allows no other).
fn control_char(s: &str) -> Option<char> {
    if s.bytes().fold(true, |ok, b| {
        ok & ((0x20..0x7f).contains(&b) | (b == b'\t') | (b == b'\n') | (b == b'\r'))
    }) {
        return None;
    }
    s.chars()
        .find(|c| c.is_control() && !matches!(c, '\t' | '\n' | '\r'))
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

    proptest::proptest! {
        /// The fast path decodes as quick-xml does, and leaves to it every `&`
        /// it does not know (character references, broken entities).
        #[test]
        fn predefined_entities_decode_as_quick_xml_does(
            text in "(n|5| |&|;|gt|lt|amp|quot|apos|#|x|3E|62|é|'|\")*"
        ) {
            let reference = quick_xml::escape::unescape(&text).map(Cow::into_owned);
            match unescape_predefined(&text) {
                Some(fast) => proptest::prop_assert_eq!(Ok(fast), reference.map_err(|_| ())),
                None => proptest::prop_assert!(text.contains('&')),
            }
        }
    }

    #[test]
    fn escaped_values_decode_and_a_broken_entity_is_refused() {
        let xml = |v: &str| {
            format!(
                r#"<root BTCPP_format="4"><BehaviorTree ID="T"><AlwaysSuccess _skipIf="{v}"/></BehaviorTree></root>"#
            )
        };
        for (raw, want) in [
            ("n &gt; 5 &amp;&amp; m &lt; 2", "n > 5 && m < 2"),
            ("&quot;a&apos;", "\"a'"),
            ("&#62;&#x3E;", ">>"),
        ] {
            let doc = parse_document(&xml(raw), "t.xml").unwrap();
            let leaf = doc.trees[0].root().unwrap();
            assert_eq!(leaf.attr_value("_skipIf"), Some(want), "{raw}");
        }
        let err = parse_document(&xml("n &foo; 5"), "t.xml").unwrap_err();
        assert!(
            err.to_string()
                .contains("malformed value of attribute _skipIf"),
            "{err}"
        );
    }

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
    fn a_doubled_byte_order_mark_is_an_error_not_a_crash() {
        // Found by the fuzzer: positions shifted into a multi-byte character.
        let e = parse_document(
            "\u{feff}\u{feff}<root><BehaviorTree ID=\"é\"><A/></BehaviorTree></root>",
            "b.xml",
        )
        .unwrap_err();
        assert!(e.to_string().contains("byte-order mark"), "{e}");
        let doc = parse_document(
            "\u{feff}<root><BehaviorTree ID=\"é\"><A x=\"1\"/></BehaviorTree></root>",
            "b.xml",
        )
        .unwrap();
        assert_eq!(doc.trees[0].children[0].attrs[0].span, Span::new(1, 31));
    }

    #[test]
    fn rejects_nesting_deeper_than_the_limit() {
        let deep = format!(
            "<root><BehaviorTree ID=\"D\">{}{}</BehaviorTree></root>",
            "<Inverter>".repeat(MAX_DEPTH),
            "</Inverter>".repeat(MAX_DEPTH)
        );
        let e = parse_document(&deep, "d.xml").unwrap_err();
        assert!(e.to_string().contains("nesting deeper than 256"), "{e}");
    }

    #[test]
    fn attribute_offsets_survive_tricky_values() {
        let raw = r#"<A x="a=b 'c'" y='"q"'   z="">"#;
        let mut cursor = skip_tag_name(raw.as_bytes());
        let o: Vec<(usize, usize)> =
            std::iter::from_fn(|| next_attr(raw.as_bytes(), &mut cursor)).collect();
        // Each value starts past its quote (the empty one at its closing quote).
        assert_eq!(
            o.iter().map(|&(_, v)| &raw[v..v + 1]).collect::<Vec<_>>(),
            ["a", "\"", "\""]
        );
        let o: Vec<usize> = o.into_iter().map(|(k, _)| k).collect();
        assert_eq!(
            o.iter().map(|&i| &raw[i..i + 1]).collect::<Vec<_>>(),
            ["x", "y", "z"]
        );
    }
}
