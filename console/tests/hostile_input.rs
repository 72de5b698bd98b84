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
        text.contains(
            "s.toml:2:12: models.m.provider: unknown variant `openaii` (did you mean openai?)"
        ),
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
            "--json",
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
                "--json",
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
    // A session file that plans (its planner named), so the store is what fails.
    std::fs::write(
        &config,
        "store = \"afile/sessions.sqlite\"\n[models.m]\nprovider = \"openai\"\nbase_url = \"http://127.0.0.1:1/v1\"\nmodel = \"x\"\n[planner]\nmodel = \"m\"\n",
    )
    .unwrap();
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

// Issue 36: what a tree or a script decides is bounded, and refused in one line
// with its place before it is allocated.

use moa_console::bt::engine::{
    build_tree, BuildOptions, Leaf, LeafCtx, LeafError, LeafSpec, ManualClock, Status, Tree,
};
use moa_console::bt::script::{Bounds, Value};

/// Its leaves run what `behave` says (dry-run scripts: `R` is RUNNING forever).
fn built(xml: &str, behave: &[(&str, &str)]) -> Tree {
    use moa_console::bt::dry_run::ScriptedFactory;
    use moa_console::bt::known_leaves::KnownLeaves;
    use moa_console::bt::schema::LeafKind;
    let doc = parse_document(xml, "t.xml").unwrap();
    let scripts = behave
        .iter()
        .map(|(k, s)| (k.to_string(), s.parse().unwrap()))
        .collect();
    let known = KnownLeaves::from_ids(
        behave
            .iter()
            .map(|(k, _)| (k.to_string(), Some(LeafKind::Action))),
    );
    let opts = BuildOptions {
        known_leaves: Some(&known),
        clock: Box::new(ManualClock::new()),
    };
    build_tree(&doc, &mut ScriptedFactory::new(scripts), opts)
        .unwrap_or_else(|e| panic!("{e}"))
        .0
}

fn str_at(t: &Tree, key: &str) -> usize {
    match t.blackboard().value(0, key) {
        Some(Value::Str(s)) => s.len(),
        other => panic!("{key}: {other:?}"),
    }
}

/// `s = s .. s` beside a running action doubled the string every tick until an
/// allocation of 2 GiB aborted the process. A value now holds at most 16 MiB:
/// the 25th tick, which would build 32 MiB, fails naming the node, and the
/// entry keeps its 16 MiB.
#[test]
fn a_doubling_string_stops_at_the_value_bound_with_the_scripts_place() {
    let xml = "<root BTCPP_format=\"4\"><BehaviorTree ID=\"M\"><Sequence>\n  <Script code=\"s := 'x'\"/>\n  <ReactiveSequence>\n    <Script code=\"s = s .. s\"/>\n    <DoWork/>\n  </ReactiveSequence>\n</Sequence></BehaviorTree></root>";
    let mut t = built(xml, &[("DoWork", "R")]);
    for tick in 1..=24 {
        assert_eq!(t.tick_exactly_once(), Ok(Status::Running), "tick {tick}");
    }
    assert_eq!(str_at(&t, "s"), 16 << 20);
    let e = t.tick_exactly_once().unwrap_err().to_string();
    assert_eq!(
        e,
        "t.xml:4:5: node 'Script::4' [Script]: Error in script [s = s .. s]: the string would be 33554432 bytes; a value holds at most 16777216 bytes"
    );
    assert_eq!(str_at(&t, "s"), 16 << 20, "refused before it was written");
}

