//! Shared helpers of the end-to-end tests: seeded random trees and leaf scripts for
//! the BT.CPP differential test, and a recording leaf.

use moa_console::bt::engine::{Event, Leaf, LeafCtx, LeafError, LeafFactory, LeafSpec, Status};
use rand::rngs::StdRng;
use rand::Rng;
use std::collections::BTreeMap;
use std::fmt::Write;

pub mod groot2;
pub mod scripted;

/// The interpreter of the reference venv (`make btcpp-venv`), or `MOA_BTCPP_PYTHON`;
/// None, with a notice, outside CI; under `CI=true` it must exist.
pub fn reference_python() -> Option<std::path::PathBuf> {
    let py = std::env::var_os("MOA_BTCPP_PYTHON")
        .map(std::path::PathBuf::from)
        .or_else(|| {
            let venv = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../.venv-btcpp/bin/python");
            venv.exists().then_some(venv)
        });
    if py.is_none() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must run the reference comparisons: run `make btcpp-venv` or set MOA_BTCPP_PYTHON"
        );
        eprintln!("SKIPPED: no reference Python environment (run `make btcpp-venv` or set MOA_BTCPP_PYTHON)");
    }
    py
}

/// Runs `tests/<driver>` with the reference Python, `request` as JSON on stdin;
/// returns what it prints as JSON.
pub fn run_driver<T: serde::de::DeserializeOwned>(
    py: &std::path::Path,
    driver: &str,
    request: &serde_json::Value,
) -> T {
    use std::io::Write;
    use std::process::{Command, Stdio};
    let script = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(driver);
    let mut child = Command::new(py)
        .arg(&script)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {}: {e}", py.display()));
    child
        .stdin
        .take()
        .expect("piped stdin")
        .write_all(request.to_string().as_bytes())
        .expect("driver reads its request");
    let out = child.wait_with_output().expect("driver runs");
    assert!(
        out.status.success(),
        "{driver} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("driver prints JSON")
}

pub const ACTIONS: &[&str] = &["A0", "A1", "A2", "A3"];
pub const CONDITIONS: &[&str] = &["C0", "C1", "C2"];

/// One generated case: a tree, a script per leaf uid, a tick budget.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Case {
    pub xml: String,
    /// uid → statuses as "S" | "F" | "R"; the last one repeats.
    pub scripts: BTreeMap<u32, Vec<String>>,
    pub ticks: u32,
    /// Report the root blackboard's final entries too.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub blackboard: bool,
}

/// One tick of a trace: leaf calls `(op, uid, returned)` in order, then the root status.
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
pub struct TickTrace {
    pub calls: Vec<(String, u32, Option<String>)>,
    pub root: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
pub struct Trace {
    pub ticks: Vec<TickTrace>,
    pub error: Option<String>,
    /// Root entries → string form (null when empty), when the case asked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blackboard: Option<BTreeMap<String, Option<String>>>,
}

struct Gen<'r> {
    rng: &'r mut StdRng,
    uid: u32,
    scripts: BTreeMap<u32, Vec<String>>,
    xml: String,
    /// Also literals BT.CPP converts when it creates the tree (see [`odd_literal`]).
    odd_literals: bool,
}

/// Literals for a typed port that BT.CPP converts when it creates the node
/// (`std::from_chars` then a range check, 4.10 `basic_types.cpp`; bools from a
/// fixed list): these load (`"3.5"` is 3, `"0x3"` is 0, `"1 "` is 1)...
pub const ODD_INTS_LOADING: &[&str] = &["3.5", "2x", "1 ", "0x3", "-0"];
/// ...and these are refused.
pub const ODD_INTS_REFUSED: &[&str] = &[
    "abc",
    "+1",
    " 1",
    "",
    "-",
    "2147483648",
    "{}",
    " {n}",
    "99999999999999999999",
];
pub const ODD_BOOLS_LOADING: &[&str] = &["TRUE", "False", "1", "0"];
pub const ODD_BOOLS_REFUSED: &[&str] = &["maybe", "", "yes", " true", "true "];
/// Unsigned literals that are all refused (a valid Delay or Timeout would run
/// on BT.CPP's wall clock).
pub const BAD_UINTS: &[&str] = &["-1", "abc", "", "4294967296", "+5", "{}"];

