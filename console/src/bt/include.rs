//! `<include path="…"/>`: the trees (and node models) of another file, read into
//! the including document as BT.CPP's `loadDocImpl` does. A path is relative to
//! the including file; each file is read with the same input limits; cycles,
//! nesting deeper than [`MAX_DEPTH`], more than [`MAX_FILES`] files and more
//! bytes in all than the input cap (`MOA_MAX_INPUT_MB`) are refused.

use super::model::Document;
use super::xml_read::{parse_document, ReadError};
use super::Span;
use std::path::{Path, PathBuf};

/// How deep includes may nest.
pub const MAX_DEPTH: usize = 16;
/// How many files one document may pull in, in all (a file including the next
/// one twice, sixteen deep, would otherwise be read 65,536 times).
pub const MAX_FILES: usize = 256;

/// What a document's includes took so far, counted over every inclusion: a
/// file included twice is read, and counted, twice.
struct Tally {
    files: usize,
    bytes: u64,
    max_bytes: u64,
}

/// Reads every `<include>` of `doc` (read from `path`) and what they include;
/// the included files together may be as large as the input cap.
pub fn resolve(doc: &mut Document, path: &Path) -> Result<(), ReadError> {
    resolve_within(doc, path, crate::input::max_bytes())
}

fn size_text(bytes: u64) -> String {
    if bytes >= 1 << 20 && bytes.is_multiple_of(1 << 20) {
        format!("{} MiB", bytes >> 20)
    } else {
        format!("{bytes} bytes")
    }
}

fn resolve_within(doc: &mut Document, path: &Path, max_bytes: u64) -> Result<(), ReadError> {
    let start = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
    let mut tally = Tally {
        files: 0,
        bytes: 0,
        max_bytes,
    };
    resolve_in(doc, path, &mut vec![start], &mut tally)
}

fn err(doc: &Document, span: Span, message: String) -> ReadError {
    ReadError::Syntax {
        file: doc.file.clone(),
        span,
        message,
    }
}

