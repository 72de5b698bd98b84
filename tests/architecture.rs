//! The layout keeps its promises: each folder of `console/src` imports only the
//! folders its `mod.rs` allows, and the central loops stay in stages (no
//! function over 120 lines anywhere in `console/src`, tests aside; the TUI's
//! update under 600 lines), the files at the top are leaves, no circle runs
//! between modules or between the files of a folder, one file maps exit
//! statuses, and docs/architecture.md's module map is the tree. Read from the
//! sources as rustfmt writes them.

use std::path::{Path, PathBuf};

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../console/src")
}

fn rust_files(at: &Path) -> Vec<PathBuf> {
    if at.is_file() {
        return vec![at.to_path_buf()];
    }
    let mut out = Vec::new();
    for e in std::fs::read_dir(at).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(rust_files(&p));
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
    out
}

/// Every `crate::FOLDER` a file names, comments aside.
fn imports(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let code = line.split("//").next().unwrap_or_default();
        let mut rest = code;
        while let Some(i) = rest.find("crate::") {
            let name: String = rest[i + 7..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            out.push((n + 1, name));
            rest = &rest[i + 7..];
        }
    }
    out
}

#[test]
fn each_folder_imports_only_what_its_mod_rs_allows() {
    // folder → the folders it must never import (its mod.rs says the same).
    let rules: [(&str, &[&str]); 9] = [
        (
            "bt",
            &[
                "llm", "metrics", "dialogue", "plugins", "exec", "session", "ui", "monitor",
            ],
        ),
        ("llm", &["dialogue", "exec", "session", "ui", "plugins"]),
        ("metrics", &["dialogue", "exec", "session", "ui", "plugins"]),
        ("dialogue", &["plugins", "exec", "session", "ui", "monitor"]),
        ("plugins", &["dialogue", "exec", "session", "ui", "monitor"]),
        ("exec", &["session", "dialogue", "ui", "monitor"]),
        ("monitor", &["session", "dialogue", "ui", "llm"]),
        ("session", &["ui"]),
        ("ui", &["llm", "plugins"]),
    ];
    let mut broken = Vec::new();
    for (folder, never) in rules {
        for file in rust_files(&src().join(folder)) {
            let text = std::fs::read_to_string(&file).unwrap();
            for (line, name) in imports(&text) {
                if never.contains(&name.as_str()) {
                    broken.push(format!(
                        "{}:{line}: {folder} imports crate::{name}",
                        file.display()
                    ));
                }
            }
        }
    }
    assert!(broken.is_empty(), "{}", broken.join("\n"));
}

/// The files at the crate's top (text, secrets, signals, the cancel token,
/// bounded input, the calls in flight) are leaves: anything may use them, and
/// they use nothing of the crate, so no arrow runs back up through them.
#[test]
fn the_top_files_are_leaves() {
    let mut broken = Vec::new();
    for entry in std::fs::read_dir(src()).unwrap() {
        let file = entry.unwrap().path();
        let name = file.file_name().unwrap().to_string_lossy().to_string();
        if file.is_dir() || ["lib.rs", "main.rs"].contains(&name.as_str()) {
            continue;
        }
        let text = std::fs::read_to_string(&file).unwrap();
        for (line, module) in imports(&text) {
            broken.push(format!("{name}:{line}: a leaf imports crate::{module}"));
        }
    }
    assert!(broken.is_empty(), "{}", broken.join("\n"));
}

/// The crate's modules, drawn by their imports, have no circle: every arrow
/// between two of them runs one way.
#[test]
fn no_circle_among_the_crates_modules() {
    let mut arrows: std::collections::BTreeMap<String, std::collections::BTreeSet<String>> =
        Default::default();
    for entry in std::fs::read_dir(src()).unwrap() {
        let at = entry.unwrap().path();
        let name = at.file_stem().unwrap().to_string_lossy().to_string();
        if ["lib", "main", "cli"].contains(&name.as_str()) {
            continue;
        }
        let to = arrows.entry(name.clone()).or_default();
        for file in rust_files(&at) {
            let text = std::fs::read_to_string(&file).unwrap();
            to.extend(
                imports(&text)
                    .into_iter()
                    .map(|(_, m)| m)
                    .filter(|m| *m != name),
            );
        }
    }
    let circles = circles(&arrows);
    assert!(circles.is_empty(), "circles: {circles:?}");
}

/// Inside each folder, the files (and subfolders) drawn by their imports
/// have no circle either, tests aside: a file and the one it builds on are
/// never each other's.
#[test]
fn no_circle_inside_any_folder() {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(src()).unwrap() {
        let folder = entry.unwrap().path();
        if !folder.is_dir() {
            continue;
        }
        let name = folder.file_name().unwrap().to_string_lossy().to_string();
        let c = circles(&unit_arrows(&folder, &name));
        if !c.is_empty() {
            found.push(format!("{name}: {c:?}"));
        }
    }
    assert!(found.is_empty(), "{}", found.join("\n"));
}