impl Gen<'_> {
    fn script(&mut self, condition: bool) -> Vec<String> {
        let len = self.rng.gen_range(1..=4);
        (0..len)
            .map(|_| {
                let r = self.rng.gen_range(0..10);
                let c = if condition {
                    if r < 6 {
                        "S"
                    } else {
                        "F"
                    }
                } else if r < 4 {
                    "S"
                } else if r < 7 {
                    "F"
                } else {
                    "R"
                };
                c.to_string()
            })
            .collect()
    }

    fn node(&mut self, depth: u32, indent: usize, parent: &str) {
        self.uid += 1;
        let uid = self.uid;
        let pad = "  ".repeat(indent);
        // The root is never a leaf, so every case exercises some control flow.
        let leaf = depth >= 4 || (depth > 0 && self.rng.gen_range(0..10) < 3);
        if leaf {
            let r = self.rng.gen_range(0..20);
            // Explicit forms too, except under ReactiveSequence, whose load-time check
            // in BT.CPP mistakes them for unknown nodes (a bug we do not copy).
            let explicit = parent != "ReactiveSequence" && self.rng.gen_bool(0.3);
            if r < 10 {
                let id = ACTIONS[self.rng.gen_range(0..ACTIONS.len())];
                let s = self.script(false);
                self.scripts.insert(uid, s);
                if explicit {
                    let _ = writeln!(self.xml, "{pad}<Action ID=\"{id}\" name=\"act {uid}\"/>");
                } else {
                    let _ = writeln!(self.xml, "{pad}<{id}/>");
                }
            } else if r < 17 {
                let id = CONDITIONS[self.rng.gen_range(0..CONDITIONS.len())];
                let s = self.script(true);
                self.scripts.insert(uid, s);
                if explicit {
                    let _ = writeln!(self.xml, "{pad}<Condition ID=\"{id}\"/>");
                } else {
                    let _ = writeln!(self.xml, "{pad}<{id}/>");
                }
            } else if r < 19 {
                let _ = writeln!(self.xml, "{pad}<AlwaysSuccess/>");
            } else {
                let _ = writeln!(self.xml, "{pad}<AlwaysFailure/>");
            }
            return;
        }
        let kinds = [
            "Sequence",
            "SequenceWithMemory",
            "AsyncSequence",
            "AsyncFallback",
            "ReactiveSequence",
            "Fallback",
            "ReactiveFallback",
            "Parallel",
            "ParallelAll",
            "IfThenElse",
            "WhileDoElse",
            "Inverter",
            "ForceSuccess",
            "ForceFailure",
            "Repeat",
            "RetryUntilSuccessful",
            "KeepRunningUntilFailure",
            "RunOnce",
        ];
        let kind = kinds[self.rng.gen_range(0..kinds.len())];
        let decorator = matches!(
            kind,
            "Inverter"
                | "ForceSuccess"
                | "ForceFailure"
                | "Repeat"
                | "RetryUntilSuccessful"
                | "KeepRunningUntilFailure"
                | "RunOnce"
        );
        let n: i32 = if decorator {
            1
        } else if matches!(kind, "IfThenElse" | "WhileDoElse") {
            self.rng.gen_range(2..=3)
        } else {
            self.rng.gen_range(1..=4)
        };
        let mut attrs = match kind {
            "Parallel" => {
                let s = self.threshold(n);
                let f = self.threshold(n);
                format!(" success_count=\"{s}\" failure_count=\"{f}\"")
            }
            "ParallelAll" => format!(" max_failures=\"{}\"", self.threshold(n)),
            "Repeat" => format!(" num_cycles=\"{}\"", self.rng.gen_range(0..=3)),
            "RetryUntilSuccessful" => format!(" num_attempts=\"{}\"", self.rng.gen_range(0..=3)),
            "RunOnce" => format!(" then_skip=\"{}\"", self.rng.gen_bool(0.5)),
            _ => String::new(),
        };
        let wrap = if self.odd_literals {
            self.odd_literal(kind, &mut attrs)
        } else {
            None
        };
        if let Some((_, open)) = &wrap {
            let _ = writeln!(self.xml, "{pad}{open}");
        }
        let _ = writeln!(self.xml, "{pad}<{kind}{attrs}>");
        for _ in 0..n {
            self.node(depth + 1, indent + 1, kind);
        }
        let _ = writeln!(self.xml, "{pad}</{kind}>");
        if let Some((timed, _)) = wrap {
            let _ = writeln!(self.xml, "{pad}</{timed}>");
        }
    }

    /// Now and then a typed port's literal from [`ODD_INTS_LOADING`] and the like
    /// instead, or (for a node without typed ports) a Delay / Timeout around it
    /// whose literal BT.CPP refuses (the tree is refused, so uids do not matter).
    /// Parallel thresholds only get literals that are refused or read as 1 (one
    /// beyond the children is an error `bt check` reports at load and BT.CPP
    /// when ticked).
    fn odd_literal(&mut self, kind: &str, attrs: &mut String) -> Option<(&'static str, String)> {
        let typed = matches!(
            kind,
            "Parallel" | "ParallelAll" | "Repeat" | "RetryUntilSuccessful" | "RunOnce"
        );
        if !self.rng.gen_bool(if typed { 0.25 } else { 0.02 }) {
            return None;
        }
        let pick = |rng: &mut StdRng, of: &[&'static str]| of[rng.gen_range(0..of.len())];
        let port = match kind {
            "Parallel" => ["success_count", "failure_count"][self.rng.gen_range(0..2)],
            "ParallelAll" => "max_failures",
            "Repeat" => "num_cycles",
            "RetryUntilSuccessful" => "num_attempts",
            "RunOnce" => "then_skip",
            _ => {
                let (timed, p) =
                    [("Delay", "delay_msec"), ("Timeout", "msec")][self.rng.gen_range(0..2)];
                let v = pick(self.rng, BAD_UINTS);
                return Some((timed, format!("<{timed} {p}=\"{v}\">")));
            }
        };
        let loads = self.rng.gen_bool(0.5);
        let value = match (kind, loads) {
            ("RunOnce", true) => pick(self.rng, ODD_BOOLS_LOADING),
            ("RunOnce", false) => pick(self.rng, ODD_BOOLS_REFUSED),
            ("Parallel" | "ParallelAll", true) => pick(self.rng, &["1x", "1.9", "1 "]),
            (_, true) => pick(self.rng, ODD_INTS_LOADING),
            (_, false) => pick(self.rng, ODD_INTS_REFUSED),
        };
        let re = format!(" {port}=\"");
        if let Some(at) = attrs.find(&re) {
            let start = at + re.len();
            let end = start + attrs[start..].find('"').unwrap_or(0);
            attrs.replace_range(start..end, value);
        }
        None
    }

    /// A threshold in 1..=n or its negative form −n..=−1.
    fn threshold(&mut self, n: i32) -> i32 {
        let t = self.rng.gen_range(1..=n);
        if self.rng.gen_bool(0.3) {
            t - n - 1
        } else {
            t
        }
    }
}

