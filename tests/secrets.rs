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