/// The arrows between the entries of `folder` (files by stem, subfolders by
/// name): `crate::FOLDER::X`, and `super::X` from the entry's own top.
fn unit_arrows(
    folder: &Path,
    name: &str,
) -> std::collections::BTreeMap<String, std::collections::BTreeSet<String>> {
    let units: Vec<(String, PathBuf)> = std::fs::read_dir(folder)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter_map(|p| {
            let stem = p.file_stem()?.to_string_lossy().to_string();
            (stem != "mod" && stem != "tests").then_some((stem, p))
        })
        .collect();
    let known: std::collections::BTreeSet<&str> = units.iter().map(|(u, _)| u.as_str()).collect();
    let mut arrows = std::collections::BTreeMap::new();
    for (unit, at) in &units {
        let mut to = std::collections::BTreeSet::new();
        for file in rust_files(at) {
            let text = std::fs::read_to_string(&file).unwrap();
            let text = without_tests(&file, &text);
            // How many `super::` reach the folder from this file.
            let inner = file.strip_prefix(at).map_or(0, |r| r.components().count());
            let up = if at.is_file() || file.ends_with("mod.rs") && inner == 1 {
                1
            } else {
                inner
            };
            let prefixes = [format!("crate::{name}::"), "super::".repeat(up)];
            for line in text.lines() {
                let code = line.split("//").next().unwrap_or_default();
                for prefix in &prefixes {
                    for (i, _) in code.match_indices(prefix.as_str()) {
                        // `super::super::x` is not `super::x` seen later in it.
                        if prefix.starts_with("super") && code[..i].ends_with("super::") {
                            continue;
                        }
                        let rest = &code[i + prefix.len()..];
                        let heads: Vec<String> = match rest.strip_prefix('{') {
                            Some(list) => list
                                .split('}')
                                .next()
                                .unwrap_or_default()
                                .split(',')
                                .map(|h| {
                                    h.trim().split("::").next().unwrap_or_default().to_string()
                                })
                                .collect(),
                            None => vec![rest
                                .chars()
                                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                                .collect()],
                        };
                        to.extend(
                            heads
                                .into_iter()
                                .filter(|h| h != unit && known.contains(h.as_str())),
                        );
                    }
                }
            }
        }
        arrows.insert(unit.clone(), to);
    }
    arrows
}

/// Each circle of `arrows` once, as the path that closes it.
fn circles(
    arrows: &std::collections::BTreeMap<String, std::collections::BTreeSet<String>>,
) -> Vec<Vec<String>> {
    fn walk(
        at: &str,
        arrows: &std::collections::BTreeMap<String, std::collections::BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut std::collections::BTreeSet<String>,
        found: &mut Vec<Vec<String>>,
    ) {
        if let Some(i) = path.iter().position(|p| p == at) {
            let mut c = path[i..].to_vec();
            c.push(at.to_string());
            found.push(c);
            return;
        }
        if !done.insert(at.to_string()) {
            return;
        }
        path.push(at.to_string());
        for next in arrows.get(at).into_iter().flatten() {
            walk(next, arrows, path, done, found);
        }
        path.pop();
    }
    let (mut done, mut found) = (Default::default(), Vec::new());
    for start in arrows.keys() {
        walk(start, arrows, &mut Vec::new(), &mut done, &mut found);
    }
    found
}

/// (name, first line, length) of every function body in a rustfmt'ed file.
fn functions(text: &str) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let t = line.trim_start();
        let indent = &line[..line.len() - t.len()];
        let t = t
            .trim_start_matches("pub ")
            .trim_start_matches("pub(crate) ")
            .trim_start_matches("pub(super) ")
            .trim_start_matches("async ")
            .trim_start_matches("const ")
            .trim_start_matches("unsafe ");
        let Some(rest) = t.strip_prefix("fn ") else {
            continue;
        };
        let name: String = rest
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        // The signature ends at the first line ending in `{` (a body) or `;` (none).
        let Some(open) = (i..lines.len()).find(|&j| {
            let l = lines[j].trim_end();
            l.ends_with('{') || l.ends_with(';')
        }) else {
            continue;
        };
        if lines[open].trim_end().ends_with(';') {
            continue;
        }
        let close = format!("{indent}}}");
        if let Some(end) = (open + 1..lines.len()).find(|&j| lines[j] == close) {
            out.push((name, i + 1, end - i + 1));
        }
    }
    out
}

/// Test code aside: a file of tests, or a file's `#[cfg(test)] mod … {` to its end.
fn without_tests(file: &Path, text: &str) -> String {
    let name = file
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_default();
    let in_tests = file
        .parent()
        .and_then(|d| d.file_name())
        .is_some_and(|d| d == "tests");
    if name == "tests.rs" || name.ends_with("_tests.rs") || in_tests {
        return String::new();
    }
    let lines: Vec<&str> = text.lines().collect();
    let end = (0..lines.len())
        .find(|&i| {
            lines[i] == "#[cfg(test)]"
                && lines
                    .get(i + 1)
                    .is_some_and(|l| l.starts_with("mod ") && l.ends_with('{'))
        })
        .unwrap_or(lines.len());
    lines[..end].join("\n")
}