/// The case as our writer puts it in strict BT.CPP form: what the reference loads.
pub fn as_written(case: &Case) -> Case {
    use moa_console::bt::xml_write::{write_document, WriteOptions};
    let doc = moa_console::bt::parse_document(&case.xml, "case.xml").expect("generated XML parses");
    Case {
        xml: write_document(
            &doc,
            WriteOptions {
                btcpp: true,
                ..Default::default()
            },
        ),
        ..case.clone()
    }
}

pub fn random_case(rng: &mut StdRng) -> Case {
    random_case_with(rng, false)
}

/// [`random_case`], with `odd_literals` some typed ports get a literal from
/// [`ODD_INTS_LOADING`] and the like, and some nodes a Delay or Timeout around them
/// whose literal BT.CPP refuses when it creates the tree.
pub fn random_case_with(rng: &mut StdRng, odd_literals: bool) -> Case {
    let mut g = Gen {
        rng,
        uid: 0,
        scripts: BTreeMap::new(),
        xml: String::new(),
        odd_literals,
    };
    g.xml
        .push_str("<root BTCPP_format=\"4\">\n<BehaviorTree ID=\"Main\">\n");
    g.node(0, 1, "BehaviorTree");
    g.xml.push_str("</BehaviorTree>\n</root>\n");
    let ticks = 30;
    Case {
        xml: g.xml,
        scripts: g.scripts,
        ticks,
        blackboard: false,
    }
}

/// What `btcpp/driver.py` prints.
#[derive(serde::Deserialize)]
pub struct DriverReply {
    pub version: String,
    pub results: Vec<Trace>,
}

/// How case `i` differs between our trace and BT.CPP's, if it does: the leaf
/// calls and roots of every tick, an error at the same tick (messages differ),
/// and the final blackboard when the case asked for it.
pub fn mismatch(i: usize, case: &Case, ours: &Trace, theirs: &Trace) -> Option<String> {
    let same = ours.ticks == theirs.ticks
        && ours.error.is_some() == theirs.error.is_some()
        && ours.blackboard == theirs.blackboard;
    (!same).then(|| {
        format!(
            "case {i}:\n{}\nscripts {:?}\nBT.CPP: {}\nours:   {}",
            case.xml,
            case.scripts,
            serde_json::to_string(theirs).unwrap(),
            serde_json::to_string(ours).unwrap()
        )
    })
}

/// Fails with the first three mismatches, if any.
pub fn assert_no_mismatches(mismatches: &[String], cases: usize) {
    assert!(
        mismatches.is_empty(),
        "{} of {cases} cases differ; first:\n{}",
        mismatches.len(),
        mismatches[..mismatches.len().min(3)].join("\n\n")
    );
}

/// A leaf that succeeds at once.
pub struct Succeeds;

impl Leaf for Succeeds {
    fn start(&mut self, _: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        Ok(Status::Success)
    }
    fn tick(&mut self, _: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        Ok(Status::Success)
    }
    fn halt(&mut self, _: &mut LeafCtx<'_>) {}
}

/// A leaf that plays its uid's script.
struct Scripted {
    script: Vec<Status>,
    calls: usize,
}

impl Scripted {
    fn next(&mut self) -> Status {
        let s = self.script[self.calls.min(self.script.len() - 1)];
        self.calls += 1;
        s
    }
}

impl Leaf for Scripted {
    fn start(&mut self, _: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        Ok(self.next())
    }
    fn tick(&mut self, _: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        Ok(self.next())
    }
    fn halt(&mut self, _: &mut LeafCtx<'_>) {}
}

pub struct CaseFactory<'c>(pub &'c Case);

impl LeafFactory for CaseFactory<'_> {
    fn create(&mut self, spec: &LeafSpec<'_>) -> Result<Box<dyn Leaf>, LeafError> {
        let script = self
            .0
            .scripts
            .get(&spec.uid)
            .cloned()
            .unwrap_or_else(|| vec!["S".into()]);
        let script = script
            .iter()
            .map(|s| match s.as_str() {
                "S" => Status::Success,
                "F" => Status::Failure,
                _ => Status::Running,
            })
            .collect();
        Ok(Box::new(Scripted { script, calls: 0 }))
    }
}

/// Runs a case on our engine and records the same trace the Python driver does.
pub fn run_ours(case: &Case) -> Trace {
    run_ours_with(case, ACTIONS, CONDITIONS)
}

