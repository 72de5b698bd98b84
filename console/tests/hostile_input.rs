//! Input that used to crash or exhaust the console (issue 14), each refused in
//! one line instead: regression tests.

use moa_console::bt::parse_document;
use moa_console::bt::validate::{validate, Options};

/// 96 trees of 250 nested Inverters, each calling the next: 24,000 levels once
/// expanded, in a 510 KB file. The expanded depth used to be computed by
/// recursion through the SubTrees and overflowed the stack before its limit was
/// checked (also in `plan`, on such a reply, and again on `--resume`).
#[test]
fn a_deep_chain_of_subtrees_is_refused_not_a_stack_overflow() {
    let trees = 96;
    let mut xml = String::from(r#"<root BTCPP_format="4" main_tree_to_execute="T0">"#);
    for t in 0..trees {
        xml += &format!(r#"<BehaviorTree ID="T{t}">"#);
        xml += &"<Inverter>".repeat(250);
        if t + 1 < trees {
            xml += &format!(r#"<SubTree ID="T{}"/>"#, t + 1);
        } else {
            xml += "<AlwaysSuccess/>";
        }
        xml += &"</Inverter>".repeat(250);
        xml += "</BehaviorTree>";
    }
    xml += "</root>";
    // Line:column of every element of this one-line file used to be counted
    // from the line's start: 22 s to read it in a debug build, now 20 ms.
    let doc = parse_document(&xml, "deep.xml").unwrap();
    // The test thread's 2 MB stack is what the old recursion overflowed.
    let report = validate(&doc, &Options { known_leaves: None });
    let errors: Vec<String> = report.errors().map(|d| d.to_string()).collect();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0].contains("nests 24096 levels deep through its SubTrees; the limit is 1024"),
        "{errors:?}"
    );
}

/// `--tick-ms 18446744073710` used to wrap the manual clock (nanoseconds in a
/// u64) round to a small time, so a `Delay` never ended; the clock now stops at
/// its end and the Delay is over after one tick.
#[test]
fn a_huge_tick_ends_a_delay_instead_of_wrapping_the_clock() {
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("d.xml");
    std::fs::write(
        &t,
        r#"<root BTCPP_format="4"><BehaviorTree ID="M"><Delay delay_msec="1000"><AlwaysSuccess/></Delay></BehaviorTree></root>"#,
    )
    .unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_moa-console"))
        .args(["bt", "run"])
        .arg(&t)
        .args(["--tick-ms", "18446744073710", "--ticks", "5"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("SUCCESS"), "{text}");
}

fn console(args: &[&str], env: &[(&str, &str)]) -> (i32, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_moa-console"))
        .args(args)
        .envs(env.iter().copied())
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    (out.status.code().unwrap_or(-1), text)
}

/// Files used to be read whole before any limit: `bt check /dev/zero` grew past
/// 8 GB. A device or a directory is refused, and a file over the cap
/// (MOA_MAX_INPUT_MB, 64 by default) before it is read.
#[test]
fn devices_and_files_over_the_cap_are_refused_before_reading() {
    let (code, text) = console(&["bt", "check", "/dev/zero"], &[]);
    assert_eq!(code, 1, "{text}");
    assert!(text.contains("/dev/zero: not a regular file"), "{text}");
    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("big.xml");
    std::fs::write(&big, " ".repeat(3 << 20)).unwrap();
    let big_s = big.to_str().unwrap();
    let (code, text) = console(&["bt", "check", big_s], &[("MOA_MAX_INPUT_MB", "1")]);
    assert_eq!(code, 1, "{text}");
    assert!(
        text.contains("3.0 MiB is over the input cap of 1 MiB (set MOA_MAX_INPUT_MB to raise it)"),
        "{text}"
    );
    assert_eq!(text.trim().lines().count(), 1, "{text}");
    // The same cap guards session configs and answers files.
    let (code, text) = console(&["run", "/dev/zero", "--instruction", "x"], &[]);
    assert_eq!(code, 1, "{text}");
    assert!(text.contains("not a regular file"), "{text}");
}

/// `eval ted` of two flat 100k-node trees used to abort allocating 40 GB; the
/// tables' size is now estimated first and refused with the figure.
#[test]
fn a_ted_too_large_for_memory_is_refused_with_its_figure() {
    let dir = tempfile::tempdir().unwrap();
    let flat = |n: usize| {
        format!(
            r#"<root BTCPP_format="4"><BehaviorTree ID="M"><Sequence>{}</Sequence></BehaviorTree></root>"#,
            "<AlwaysSuccess/>".repeat(n)
        )
    };
    let (a, b) = (dir.path().join("a.xml"), dir.path().join("b.xml"));
    std::fs::write(&a, flat(100_000)).unwrap();
    std::fs::write(&b, flat(100_000)).unwrap();
    let (code, text) = console(
        &["eval", "ted", a.to_str().unwrap(), b.to_str().unwrap()],
        &[],
    );
    assert_eq!(code, 1, "{text}");
    assert!(
        text.contains("comparing trees of 100001 and 100001 nodes needs 76296.2 MiB of tables; the cap is 1024 MiB (raise it with --max-memory-mb)"),
        "{text}"
    );
    // Small trees pass under a small cap.
    std::fs::write(&a, flat(10)).unwrap();
    let (code, text) = console(
        &[
            "eval",
            "ted",
            a.to_str().unwrap(),
            a.to_str().unwrap(),
            "--max-memory-mb",
            "1",
        ],
        &[],
    );
    assert_eq!(code, 0, "{text}");
}

/// Errors say what and where once: a missing plugin directory used to end in
/// "robot: no plugin named 'sim-aloha' is loaded: no plugin named 'sim-aloha' is
/// loaded" (twice, the cause absent), an unknown provider in toml's five-line
/// snippet.
#[test]
fn an_error_names_its_cause_once_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("s.toml");
    std::fs::write(
        &cfg,
        "plugin_dirs = [\"/nonexistent/plugins\"]\ndefault_policy = \"p\"\n[robot]\nplugin = \"sim-aloha\"\n[policies.p]\nplugin = \"sim-aloha\"\n",
    )
    .unwrap();
    let tree = dir.path().join("t.xml");
    std::fs::write(
        &tree,
        r#"<root BTCPP_format="4"><BehaviorTree ID="M"><AlwaysSuccess/></BehaviorTree></root>"#,
    )
    .unwrap();
    let (code, text) = console(
        &[
            "exec",
            tree.to_str().unwrap(),
            "--config",
            cfg.to_str().unwrap(),
            "--no-record",
        ],
        &[("XDG_STATE_HOME", dir.path().to_str().unwrap())],
    );
    assert_eq!(code, 1, "{text}");
    let error = text.lines().find(|l| l.starts_with("error:")).unwrap();
    assert_eq!(
        error
            .matches("no plugin named 'sim-aloha' is loaded")
            .count(),
        1,
        "{error}"
    );
    assert!(
        error.contains("(/nonexistent/plugins: plugin directory cannot be read"),
        "{error}"
    );

    std::fs::write(&cfg, "[models.m]\nprovider = \"openaii\"\n").unwrap();
    let (code, text) = console(&["run", cfg.to_str().unwrap(), "--instruction", "x"], &[]);
    assert_eq!(code, 1, "{text}");
    assert_eq!(text.trim().lines().count(), 1, "{text}");
    assert!(
        text.contains("s.toml:2:12: models.m.provider: unknown variant `openaii`, expected one of `openai`, `gemini`, `embedded`"),
        "{text}"
    );
}

/// Control characters in attributes (`&#x1b;`) were written raw by `bt fmt`
/// (not XML 1.0) and printed raw to the terminal by `bt run`: refused, with the
/// place.
#[test]
fn control_characters_in_attributes_are_refused_with_their_place() {
    let xml = "<root BTCPP_format=\"4\">\n<BehaviorTree ID=\"M\">\n  <AlwaysSuccess name=\"ok&#x1b;[2J\"/>\n</BehaviorTree></root>";
    let e = parse_document(xml, "ctl.xml").unwrap_err().to_string();
    assert_eq!(
        e,
        "ctl.xml:3:18: attribute name of <AlwaysSuccess> holds the control character U+001B; XML 1.0 allows none but tab and line breaks"
    );
    // Tabs and line breaks stay allowed in values that are not names.
    let ok = xml.replace("name=\"ok&#x1b;[2J\"", "note=\"a&#9;b&#10;c\"");
    assert!(parse_document(&ok, "ok.xml").is_ok());
}

/// `&#10;` in a name forged lines of the trace and the summary table (a fake
/// "SUCCESS after 0.00 s"); ESC or a bidi override in an element name or an
/// attribute key passed `bt fmt`, `check`, `render` and `run`. Refused at load
/// with the place.
#[test]
fn names_with_line_breaks_escapes_or_bidi_are_refused_with_their_place() {
    let tree = |node: &str| {
        format!(
            "<root BTCPP_format=\"4\">\n<BehaviorTree ID=\"M\">\n  {node}\n</BehaviorTree></root>"
        )
    };
    let e = parse_document(
        &tree("<AlwaysSuccess name=\"x&#10;SUCCESS after 0.00 s\"/>"),
        "n.xml",
    )
    .unwrap_err()
    .to_string();
    assert_eq!(
        e,
        "n.xml:3:18: attribute name of <AlwaysSuccess> holds U+000A; names have no control, bidi or zero-width characters (line breaks included)"
    );
    let e = parse_document(&tree("<Always\u{1b}[2J/>"), "n.xml")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("n.xml:3:3: an element name holds U+001B;"),
        "{e}"
    );
    let e = parse_document(&tree("<AlwaysSuccess na\u{202e}me=\"x\"/>"), "n.xml")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("n.xml:3:18: an attribute name of <AlwaysSuccess> holds U+202E;"),
        "{e}"
    );
    let e = parse_document(&tree("<Action ID=\"Go\u{2066}\"/>"), "n.xml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("attribute ID of <Action> holds U+2066"), "{e}");
}