/// Every function of `console/src` is at most 120 lines, tests aside: the
/// long loops are in stages.
#[test]
fn no_function_in_console_src_is_over_120_lines() {
    let mut long = Vec::new();
    for file in rust_files(&src()) {
        let text = std::fs::read_to_string(&file).unwrap();
        for (name, line, len) in functions(&without_tests(&file, &text)) {
            if len > 120 {
                long.push(format!(
                    "{}:{line}: fn {name} is {len} lines",
                    file.display()
                ));
            }
        }
    }
    assert!(long.is_empty(), "{}", long.join("\n"));
}

/// The TUI's update holds the events, the commands and their folding; the
/// keys and the prompts are modules of their own.
#[test]
fn the_tui_update_stays_under_600_lines() {
    let file = src().join("ui/tui/update.rs");
    let text = std::fs::read_to_string(&file).unwrap();
    let n = without_tests(&file, &text).lines().count();
    assert!(n < 600, "{}: {n} lines", file.display());
}

/// One map from outcomes to exit statuses: no other file of the console makes
/// an `ExitCode` from a number.
#[test]
fn exit_statuses_are_mapped_in_one_file() {
    let bin = Path::new(env!("CARGO_MANIFEST_DIR")).join("../console/src");
    let mut makers: Vec<String> = rust_files(&bin)
        .into_iter()
        .filter(|f| {
            let text = std::fs::read_to_string(f).unwrap();
            text.contains("ExitCode::from") || text.contains("process::exit(")
        })
        .map(|f| f.strip_prefix(&bin).unwrap().display().to_string())
        .collect();
    makers.sort();
    assert_eq!(makers, ["cli/interrupt.rs", "session/exit.rs"]);
}

/// docs/architecture.md's module map is the tree's: every file of
/// `console/src` (tests aside) with the first line of its `//!` comment.
#[test]
fn the_module_map_in_the_docs_is_the_tree() {
    let mut files: Vec<PathBuf> = rust_files(&src())
        .into_iter()
        .filter(|f| {
            let name = f.file_name().unwrap().to_string_lossy();
            !(name == "tests.rs"
                || name.ends_with("_tests.rs")
                || f.strip_prefix(src())
                    .unwrap()
                    .components()
                    .any(|c| c.as_os_str() == "tests"))
        })
        .collect();
    files.sort();
    let mut map = String::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let first = first_sentence(&text);
        let first = first.as_str();
        let rel = f.strip_prefix(src()).unwrap().display().to_string();
        assert!(!first.is_empty(), "{rel} has no //! comment");
        map.push_str(&format!("- `{rel}`: {first}\n"));
    }
    let doc_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/architecture.md");
    let doc = std::fs::read_to_string(&doc_path).unwrap();
    let (open, close) = ("<!-- module map -->\n", "<!-- end module map -->");
    let start = doc.find(open).expect("the module map's opening marker") + open.len();
    let end = doc.find(close).expect("the module map's closing marker");
    if std::env::var_os("MOA_WRITE_MODULE_MAP").is_some() {
        let written = format!("{}{map}{}", &doc[..start], &doc[end..]);
        std::fs::write(&doc_path, written).unwrap();
        return;
    }
    assert!(
        doc[start..end] == map,
        "docs/architecture.md's module map differs from console/src; rerun with \
         MOA_WRITE_MODULE_MAP=1 and read the diff"
    );
}

/// The first sentence of a file's `//!` comment, on one line.
fn first_sentence(text: &str) -> String {
    let paragraph: Vec<&str> = text
        .lines()
        .skip_while(|l| !l.starts_with("//!"))
        .map_while(|l| l.strip_prefix("//!"))
        .map(str::trim)
        .take_while(|l| !l.is_empty())
        .collect();
    let joined = paragraph.join(" ");
    match joined.find(". ") {
        Some(i) => joined[..=i].to_string(),
        None => joined,
    }
}

/// The checks themselves: they see an import and a long function.
#[test]
fn the_checks_find_what_they_look_for() {
    assert_eq!(
        imports("use crate::session::Event; // crate::ui\n"),
        [(1, "session".to_string())]
    );
    let body = "    let x = 1;\n".repeat(130);
    let text = format!("pub fn big() {{\n{body}}}\n\nfn small() {{\n}}\n");
    let f = functions(&text);
    assert_eq!(f[0], ("big".to_string(), 1, 132));
    assert_eq!(f[1], ("small".to_string(), 134, 2));
    let with_tests = format!("fn small() {{\n}}\n\n#[cfg(test)]\nmod tests {{\n{text}}}\n");
    let f = functions(&without_tests(Path::new("a.rs"), &with_tests));
    assert_eq!(f, [("small".to_string(), 1, 2)]);
    assert!(without_tests(Path::new("ui/tui/tests.rs"), &text).is_empty());
    let arrows = [("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")]
        .iter()
        .fold(std::collections::BTreeMap::new(), |mut m, (f, t)| {
            m.entry(f.to_string())
                .or_insert_with(std::collections::BTreeSet::new)
                .insert(t.to_string());
            m
        });
    assert_eq!(circles(&arrows), [["a", "b", "c", "a"]]);
}