/// Like [`run_ours`], with the registered action and condition IDs given.
pub fn run_ours_with<A: AsRef<str>, C: AsRef<str>>(
    case: &Case,
    actions: &[A],
    conditions: &[C],
) -> Trace {
    use moa_console::bt::engine::{build_tree, BuildOptions, ManualClock};
    let doc = match moa_console::bt::parse_document(&case.xml, "case.xml") {
        Ok(d) => d,
        Err(e) => {
            return Trace {
                ticks: vec![],
                error: Some(format!("load: {e}")),
                blackboard: None,
            }
        }
    };
    use moa_console::bt::{known_leaves::KnownLeaves, schema::LeafKind};
    // What BT.CPP knows from registration: A* are stateful actions, C* conditions.
    let known = KnownLeaves::from_ids(
        actions
            .iter()
            .map(|a| (a.as_ref().to_string(), Some(LeafKind::Action)))
            .chain(
                conditions
                    .iter()
                    .map(|c| (c.as_ref().to_string(), Some(LeafKind::Condition))),
            ),
    );
    let mut factory = CaseFactory(case);
    let opts = BuildOptions {
        known_leaves: Some(&known),
        clock: Box::new(ManualClock::new()),
    };
    let mut tree = match build_tree(&doc, &mut factory, opts) {
        Ok((t, _)) => t,
        Err(e) => {
            return Trace {
                ticks: vec![],
                error: Some(format!("load: {e}")),
                blackboard: None,
            }
        }
    };
    let mut trace = Trace::default();
    for _ in 0..case.ticks {
        let r = tree.tick_exactly_once();
        let calls = tree
            .drain_events()
            .filter_map(|e| match e {
                Event::LeafTick {
                    uid,
                    started,
                    returns,
                } => Some((
                    if started { "start" } else { "tick" }.to_string(),
                    uid,
                    Some(returns.as_str().to_string()),
                )),
                Event::Halted { uid } if case.scripts.contains_key(&uid) => {
                    Some(("halt".to_string(), uid, None))
                }
                _ => None,
            })
            .collect();
        match r {
            Ok(s) => {
                trace.ticks.push(TickTrace {
                    calls,
                    root: Some(s.as_str().to_string()),
                });
                if s.is_completed() {
                    break;
                }
            }
            Err(e) => {
                trace.ticks.push(TickTrace { calls, root: None });
                trace.error = Some(format!("tick: {e}"));
                break;
            }
        }
    }
    if case.blackboard {
        trace.blackboard = Some(tree.root_entries().into_iter().collect());
    }
    trace
}

/// A random recursive tree: node k hangs under a uniformly chosen earlier node;
/// labels from the first `alphabet` letters.
pub fn random_labelled_tree(
    rng: &mut StdRng,
    nodes: usize,
    alphabet: u8,
) -> moa_console::metrics::tree::Nested {
    use moa_console::metrics::tree::Nested;
    let labels: Vec<String> = (0..nodes)
        .map(|_| ((b'a' + rng.gen_range(0..alphabet)) as char).to_string())
        .collect();
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); nodes];
    for k in 1..nodes {
        let parent = rng.gen_range(0..k);
        children[parent].push(k);
    }
    fn build(k: usize, labels: &[String], children: &[Vec<usize>]) -> Nested {
        Nested(
            labels[k].clone(),
            children[k]
                .iter()
                .map(|&c| build(c, labels, children))
                .collect(),
        )
    }
    build(0, &labels, &children)
}

/// The cargo target folder of this workspace (`CARGO_TARGET_DIR` when set).
pub fn target_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target"))
}

/// A built file of the debug profile; panics with the command that builds it.
pub fn built(file: &str) -> std::path::PathBuf {
    let p = target_dir().join("debug").join(file);
    assert!(
        p.exists(),
        "{} is missing: run `cargo build --workspace` first (make test does)",
        p.display()
    );
    p
}

/// The built console, run in `dir` with its state (logs) kept there.
pub fn console_in(dir: &std::path::Path) -> std::process::Command {
    let mut c = std::process::Command::new(built("moa-console"));
    c.current_dir(dir).env("XDG_STATE_HOME", dir.join("state"));
    c
}

/// Issue 41's bench tasks (`examples/sessions/unseen/NAME.toml`, over
/// vocabularies at least twice what each needs) and their instructions.
pub const BENCH_TASKS: [(&str, &str); 8] = [
    ("moka", "Make a black coffee with the moka pot"),
    ("cat", "Feed the cat"),
    ("lunchbox", "Pack a lunch box with a sandwich and an apple"),
    (
        "pipetting",
        "Fill eight wells of the plate with buffer and seal it",
    ),
    ("recycling", "Sort the recycling into its bins"),
    ("towels", "Fold the towels and put them away"),
    ("dishwasher", "Load the dishwasher and start it"),
    ("salad", "Prepare a salad"),
];

/// A pseudo-terminal of 80×24 whose shell runs `sh -c LINE` in `dir` as an
/// operator's terminal would: NO_COLOR, xterm-256color, the console's state
/// and session store the test's own (`dir/state`, `dir/data`).
pub struct TestPty {
    pub master: Box<dyn portable_pty::MasterPty + Send>,
    pub writer: Box<dyn std::io::Write + Send>,
    pub reader: Box<dyn std::io::Read + Send>,
    pub child: Box<dyn portable_pty::Child + Send + Sync>,
}

