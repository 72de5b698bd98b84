//! A session's edges, on the real binary against a scripted LLM server on
//! 127.0.0.1: one process holds a session (a second console is told who, a
//! crashed one leaves no stale lock), an edited final tree survives a resume,
//! a stopped plan says how to resume, and nothing a server sends reaches the
//! terminal or the store as escape sequences or as the session's key.

use moa_e2e_tests::{built, console_in, plugin_dir, read_until_event, smoothie, ScriptedServer};
use serde_json::Value;
use std::io::{BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

fn planning(dir: &Path, url: &str) {
    std::fs::write(
        dir.join("session.toml"),
        smoothie::planning_config(dir, url),
    )
    .unwrap();
    std::fs::write(
        dir.join("answers.toml"),
        "[answers]\n\"*\" = \"the tall glass\"\n",
    )
    .unwrap();
}

fn plan(dir: &Path, extra: &[&str]) -> Command {
    let mut c = console_in(dir);
    c.args(["plan", "--config", "session.toml", "--json"])
        .args(extra);
    c
}

/// Two consoles resuming one session both went on (and both drove the robot
/// when it came to that). The second is refused with who holds it; a holder
/// killed with -9 leaves the session free.
#[cfg(unix)]
#[test]
fn a_session_is_held_by_one_process_and_a_crash_frees_it() {
    let dir = plugin_dir(&["expert-llm"]);
    let server = ScriptedServer::start(smoothie::respond(Arc::new(AtomicBool::new(false))));
    planning(dir.path(), &server.url);
    let mut first = plan(
        dir.path(),
        &["--instruction", "Make a smoothie", "--answers", "-"],
    )
    .stdin(Stdio::piped())
    .stdout(Stdio::piped())
    .stderr(Stdio::null())
    .spawn()
    .unwrap();
    let _stdin = first.stdin.take().unwrap();
    let mut out = BufReader::new(first.stdout.take().unwrap());
    let got = read_until_event(&mut out, "CONFIRM");
    let id = got[0]["session"].as_str().unwrap().to_string();
    // The first waits on its operator, holding the session.
    let second = plan(dir.path(), &["--resume", &id, "--answers", "answers.toml"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "{err}");
    assert_eq!(
        err.trim(),
        format!(
            "error: session {id} is open in process {} on host {}; stop that console first (or wait for it to finish)",
            first.id(),
            std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap().trim()
        )
    );
    first.kill().unwrap();
    first.wait().unwrap();
    let resumed = plan(dir.path(), &["--resume", &id, "--answers", "answers.toml"])
        .output()
        .unwrap();
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
}

/// Resuming after final.xml was edited overwrote the edit without a word.
#[test]
fn an_edited_final_tree_is_kept_on_resume_and_said_so() {
    let dir = plugin_dir(&["expert-llm"]);
    let server = ScriptedServer::start(smoothie::respond(Arc::new(AtomicBool::new(false))));
    planning(dir.path(), &server.url);
    let out = plan(
        dir.path(),
        &[
            "--instruction",
            "Make a smoothie",
            "--answers",
            "answers.toml",
        ],
    )
    .output()
    .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let first: Value =
        serde_json::from_slice(out.stdout.split(|b| *b == b'\n').next().unwrap()).unwrap();
    let id = first["session"].as_str().unwrap().to_string();
    let final_xml = dir.path().join("plans").join(&id).join("final.xml");
    let edited = std::fs::read_to_string(&final_xml).unwrap() + "<!-- checked by the lab -->\n";
    std::fs::write(&final_xml, &edited).unwrap();
    let out = plan(dir.path(), &["--resume", &id, "--answers", "answers.toml"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(std::fs::read_to_string(&final_xml).unwrap(), edited);
    let planned = dir.path().join("plans").join(&id).join("final-planned.xml");
    assert!(planned.exists());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("final.xml was edited after it was written: kept as it is"),
        "{stdout}"
    );
}

/// `plan` stopped with Ctrl-C printed nothing, not even how to resume.
#[cfg(unix)]
#[test]
fn a_stopped_plan_says_how_to_resume() {
    let dir = plugin_dir(&["expert-llm"]);
    let server = ScriptedServer::start(smoothie::respond(Arc::new(AtomicBool::new(true))));
    planning(dir.path(), &server.url);
    let mut child = plan(
        dir.path(),
        &[
            "--instruction",
            "Make a smoothie",
            "--answers",
            "answers.toml",
        ],
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let got = read_until_event(&mut out, "TURN");
    let id = got[0]["session"].as_str().unwrap().to_string();
    std::thread::sleep(Duration::from_millis(200));
    Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    let status = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(130));
    assert_eq!(
        err.trim(),
        // The program as it was started (a path here), so the line can be pasted.
        format!(
            "stopped: the answers given so far are kept; resume with: {} plan session.toml --resume {id}",
            moa_e2e_tests::built("moa-console").display()
        )
    );
}

/// The planner's question carried ESC, OSC 52, CSI 2J, C1 and a bidi
/// override; the key came back in a 401 body. None of it reaches stdout,
/// stderr, the store's export or the log raw.
#[test]
fn what_a_server_sends_reaches_no_terminal_raw_and_no_key_is_echoed() {
    const KEY: &str = "sk-echoed-KEY-0b5e17c2";
    let hostile = "Which cup?\u{1b}]52;c;aGk=\u{7}\u{1b}[2J\u{9b}31m\u{202e}txt.exe";
    let dir = plugin_dir(&["expert-llm"]);
    let server = ScriptedServer::start(Box::new(move |_, body: &Value| {
        let prompt = body["messages"][0]["content"].as_str().unwrap_or_default();
        if body["model"] == "scripted-expert" {
            // An expert's model answers with the key the server was sent.
            return (
                401,
                format!("{{\"error\": \"Incorrect API key provided: Bearer {KEY}\"}}"),
                Duration::ZERO,
            );
        }
        let reply = if prompt.contains("Reply with the XML of the tree only") {
            smoothie::tree_reply()
        } else if prompt.contains("List the information the tree needs") {
            if prompt.contains("What is known so far") {
                "NONE".into()
            } else {
                format!("Q1: {hostile}")
            }
        } else {
            smoothie::tree_reply()
        };
        (200, moa_e2e_tests::completion(&reply), Duration::ZERO)
    }));
    let config = smoothie::planning_config(dir.path(), &server.url).replace(
        "model = \"scripted-expert\"\n",
        "model = \"scripted-expert\"\napi_key_env = \"MOA_TEST_ECHOED_KEY\"\n",
    );
    std::fs::write(dir.path().join("session.toml"), config).unwrap();
    std::fs::write(
        dir.path().join("answers.toml"),
        "[answers]\nQ1 = \"the tall glass\"\n",
    )
    .unwrap();
    let run = |json: bool| {
        let mut c = console_in(dir.path());
        c.env("MOA_TEST_ECHOED_KEY", KEY)
            .args([
                "plan",
                "--config",
                "session.toml",
                "--instruction",
                "Make a smoothie",
            ])
            .args(["--answers", "answers.toml"]);
        if json {
            c.arg("--json");
        }
        c.output().unwrap()
    };
    let raw = |bytes: &[u8]| {
        let text = String::from_utf8_lossy(bytes);
        text.chars()
            .find(|&c| (c.is_control() && c != '\n') || ('\u{202a}'..='\u{202e}').contains(&c))
    };
    for json in [false, true] {
        let out = run(json);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        for (what, bytes) in [("stdout", &out.stdout), ("stderr", &out.stderr)] {
            assert_eq!(
                raw(bytes),
                None,
                "json {json}: {what}: {}",
                String::from_utf8_lossy(bytes)
            );
            let text = String::from_utf8_lossy(bytes);
            assert!(
                !text.contains(KEY),
                "json {json}: {what} has the key: {text}"
            );
        }
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("Which cup?"), "{text}");
        if json {
            // Still the same text once read back.
            let q = text
                .lines()
                .map(|l| serde_json::from_str::<Value>(l).unwrap())
                .find(|e| e["event"] == "QUESTION")
                .unwrap();
            assert_eq!(q["text"], hostile);
        } else {
            assert!(
                text.contains("\\u{1b}]52;c;aGk=\\u{7}\\u{1b}[2J\\u{9b}31m\\u{202e}txt.exe"),
                "{text}"
            );
        }
    }
    let id = {
        let out = Command::new(built("moa-console"))
            .current_dir(dir.path())
            .args(["sessions", "list", "--store", "sessions.sqlite", "--json"])
            .output()
            .unwrap();
        let rows: Value = serde_json::from_slice(&out.stdout).unwrap();
        rows[0]["id"].as_str().unwrap().to_string()
    };
    for args in [
        vec![
            "sessions",
            "export",
            id.as_str(),
            "--store",
            "sessions.sqlite",
        ],
        vec![
            "sessions",
            "show",
            id.as_str(),
            "--store",
            "sessions.sqlite",
        ],
        vec![
            "sessions",
            "replay",
            id.as_str(),
            "--store",
            "sessions.sqlite",
        ],
    ] {
        let out = console_in(dir.path()).args(&args).output().unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(raw(&out.stdout), None, "{args:?}");
        if args[1] == "export" {
            // Escaped, still the same JSON: the question reads back as it came.
            let v: Value = serde_json::from_slice(&out.stdout).unwrap();
            assert!(
                serde_json::to_string(&v)
                    .unwrap()
                    .contains("\u{202e}txt.exe"),
                "the bidi override is kept as a value: {v}"
            );
        }
        assert!(
            !String::from_utf8_lossy(&out.stdout).contains(KEY),
            "{args:?}"
        );
    }
    let store = std::fs::read(dir.path().join("sessions.sqlite")).unwrap();
    assert!(
        !store.windows(KEY.len()).any(|w| w == KEY.as_bytes()),
        "the store has the key"
    );
    let mut log = Vec::new();
    for e in std::fs::read_dir(dir.path().join("state/moa-console")).unwrap() {
        log.extend(std::fs::read(e.unwrap().path()).unwrap());
    }
    assert!(
        !log.windows(KEY.len()).any(|w| w == KEY.as_bytes()),
        "the log has the key"
    );
}

/// `--answers -` read a line with no bound: `/dev/zero` on stdin grew to 4 GiB.
#[cfg(unix)]
#[test]
fn a_line_without_end_on_stdin_is_refused_in_one_line() {
    let dir = plugin_dir(&["expert-llm"]);
    let server = ScriptedServer::start(smoothie::respond(Arc::new(AtomicBool::new(false))));
    planning(dir.path(), &server.url);
    let out = plan(
        dir.path(),
        &["--instruction", "Make a smoothie", "--answers", "-"],
    )
    .stdin(std::fs::File::open("/dev/zero").unwrap())
    .output()
    .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("stdin: a line is over 1024 KiB; an answer is one JSON line"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
}

/// A server that trickles a byte every half second kept `plan` waiting forever
/// with `timeout_s = 2`: the timeout bounds the whole exchange.
#[test]
fn a_trickling_server_is_given_up_on_at_the_timeout() {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    std::thread::spawn(move || {
        for stream in listener.incoming().take(4) {
            let Ok(mut s) = stream else { continue };
            std::thread::spawn(move || {
                let mut buf = [0u8; 65536];
                let _ = std::io::Read::read(&mut s, &mut buf);
                let _ = s.write_all(
                    b"HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nTransfer-Encoding: chunked\r\n\r\n",
                );
                // At most 40 s: the test ends long before.
                for _ in 0..80 {
                    if s.write_all(b"1\r\n \r\n").is_err() {
                        return;
                    }
                    std::thread::sleep(Duration::from_millis(500));
                }
            });
        }
    });
    let dir = plugin_dir(&["expert-llm"]);
    let config = smoothie::planning_config(dir.path(), &url)
        .replace("retries = 0\n", "retries = 0\ntimeout_s = 2\n");
    std::fs::write(dir.path().join("session.toml"), config).unwrap();
    let t0 = Instant::now();
    let out = plan(dir.path(), &["--instruction", "Make a smoothie"])
        .output()
        .unwrap();
    let waited = t0.elapsed();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(waited < Duration::from_secs(10), "waited {waited:?}: {err}");
    assert!(err.contains("no answer within 2s"), "{err}");
}

/// The statuses of every session in `dir`'s store, as `sessions list --json` gives them.
fn stored_statuses(dir: &Path) -> Vec<String> {
    let out = console_in(dir)
        .args(["sessions", "list", "--store", "sessions.sqlite", "--json"])
        .output()
        .unwrap();
    let rows: Value = serde_json::from_slice(&out.stdout).unwrap();
    rows.as_array()
        .unwrap()
        .iter()
        .map(|r| r["status"].as_str().unwrap().to_string())
        .collect()
}

/// A config that cannot plan (no [planner]), an answers file that does not
/// read, and `--answers -` without --json each used to leave a session marked
/// "planning" in the store, or mixed JSON prompts into readable lines: each is
/// now one error line before a session exists, with stdout in one format.
#[test]
fn a_session_that_cannot_begin_leaves_nothing_planning_in_the_store() {
    let dir = plugin_dir(&["expert-llm"]);
    let server = ScriptedServer::start(smoothie::respond(Arc::new(AtomicBool::new(false))));
    planning(dir.path(), &server.url);
    let text = std::fs::read_to_string(dir.path().join("session.toml")).unwrap();
    let cut = text.replace("[planner]\nmodel = \"planner\"\nmax_turns = 4\n", "");
    assert_ne!(cut, text, "the config has a [planner] to take out");
    std::fs::write(dir.path().join("no-planner.toml"), cut).unwrap();
    std::fs::write(dir.path().join("broken.toml"), "[answers\nspeed = 3\n").unwrap();
    let cases: [(&[&str], &str); 4] = [
        (
            &["plan", "no-planner.toml", "--instruction", "x", "--json"],
            "error: no-planner.toml: no [planner] section",
        ),
        (
            &["run", "no-planner.toml", "--instruction", "x", "--headless"],
            "error: no-planner.toml: no [planner] section",
        ),
        (
            &[
                "plan",
                "session.toml",
                "--instruction",
                "x",
                "--answers",
                "broken.toml",
            ],
            "error: not an answers file: broken.toml:1:9",
        ),
        (
            &[
                "plan",
                "session.toml",
                "--instruction",
                "x",
                "--answers",
                "-",
            ],
            "error: --answers - asks its questions as JSON lines on stdout: add --json",
        ),
    ];
    for (args, said) in cases {
        let out = console_in(dir.path())
            .args(args)
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.starts_with(said), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        // One format on stdout: the stream's end in JSON, or readable lines.
        let stdout = String::from_utf8_lossy(&out.stdout);
        let json = args.contains(&"--json");
        assert!(
            stdout
                .lines()
                .all(|l| serde_json::from_str::<Value>(l).is_ok() == json),
            "{args:?}: {stdout}"
        );
        assert!(
            !stored_statuses(dir.path()).contains(&"planning".to_string()),
            "{args:?}"
        );
    }
    assert!(stored_statuses(dir.path()).is_empty());
    // A session that began (here one left "planning" by a killed console)
    // and then failed is marked failed, not left planning; `plan --config
    // FILE`, the older spelling, is the same command.
    let store = moa_console::session::Store::open(&dir.path().join("sessions.sqlite")).unwrap();
    let id = store.create_session("x", "").unwrap();
    drop(store);
    assert_eq!(stored_statuses(dir.path()), ["planning"]);
    let failed = console_in(dir.path())
        .args([
            "plan",
            "--config",
            "no-planner.toml",
            "--resume",
            &id,
            "--json",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&failed.stderr);
    assert!(
        err.contains("no-planner.toml: no [planner] section"),
        "{err}"
    );
    assert_eq!(stored_statuses(dir.path()), ["failed"]);
}

/// `sessions list` was oldest first and without dates while the browser is
/// newest first: both are newest first now, the list with the date each began.
#[test]
fn sessions_list_is_newest_first_with_dates() {
    let dir = tempfile::tempdir().unwrap();
    let store = moa_console::session::Store::open(&dir.path().join("sessions.sqlite")).unwrap();
    let first = store.create_session("the first", "").unwrap();
    std::thread::sleep(Duration::from_millis(5));
    let second = store.create_session("the second", "").unwrap();
    drop(store);
    let out = console_in(dir.path())
        .args(["sessions", "list", "--store", "sessions.sqlite"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 2, "{text}");
    assert!(
        lines[0].starts_with(&second) && lines[0].ends_with("the second"),
        "{text}"
    );
    assert!(
        lines[1].starts_with(&first) && lines[1].ends_with("the first"),
        "{text}"
    );
    // `ID  YYYY-MM-DD HH:MM UTC  status …`
    let date = &lines[0][second.len() + 2..];
    let (day, rest) = date.split_at(10);
    assert!(
        day.chars().filter(|c| *c == '-').count() == 2 && day.starts_with("20"),
        "{text}"
    );
    assert!(
        rest.starts_with(' ')
            && rest[1..].starts_with(|c: char| c.is_ascii_digit())
            && rest.contains(" UTC  planning"),
        "{text}"
    );
    assert_eq!(stored_statuses(dir.path()), ["planning", "planning"]);
}