/// A session that failed before its dialogue began stayed "planning" for ever;
/// `sessions list` created the store it was asked to read.
#[test]
fn a_session_failing_before_its_dialogue_is_marked_failed_and_listing_creates_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().to_str().unwrap();
    let env = [("XDG_DATA_HOME", data), ("XDG_STATE_HOME", data)];
    let store = dir.path().join("moa-console/sessions.sqlite");
    let (code, text) = console(&["sessions", "list", "--json"], &env);
    assert_eq!((code, text.trim()), (0, "[]"), "{text}");
    assert!(!store.exists(), "listing created the store");
    let (code, text) = console(&["sessions", "export", "s1"], &env);
    assert_eq!(code, 1);
    assert!(text.contains("no session store at"), "{text}");
    assert!(!store.exists());

    // An expert plugin that is not there: the dialogue never starts.
    let cfg = dir.path().join("s.toml");
    std::fs::write(
        &cfg,
        "[models.m]\nprovider = \"openai\"\nbase_url = \"http://127.0.0.1:1/v1\"\nmodel = \"x\"\n[planner]\nmodel = \"m\"\n[[experts]]\nname = \"e\"\nplugin = \"no-such-plugin\"\n[vocabulary.actions]\nGo = \"go\"\n",
    )
    .unwrap();
    let (code, text) = console(
        &[
            "plan",
            "--config",
            cfg.to_str().unwrap(),
            "--instruction",
            "go",
            "--answers",
            "-",
        ],
        &env,
    );
    assert_eq!(code, 1, "{text}");
    let (_, list) = console(&["sessions", "list", "--json"], &env);
    let rows: serde_json::Value = serde_json::from_str(list.trim()).unwrap();
    assert_eq!(rows[0]["status"], "failed", "{list}");
    let id = rows[0]["id"].as_str().unwrap();
    let (_, events) = console(&["sessions", "replay", id, "--json"], &env);
    assert!(
        events.contains("the session failed before its dialogue began")
            && events.contains("no-such-plugin"),
        "{events}"
    );

    // An answers file or a config that does not read: one line naming its
    // place, and no session at all (none left "planning").
    let answers = dir.path().join("a.toml");
    std::fs::write(&answers, "[answers]\ncup = \"the tall glass\n").unwrap();
    let bad_cfg = dir.path().join("bad.toml");
    std::fs::write(&bad_cfg, "[planner\nmodel = \"m\"\n").unwrap();
    for (what, args) in [
        (
            "a.toml",
            vec![
                "run",
                cfg.to_str().unwrap(),
                "--instruction",
                "go",
                "--answers",
                answers.to_str().unwrap(),
            ],
        ),
        (
            "a.toml",
            vec![
                "plan",
                "--config",
                cfg.to_str().unwrap(),
                "--instruction",
                "go",
                "--answers",
                answers.to_str().unwrap(),
            ],
        ),
        (
            "bad.toml",
            vec![
                "run",
                bad_cfg.to_str().unwrap(),
                "--instruction",
                "go",
                "--answers",
                "-",
            ],
        ),
    ] {
        let (code, text) = console(&args, &env);
        assert_eq!(code, 1, "{text}");
        assert!(text.contains(what), "{text}");
        let (_, list) = console(&["sessions", "list", "--json"], &env);
        let rows: serde_json::Value = serde_json::from_str(list.trim()).unwrap();
        assert_eq!(rows.as_array().unwrap().len(), 1, "{what}: {list}");
    }
}

/// A store path under a regular file said only "File exists (os error 17)".
#[test]
fn a_store_under_a_file_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("afile"), "not a folder").unwrap();
    let config = dir.path().join("s.toml");
    std::fs::write(&config, "store = \"afile/sessions.sqlite\"\n").unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_moa-console"))
        .current_dir(dir.path())
        .env("XDG_STATE_HOME", dir.path().join("state"))
        .args(["plan", "--config", "s.toml", "--instruction", "x"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(
        err.trim(),
        "error: session store afile/sessions.sqlite: cannot create its folder afile: afile is a file, not a folder"
    );
}