pub fn open_pty(dir: &std::path::Path, line: &str) -> TestPty {
    use portable_pty::{native_pty_system, CommandBuilder, PtySize};
    let pty = native_pty_system()
        .openpty(PtySize {
            rows: 24,
            cols: 80,
            pixel_width: 0,
            pixel_height: 0,
        })
        .expect("a pseudo-terminal");
    let mut cmd = CommandBuilder::new("sh");
    cmd.arg("-c");
    cmd.arg(line);
    cmd.cwd(dir);
    cmd.env("NO_COLOR", "1");
    cmd.env("TERM", "xterm-256color");
    cmd.env("XDG_STATE_HOME", dir.join("state"));
    cmd.env("XDG_DATA_HOME", dir.join("data"));
    let child = pty.slave.spawn_command(cmd).expect("sh in the pty");
    drop(pty.slave);
    let reader = pty.master.try_clone_reader().expect("the pty's reader");
    let writer = pty.master.take_writer().expect("the pty's writer");
    TestPty {
        master: pty.master,
        writer,
        reader,
        child,
    }
}

/// The built console with `args`, each quoted, as a shell command line.
pub fn console_line(args: &[&str]) -> String {
    let quoted: Vec<String> = args.iter().map(|a| format!("'{a}'")).collect();
    format!("'{}' {}", built("moa-console").display(), quoted.join(" "))
}

/// A `--json` run's stdout as its events, one per line.
pub fn json_lines(stdout: &[u8]) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect()
}

/// Reads a child's JSON lines until one is `event` (60 s at most); returns
/// them all, that one last.
pub fn read_until_event(out: &mut impl std::io::BufRead, event: &str) -> Vec<serde_json::Value> {
    let t0 = std::time::Instant::now();
    let mut got = Vec::new();
    let mut line = String::new();
    while t0.elapsed() < std::time::Duration::from_secs(60) {
        line.clear();
        if out.read_line(&mut line).unwrap_or(0) == 0 {
            break;
        }
        let v: serde_json::Value =
            serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"));
        let done = v["event"] == event;
        got.push(v);
        if done {
            return got;
        }
    }
    panic!("no {event} came");
}

/// The file name a plugin crate's cdylib gets on this platform.
pub fn plugin_file(crate_name: &str) -> String {
    format!(
        "{}{}.{}",
        std::env::consts::DLL_PREFIX,
        crate_name.replace('-', "_"),
        std::env::consts::DLL_EXTENSION
    )
}

/// A private plugin folder holding copies of the named plugins' libraries.
pub fn plugin_dir(plugins: &[&str]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("temp dir");
    for p in plugins {
        let file = plugin_file(&format!("moa-plugin-{p}"));
        std::fs::copy(built(&file), dir.path().join(&file)).expect("copy plugin");
    }
    dir
}

/// How many strawberries went into sim-aloha's blender, by its command log in
/// `dir` (`motors.jsonl`): every rise of the jar's count is one put (a console
/// process without a `world_file` starts a fresh table, whose count starts
/// again from its own).
pub fn strawberries_put(dir: &std::path::Path) -> usize {
    let log = std::fs::read_to_string(dir.join("motors.jsonl")).expect("a command log");
    let mut last = 0u64;
    let mut rises = 0;
    for l in log.lines() {
        let v: serde_json::Value = serde_json::from_str(l).expect("a JSON line");
        if let Some(scene) = v.get("scene") {
            let n = scene["blender"]["strawberry"].as_u64().unwrap_or(0);
            rises += n.saturating_sub(last) as usize;
            last = n;
        }
    }
    rises
}

/// An execution's events as JSON objects, and its summary.
pub struct ExecRun {
    pub events: Vec<serde_json::Value>,
    pub summary: moa_console::exec::RunSummary,
}

impl ExecRun {
    /// Events of one kind (`"VERDICT"`, `"OPERATOR_ALERT"`, …).
    pub fn of(&self, kind: &str) -> Vec<&serde_json::Value> {
        self.events.iter().filter(|e| e["event"] == kind).collect()
    }
}

/// Builds `tree_xml` on the session `config_toml` (its `plugin_dirs` replaced by
/// `dir`) and runs it with `seed`.
pub fn exec_in(
    dir: &std::path::Path,
    tree_xml: &str,
    config_toml: &str,
    seed: u64,
) -> Result<ExecRun, String> {
    exec_scaled(dir, tree_xml, config_toml, seed, 0.0)
}

/// As [`exec_in`], paced at `time_scale` (1: real time).
pub fn exec_scaled(
    dir: &std::path::Path,
    tree_xml: &str,
    config_toml: &str,
    seed: u64,
    time_scale: f64,
) -> Result<ExecRun, String> {
    use moa_console::exec::{Executor, StopHandle};
    use moa_console::session::config::SessionConfig;
    let mut config =
        SessionConfig::parse(config_toml, "session.toml").map_err(|e| e.to_string())?;
    config.plugin_dirs = vec![dir.to_path_buf()];
    let doc = moa_console::bt::parse_document(tree_xml, "tree.xml").map_err(|e| e.to_string())?;
    let registry = moa_console::plugins::load_dirs(&config.plugin_dirs);
    if let Some(f) = registry.failures.first() {
        return Err(format!("{}: {}", f.path.display(), f.reason));
    }
    let time_scale = moa_console::exec::TimeScale::new(time_scale)?;
    let mut ex = Executor::prepare(&doc, &config.bindings, &registry, seed, time_scale)
        .map_err(|e| e.to_string())?;
    let mut events = Vec::new();
    let summary = ex
        .run(&registry, &StopHandle::new(), &mut |s| {
            events.push(serde_json::to_value(s).expect("events serialize"))
        })
        .map_err(|e| e.to_string())?;
    Ok(ExecRun { events, summary })
}

