//! `bt fmt --upgrade`: a BT.CPP v3 tree rewritten as v4, as BT.CPP's own
//! `convert_v3_to_v4.py` does: `BTCPP_format="4"` on `<root>`, `SequenceStar` →
//! `SequenceWithMemory`, v3's `<SubTree>` ports (blackboard keys written bare)
//! wrapped in braces and `__shared_blackboard` → `_autoremap`, `<SubTreePlus>` →
//! `<SubTree>` with `__autoremap` → `_autoremap`. Each change is reported.

use super::model::{Attr, Document, ExplicitTag, Node, NodeForm};
use super::schema::SCRIPT_ATTRS;

/// Rewrites `doc` in place; returns one line per change (file:line:col: what).
pub fn v3_to_v4(doc: &mut Document) -> Vec<String> {
    let mut notes = Vec::new();
    let file = doc.file.clone();
    match doc.root_attrs.iter_mut().find(|a| a.key == "BTCPP_format") {
        Some(a) if a.value == "4" => {}
        Some(a) => {
            notes.push(format!(
                "{file}:{}: BTCPP_format \"{}\" → \"4\"",
                a.span, a.value
            ));
            a.value = "4".into();
        }
        None => {
            notes.push(format!(
                "{file}:{}: BTCPP_format=\"4\" added",
                doc.root_span
            ));
            doc.root_attrs.insert(
                0,
                Attr {
                    key: "BTCPP_format".into(),
                    value: "4".into(),
                    span: doc.root_span,
                },
            );
        }
    }
    for tree in &mut doc.trees {
        let file = tree.file.clone().unwrap_or_else(|| file.clone());
        for root in &mut tree.children {
            node(root, &file, &mut notes);
        }
    }
    notes
}

fn node(n: &mut Node, file: &str, notes: &mut Vec<String>) {
    let at = format!("{file}:{}", n.span);
    if n.id == "SequenceStar" {
        n.id = "SequenceWithMemory".into();
        notes.push(format!("{at}: SequenceStar → SequenceWithMemory"));
    }
    match (n.form, n.id.as_str()) {
        (NodeForm::Compact, "SubTreePlus") => {
            if let Some(k) = n.attrs.iter().position(|a| a.key == "ID") {
                let id = n.attrs.remove(k);
                n.form = NodeForm::Explicit(ExplicitTag::SubTree);
                n.id = id.value;
                n.id_span = id.span;
            }
            for a in &mut n.attrs {
                if a.key == "__autoremap" {
                    a.key = "_autoremap".into();
                }
            }
            notes.push(format!("{at}: SubTreePlus → SubTree"));
        }
        (NodeForm::Explicit(ExplicitTag::SubTree), _) => {
            for a in &mut n.attrs {
                if a.key == "__shared_blackboard" {
                    let on = matches!(
                        a.value.to_ascii_lowercase().as_str(),
                        "1" | "true" | "yes" | "t"
                    );
                    a.key = "_autoremap".into();
                    a.value = if on { "1" } else { "0" }.into();
                    notes.push(format!("{at}: __shared_blackboard → _autoremap (v4 remaps only what it is told to; check the ports)"));
                } else if a.key != "name" && !a.key.starts_with('_') && !a.value.starts_with('{') {
                    notes.push(format!(
                        "{at}: SubTree port {}=\"{}\" → \"{{{}}}\" (v3 wrote blackboard keys bare)",
                        a.key, a.value, a.value
                    ));
                    a.value = format!("{{{}}}", a.value);
                }
            }
        }
        _ => {}
    }
    for a in &n.attrs {
        if SCRIPT_ATTRS.contains(&a.key.as_str()) {
            notes.push(format!(
                "{file}:{}: {} is a script in v4, not a port: edit the node by hand",
                a.span, a.key
            ));
        }
    }
    for c in &mut n.children {
        node(c, file, notes);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_v3_tree_becomes_v4() {
        let v3 = r#"<root main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <SequenceStar>
      <SubTree ID="Go" target="goal" __shared_blackboard="true"/>
      <SubTreePlus ID="Go" target="{goal}" __autoremap="false"/>
    </SequenceStar>
  </BehaviorTree>
  <BehaviorTree ID="Go"><AlwaysSuccess/></BehaviorTree>
</root>"#;
        let mut doc = crate::bt::parse_document(v3, "v3.xml").unwrap();
        let notes = v3_to_v4(&mut doc);
        assert_eq!(notes.len(), 5, "{notes:#?}");
        let v4 = crate::bt::xml_write::write_document(&doc, Default::default());
        assert!(
            v4.contains(r#"<root BTCPP_format="4" main_tree_to_execute="Main">"#),
            "{v4}"
        );
        assert!(v4.contains("<SequenceWithMemory>"), "{v4}");
        assert!(
            v4.contains(r#"<SubTree ID="Go" target="{goal}" _autoremap="1"/>"#),
            "{v4}"
        );
        assert!(
            v4.contains(r#"<SubTree ID="Go" target="{goal}" _autoremap="false"/>"#),
            "{v4}"
        );
        let back = crate::bt::parse_document(&v4, "v4.xml").unwrap();
        let report = crate::bt::validate::validate(&back, &Default::default());
        assert!(!report.has_errors(), "{:?}", report.diagnostics);
    }
}
