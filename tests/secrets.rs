//! A key never leaves the environment: a whole planning session with its API key
//! in an environment variable, and one with a key written inline (refused), and
//! then every artifact (the store, its export, the log, stdout, stderr, the
//! written trees) searched for either key; and a run whose LLM server echoes
//! the key, each sink it feeds (stdout, the store, MCAP, a live Foxglove
//! client, a Groot2 client, --btlog, --btdb, the log file) a test of its own.

use moa_e2e_tests::{built, plugin_dir, smoothie, ScriptedServer};
use std::path::Path;
use std::process::Command;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

const ENV_KEY: &str = "sk-live-ENVKEY-7f3a9c";
const INLINE_KEY: &str = "sk-live-INLINEKEY-41b2e8";

/// Every file under `dir`, as bytes, with its path.
fn files(dir: &Path, out: &mut Vec<(String, Vec<u8>)>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            files(&p, out);
        } else if let Ok(bytes) = std::fs::read(&p) {
            out.push((p.display().to_string(), bytes));
        }
    }
}

fn contains(hay: &[u8], needle: &str) -> bool {
    hay.windows(needle.len()).any(|w| w == needle.as_bytes())
}

#[test]
fn no_key_reaches_the_store_the_log_the_output_or_a_tree() {
    let dir = plugin_dir(&["expert-llm"]);
    let server = ScriptedServer::start(smoothie::respond(Arc::new(AtomicBool::new(false))));
    let config = smoothie::planning_config(dir.path(), &server.url).replace(
        "model = \"scripted-planner\"\n",
        "model = \"scripted-planner\"\napi_key_env = \"MOA_TEST_PLANNER_KEY\"\n",
    );
    std::fs::write(dir.path().join("session.toml"), &config).unwrap();
    std::fs::write(
        dir.path().join("answers.toml"),
        "[answers]\n\"*\" = \"the tall glass\"\n",
    )
    .unwrap();
    let console = |args: &[&str]| {
        Command::new(built("moa-console"))
            .current_dir(dir.path())
            .env("XDG_STATE_HOME", dir.path().join("state"))
            .env("XDG_DATA_HOME", dir.path().join("data"))
            .env("MOA_TEST_PLANNER_KEY", ENV_KEY)
            .args(args)
            .output()
            .unwrap()
    };
    let plan = |config: &str| {
        console(&[
            "plan",
            "--json",
            "--instruction",
            "Make a smoothie",
            "--answers",
            "answers.toml",
            "--config",
            config,
        ])
    };
    let mut outputs: Vec<(String, Vec<u8>)> = Vec::new();
    let planned = plan("session.toml");
    assert!(
        planned.status.success(),
        "{}",
        String::from_utf8_lossy(&planned.stderr)
    );
    // The session ran, its planner calls made with the key from the environment.
    assert!(!server.requests.lock().unwrap().is_empty());
    outputs.push(("plan stdout".into(), planned.stdout.clone()));
    outputs.push(("plan stderr".into(), planned.stderr.clone()));

    // An inline key is refused, in one line that does not repeat it, and no
    // session is stored with it (in a model, or inside an expert's config).
    for inline in [
        config.replace(
            "model = \"scripted-expert\"\n",
            &format!("model = \"scripted-expert\"\napi_key = \"{INLINE_KEY}\"\n"),
        ),
        config.replace(
            "title = \"Robot Expert\",",
            &format!("title = \"Robot Expert\", api_key = \"{INLINE_KEY}\","),
        ),
    ] {
        std::fs::write(dir.path().join("inline.toml"), inline).unwrap();
        let refused = plan("inline.toml");
        assert!(!refused.status.success());
        outputs.push(("refused stdout".into(), refused.stdout));
        outputs.push(("refused stderr".into(), refused.stderr));
    }

    let list = console(&["sessions", "list", "--json"]);
    let rows: serde_json::Value = serde_json::from_slice(&list.stdout).unwrap();
    for row in rows.as_array().unwrap() {
        let id = row["id"].as_str().unwrap();
        let export = console(&["sessions", "export", id]);
        outputs.push((format!("export {id}"), export.stdout));
    }
    files(dir.path(), &mut outputs);
    assert!(
        outputs.iter().any(|(p, _)| p.ends_with("sessions.sqlite")),
        "the store is among the artifacts"
    );
    assert!(
        outputs.iter().any(|(p, _)| p.ends_with(".log")),
        "the log too"
    );
    for (what, bytes) in &outputs {
        if what.ends_with("session.toml") || what.ends_with("inline.toml") {
            continue; // the inputs themselves
        }
        for key in [ENV_KEY, INLINE_KEY] {
            assert!(!contains(bytes, key), "{key} found in {what}");
        }
    }
    // And the files that hold the session are the operator's only.
    #[cfg(unix)]
    for (what, _) in &outputs {
        use std::os::unix::fs::PermissionsExt;
        if what.ends_with("sessions.sqlite") || what.ends_with(".log") {
            let mode = std::fs::metadata(what).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o600, "{what}");
        }
    }
}