/// The example folder of the workspace. A session's platform spec is named by
/// its absolute path, so the text works from any folder.
pub fn example(path: &str) -> String {
    let examples = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples");
    let p = examples.join(path);
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    text.replace(
        "\"../platforms/",
        &format!("\"{}/", examples.join("platforms").display()),
    )
}

/// The example sim-aloha session, its plugin folder pointed at `dir`, with
/// `extra` appended; written to `dir/session.toml`.
pub fn sim_aloha_session(dir: &std::path::Path, extra: &str) -> std::path::PathBuf {
    let text = example("sessions/sim-aloha.toml").replace(
        "plugin_dirs = [\"../../target/debug\"]",
        &format!("plugin_dirs = [{:?}]", dir.display().to_string()),
    );
    assert!(
        text.contains(&dir.display().to_string()),
        "the example names its plugin_dirs"
    );
    let path = dir.join("session.toml");
    std::fs::write(&path, format!("{text}\n{extra}")).expect("session written");
    path
}

/// A scripted LLM server on 127.0.0.1: every request is recorded and answered by
/// `respond(path, body)` with (status, body, delay).
pub struct ScriptedServer {
    pub url: String,
    pub requests: std::sync::Arc<std::sync::Mutex<Vec<(String, serde_json::Value)>>>,
    _thread: std::thread::JoinHandle<()>,
}

pub type Respond =
    dyn Fn(&str, &serde_json::Value) -> (u16, String, std::time::Duration) + Send + Sync;

/// As `Respond`, with extra response headers (name, value).
pub type RespondWithHeaders = dyn Fn(&str, &serde_json::Value) -> (u16, String, std::time::Duration, Vec<(String, String)>)
    + Send
    + Sync;

impl ScriptedServer {
    pub fn start(respond: Box<Respond>) -> ScriptedServer {
        Self::start_with_headers(Box::new(move |path, v| {
            let (status, text, delay) = respond(path, v);
            (status, text, delay, Vec::new())
        }))
    }

    pub fn start_with_headers(respond: Box<RespondWithHeaders>) -> ScriptedServer {
        let server = tiny_http::Server::http("127.0.0.1:0").expect("bind 127.0.0.1");
        let url = format!(
            "http://{}",
            server.server_addr().to_ip().expect("an IP address")
        );
        let requests = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let log = requests.clone();
        let respond: std::sync::Arc<RespondWithHeaders> = respond.into();
        let thread = std::thread::spawn(move || {
            for mut req in server.incoming_requests() {
                let mut body = String::new();
                let _ = std::io::Read::read_to_string(req.as_reader(), &mut body);
                let v: serde_json::Value =
                    serde_json::from_str(&body).unwrap_or(serde_json::Value::Null);
                let path = req.url().to_string();
                log.lock().unwrap().push((path.clone(), v.clone()));
                let respond = respond.clone();
                // One thread per request, so a slow reply does not hold up the next.
                std::thread::spawn(move || {
                    let (status, text, delay, headers) = respond(&path, &v);
                    std::thread::sleep(delay);
                    let header =
                        tiny_http::Header::from_bytes("Content-Type", "application/json").unwrap();
                    let mut response = tiny_http::Response::from_string(text)
                        .with_status_code(status)
                        .with_header(header);
                    for (k, val) in headers {
                        if let Ok(h) = tiny_http::Header::from_bytes(k.as_bytes(), val.as_bytes()) {
                            response = response.with_header(h);
                        }
                    }
                    let _ = req.respond(response);
                });
            }
        });
        ScriptedServer {
            url,
            requests,
            _thread: thread,
        }
    }

    /// The text of the user message of each chat-completion request so far.
    pub fn prompts(&self) -> Vec<String> {
        self.bodies()
            .iter()
            .map(|v| {
                v["messages"]
                    .as_array()
                    .and_then(|m| m.last())
                    .map(|m| message_text(&m["content"]))
                    .unwrap_or_default()
            })
            .collect()
    }

    /// Each request's JSON body so far.
    pub fn bodies(&self) -> Vec<serde_json::Value> {
        self.requests
            .lock()
            .unwrap()
            .iter()
            .map(|(_, v)| v.clone())
            .collect()
    }
}

/// An OpenAI chat-completion response carrying `text`.
pub fn completion(text: &str) -> String {
    serde_json::json!({
        "id": "x", "object": "chat.completion", "model": "scripted",
        "choices": [{"index": 0, "message": {"role": "assistant", "content": text}, "finish_reason": "stop"}],
        "usage": {"prompt_tokens": 11, "completion_tokens": 7, "total_tokens": 18}
    })
    .to_string()
}

/// The smoothie dialogue of the end-to-end tests: a scripted planner and three
/// expert replies told apart by their prompts, and the session config planning
/// it (three expert-llm instances, the smoothie vocabulary).
pub mod smoothie {
    use super::completion;
    use serde_json::Value;
    use std::path::Path;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    use std::time::Duration;

