//! Property tests: write-then-read is the identity, and no input makes the reader
//! or the validator panic.

use moa_console::bt::model::*;
use moa_console::bt::validate::{validate, Options};
use moa_console::bt::xml_write::{write_document, WriteOptions};
use moa_console::bt::{parse_document, Span};
use proptest::prelude::*;

fn text() -> impl Strategy<Value = String> {
    // Attribute values with characters that need escaping, and unicode.
    proptest::string::string_regex("[a-zA-Z0-9 _.&<>\"'{}=é\\n\\t-]{0,12}").unwrap()
}

fn ident() -> impl Strategy<Value = String> {
    proptest::string::string_regex("[A-Z][a-zA-Z0-9_]{0,10}").unwrap()
}

fn attrs() -> impl Strategy<Value = Vec<Attr>> {
    proptest::collection::btree_map(
        proptest::string::string_regex("[a-z][a-z_0-9]{0,6}").unwrap(),
        text(),
        0..3,
    )
    .prop_map(|m| {
        m.into_iter()
            .map(|(key, value)| Attr {
                key,
                value,
                span: Span::default(),
            })
            .collect()
    })
}

fn node() -> impl Strategy<Value = Node> {
    let leaf = (ident(), attrs(), prop::bool::ANY).prop_map(|(id, attrs, explicit)| Node {
        form: if explicit {
            NodeForm::Explicit(ExplicitTag::Action)
        } else {
            NodeForm::Compact
        },
        id,
        id_span: Span::default(),
        attrs,
        children: vec![],
        span: Span::default(),
    });
    leaf.prop_recursive(5, 40, 4, |inner| {
        (
            prop::sample::select(vec![
                "Sequence", "Selector", "Fallback", "Repeat", "Parallel",
            ]),
            attrs(),
            proptest::collection::vec(inner, 1..4),
        )
            .prop_map(|(id, attrs, children)| Node {
                form: NodeForm::Compact,
                id: id.to_string(),
                id_span: Span::default(),
                attrs,
                children,
                span: Span::default(),
            })
    })
}

fn document() -> impl Strategy<Value = Document> {
    proptest::collection::vec((ident(), node()), 1..3).prop_map(|trees| Document {
        file: String::new(),
        root_attrs: vec![Attr {
            key: "BTCPP_format".into(),
            value: "4".into(),
            span: Span::default(),
        }],
        root_span: Span::default(),
        trees: trees
            .into_iter()
            .map(|(id, root)| TreeDef {
                id: Some(id),
                id_span: Span::default(),
                attrs: vec![],
                children: vec![root],
                span: Span::default(),
                file: None,
            })
            .collect(),
        models: vec![],
        includes: vec![],
        index: Default::default(),
    })
}

proptest! {
    #[test]
    fn write_then_read_is_the_identity(doc in document()) {
        let xml = write_document(&doc, WriteOptions::default());
        let back = parse_document(&xml, "w.xml").map_err(|e| TestCaseError::fail(format!("{e}\n{xml}")))?;
        prop_assert_eq!(back.without_spans(), doc.without_spans());
        // And again: the writer is stable.
        prop_assert_eq!(write_document(&back, WriteOptions::default()), xml);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes);
        if let Ok(doc) = parse_document(&text, "x.xml") {
            let _ = validate(&doc, &Options::default());
        }
    }

    #[test]
    fn mutated_trees_never_panic(cut in 0usize..2000, insert in "[<>/=\"a-zA-Z ]{0,6}") {
        let base = include_str!("../../examples/trees/cocktail.xml");
        let cut = cut.min(base.len());
        let cut = (0..=cut).rev().find(|&i| base.is_char_boundary(i)).unwrap_or(0);
        let text = format!("{}{}{}", &base[..cut], insert, &base[cut..]);
        if let Ok(doc) = parse_document(&text, "x.xml") {
            let r = validate(&doc, &Options::default());
            for d in r.diagnostics {
                prop_assert!(d.span.line >= 1 && d.span.col >= 1);
            }
        }
    }
}

#[test]
fn btcpp_mode_writes_fallback_for_selector() {
    let doc = parse_document(
        r#"<root><BehaviorTree ID="M"><Selector><DoA/></Selector></BehaviorTree></root>"#,
        "t.xml",
    )
    .unwrap();
    let xml = write_document(
        &doc,
        WriteOptions {
            btcpp: true,
            ..Default::default()
        },
    );
    assert!(
        xml.contains("<Fallback>")
            && !xml.contains("Selector")
            && xml.contains("BTCPP_format=\"4\""),
        "{xml}"
    );
}