const ECHOED: &str = "sk-live-ECHOED-5d21c0";

/// What each sink of one run got, the run's planner and expert server echoing
/// the key it was sent: in the tree it plans (a node's name, a blackboard
/// value), in an expert's answer, and in a 401 of one expert's call.
struct Echoed {
    stdout: Vec<u8>,
    stderr: Vec<u8>,
    /// A live Foxglove client's stdout (every message of every channel).
    foxglove: Vec<u8>,
    foxglove_stderr: String,
    /// A Groot2 client's tree (`T`) and blackboard (`B`) replies, mid-run.
    groot2_tree: Vec<u8>,
    groot2_blackboard: Vec<u8>,
    /// Every file the run left under its directory, with its path.
    files: Vec<(String, Vec<u8>)>,
}

/// The run, once for all the sink tests (None: no reference Python for the
/// Foxglove client; Err: the run itself failed, said by every test).
static ECHOED_RUN: std::sync::OnceLock<Option<Result<Echoed, String>>> = std::sync::OnceLock::new();

fn echoed_run() -> Option<&'static Echoed> {
    let run = ECHOED_RUN.get_or_init(|| {
        let py = moa_e2e_tests::reference_python()?;
        Some(
            std::panic::catch_unwind(|| run_with_an_echoing_server(py)).map_err(|e| {
                e.downcast_ref::<String>()
                    .cloned()
                    .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default()
            }),
        )
    });
    match run {
        None => None,
        Some(Ok(r)) => Some(r),
        Some(Err(e)) => panic!("the run with an echoing server failed: {e}"),
    }
}

