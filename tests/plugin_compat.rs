//! Libraries built against another plugin-api are refused in one line, never
//! loaded: one against a newer version, one whose types changed under the same
//! version. Both are built here from a copy of plugin-api (offline, from the
//! crates this workspace already fetched; the first run compiles abi_stable once
//! into target/compat-plugins).

use moa_e2e_tests::{plugin_file, target_dir};
use std::path::{Path, PathBuf};
use std::process::Command;

fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Copies plugin-api with `version` and `edit` applied to its types, builds a
/// one-checker plugin against it, and returns the library.
fn build_variant(name: &str, version: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let root = target_dir().join("compat-plugins").join(name);
    let api = root.join("plugin-api");
    std::fs::create_dir_all(api.join("src")).unwrap();
    for entry in std::fs::read_dir(workspace().join("plugin-api/src")).unwrap() {
        let p = entry.unwrap().path();
        let text = std::fs::read_to_string(&p).unwrap();
        let text = if p.ends_with("types.rs") {
            edit(text)
        } else {
            text
        };
        std::fs::write(api.join("src").join(p.file_name().unwrap()), text).unwrap();
    }
    std::fs::write(
        api.join("Cargo.toml"),
        format!(
            "[package]\nname = \"moa-plugin-api\"\nversion = \"{version}\"\nedition = \"2021\"\n\
             [dependencies]\nabi_stable = \"=0.11.3\"\nstrsim = \"0.11\"\n[features]\ntesting = []\n"
        ),
    )
    .unwrap();
    let plugin = root.join("plugin");
    std::fs::create_dir_all(plugin.join("src")).unwrap();
    let crate_name = format!("moa-plugin-compat-{name}");
    std::fs::write(
        plugin.join("Cargo.toml"),
        format!(
            "[package]\nname = \"{crate_name}\"\nversion = \"0.1.0\"\nedition = \"2021\"\n\
             [lib]\ncrate-type = [\"cdylib\"]\n\
             [dependencies]\nabi_stable = \"=0.11.3\"\nmoa-plugin-api = {{ path = \"../plugin-api\" }}\n\
             [workspace]\n"
        ),
    )
    .unwrap();
    std::fs::write(
        plugin.join("src/lib.rs"),
        r#"use moa_plugin_api::*;
struct Yes;
impl Checker for Yes {
    fn check(&mut self, _: &CheckRequest) -> Result<CheckReply, PluginError> {
        Ok(CheckReply { verdict: Verdict::Holds, reason: "yes".into() })
    }
}
moa_plugin_api::export_plugin! {
    name: "compat",
    description: "built against a copy of plugin-api",
    config_example: "",
    checker: |_, _| Ok(Yes),
}
"#,
    )
    .unwrap();
    // The workspace's lock file pins the same abi_stable and its dependencies.
    std::fs::copy(workspace().join("Cargo.lock"), plugin.join("Cargo.lock")).unwrap();
    let target = target_dir().join("compat-plugins/target");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(&plugin)
        .args(["build", "--offline", "--quiet"])
        .env("CARGO_TARGET_DIR", &target)
        .env_remove("RUSTFLAGS")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "building the {name} variant failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    target.join("debug").join(plugin_file(&crate_name))
}

fn refusal(lib: &Path) -> String {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(lib, dir.path().join(lib.file_name().unwrap())).unwrap();
    let reg = moa_console::plugins::load_dirs(&[dir.path().to_path_buf()]);
    assert!(reg.plugins.is_empty(), "{:?}", reg.plugins);
    assert_eq!(reg.failures.len(), 1);
    reg.failures[0].reason.clone()
}

#[test]
fn plugins_built_against_another_api_are_refused_with_the_reason() {
    let ours = moa_plugin_api::API_VERSION;
    // An older minor version: refused by the version check alone.
    let older = build_variant("older", "0.1.0", |t| t);
    let file = |p: &Path| p.file_name().unwrap().to_string_lossy().to_string();
    assert_eq!(
        refusal(&older),
        format!(
            "library {} was built against plugin-api 0.1.0, this console is {ours}: rebuild it",
            file(&older)
        )
    );
    // A newer one passes the version check (abi_stable allows newer minors) and
    // is caught by the layout check, which finds only the versions differ.
    let newer = build_variant("newer", "0.9.0", |t| t);
    assert_eq!(
        refusal(&newer),
        format!(
            "library {} was built against plugin-api 0.9.0, newer than this console's {ours}; the layouts agree, but a console loads no plugin built against a newer plugin-api: rebuild it against {ours}, or update the console",
            file(&newer)
        )
    );
    // Same version, but an observation grew a field: the line names the type,
    // the way there and the sizes; the thousand-line report is in the log.
    let changed = build_variant("changed-layout", ours, |t| {
        let old = "    pub sim_state_json: RString,\n}";
        assert!(t.contains(old), "types.rs changed: update this test");
        t.replacen(
            old,
            "    pub sim_state_json: RString,\n    pub extra: u64,\n}",
            1,
        )
    });
    let why = refusal(&changed);
    assert!(
        why.starts_with(&format!(
            "library {} does not match this console's plugin-api {ours}: incompatible type size of Observation (via ",
            file(&changed)
        )),
        "{why}"
    );
    assert!(
        why.ends_with("(full report in the log): rebuild it"),
        "{why}"
    );
    assert!(!why.contains('\n'), "{why}");
}