    pub fn tree_reply() -> String {
        let text = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/trees/smoothie.xml"),
        )
        .unwrap();
        format!("Here is the tree:\n```xml\n{text}\n```")
    }

    /// The planner and the three experts, told apart by their prompts.
    pub fn respond(update_delay: Arc<AtomicBool>) -> Box<crate::Respond> {
        Box::new(move |_, body: &Value| {
            let prompt = body["messages"][0]["content"]
                .as_str()
                .unwrap_or_default()
                .to_string();
            let reply = if prompt.contains("Reply with the XML of the tree only") {
                tree_reply()
            } else if prompt.contains("List the information the tree needs") {
                if prompt.contains("What is known so far") {
                    "NONE".to_string()
                } else {
                    "Q1: How many strawberries go into the smoothie?\nQ2: Can the robot close the blender lid?\nQ3: Should the blender be switched off after blending?\nQ4: Which cup does the customer want?".to_string()
                }
            } else if prompt.contains("You are the Robot Expert") {
                "a) Analysis of answerability\nQ2 is about the robot's skills.\nb) Answer\nQ2: Yes, it has the CloseBlenderLid skill.\nc) Output of questions not answered\nQ1: How many strawberries go into the smoothie?\nQ3: Should the blender be switched off after blending?\nQ4: Which cup does the customer want?".to_string()
            } else if prompt.contains("You are the Task Domain Expert") {
                // Also answers Q2, which is no longer in its residual: dropped by the host.
                "a) Analysis\nThe manual gives the recipe.\nb) Answer\nQ1: Two strawberries.\nQ2: Of course.\nc) Output of questions not answered\nQ3, Q4".to_string()
            } else if prompt.contains("You are the Commonsense Expert") {
                "a) Analysis\nMachines are switched off after use.\nb) Answer\nQ3: Yes, switch it off.\nc) Output of questions not answered\nQ4: Which cup does the customer want?".to_string()
            } else if prompt.contains("Update the behavior tree") {
                if update_delay.load(Ordering::SeqCst) {
                    std::thread::sleep(Duration::from_secs(30));
                }
                tree_reply()
            } else {
                return (400, format!("unexpected prompt: {prompt}"), Duration::ZERO);
            };
            (200, completion(&reply), Duration::ZERO)
        })
    }

    pub fn planning_config(dir: &Path, url: &str) -> String {
        let platform =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/platforms/aloha.toml");
        let prompts = Path::new(env!("CARGO_MANIFEST_DIR")).join("../prompts/prerequisites");
        let text = format!(
            r#"
plugin_dirs = [{dir:?}]
store = "sessions.sqlite"

[models.planner]
provider = "openai"
base_url = "{url}/v1"
model = "scripted-planner"
temperature = 0.0
retries = 0

[models.experts]
provider = "openai"
base_url = "{url}/v1"
model = "scripted-expert"
retries = 0

[planner]
model = "planner"
max_turns = 4

[[experts]]
name = "robot"
plugin = "expert-llm"
config = {{ title = "Robot Expert", model = "experts", platform = {platform:?} }}

[[experts]]
name = "smoothie"
plugin = "expert-llm"
config = {{ title = "Task Domain Expert", model = "experts", prerequisites = {smoothie:?} }}

[[experts]]
name = "commonsense"
plugin = "expert-llm"
config = {{ title = "Commonsense Expert", model = "experts", prerequisites = {commonsense:?} }}

[vocabulary.actions]
PutOneStrawberryInBlender = "put one strawberry in the blender"
PutOneBananaInBlender = "put one banana in the blender"
PutOneKiwiInBlender = "put one kiwi in the blender"
CloseBlenderLid = "close the lid"
SwitchBlenderOn = "switch the blender on"
SwitchBlenderOff = "switch the blender off"
InformStaffProblem = "ask the staff for help"

[vocabulary.conditions]
IsStrawberryAvailable = "a strawberry is on the counter"
IsStrawberryInBlender = "the strawberry is in the jar"
IsBananaAvailable = "a banana is on the counter"
IsBananaInBlender = "the banana is in the jar"
IsKiwiAvailable = "a kiwi is on the counter"
IsKiwiInBlender = "the kiwi is in the jar"
IsBlenderLidClosed = "the lid is on"
IsBlenderOn = "the blender runs"
IsBlenderOff = "the blender is off"
"#,
            dir = dir.display().to_string(),
            platform = platform.display().to_string(),
            smoothie = prompts.join("smoothie.md").display().to_string(),
            commonsense = prompts.join("commonsense.md").display().to_string(),
        );
        text
    }

    /// `planning_config` with sim-aloha's robot, skills and ground-truth checker
    /// and the paper's rates for the estimate gate, `exec_extra` appended to
    /// `[exec]`; written to `dir/session.toml`.
    pub fn run_config(dir: &Path, url: &str, exec_extra: &str) -> std::path::PathBuf {
        let sim = crate::example("sessions/sim-aloha.toml");
        let tables = &sim[sim.find("[robot]").expect("the example has a [robot]")..];
        let rates =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/rates/table_iv_best.toml");
        let text = format!(
            "default_policy = \"skills\"\ndefault_checker = \"truth\"\n{}\n{tables}\nrates = {:?}\n{exec_extra}\n",
            planning_config(dir, url),
            rates.display().to_string(),
        );
        let path = dir.join("session.toml");
        std::fs::write(&path, text).unwrap();
        path
    }
}

/// The recovery tests' and bench's fixture: a smoothie session on sim-aloha
/// whose banana step fails, and a scripted planner that repairs it with a
/// kiwi step (one question of the round answered by the task expert).
/// The text of a chat message's `content`: the string, or its text parts
/// (a message with images is an array of parts).
pub fn message_text(content: &serde_json::Value) -> String {
    match content.as_array() {
        Some(parts) => parts
            .iter()
            .filter_map(|p| p["text"].as_str())
            .collect::<Vec<_>>()
            .join(""),
        None => content.as_str().unwrap_or_default().to_string(),
    }
}