/// Every way a value reaches the blackboard is bounded, by value and in all:
/// a leaf's output, a copy by SetBlackboard, a Loop's queue read from an entry
/// (counted before it is parsed: a short string names many elements).
#[test]
fn leaf_outputs_copies_and_loop_queues_are_bounded_too() {
    let small = Bounds {
        value_bytes: 64,
        total_bytes: 256,
    };
    /// Writes `out` = that many bytes.
    struct Writes(usize);
    impl Leaf for Writes {
        fn start(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
            ctx.set_output("out", "w".repeat(self.0));
            Ok(Status::Success)
        }
        fn tick(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
            self.start(ctx)
        }
        fn halt(&mut self, _: &mut LeafCtx<'_>) {}
    }
    let writing = |xml: &str, n: usize| {
        let doc = parse_document(xml, "t.xml").unwrap();
        let mut f =
            move |_: &LeafSpec<'_>| -> Result<Box<dyn Leaf>, LeafError> { Ok(Box::new(Writes(n))) };
        let opts = BuildOptions {
            known_leaves: None,
            clock: Box::new(ManualClock::new()),
        };
        let mut t = build_tree(&doc, &mut f, opts).unwrap().0;
        t.blackboard_mut().set_bounds(small);
        t
    };
    let one = "<root BTCPP_format=\"4\"><BehaviorTree ID=\"M\">\n<DoWrite out=\"{o}\"/>\n</BehaviorTree></root>";
    let e = writing(one, 100)
        .tick_exactly_once()
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "t.xml:2:1: node 'DoWrite::1' [DoWrite]: output port [out]: a value of 100 bytes; a blackboard value holds at most 64 bytes"
    );
    assert_eq!(writing(one, 64).tick_exactly_once(), Ok(Status::Success));

    let copies = format!(
        "<root BTCPP_format=\"4\"><BehaviorTree ID=\"M\"><Sequence>\n<DoWrite out=\"{{a}}\"/>\n{}</Sequence></BehaviorTree></root>",
        (1..=4)
            .map(|k| format!("<SetBlackboard value=\"{{a}}\" output_key=\"b{k}\"/>\n"))
            .collect::<String>()
    );
    let mut t = writing(&copies, 60);
    let e = t.tick_exactly_once().unwrap_err().to_string();
    assert_eq!(
        e,
        "t.xml:6:1: node 'SetBlackboard::6' [SetBlackboard]: the blackboard would hold 300 bytes of strings; the bound is 256 bytes"
    );
    assert_eq!(str_at(&t, "b3"), 60);
    assert!(t.blackboard().value(0, "b4").is_none());

    let q = "1;".repeat(20);
    let xml = format!(
        "<root BTCPP_format=\"4\"><BehaviorTree ID=\"M\"><Sequence>\n<Script code=\"q := '{q}'\"/>\n<LoopInt queue=\"{{q}}\" value=\"{{v}}\"><AlwaysSuccess/></LoopInt>\n</Sequence></BehaviorTree></root>"
    );
    let mut t = built(&xml, &[]);
    t.blackboard_mut().set_bounds(small);
    let e = t.tick_exactly_once().unwrap_err().to_string();
    let each = std::mem::size_of::<Value>();
    assert_eq!(
        e,
        format!("t.xml:3:1: node 'LoopInt::3' [LoopInt]: the queue would take {} bytes, the blackboard {} with it; the bound is 256 bytes", 20 * each, 40 + 20 * each)
    );
    let mut t = built(&xml, &[]);
    assert_eq!(
        t.tick_exactly_once(),
        Ok(Status::Running),
        "fits the default"
    );
}

/// `n := 99999999999999999999` loaded as 0, so `Repeat num_cycles="{n}"` ran no
/// cycle and succeeded. BT.CPP 4.8.2 refuses it ("integer overflow"; 4.10 reads
/// 0): refused at load with the literal's place, as is a real beyond a double
/// (4.10: "Can't convert string [1e999] to double").
#[test]
fn numbers_beyond_their_type_are_refused_where_the_script_is() {
    let xml = "<root BTCPP_format=\"4\"><BehaviorTree ID=\"M\"><Sequence>\n  <Script code=\"n := 99999999999999999999\"/>\n  <Script code=\"x := 1e999\"/>\n  <Repeat num_cycles=\"{n}\"><AlwaysSuccess/></Repeat>\n</Sequence></BehaviorTree></root>";
    let doc = parse_document(xml, "t.xml").unwrap();
    let report = validate(&doc, &Options { known_leaves: None });
    let errors: Vec<String> = report.errors().map(|d| d.to_string()).collect();
    assert_eq!(
        errors,
        [
            "t.xml:2:22: code: integer overflow: 99999999999999999999 is beyond int64",
            "t.xml:3:22: code: Can't convert string [1e999] to double",
        ]
    );
    let doc = parse_document(
        &xml.replace("99999999999999999999", "9223372036854775807")
            .replace("1e999", "1e308"),
        "t.xml",
    )
    .unwrap();
    assert_eq!(
        validate(&doc, &Options { known_leaves: None })
            .errors()
            .count(),
        0
    );
}

