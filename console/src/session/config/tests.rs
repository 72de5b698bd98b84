//! Tests of the session config.

use super::*;
use std::time::Duration;

/// Found by the session_config fuzz target: a name with an escaped newline
/// was echoed raw and split the error over two lines.
#[test]
fn a_name_with_control_characters_is_escaped_in_the_error() {
    let text = "[models.planner]\nprovider = \"openai\"\nmodel = \"m\"\n[planner]\nmodel = \"plan\\ner\\u001b[2J\"\n";
    let e = SessionConfig::parse(text, "s.toml")
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "s.toml: planner.model = \"plan\\ner\\u{1b}[2J\": a name has no control characters"
    );
    let text = "[models.\"a\\tb\"]\nprovider = \"openai\"\nmodel = \"m\"\n";
    let e = SessionConfig::parse(text, "s.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("the key \"models.a\\tb\" has a control character"),
        "{e}"
    );
    // Whatever else a message echoes stays on its line.
    let e = ConfigError::Invalid {
        file: "s.toml".into(),
        message: "two\nlines".into(),
    };
    assert_eq!(e.to_string(), "s.toml: two\\nlines");
}

#[test]
fn every_example_session_config_loads() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/sessions");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let path = e.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        // Answers files live beside the configs.
        if path.extension().is_some_and(|x| x == "toml") && !name.contains("answers") {
            SessionConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 4, "{n} configs in {}", dir.display());
}

const BASE: &str = r#"
    default_policy = "sim"
    [robot]
    plugin = "sim-aloha"
    [policies.sim]
    plugin = "sim-aloha"
    [checkers.truth]
    plugin = "sim-aloha"
"#;

#[test]
fn bindings_fall_back_to_the_defaults() {
    let text = format!(
        "{BASE}\n[actions.CloseBlenderLid]\nbudget_s = 5\ninstruction = \"close the lid\"\n"
    );
    let c = SessionConfig::parse(&text, "s.toml").unwrap();
    assert_eq!(
        c.bindings.policy_for("PutOneKiwiInBlender").unwrap().0,
        "sim"
    );
    assert_eq!(
        c.bindings.budget_for("CloseBlenderLid"),
        Duration::from_secs(5)
    );
    assert_eq!(
        c.bindings.budget_for("PutOneKiwiInBlender"),
        Duration::from_secs(20)
    );
    assert_eq!(c.bindings.checker_for("IsBlenderOn"), None);
}

#[test]
fn a_reference_to_an_undefined_policy_is_named_with_a_suggestion() {
    let text = format!("{BASE}\n[actions.CloseBlenderLid]\npolicy = \"sm\"\n");
    let e = SessionConfig::parse(&text, "s.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("actions.CloseBlenderLid.policy: policy 'sm' is not defined"),
        "{e}"
    );
    assert!(e.contains("did you mean sim?"), "{e}");
}

#[test]
fn the_vocabulary_keeps_the_files_order_and_checks_its_references() {
    let text = r#"
        [vocabulary.actions]
        InformStaffProblem = "tell the staff"
        [vocabulary.actions.Zebra]
        description = "z"
        verify = "IsDone"
        count = "How many?"
        [vocabulary.actions.Apple]
        description = "a"
        [vocabulary.conditions]
        IsDone = "done"
    "#;
    let c = SessionConfig::parse(text, "s.toml").unwrap();
    let v = c.vocabulary.to_vocabulary(None);
    assert_eq!(v.action_ids(), ["InformStaffProblem", "Zebra", "Apple"]);
    assert_eq!(v.action("Zebra").unwrap().verify.as_deref(), Some("IsDone"));
    // A typo is named, and so is a condition the vocabulary lacks.
    let e = SessionConfig::parse(&text.replace("verify =", "verfy ="), "s.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown field `verfy`"), "{e}");
    let e = SessionConfig::parse(
        &text.replace("verify = \"IsDone\"", "verify = \"IsDon\""),
        "s.toml",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("vocabulary.actions.Zebra.verify: 'IsDon' is not in [vocabulary.conditions]")
            && e.contains("did you mean IsDone?"),
        "{e}"
    );
}