fn resolve_in(
    doc: &mut Document,
    path: &Path,
    stack: &mut Vec<PathBuf>,
    tally: &mut Tally,
) -> Result<(), ReadError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    for k in 0..doc.includes.len() {
        let inc = &doc.includes[k];
        let span = inc.span;
        if inc.attrs.iter().any(|a| a.key == "ros_pkg") {
            return Err(err(
                doc,
                span,
                "<include ros_pkg=…> needs a ROS package path; write path= relative to this file"
                    .into(),
            ));
        }
        let Some(rel) = inc.path.clone() else {
            return Err(err(doc, span, "<include> needs a path attribute".into()));
        };
        if stack.len() > MAX_DEPTH {
            return Err(err(
                doc,
                span,
                format!("includes nest deeper than {MAX_DEPTH} files"),
            ));
        }
        tally.files += 1;
        if tally.files > MAX_FILES {
            return Err(err(
                doc,
                span,
                format!("more than {MAX_FILES} included files in all"),
            ));
        }
        let target = dir.join(&rel);
        let canon = target.canonicalize().map_err(|e| {
            err(
                doc,
                span,
                format!("cannot read included file {}: {e}", target.display()),
            )
        })?;
        if let Some(at) = stack.iter().position(|p| *p == canon) {
            let chain: Vec<String> = stack[at..]
                .iter()
                .chain([&canon])
                .map(|p| {
                    p.file_name()
                        .unwrap_or_default()
                        .to_string_lossy()
                        .into_owned()
                })
                .collect();
            return Err(err(
                doc,
                span,
                format!("include cycle: {}", chain.join(" → ")),
            ));
        }
        // Refused before the file is read when its size would pass the cap.
        let over = |bytes: u64| {
            err(
                doc,
                span,
                format!(
                    "the included files would total {bytes} bytes, over the {} all of a file's includes may take (the input cap; set {} to raise it)",
                    size_text(tally.max_bytes),
                    crate::input::MAX_MB_ENV
                ),
            )
        };
        let size = std::fs::metadata(&canon).map_or(0, |m| m.len());
        if tally.bytes.saturating_add(size) > tally.max_bytes {
            return Err(over(tally.bytes.saturating_add(size)));
        }
        let text = crate::input::read_text(&target).map_err(|e| {
            err(
                doc,
                span,
                format!(
                    "cannot read included file {}: {}",
                    target.display(),
                    e.reason()
                ),
            )
        })?;
        tally.bytes = tally.bytes.saturating_add(text.len() as u64);
        if tally.bytes > tally.max_bytes {
            return Err(over(tally.bytes));
        }
        let mut sub = parse_document(&text, &target.display().to_string())?;
        drop(text);
        stack.push(canon);
        resolve_in(&mut sub, &target, stack, tally)?;
        stack.pop();
        let file = sub.file.clone();
        for mut tree in sub.trees {
            tree.file.get_or_insert_with(|| file.clone());
            doc.trees.push(tree);
        }
        for mut model in sub.models {
            model.file.get_or_insert_with(|| file.clone());
            doc.models.push(model);
        }
        doc.includes[k].resolved = true;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, body: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, format!("<root BTCPP_format=\"4\">{body}</root>")).unwrap();
        p
    }

    #[test]
    fn includes_are_read_relative_to_the_including_file() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("sub")).unwrap();
        write(
            &dir.path().join("sub"),
            "grasp.xml",
            r#"<include path="more.xml"/><BehaviorTree ID="Grasp"><SubTree ID="More"/></BehaviorTree>"#,
        );
        write(
            &dir.path().join("sub"),
            "more.xml",
            r#"<BehaviorTree ID="More"><AlwaysSuccess/></BehaviorTree>"#,
        );
        let main = write(
            dir.path(),
            "main.xml",
            r#"<include path="sub/grasp.xml"/><BehaviorTree ID="Main"><SubTree ID="Grasp"/></BehaviorTree>"#,
        );
        let doc = crate::bt::load_file(&main).unwrap();
        let ids: Vec<_> = doc.trees.iter().map(|t| t.id.clone().unwrap()).collect();
        assert_eq!(ids, ["Main", "Grasp", "More"]);
        assert!(doc.trees[2].file.as_deref().unwrap().ends_with("more.xml"));
        assert!(doc.includes.iter().all(|i| i.resolved));
    }

    #[test]
    fn cycles_and_missing_files_are_refused_at_the_include() {
        let dir = tempfile::tempdir().unwrap();
        write(
            dir.path(),
            "a.xml",
            r#"<include path="b.xml"/><BehaviorTree ID="A"><AlwaysSuccess/></BehaviorTree>"#,
        );
        write(
            dir.path(),
            "b.xml",
            r#"<include path="a.xml"/><BehaviorTree ID="B"><AlwaysSuccess/></BehaviorTree>"#,
        );
        let e = crate::bt::load_file(&dir.path().join("a.xml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("include cycle: a.xml → b.xml → a.xml"), "{e}");
        assert!(e.contains("b.xml:1:"), "named where the cycle closes: {e}");
        let m = write(
            dir.path(),
            "m.xml",
            r#"<include path="nope.xml"/><BehaviorTree ID="M"><AlwaysSuccess/></BehaviorTree>"#,
        );
        let e = crate::bt::load_file(&m).unwrap_err().to_string();
        assert!(
            e.contains("m.xml:1:") && e.contains("cannot read included file"),
            "{e}"
        );
    }

    #[test]
    fn the_bytes_of_every_inclusion_count_against_one_cap() {
        let dir = tempfile::tempdir().unwrap();
        let big = write(
            dir.path(),
            "big.xml",
            &format!(
                r#"<BehaviorTree ID="B"><AlwaysSuccess name="{}"/></BehaviorTree>"#,
                "n".repeat(910)
            ),
        );
        let size = std::fs::metadata(&big).unwrap().len();
        assert_eq!(size, 1000);
        let main = write(
            dir.path(),
            "main.xml",
            &"\n<include path=\"big.xml\"/>".repeat(8),
        );
        let text = std::fs::read_to_string(&main).unwrap();
        let mut doc = parse_document(&text, "main.xml").unwrap();
        let e = resolve_within(&mut doc, &main, 4500)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "main.xml:6:1: the included files would total 5000 bytes, over the 4500 bytes all of a file's includes may take (the input cap; set MOA_MAX_INPUT_MB to raise it)"
        );
        assert_eq!(doc.trees.len(), 4, "refused before the fifth was read");
        let mut doc = parse_document(&text, "main.xml").unwrap();
        resolve_within(&mut doc, &main, 8000).unwrap();
        assert_eq!(doc.trees.len(), 8);
    }

    #[test]
    fn a_fan_out_of_includes_is_bounded() {
        let dir = tempfile::tempdir().unwrap();
        for k in 0..20 {
            let next = k + 1;
            write(
                dir.path(),
                &format!("f{k}.xml"),
                &format!(
                    r#"<include path="f{next}.xml"/><include path="f{next}.xml"/><BehaviorTree ID="T{k}"><AlwaysSuccess/></BehaviorTree>"#
                ),
            );
        }
        write(
            dir.path(),
            "f20.xml",
            r#"<BehaviorTree ID="T20"><AlwaysSuccess/></BehaviorTree>"#,
        );
        let e = crate::bt::load_file(&dir.path().join("f0.xml"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("deeper than 16") || e.contains("more than 256"),
            "{e}"
        );
    }
}