/// One 58 MB file included 16 times (256 are allowed) read 5.3 GB and aborted:
/// the included files now total at most the input cap, counted over every
/// inclusion, and the include that would pass it is refused before it is read.
#[test]
fn included_files_together_are_held_to_the_input_cap() {
    let dir = tempfile::tempdir().unwrap();
    let tree = |id: &str| {
        format!(
            "<root BTCPP_format=\"4\"><BehaviorTree ID=\"{id}\"><AlwaysSuccess name=\"{}\"/></BehaviorTree></root>",
            "n".repeat(600_000)
        )
    };
    std::fs::write(dir.path().join("a.xml"), tree("A")).unwrap();
    std::fs::write(dir.path().join("b.xml"), tree("B")).unwrap();
    let main = dir.path().join("main.xml");
    std::fs::write(
        &main,
        "<root BTCPP_format=\"4\" main_tree_to_execute=\"M\">\n<include path=\"a.xml\"/>\n<include path=\"b.xml\"/>\n<BehaviorTree ID=\"M\"><Sequence><SubTree ID=\"A\"/><SubTree ID=\"B\"/></Sequence></BehaviorTree></root>",
    )
    .unwrap();
    let m = main.to_str().unwrap();
    let (code, text) = console(&["bt", "check", m], &[("MOA_MAX_INPUT_MB", "1")]);
    assert_eq!(code, 1, "{text}");
    assert!(
        text.contains("main.xml:3:1: the included files would total 1200180 bytes,"),
        "{text}"
    );
    assert!(text.contains("over the 1 MiB all of a file's includes may take (the input cap; set MOA_MAX_INPUT_MB to raise it)"), "{text}");
    assert_eq!(text.trim().lines().count(), 1, "{text}");
    let (code, text) = console(&["bt", "check", m], &[("MOA_MAX_INPUT_MB", "2")]);
    assert_eq!(code, 0, "{text}");
}

/// Few nodes with a long attribute, used through SubTrees many times, pass the
/// node bound and used to copy the attribute into every instance (4,096 copies
/// of 20 KB here; the same shape at 2^17 aborted past 8 GB). What building the
/// expanded tree copies is bounded (64 MiB), as are a literal Loop queue's
/// elements, a value each.
#[test]
fn what_subtree_instances_copy_is_bounded_at_load() {
    let k = 12;
    let mut xml = String::from("<root BTCPP_format=\"4\" main_tree_to_execute=\"T0\">\n");
    for i in 0..k {
        xml += &format!("<BehaviorTree ID=\"T{i}\"><Sequence><SubTree ID=\"T{n}\"/><SubTree ID=\"T{n}\"/></Sequence></BehaviorTree>\n", n = i + 1);
    }
    xml += &format!(
        "<BehaviorTree ID=\"T{k}\"><SetBlackboard value=\"{}\" output_key=\"k\"/></BehaviorTree>\n</root>",
        "x".repeat(20_000)
    );
    let doc = parse_document(&xml, "fan.xml").unwrap();
    let errors: Vec<String> = validate(&doc, &Options { known_leaves: None })
        .errors()
        .map(|d| d.to_string())
        .collect();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0].starts_with("fan.xml:2:1: building the main tree, its SubTrees expanded, copies 82095092 bytes of attributes") && errors[0].ends_with("Loop queue elements; the limit is 67108864 (64 MiB)"),
        "{errors:?}"
    );
    // The same through a model's default, copied into each SubTree's scope.
    let mut xml = String::from("<root BTCPP_format=\"4\" main_tree_to_execute=\"T0\">\n");
    for i in 0..k {
        xml += &format!("<BehaviorTree ID=\"T{i}\"><Sequence><SubTree ID=\"T{n}\"/><SubTree ID=\"T{n}\"/></Sequence></BehaviorTree>\n", n = i + 1);
    }
    xml += &format!(
        "<BehaviorTree ID=\"T{k}\"><SubTree ID=\"B\"/></BehaviorTree><BehaviorTree ID=\"B\"><AlwaysSuccess/></BehaviorTree>\n<TreeNodesModel><SubTree ID=\"B\"><input_port name=\"p\" default=\"{}\"/></SubTree></TreeNodesModel>\n</root>",
        "x".repeat(20_000)
    );
    let doc = parse_document(&xml, "fan.xml").unwrap();
    let errors: Vec<String> = validate(&doc, &Options { known_leaves: None })
        .errors()
        .map(|d| d.to_string())
        .collect();
    assert!(
        errors.len() == 1 && errors[0].contains("copies 82037748 bytes"),
        "{errors:?}"
    );
    let queue = "1;".repeat(3_000_000);
    let flat = format!("<root BTCPP_format=\"4\"><BehaviorTree ID=\"M\"><LoopInt queue=\"{queue}\"><AlwaysSuccess/></LoopInt></BehaviorTree></root>");
    let doc = parse_document(&flat, "q.xml").unwrap();
    let errors: Vec<String> = validate(&doc, &Options { known_leaves: None })
        .errors()
        .map(|d| d.to_string())
        .collect();
    assert!(
        errors.len() == 1 && errors[0].contains("copies 78000025 bytes"),
        "{errors:?}"
    );
}