/// The image URLs of a chat message's `content` parts.
pub fn message_images(content: &serde_json::Value) -> Vec<String> {
    content
        .as_array()
        .map(|parts| {
            parts
                .iter()
                .filter_map(|p| p["image_url"]["url"].as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default()
}

pub mod recovery {
    use super::{completion, smoothie, ScriptedServer};
    use serde_json::Value;
    use std::path::Path;
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;
    use std::time::Duration;

    pub const KIWI_STEP: &str = r#"```xml
    <root BTCPP_format="4" main_tree_to_execute="Repair">
      <BehaviorTree ID="Repair">
        <Fallback name="kiwi_for_banana">
          <Sequence>
            <Condition ID="IsKiwiAvailable"/>
            <RetryUntilSuccessful num_attempts="3">
              <Sequence>
                <Action ID="PutOneKiwiInBlender" name="put one kiwi in the blender"/>
                <Condition ID="IsKiwiInBlender"/>
              </Sequence>
            </RetryUntilSuccessful>
          </Sequence>
          <Action ID="InformStaffProblem" name="ask staff: kiwi for banana"/>
        </Fallback>
      </BehaviorTree>
    </root>
    ```"#;

    pub const QUESTION: &str = "Q1: Is a kiwi a good replacement for the banana?";

    /// The smoothie's planner and experts, and the recovery round's replies.
    pub fn server() -> ScriptedServer {
        serve(None, Duration::ZERO)
    }

    /// As `server`, but the planner plans `tree` and asks nothing.
    pub fn server_planning(tree: &str) -> ScriptedServer {
        serve(Some(format!("```xml\n{tree}\n```")), Duration::ZERO)
    }

    /// As `server`, but the repair's reply takes `delay`.
    pub fn server_slow_to_repair(delay: Duration) -> ScriptedServer {
        serve(None, delay)
    }

    /// As `server`, but the round's task expert takes `delay` to answer its
    /// question (the repair itself comes at once).
    pub fn server_slow_to_answer(delay: Duration) -> ScriptedServer {
        serve_with(None, Duration::ZERO, delay)
    }

    fn serve(tree: Option<String>, repair_delay: Duration) -> ScriptedServer {
        serve_with(tree, repair_delay, Duration::ZERO)
    }

    fn serve_with(
        tree: Option<String>,
        repair_delay: Duration,
        answer_delay: Duration,
    ) -> ScriptedServer {
        let plan = smoothie::respond(Arc::new(AtomicBool::new(false)));
        ScriptedServer::start(Box::new(move |path, body: &Value| {
            let prompt = &super::message_text(&body["messages"][0]["content"]);
            let repairing = prompt.contains("(repairing ");
            let planning = |what: &str| !repairing && prompt.contains(what);
            let reply = if prompt.contains("one step failed for good") {
                return (200, completion(KIWI_STEP), repair_delay);
            } else if let (Some(t), true) = (
                &tree,
                planning("Reply with the XML of the tree only")
                    || planning("Update the behavior tree"),
            ) {
                t.clone()
            } else if tree.is_some() && planning("List the information the tree needs") {
                "NONE".to_string()
            } else if repairing && prompt.contains("List the information the tree needs") {
                if prompt.contains("What is known so far") {
                    "NONE".to_string()
                } else {
                    QUESTION.to_string()
                }
            } else if repairing && prompt.contains("You are the Robot Expert") {
                format!("a) Analysis\nNot about the robot.\nb) Answer\nNONE\nc) Output of questions not answered\n{QUESTION}")
            } else if repairing && prompt.contains("You are the Task Domain Expert") {
                return (
                    200,
                    completion("a) Analysis\nThe manual allows a kiwi for a banana.\nb) Answer\nQ1: Yes, a kiwi replaces a banana.\nc) Output of questions not answered\nNONE"),
                    answer_delay,
                );
            } else if repairing && prompt.contains("Update the behavior tree") {
                KIWI_STEP.to_string()
            } else {
                return plan(path, body);
            };
            (200, completion(&reply), Duration::ZERO)
        }))
    }

    /// The run session with three kiwis, and every skill sure to succeed but the
    /// banana's (`banana_success`); with 1.0 the world has no banana, so its step
    /// fails before any attempt.
    pub fn session(dir: &Path, url: &str, banana_success: f64) -> std::path::PathBuf {
        let path = smoothie::run_config(dir, url, "");
        let text = std::fs::read_to_string(&path).unwrap();
        let world = "fruit = { strawberry = 4, banana = 3, kiwi = 2 }";
        assert!(text.contains(world), "the example's world changed");
        let bananas = if banana_success >= 1.0 { 0 } else { 3 };
        let text = text.replace(
            world,
            &format!("fruit = {{ strawberry = 4, banana = {bananas}, kiwi = 3 }}"),
        );
        let success = "success = { PutOneStrawberryInBlender = 0.3, PutOneBananaInBlender = 0.6, PutOneKiwiInBlender = 0.6, CloseBlenderLid = 0.7 }";
        assert!(text.contains(success), "the example's skills changed");
        let text = text.replace(
            success,
            &format!("success = {{ PutOneStrawberryInBlender = 1.0, PutOneBananaInBlender = {banana_success:?}, PutOneKiwiInBlender = 1.0, CloseBlenderLid = 1.0 }}"),
        );
        std::fs::write(&path, text).unwrap();
        path
    }
}
