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
        "[vocabulary.actions]\nPutOneBananaInBlender = \"b\"\nPutOneKiwiInBlender = \"k\"\nOpenLid = \"o\"\nInformStaffProblem = \"s\"\n[vocabulary.conditions]\nIsBananaInBlender = \"b\"\nIsKiwiInBlender = \"k\"\nIsLidOpen = \"l\"\n",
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

/// The banana step of the paper's idiom: a precondition, three attempts
/// verified by a condition, the staff after.
const BANANA: &str = r#"<Action ID="PutOneBananaInBlender"/><Condition ID="IsBananaInBlender"/>"#;

fn step(inner: &str) -> String {
    format!(
        r#"<Fallback><Sequence><Condition ID="IsLidOpen"/><RetryUntilSuccessful num_attempts="3"><Sequence>{inner}</Sequence></RetryUntilSuccessful></Sequence><Action ID="InformStaffProblem"/></Fallback>"#
    )
}

/// A repair that keeps the step's leaves but lets the step succeed without
/// running them, or without their results, goes to the operator; one whose
/// success still needs theirs is kept.
#[test]
fn auto_mode_refuses_a_wrapper_that_lets_the_step_succeed_without_its_own_work() {
    let v = vocabulary();
    let failed = node(&step(BANANA));
    let action = r#"<Action ID="PutOneBananaInBlender"/>"#;
    let check = r#"<Condition ID="IsBananaInBlender"/>"#;
    for (inner, why) in [
        (
            format!(r#"<Repeat num_cycles="0"><Sequence>{BANANA}</Sequence></Repeat>"#),
            "under a Repeat with num_cycles=\"0\"",
        ),
        (
            format!(r#"<Repeat num_cycles="{{n}}"><Sequence>{BANANA}</Sequence></Repeat>"#),
            "num_cycles=\"{n}\" (not a number",
        ),
        (
            format!(
                r#"<RetryUntilSuccessful num_attempts="0">{action}</RetryUntilSuccessful>{check}"#
            ),
            "num_attempts=\"0\"",
        ),
        (
            format!(
                r#"<Precondition if="false" else="SUCCESS"><Sequence>{BANANA}</Sequence></Precondition>"#
            ),
            "under a Precondition",
        ),
        (
            format!(r#"<Fallback><Sequence>{BANANA}</Sequence><Sleep msec="1"/></Fallback>"#),
            "under a Fallback with another child",
        ),
        (
            format!(
                r#"<Fallback><Action ID="PutOneKiwiInBlender"/><Sequence>{BANANA}</Sequence></Fallback>"#
            ),
            "under a Fallback with another child",
        ),
        (
            format!(
                r#"<ReactiveFallback><Sequence>{BANANA}</Sequence><Condition ID="IsKiwiInBlender"/></ReactiveFallback>"#
            ),
            "under a ReactiveFallback",
        ),
        (
            format!(r#"{action}<Inverter>{check}</Inverter>"#),
            "puts IsBananaInBlender under an Inverter",
        ),
        (
            format!(r#"<SkipUnlessUpdated entry="{{x}}">{action}</SkipUnlessUpdated>{check}"#),
            "puts PutOneBananaInBlender under a SkipUnlessUpdated",
        ),
        (
            format!(r#"<RunOnce then_skip="true"><Sequence>{BANANA}</Sequence></RunOnce>"#),
            "under a RunOnce",
        ),
        (
            format!(
                r#"<Parallel success_count="1" failure_count="2">{action}<Action ID="PutOneKiwiInBlender"/></Parallel>{check}"#
            ),
            "under a Parallel",
        ),
        (
            format!(r#"<KeepRunningUntilFailure>{action}</KeepRunningUntilFailure>{check}"#),
            "under a KeepRunningUntilFailure",
        ),
    ] {
        let repair = step(&inner);
        let got = auto_refusal(&failed, &node(&repair), &v).unwrap_or_default();
        assert!(got.contains(why), "{repair}: {got}");
        assert!(got.contains("could succeed without it"), "{repair}: {got}");
    }
    // A deciding script of a kind the failed step already had elsewhere is
    // still refused where it changes on one of the step's own leaves.
    let failed_skip = node(&step(&format!(
        r#"<Action ID="OpenLid" _skipIf="lid_open"/>{BANANA}"#
    )));
    for (inner, why) in [
        (
            format!(
                r#"<Action ID="OpenLid" _skipIf="lid_open"/><Action ID="PutOneBananaInBlender" _skipIf="true"/>{check}"#
            ),
            "_skipIf=\"true\" on PutOneBananaInBlender",
        ),
        (
            format!(r#"<Action ID="OpenLid" _skipIf="true"/>{BANANA}"#),
            "_skipIf=\"true\" on OpenLid",
        ),
    ] {
        let repair = step(&inner);
        let got = auto_refusal(&failed_skip, &node(&repair), &v).unwrap_or_default();
        assert!(got.contains(why), "{repair}: {got}");
    }
    let same = step(&format!(
        r#"<Action ID="OpenLid" _skipIf="lid_open"/>{BANANA}"#
    ));
    assert_eq!(auto_refusal(&failed_skip, &node(&same), &v), None);
    let sequence_skip = step(&format!(
        r#"<Sequence _successIf="true">{BANANA}</Sequence>"#
    ));
    let got = auto_refusal(&failed, &node(&sequence_skip), &v).unwrap_or_default();
    assert!(got.contains("_successIf"), "{got}");
    // Kept: the same step with more attempts, a Retry or a Repeat of one
    // around it, a wait first, a time bound, an action inserted before it,
    // the same leaves in another order.
    for inner in [
        BANANA.to_string(),
        format!(
            r#"<RetryUntilSuccessful num_attempts="2"><Sequence>{BANANA}</Sequence></RetryUntilSuccessful>"#
        ),
        format!(r#"<Repeat num_cycles="1"><Sequence>{BANANA}</Sequence></Repeat>"#),
        format!(r#"<Delay delay_msec="500"><Sequence>{BANANA}</Sequence></Delay>"#),
        format!(r#"<Timeout msec="30000">{action}</Timeout>{check}"#),
        format!(r#"<Action ID="OpenLid"/><SequenceWithMemory>{BANANA}</SequenceWithMemory>"#),
        format!(r#"<ReactiveSequence>{action}</ReactiveSequence>{check}"#),
    ] {
        let repair = step(&inner);
        assert_eq!(auto_refusal(&failed, &node(&repair), &v), None, "{repair}");
    }
    let more = step(BANANA).replace(r#"num_attempts="3""#, r#"num_attempts="5""#);
    assert_eq!(auto_refusal(&failed, &node(&more), &v), None, "{more}");
    // An insertion before the whole step: a Sequence holding both.
    let insertion = format!(
        r#"<Sequence><Action ID="OpenLid"/>{}</Sequence>"#,
        step(BANANA)
    );
    assert_eq!(auto_refusal(&failed, &node(&insertion), &v), None);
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