/// A checkpoint is read from a file: one whose blackboard is past the bounds the
/// run had is refused whole, before anything changes.
#[test]
fn a_checkpoint_past_the_bounds_is_refused() {
    use moa_console::bt::engine::Stored;
    let xml = "<root BTCPP_format=\"4\"><BehaviorTree ID=\"M\"><Sequence><Script code=\"s := 'a;b;c'\"/><LoopString queue=\"{s}\" value=\"{v}\"><DoWork/></LoopString></Sequence></BehaviorTree></root>";
    let mut t = built(xml, &[("DoWork", "R")]);
    assert_eq!(t.tick_exactly_once(), Ok(Status::Running));
    let cp = t.checkpoint();
    let bounded = |total_bytes| {
        let mut t = built(xml, &[("DoWork", "R")]);
        t.blackboard_mut().set_bounds(Bounds {
            value_bytes: 64,
            total_bytes,
        });
        t
    };
    // s and v (6 bytes), and the queue left: b and c, a value each.
    let queue = 2 * std::mem::size_of::<Value>() + 2;
    let mut fits = bounded(6 + queue);
    assert!(fits.restore(&cp, &[]).is_ok());
    assert_eq!(fits.blackboard().bytes(), 6 + queue);
    let e = bounded(5 + queue)
        .restore(&cp, &[])
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        format!(
            "the checkpoint's blackboard is past its bounds: it holds {} bytes of strings and queues; the bound is {} bytes",
            6 + queue,
            5 + queue
        )
    );
    let mut long = cp.clone();
    for e in &mut long.entries {
        if e.key == "s" {
            e.value = Some(Stored::Str("s".repeat(65)));
        }
    }
    let mut t = bounded(1000);
    let e = t.restore(&long, &[]).unwrap_err().to_string();
    assert_eq!(
        e,
        "the checkpoint's blackboard is past its bounds: entry [s] is 65 bytes; a blackboard value holds at most 64 bytes"
    );
    assert_eq!(t.blackboard().value(0, "s"), None, "nothing changed");
}

/// The event stream copied every write: a tick of scripts rewriting a long
/// string copied it once per script. A write event now carries at most 64 KiB
/// of the value (then its length), and the writes of one tick at most the
/// blackboard's total bound of text.
#[test]
fn write_events_carry_at_most_a_bounded_copy_of_the_value() {
    use moa_console::bt::engine::NodeEvent;
    let xml = format!(
        "<root BTCPP_format=\"4\"><BehaviorTree ID=\"M\"><Sequence><Script code=\"s := 'x'\"/>{}</Sequence></BehaviorTree></root>",
        "<Script code=\"s = s .. s\"/>".repeat(14)
    );
    let writes = |t: &mut Tree| -> Vec<String> {
        assert_eq!(t.tick_exactly_once(), Ok(Status::Success));
        let events: Vec<_> = t.drain_events().collect();
        events
            .iter()
            .filter_map(|e| match t.describe(e) {
                NodeEvent::BlackboardWrite { value, .. } => value,
                _ => None,
            })
            .collect()
    };
    let mut t = built(&xml, &[]);
    let values = writes(&mut t);
    assert_eq!(values.len(), 15);
    assert_eq!(values[12], "x".repeat(4096), "4 KiB is carried whole");
    assert_eq!(values[13], format!("{}… (8192 bytes)", "x".repeat(4096)));
    assert_eq!(str_at(&t, "s"), 16384, "the entry has all of it");
    // The tick's writes share one budget: here 256 bytes of text.
    let xml = format!(
        "<root BTCPP_format=\"4\"><BehaviorTree ID=\"M\"><Sequence><Script code=\"t := '{}'\"/>{}</Sequence></BehaviorTree></root>",
        "y".repeat(100),
        "<Script code=\"s := t\"/>".repeat(4)
    );
    let mut t = built(&xml, &[]);
    t.blackboard_mut().set_bounds(Bounds {
        value_bytes: 100,
        total_bytes: 256,
    });
    let values = writes(&mut t);
    let y = |n| "y".repeat(n);
    assert_eq!(
        values,
        [
            y(100),
            y(100),
            format!("{}… (100 bytes)", y(56)),
            "… (100 bytes)".into(),
            "… (100 bytes)".into()
        ]
    );
    assert_eq!(writes(&mut t)[0], y(100), "the next tick has its own");
}
