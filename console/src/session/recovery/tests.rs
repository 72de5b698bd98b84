//! Tests of repairing the plan at a failed step.

use super::*;
use crate::bt::splice;

fn node(xml: &str) -> crate::bt::model::Node {
    let doc = crate::bt::parse_document(
        &format!(r#"<root BTCPP_format="4"><BehaviorTree ID="R">{xml}</BehaviorTree></root>"#),
        "r.xml",
    )
    .unwrap();
    splice::proposed(&doc).unwrap()
}

fn vocabulary() -> crate::dialogue::planner::Vocabulary {
    super::super::config::SessionConfig::parse(
        "[vocabulary.actions]\nPutOneBananaInBlender = \"b\"\nPutOneKiwiInBlender = \"k\"\n[vocabulary.conditions]\nIsBananaInBlender = \"b\"\nIsKiwiInBlender = \"k\"\n",
        "s.toml",
    )
    .unwrap()
    .planner_vocabulary()
    .unwrap()
}

#[test]
fn auto_mode_keeps_only_a_repair_that_keeps_the_failed_steps_own_work() {
    let v = vocabulary();
    let failed = node(
        r#"<RetryUntilSuccessful num_attempts="3"><Sequence><Action ID="PutOneBananaInBlender"/><Condition ID="IsBananaInBlender"/></Sequence></RetryUntilSuccessful>"#,
    );
    // More attempts at the same action, verified the same way: kept.
    let more = node(
        r#"<RetryUntilSuccessful num_attempts="5"><Sequence><Action ID="PutOneBananaInBlender"/><Condition ID="IsBananaInBlender"/></Sequence></RetryUntilSuccessful>"#,
    );
    assert_eq!(auto_refusal(&failed, &more, &v), None);
    for (repair, why) in [
        (
            r#"<Sequence><Action ID="PutOneKiwiInBlender"/><Condition ID="IsKiwiInBlender"/></Sequence>"#,
            "drops PutOneBananaInBlender",
        ),
        (
            r#"<Sequence><Action ID="PutOneBananaInBlender"/></Sequence>"#,
            "drops IsBananaInBlender",
        ),
        (
            r#"<Sequence><Action ID="PutOneBananaInBlender"/><ForceSuccess><Condition ID="IsBananaInBlender"/></ForceSuccess></Sequence>"#,
            "adds a ForceSuccess",
        ),
        (
            r#"<Sequence><Action ID="PutOneBananaInBlender"/><Condition ID="IsBananaInBlender" _successIf="true"/></Sequence>"#,
            "_successIf",
        ),
        (
            r#"<Sequence><AlwaysSuccess/><Action ID="PutOneBananaInBlender"/><Condition ID="IsBananaInBlender"/></Sequence>"#,
            "adds a AlwaysSuccess",
        ),
    ] {
        let got = auto_refusal(&failed, &node(repair), &v).unwrap_or_default();
        assert!(got.contains(why), "{repair}: {got}");
    }
}

fn settings(toml_text: &str) -> Result<(), String> {
    let s: RecoverySettings = toml::from_str(toml_text).map_err(|e| e.to_string())?;
    s.check()
}

#[test]
fn the_bounds_of_recovery_are_checked_where_they_are_read() {
    assert_eq!(settings(""), Ok(()), "the defaults");
    assert_eq!(
        settings("mode = \"auto\"\nimages = true\nbudget_s = 3600"),
        Ok(())
    );
    let e = settings("max_repairs = 21").unwrap_err();
    assert!(
        e.contains("[recovery] max_repairs and max_per_node: at most 20 (got 21 and 1)"),
        "{e}"
    );
    let e = settings("max_per_node = 1000000").unwrap_err();
    assert!(e.contains("at most 20"), "{e}");
    for bad in ["0", "0.5", "3601", "nan", "inf", "-1"] {
        let e = settings(&format!("budget_s = {bad}")).unwrap_err();
        assert!(e.starts_with("[recovery] budget_s: "), "{bad}: {e}");
    }
    let e = settings("mode = \"sometimes\"").unwrap_err();
    assert!(e.contains("sometimes"), "{e}");
    let e = settings("decision = \"accept\"").unwrap_err();
    assert!(
        e.contains("decision"),
        "an answers-file key in a session file: {e}"
    );
}
