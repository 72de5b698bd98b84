//! A key never leaves the environment: a whole planning session with its API key
//! in an environment variable, and one with a key written inline (refused), and
//! then every artifact (the store, its export, the log, stdout, stderr, the
//! written trees) searched for either key.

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

/// A server that echoes the key it was sent — in the tree it plans (a node's
/// name, a blackboard value), in an expert's answer, and in a 401 of one
/// expert's call — reaches no sink: not the stream, the store, the trees, the
/// MCAP recording, the live Foxglove stream, the Groot2 tree and blackboard,
/// nor the BT.CPP log files. The key is redacted before any subscriber sees
/// the event, and before the planner sees the reply.
#[cfg(unix)]
#[test]
fn a_key_a_server_echoes_reaches_no_sink() {
    use std::io::BufRead;
    let Some(py) = moa_e2e_tests::reference_python() else {
        return;
    };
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
    let client = {
        let py = py.clone();
        std::thread::spawn(move || {
            let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("btcpp/foxglove_client.py");
            Command::new(py)
                .arg(script)
                .args([fox.to_string(), "60".into()])
                .output()
                .unwrap()
        })
    };
    let mut seen = vec![first.into_bytes()];
    let mut groot2_seen = Vec::new();
    let mut lines = (&mut out).lines();
    for line in lines.by_ref() {
        let line = line.unwrap();
        let started = line.contains("\"event\":\"RUN_STARTED\"");
        seen.push(line.into_bytes());
        if started {
            // The tree and its blackboard as Groot2 gets them, mid-run.
            std::thread::sleep(std::time::Duration::from_millis(300));
            let mut g = moa_e2e_tests::groot2::Client::connect(groot);
            groot2_seen.extend(g.ask(b'T', None));
            groot2_seen.extend(g.ask(b'B', Some(b"MakeSmoothie")));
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
    // The sinks saw what the key was in: the tree, the fault, the blackboard.
    let stream = String::from_utf8_lossy(&seen.concat()).into_owned();
    assert!(
        stream.contains("[redacted]"),
        "the echoes reached the stream"
    );
    assert!(
        String::from_utf8_lossy(&fox_out.stdout).contains("[redacted]"),
        "the fault reached Foxglove: {}",
        String::from_utf8_lossy(&fox_out.stderr)
    );
    assert!(groot2_seen
        .iter()
        .any(|f| contains(f, "make_smoothie [redacted]")));
    let mut outputs: Vec<(String, Vec<u8>)> = vec![
        ("stdout".into(), seen.concat()),
        ("stderr".into(), stderr),
        ("foxglove".into(), fox_out.stdout),
        ("groot2".into(), groot2_seen.concat()),
    ];
    files(dir.path(), &mut outputs);
    for name in ["run.mcap", "run.btlog", "run.db3", "sessions.sqlite"] {
        assert!(
            outputs.iter().any(|(p, _)| p.ends_with(name)),
            "{name} is among the artifacts"
        );
    }
    for (what, bytes) in &outputs {
        assert!(!contains(bytes, ECHOED), "the key was found in {what}");
    }
}
