//! A third party's route, end to end: `plugins/template` copied out of the
//! workspace, built against the path of plugin-api with the template's own
//! Cargo.toml, its own tests run (through the test kit's harness), the library
//! listed by `plugins list`, and an `exec` that uses its policy and checker on
//! sim-aloha. Offline, from the crates the workspace already fetched; the build
//! is kept in target/sdk-template for the next run.

use moa_e2e_tests::{built, plugin_dir, plugin_file, target_dir};
use std::path::{Path, PathBuf};
use std::process::Command;

fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .canonicalize()
        .unwrap()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let dest = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &dest);
        } else {
            std::fs::copy(&p, &dest).unwrap();
        }
    }
}

fn cargo(dir: &Path, args: &[&str], target: &Path) -> std::process::Output {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    Command::new(cargo)
        .current_dir(dir)
        .args(args)
        .env("CARGO_TARGET_DIR", target)
        .env_remove("RUSTFLAGS")
        .output()
        .unwrap()
}

const TREE: &str = r#"<root BTCPP_format="4" main_tree_to_execute="T">
  <BehaviorTree ID="T">
    <Sequence>
      <Action ID="HoldStill" name="hold still"/>
      <Inverter><Condition ID="IsSceneChanged" name="nothing moved"/></Inverter>
    </Sequence>
  </BehaviorTree>
  <TreeNodesModel><Action ID="HoldStill"/><Condition ID="IsSceneChanged"/></TreeNodesModel>
</root>"#;

/// docs/plugins.md's TOML blocks: the Cargo one is the template's manifest (its
/// library and dependency lines, verbatim), the others parse as session configs.
#[test]
fn the_guides_toml_is_the_templates_and_its_session_snippets_parse() {
    let guide = std::fs::read_to_string(workspace().join("docs/plugins.md")).unwrap();
    let blocks: Vec<&str> = guide
        .split("```toml\n")
        .skip(1)
        .map(|b| b.split("```").next().unwrap())
        .collect();
    assert!(blocks.len() >= 2, "{blocks:?}");
    let (cargo, sessions): (Vec<&str>, Vec<&str>) =
        blocks.iter().partition(|b| b.contains("crate-type"));
    assert_eq!(cargo.len(), 1, "one Cargo.toml block: {blocks:?}");
    let manifest =
        std::fs::read_to_string(workspace().join("plugins/template/Cargo.toml")).unwrap();
    for line in cargo[0].lines().filter(|l| !l.trim().is_empty()) {
        assert!(
            manifest.lines().any(|m| m == line),
            "the guide's `{line}` is not in plugins/template/Cargo.toml"
        );
    }
    for b in &sessions {
        moa_console::session::SessionConfig::parse(b, "guide.toml")
            .unwrap_or_else(|e| panic!("{e}\n{b}"));
    }
}

#[test]
fn the_template_builds_tests_loads_and_runs_outside_the_workspace() {
    let out_of_tree = tempfile::tempdir().unwrap();
    let crate_dir = out_of_tree.path().join("my-policy");
    let template = workspace().join("plugins/template");
    for part in ["Cargo.toml", "README.md"] {
        std::fs::create_dir_all(&crate_dir).unwrap();
        std::fs::copy(template.join(part), crate_dir.join(part)).unwrap();
    }
    copy_dir(&template.join("src"), &crate_dir.join("src"));
    copy_dir(&template.join("tests"), &crate_dir.join("tests"));
    // What its README tells an author to do: point the paths at plugin-api.
    let manifest = std::fs::read_to_string(crate_dir.join("Cargo.toml")).unwrap();
    assert!(!manifest.contains("workspace = true"), "{manifest}");
    let api = workspace().join("plugin-api");
    let manifest = manifest.replace(
        "path = \"../../plugin-api\"",
        &format!("path = \"{}\"", api.display()),
    );
    std::fs::write(crate_dir.join("Cargo.toml"), manifest).unwrap();
    // The workspace's lock pins the same abi_stable, so the build is offline.
    std::fs::copy(workspace().join("Cargo.lock"), crate_dir.join("Cargo.lock")).unwrap();
    let target = target_dir().join("sdk-template");
    let build = cargo(&crate_dir, &["build", "--offline", "--quiet"], &target);
    assert!(
        build.status.success(),
        "the copied template does not build:\n{}",
        String::from_utf8_lossy(&build.stderr)
    );
    let test = cargo(&crate_dir, &["test", "--offline", "--quiet"], &target);
    let test_out = String::from_utf8_lossy(&test.stdout);
    assert!(
        test.status.success() && test_out.contains("test result: ok. 4 passed"),
        "the template's own tests:\n{test_out}\n{}",
        String::from_utf8_lossy(&test.stderr)
    );

    // Listed by the console, with the plugin-api it was built against.
    let lib_dir = tempfile::tempdir().unwrap();
    let lib = plugin_file("moa-plugin-template");
    std::fs::copy(target.join("debug").join(&lib), lib_dir.path().join(&lib)).unwrap();
    let list = Command::new(built("moa-console"))
        .args(["plugins", "list", "--json", "--dir"])
        .arg(lib_dir.path())
        .output()
        .unwrap();
    assert!(
        list.status.success(),
        "{}",
        String::from_utf8_lossy(&list.stdout)
    );
    let v: serde_json::Value = serde_json::from_slice(&list.stdout).unwrap();
    assert_eq!(v["loaded"][0]["name"], "template");
    assert_eq!(v["loaded"][0]["api_version"], moa_plugin_api::API_VERSION);
    assert_eq!(
        v["loaded"][0]["path"],
        lib_dir.path().join(&lib).display().to_string()
    );

    // And run: its policy holds sim-aloha still, its checker sees no change.
    let sim = plugin_dir(&["sim-aloha"]);
    let session = format!(
        r#"plugin_dirs = ["{}", "{}"]
default_policy = "hold"
default_checker = "moved"
[robot]
plugin = "sim-aloha"
[policies.hold]
plugin = "template"
config = {{ hold_s = 0.5 }}
[checkers.moved]
plugin = "template"
config = {{ camera = "cam_high" }}
"#,
        sim.path().display(),
        lib_dir.path().display()
    );
    let work = tempfile::tempdir().unwrap();
    std::fs::write(work.path().join("session.toml"), session).unwrap();
    std::fs::write(work.path().join("tree.xml"), TREE).unwrap();
    let run = Command::new(built("moa-console"))
        .current_dir(work.path())
        .env("XDG_STATE_HOME", work.path())
        .env("XDG_DATA_HOME", work.path())
        .args([
            "exec",
            "tree.xml",
            "--config",
            "session.toml",
            "--json",
            "--no-record",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let events: Vec<serde_json::Value> = stdout
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    let ended = events
        .iter()
        .find(|e| e["event"] == "ACTION_ENDED")
        .unwrap();
    assert_eq!(ended["policy"], "hold");
    assert_eq!(ended["status"], "SUCCESS");
    let verdict = events.iter().find(|e| e["event"] == "VERDICT").unwrap();
    assert_eq!(verdict["verdict"], "does not hold", "{verdict}");
    assert!(
        verdict["reason"]
            .as_str()
            .unwrap()
            .contains("mean pixel change"),
        "{verdict}"
    );
    let end = events.iter().find(|e| e["event"] == "RUN_ENDED").unwrap();
    assert_eq!(end["status"], "SUCCESS");
}