/// Numbers that became durations or loop counts used to panic later
/// (`Duration::from_secs_f64(1e20)`, a backoff doubling past `Duration::MAX`).
#[test]
fn model_durations_and_retries_are_checked_when_the_config_is_read() {
    for (field, value, expect) in [
        (
            "timeout_s",
            "1e20",
            "models.m.timeout_s = 1e20: give seconds from 0.001 to 86400",
        ),
        ("timeout_s", "-1", "models.m.timeout_s = -1"),
        ("timeout_s", "nan", "models.m.timeout_s = NaN"),
        (
            "backoff_s",
            "1e19",
            "models.m.backoff_s = 10000000000000000000: give seconds from 0 to 30",
        ),
        ("backoff_s", "inf", "models.m.backoff_s = inf"),
        (
            "retries",
            "4000000000",
            "models.m.retries = 4000000000: at most 20",
        ),
        (
            "drafts",
            "false",
            "models.m.drafts: only the embedded provider drafts tokens",
        ),
    ] {
        let text = format!(
            "[models.m]\nprovider = \"openai\"\nbase_url = \"http://127.0.0.1:1/v1\"\nmodel = \"x\"\n{field} = {value}\n"
        );
        let e = SessionConfig::parse(&text, "s.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(expect) && !e.contains('\n'),
            "{field} = {value}: {e}"
        );
    }
}

#[test]
fn an_expert_naming_no_configured_model_is_refused_at_load() {
    let text = r#"
        [models.experts]
        provider = "openai"
        base_url = "http://127.0.0.1:1/v1"
        model = "x"
        [[experts]]
        name = "robot"
        plugin = "expert-llm"
        config = { title = "Robot Expert", model = "expert" }
    "#;
    let e = SessionConfig::parse(text, "s.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains(
            "experts 'robot' config.model: model 'expert' is not defined (defined: experts)"
        ) && e.contains("did you mean experts?"),
        "{e}"
    );
    assert!(SessionConfig::parse(&text.replace("\"expert\" }", "\"experts\" }"), "s.toml").is_ok());
}

#[test]
fn unknown_keys_and_bad_numbers_are_refused() {
    let e = SessionConfig::parse(&format!("{BASE}\nplugin_dir = []\n"), "s.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown field `plugin_dir`"), "{e}");
    let e = SessionConfig::parse(&format!("plugin_dir = []\n{BASE}"), "s.toml")
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "s.toml:1:1: unknown field `plugin_dir` (did you mean plugin_dirs?)"
    );
    // Deeper down too: a section's key, with its place.
    let e = SessionConfig::parse(&format!("{BASE}\n[exec]\nbudget = 3\n"), "s.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("s.toml:")
            && e.ends_with(": unknown field `budget` (did you mean budget_s?)"),
        "{e}"
    );
    let e = SessionConfig::parse(&format!("{BASE}\n[exec]\nbudget_s = -1\n"), "s.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("exec.budget_s = -1"), "{e}");
}

/// The plugins view lists what the session uses: the libraries its robot,
/// policies, checkers and experts are instances of, each once.
#[test]
fn the_plugins_a_session_uses_are_its_instances_plugins() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/sessions");
    let c = SessionConfig::load(&dir.join("demo.toml")).unwrap();
    let used: Vec<&str> = c.plugins_used().into_iter().collect();
    assert_eq!(used, ["expert-facts", "sim-aloha"]);
    let c = SessionConfig::load(&dir.join("sim-aloha.toml")).unwrap();
    assert_eq!(
        c.plugins_used().into_iter().collect::<Vec<_>>(),
        ["sim-aloha"]
    );
}