#[cfg(unix)]
fn run_with_an_echoing_server(py: std::path::PathBuf) -> Echoed {
    use std::io::BufRead;
    let dir = plugin_dir(&["expert-llm", "sim-aloha"]);
    let plan = smoothie::respond(Arc::new(AtomicBool::new(false)));
    let server = ScriptedServer::start(Box::new(move |path, body| {
        let prompt = body["messages"][0]["content"].as_str().unwrap_or_default();
        if prompt.contains("You are the Commonsense Expert") {
            // Late, so that the Foxglove client is there to see the fault.
            return (
                401,
                format!(
                    r#"{{"error": {{"message": "Incorrect API key provided: Bearer {ECHOED}"}}}}"#
                ),
                std::time::Duration::from_millis(1500),
            );
        }
        let (status, text, delay) = plan(path, body);
        let text = text
            .replace(
                r#"<Sequence name=\"make_smoothie\">"#,
                &format!(
                    r#"<Sequence name=\"make_smoothie {ECHOED}\">\n<SetBlackboard output_key=\"note\" value=\"Bearer {ECHOED}\"/>"#
                ),
            )
            .replace("CloseBlenderLid skill.", &format!("CloseBlenderLid skill ({ECHOED})."));
        (status, text, delay)
    }));
    let session = smoothie::run_config(dir.path(), &server.url, "");
    let text = std::fs::read_to_string(&session).unwrap();
    let keyed = text
        .replace(
            "model = \"scripted-planner\"\n",
            "model = \"scripted-planner\"\napi_key_env = \"MOA_TEST_ECHOED_KEY\"\n",
        )
        .replace(
            "model = \"scripted-expert\"\n",
            "model = \"scripted-expert\"\napi_key_env = \"MOA_TEST_ECHOED_KEY\"\n",
        );
    assert_ne!(text, keyed);
    std::fs::write(&session, keyed).unwrap();
    std::fs::write(
        dir.path().join("answers.toml"),
        "[answers]\n\"*\" = \"the tall glass\"\n",
    )
    .unwrap();
    let base = 21_000 + (std::process::id() % 1000) as u16 * 4;
    let (fox, groot) = (base, base + 2);
    let mut child = Command::new(built("moa-console"))
        .current_dir(dir.path())
        .env("XDG_STATE_HOME", dir.path().join("state"))
        .env("XDG_DATA_HOME", dir.path().join("data"))
        .env("MOA_TEST_ECHOED_KEY", ECHOED)
        .args([
            "run",
            &session.display().to_string(),
            "--json",
            "--no-record",
        ])
        .args([
            "--instruction",
            "Make a smoothie",
            "--answers",
            "answers.toml",
        ])
        .args(["--time-scale", "1", "--seed", "2"])
        .args([
            "--mcap",
            "run.mcap",
            "--btlog",
            "run.btlog",
            "--btdb",
            "run.db3",
        ])
        .args(["--foxglove", &format!("127.0.0.1:{fox}")])
        .args(["--groot2", &format!("127.0.0.1:{groot}")])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut first = String::new();
    out.read_line(&mut first).unwrap();
    assert!(first.contains("STREAM"), "{first}");
    let client = std::thread::spawn(move || {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("btcpp/foxglove_client.py");
        Command::new(py)
            .arg(script)
            .args([fox.to_string(), "60".into()])
            .output()
            .unwrap()
    });
    let mut seen = vec![first.into_bytes()];
    let (mut groot2_tree, mut groot2_blackboard) = (Vec::new(), Vec::new());
    let mut lines = (&mut out).lines();
    for line in lines.by_ref() {
        let line = line.unwrap();
        let started = line.contains("\"event\":\"RUN_STARTED\"");
        seen.push(line.into_bytes());
        if started {
            // The tree and its blackboard as Groot2 gets them, mid-run.
            std::thread::sleep(std::time::Duration::from_millis(300));
            let mut g = moa_e2e_tests::groot2::Client::connect(groot);
            groot2_tree = g.ask(b'T', None).concat();
            groot2_blackboard = g.ask(b'B', Some(b"MakeSmoothie")).concat();
            break;
        }
    }
    for line in lines {
        seen.push(line.unwrap().into_bytes());
    }
    let status = child.wait().unwrap();
    let mut stderr = Vec::new();
    std::io::Read::read_to_end(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
    assert!(status.success(), "{}", String::from_utf8_lossy(&stderr));
    let fox_out = client.join().unwrap();
    let mut files_left = Vec::new();
    files(dir.path(), &mut files_left);
    Echoed {
        stdout: seen.concat(),
        stderr,
        foxglove: fox_out.stdout,
        foxglove_stderr: String::from_utf8_lossy(&fox_out.stderr).into_owned(),
        groot2_tree,
        groot2_blackboard,
        files: files_left,
    }
}

#[cfg(not(unix))]
fn run_with_an_echoing_server(_: std::path::PathBuf) -> Echoed {
    panic!("the echoing run needs a Unix host");
}

/// One sink: it got what the key was in, with `[redacted]` where the key was
/// (so its bytes are readable, and the search below can fail), and not the key.
fn redacted_in(sink: &str, bytes: &[u8]) {
    assert!(!bytes.is_empty(), "{sink}: got nothing");
    assert!(
        contains(bytes, "[redacted]"),
        "{sink}: the echoes did not reach it (no [redacted] in {} bytes)",
        bytes.len()
    );
    assert!(!contains(bytes, ECHOED), "{sink}: the key was found in it");
}

/// The files of the run whose path ends with one of `names`, as one sink.
fn file_sink(run: &Echoed, names: &[&str]) -> Vec<u8> {
    let hits: Vec<&(String, Vec<u8>)> = run
        .files
        .iter()
        .filter(|(p, _)| names.iter().any(|n| p.ends_with(n)))
        .collect();
    assert!(
        !hits.is_empty(),
        "no file ending in {names:?} among the artifacts"
    );
    hits.iter().flat_map(|(_, b)| b.iter().copied()).collect()
}

// One test per sink of the issue's list (issue 36, Deliver 3): the key is
// redacted before any subscriber sees an event, and a failing sink is named.

#[test]
fn an_echoed_key_is_redacted_in_the_stdout_stream() {
    let Some(run) = echoed_run() else { return };
    redacted_in("the --json stream on stdout", &run.stdout);
    assert!(
        !contains(&run.stderr, ECHOED),
        "the key was found on stderr"
    );
}

#[test]
fn an_echoed_key_is_redacted_in_the_session_store() {
    let Some(run) = echoed_run() else { return };
    let store = file_sink(run, &["sessions.sqlite", "sessions.sqlite-wal"]);
    redacted_in("the session store (sessions.sqlite)", &store);
}

#[test]
fn an_echoed_key_is_redacted_in_the_mcap_recording() {
    let Some(run) = echoed_run() else { return };
    redacted_in(
        "the MCAP recording (--mcap)",
        &file_sink(run, &["run.mcap"]),
    );
}

#[test]
fn an_echoed_key_is_redacted_for_a_live_foxglove_client() {
    let Some(run) = echoed_run() else { return };
    assert!(
        contains(&run.foxglove, "LLM_CALL"),
        "the Foxglove client saw the failed call: {}",
        run.foxglove_stderr
    );
    redacted_in(
        "a live Foxglove client (/moa/stream and the rest)",
        &run.foxglove,
    );
}

#[test]
fn an_echoed_key_is_redacted_for_a_groot2_client() {
    let Some(run) = echoed_run() else { return };
    assert!(
        contains(&run.groot2_tree, "make_smoothie [redacted]"),
        "a Groot2 client's tree (T): the node's name without the key"
    );
    redacted_in("a Groot2 client's tree (T)", &run.groot2_tree);
    assert!(
        contains(&run.groot2_blackboard, "note"),
        "a Groot2 client's blackboard (B) holds the entry the key was in"
    );
    redacted_in("a Groot2 client's blackboard (B)", &run.groot2_blackboard);
}

#[test]
fn an_echoed_key_is_redacted_in_the_btlog() {
    let Some(run) = echoed_run() else { return };
    redacted_in(
        "the BT.CPP log file (--btlog)",
        &file_sink(run, &["run.btlog"]),
    );
}

#[test]
fn an_echoed_key_is_redacted_in_the_btdb() {
    let Some(run) = echoed_run() else { return };
    redacted_in(
        "the BT.CPP SQLite log (--btdb)",
        &file_sink(run, &["run.db3"]),
    );
}

#[test]
fn an_echoed_key_is_redacted_in_the_log_file() {
    let Some(run) = echoed_run() else { return };
    // The log has no line this run's echoes go into (the 401 is a stream
    // event, not a log line): this one shows the key is absent from a log
    // that recorded the run, not that a line was redacted.
    let log = file_sink(run, &[".log"]);
    assert!(
        contains(&log, "Groot2 server listening") && contains(&log, "Foxglove server listening"),
        "the console's log file recorded the run"
    );
    assert!(
        !contains(&log, ECHOED),
        "the console's log file: the key was found in it"
    );
}

#[test]
fn an_echoed_key_is_in_no_other_file_the_run_left() {
    let Some(run) = echoed_run() else { return };
    for (path, bytes) in &run.files {
        assert!(!contains(bytes, ECHOED), "the key was found in {path}");
    }
}
