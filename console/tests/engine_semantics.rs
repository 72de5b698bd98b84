//! BT.CPP 4.10 behaviours the engine must reproduce (reference §2 and the source),
//! each pinned as leaf calls per tick.

mod common;
use common::*;
use moa_console::bt::engine::{Event, ManualClock, Status};
use std::time::Duration;

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

#[test]
fn retry_yields_after_each_synchronous_failure_and_gives_up_after_n() {
    let mut t = tree(
        &wrap(r#"<RetryUntilSuccessful num_attempts="3"><DoPick/></RetryUntilSuccessful>"#),
        &[("DoPick", "F")],
        ManualClock::new(),
    );
    let (ticks, root) = run(&mut t, 10);
    assert_eq!(
        ticks,
        vec![
            s(&["DoPick:start=F"]),
            s(&["DoPick:start=F"]),
            s(&["DoPick:start=F"])
        ]
    );
    assert_eq!(root, Status::Failure);
}

#[test]
fn running_never_counts_as_an_attempt_and_a_running_failure_retries_in_the_same_tick() {
    let mut t = tree(
        &wrap(r#"<RetryUntilSuccessful num_attempts="2"><DoPick/></RetryUntilSuccessful>"#),
        &[("DoPick", "R,R,F,S")],
        ManualClock::new(),
    );
    let (ticks, root) = run(&mut t, 10);
    assert_eq!(
        ticks,
        vec![
            s(&["DoPick:start=R"]),
            s(&["DoPick:tick=R"]),
            s(&["DoPick:tick=F", "DoPick:start=S"])
        ],
        "the child was RUNNING before failing, so Retry re-ticks it at once"
    );
    assert_eq!(root, Status::Success);
}

#[test]
fn repeat_runs_one_cycle_per_tick_with_a_synchronous_child() {
    let mut t = tree(
        &wrap(r#"<Repeat num_cycles="3"><DoPick/></Repeat>"#),
        &[],
        ManualClock::new(),
    );
    let (ticks, root) = run(&mut t, 10);
    assert_eq!(ticks.len(), 3);
    assert!(ticks.iter().all(|c| c == &s(&["DoPick:start=S"])));
    assert_eq!(root, Status::Success);
    let mut t = tree(
        &wrap(r#"<Repeat num_cycles="3"><DoPick/></Repeat>"#),
        &[("DoPick", "S,F")],
        ManualClock::new(),
    );
    assert_eq!(
        run(&mut t, 10).1,
        Status::Failure,
        "a failing cycle fails the Repeat"
    );
}

#[test]
fn sequence_resumes_the_running_child_without_reticking_earlier_ones() {
    let xml = wrap(r#"<Sequence><IsReady/><DoA/><DoB/></Sequence>"#);
    let mut t = tree(&xml, &[("DoA", "R,R,S")], ManualClock::new());
    let (ticks, root) = run(&mut t, 10);
    assert_eq!(
        ticks,
        vec![
            s(&["IsReady:start=S", "DoA:start=R"]),
            s(&["DoA:tick=R"]),
            s(&["DoA:tick=S", "DoB:start=S"])
        ]
    );
    assert_eq!(root, Status::Success);
}

#[test]
fn sequence_with_memory_resumes_at_the_failed_child_and_yields_between_children() {
    let xml = wrap(r#"<SequenceWithMemory><DoA/><IsOk/><DoB/></SequenceWithMemory>"#);
    let mut t = tree(&xml, &[("IsOk", "F*2,S")], ManualClock::new());
    let ticks: Vec<_> = (0..5).map(|_| tick(&mut t)).collect();
    assert_eq!(
        ticks[0],
        (s(&["DoA:start=S"]), Status::Running),
        "yields after DoA completed synchronously"
    );
    assert_eq!(ticks[1], (s(&["IsOk:start=F"]), Status::Failure));
    assert_eq!(
        ticks[2],
        (s(&["IsOk:start=F"]), Status::Failure),
        "resumes at the failed child; DoA is not re-ticked"
    );
    assert_eq!(ticks[3], (s(&["IsOk:start=S"]), Status::Running));
    assert_eq!(ticks[4], (s(&["DoB:start=S"]), Status::Success));
}

#[test]
fn reactive_sequence_rechecks_conditions_and_halts_the_action_when_one_fails() {
    let xml = wrap(r#"<ReactiveSequence><IsSafe/><DoMove/></ReactiveSequence>"#);
    let mut t = tree(
        &xml,
        &[("IsSafe", "S,S,F"), ("DoMove", "R")],
        ManualClock::new(),
    );
    let (ticks, root) = run(&mut t, 10);
    assert_eq!(
        ticks,
        vec![
            s(&["IsSafe:start=S", "DoMove:start=R"]),
            s(&["IsSafe:start=S", "DoMove:tick=R"]),
            s(&["IsSafe:start=F", "DoMove:halt"])
        ]
    );
    assert_eq!(root, Status::Failure);
}

#[test]
fn reactive_fallback_halts_the_action_when_the_condition_starts_to_hold() {
    let xml = wrap(r#"<ReactiveFallback><IsDone/><DoWork/></ReactiveFallback>"#);
    let mut t = tree(
        &xml,
        &[("IsDone", "F,S"), ("DoWork", "R")],
        ManualClock::new(),
    );
    let (ticks, root) = run(&mut t, 10);
    assert_eq!(
        ticks,
        vec![
            s(&["IsDone:start=F", "DoWork:start=R"]),
            s(&["IsDone:start=S", "DoWork:halt"])
        ]
    );
    assert_eq!(root, Status::Success);
}

#[test]
fn parallel_success_one_halts_the_slow_child() {
    let xml =
        wrap(r#"<Parallel success_count="1" failure_count="2"><DoSlow/><DoFast/></Parallel>"#);
    let mut t = tree(
        &xml,
        &[("DoSlow", "R"), ("DoFast", "R,S")],
        ManualClock::new(),
    );
    let (ticks, root) = run(&mut t, 10);
    assert_eq!(
        ticks,
        vec![
            s(&["DoSlow:start=R", "DoFast:start=R"]),
            s(&["DoSlow:tick=R", "DoFast:tick=S", "DoSlow:halt"])
        ]
    );
    assert_eq!(root, Status::Success);
}

#[test]
fn parallel_fails_when_success_became_impossible() {
    let xml = wrap(
        r#"<Parallel success_count="3" failure_count="3"><DoA/><DoB/><DoC/><DoD/></Parallel>"#,
    );
    let mut t = tree(
        &xml,
        &[("DoA", "F"), ("DoB", "F"), ("DoC", "R"), ("DoD", "R")],
        ManualClock::new(),
    );
    let (ticks, root) = tick(&mut t);
    assert_eq!(
        ticks,
        s(&["DoA:start=F", "DoB:start=F"]),
        "after two failures only 2 of 4 can succeed"
    );
    assert_eq!(root, Status::Failure);
}

#[test]
fn parallel_all_waits_for_every_child() {
    let xml = wrap(r#"<ParallelAll max_failures="1"><DoA/><DoB/></ParallelAll>"#);
    let mut t = tree(&xml, &[("DoA", "F"), ("DoB", "R,S")], ManualClock::new());
    let (ticks, root) = run(&mut t, 5);
    assert_eq!(
        ticks,
        vec![s(&["DoA:start=F", "DoB:start=R"]), s(&["DoB:tick=S"])]
    );
    assert_eq!(root, Status::Failure);
    let xml = wrap(r#"<ParallelAll max_failures="2"><DoA/><DoB/></ParallelAll>"#);
    let mut t = tree(&xml, &[("DoA", "F")], ManualClock::new());
    assert_eq!(run(&mut t, 5).1, Status::Success);
}

#[test]
fn if_then_else_checks_the_condition_once_and_fails_without_else() {
    let xml = wrap(r#"<IfThenElse><IsOpen/><DoEnter/><DoKnock/></IfThenElse>"#);
    let mut t = tree(
        &xml,
        &[("IsOpen", "S,F"), ("DoEnter", "R,S")],
        ManualClock::new(),
    );
    let (ticks, root) = run(&mut t, 5);
    assert_eq!(
        ticks,
        vec![
            s(&["IsOpen:start=S", "DoEnter:start=R"]),
            s(&["DoEnter:tick=S"])
        ]
    );
    assert_eq!(root, Status::Success);
    let mut t = tree(
        &wrap(r#"<IfThenElse><IsOpen/><DoEnter/></IfThenElse>"#),
        &[("IsOpen", "F")],
        ManualClock::new(),
    );
    assert_eq!(
        run(&mut t, 5),
        (vec![s(&["IsOpen:start=F"])], Status::Failure)
    );
}

#[test]
fn while_do_else_switches_branches_and_halts_the_old_one() {
    let xml = wrap(r#"<WhileDoElse><IsDay/><DoWork/><DoSleep/></WhileDoElse>"#);
    let mut t = tree(
        &xml,
        &[("IsDay", "S,F"), ("DoWork", "R"), ("DoSleep", "R,S")],
        ManualClock::new(),
    );
    let (ticks, root) = run(&mut t, 5);
    assert_eq!(
        ticks,
        vec![
            s(&["IsDay:start=S", "DoWork:start=R"]),
            s(&["IsDay:start=F", "DoWork:halt", "DoSleep:start=R"]),
            s(&["IsDay:start=F", "DoSleep:tick=S"])
        ]
    );
    assert_eq!(root, Status::Success);
}

#[test]
fn keep_running_until_failure_and_run_once() {
    let mut t = tree(
        &wrap(r#"<KeepRunningUntilFailure><DoA/></KeepRunningUntilFailure>"#),
        &[("DoA", "S,S,F")],
        ManualClock::new(),
    );
    let statuses: Vec<Status> = (0..3).map(|_| tick(&mut t).1).collect();
    assert_eq!(
        statuses,
        [Status::Running, Status::Running, Status::Failure]
    );

    let xml = wrap(r#"<Sequence><RunOnce><DoSetup/></RunOnce><DoWork/></Sequence>"#);
    let mut t = tree(&xml, &[], ManualClock::new());
    let mut setup = 0;
    let mut work = 0;
    for _ in 0..5 {
        let (calls, root) = tick(&mut t);
        assert_eq!(root, Status::Success);
        setup += calls.iter().filter(|c| c.starts_with("DoSetup")).count();
        work += calls.iter().filter(|c| c.starts_with("DoWork")).count();
    }
    assert_eq!((setup, work), (1, 5));
}

#[test]
fn timeout_halts_a_slow_child_at_the_deadline() {
    let clock = ManualClock::new();
    let mut t = tree(
        &wrap(r#"<Timeout msec="100"><DoSlow/></Timeout>"#),
        &[("DoSlow", "R")],
        clock.clone(),
    );
    assert_eq!(tick(&mut t), (s(&["DoSlow:start=R"]), Status::Running));
    clock.advance(Duration::from_millis(99));
    assert_eq!(tick(&mut t), (s(&["DoSlow:tick=R"]), Status::Running));
    clock.advance(Duration::from_millis(1));
    assert_eq!(tick(&mut t), (s(&["DoSlow:halt"]), Status::Failure));
    assert_eq!(t.status(2), Some(Status::Idle));
}

#[test]
fn delay_and_sleep_follow_the_clock() {
    let clock = ManualClock::new();
    let mut t = tree(
        &wrap(r#"<Delay delay_msec="50"><DoA/></Delay>"#),
        &[],
        clock.clone(),
    );
    assert_eq!(tick(&mut t), (vec![], Status::Running));
    clock.advance(Duration::from_millis(49));
    assert_eq!(tick(&mut t), (vec![], Status::Running));
    clock.advance(Duration::from_millis(1));
    assert_eq!(tick(&mut t), (s(&["DoA:start=S"]), Status::Success));

    let clock = ManualClock::new();
    let mut t = tree(&wrap(r#"<Sleep msec="20"/>"#), &[], clock.clone());
    assert_eq!(tick(&mut t).1, Status::Running);
    clock.advance(Duration::from_millis(20));
    assert_eq!(tick(&mut t).1, Status::Success);
}

#[test]
fn uids_are_preorder_from_one_with_subtrees_expanded_and_paths_follow_btcpp() {
    let xml = r#"<root BTCPP_format="4" main_tree_to_execute="Main">
      <BehaviorTree ID="Main"><Sequence><DoA/><SubTree ID="Go" target="{goal}"/><DoB name="last"/></Sequence></BehaviorTree>
      <BehaviorTree ID="Go"><Fallback><DoMove/></Fallback></BehaviorTree>
    </root>"#;
    let t = tree(xml, &[], ManualClock::new());
    let ids: Vec<String> = t
        .infos()
        .iter()
        .map(|i| format!("{} {} {}", i.uid, i.id, t.path(i.uid)))
        .collect();
    assert_eq!(
        ids,
        [
            "1 Sequence Sequence::1",
            "2 DoA DoA::2",
            "3 Go Go::3",
            "4 Fallback Go::3/Fallback::4",
            "5 DoMove Go::3/DoMove::5",
            "6 DoB last",
        ]
    );
    assert_eq!(t.infos()[2].children, [4]);
}

#[test]
fn switch_follows_the_blackboard_and_halts_the_branch_it_leaves() {
    let xml = r#"<root BTCPP_format="4" main_tree_to_execute="Main">
      <BehaviorTree ID="Main"><SubTree ID="Pick" colour="blue"/></BehaviorTree>
      <BehaviorTree ID="Pick"><Switch2 variable="{colour}" case_1="red" case_2="blue"><DoRed/><DoBlue/><DoOther/></Switch2></BehaviorTree>
    </root>"#;
    let mut t = tree(xml, &[("DoBlue", "R")], ManualClock::new());
    assert_eq!(tick(&mut t), (s(&["DoBlue:start=R"]), Status::Running));
    // The literal port set "colour" in the SubTree's own blackboard scope.
    t.blackboard_mut().set(1, "colour", "green");
    assert_eq!(
        tick(&mut t),
        (s(&["DoBlue:halt", "DoOther:start=S"]), Status::Success)
    );
}

#[test]
fn transitions_are_reported_and_completed_nodes_go_back_to_idle() {
    let mut t = tree(
        &wrap(r#"<Sequence><DoA/><DoB/></Sequence>"#),
        &[("DoB", "R,S")],
        ManualClock::new(),
    );
    t.tick_exactly_once().unwrap();
    let tr: Vec<(u32, Status, Status)> = t
        .drain_events()
        .filter_map(|e| match e {
            Event::Transition { uid, from, to } => Some((uid, from, to)),
            _ => None,
        })
        .collect();
    use Status::*;
    assert_eq!(
        tr,
        [(1, Idle, Running), (2, Idle, Success), (3, Idle, Running)]
    );
    t.tick_exactly_once().unwrap();
    let tr: Vec<(u32, Status, Status)> = t
        .drain_events()
        .filter_map(|e| match e {
            Event::Transition { uid, from, to } => Some((uid, from, to)),
            _ => None,
        })
        .collect();
    assert_eq!(
        tr,
        [
            (3, Running, Success),
            (2, Success, Idle),
            (3, Success, Idle),
            (1, Running, Success),
            (1, Success, Idle)
        ]
    );
    assert!((1..=3).all(|u| t.status(u) == Some(Idle)));
}

#[test]
fn retry_and_repeat_counters_are_visible() {
    let xml = wrap(
        r#"<Repeat num_cycles="2"><RetryUntilSuccessful num_attempts="3"><DoPick/></RetryUntilSuccessful></Repeat>"#,
    );
    let mut t = tree(&xml, &[("DoPick", "F,S,F")], ManualClock::new());
    t.tick_exactly_once().unwrap();
    let c = t.counter(2).unwrap();
    assert_eq!((c.done, c.total), (1, 3), "one failed attempt of three");
    assert_eq!(t.status(2), Some(Status::Running));
    t.tick_exactly_once().unwrap();
    // Cycle 1 succeeds, cycle 2 starts in the same tick (the Retry was RUNNING, so
    // no yield) and its first attempt fails.
    assert_eq!(t.counter(1).unwrap().done, 1, "one cycle of two done");
    assert_eq!(
        t.counter(2).unwrap().done,
        1,
        "a fresh retry with one failed attempt"
    );
}

#[test]
fn halt_tree_halts_running_leaves_only() {
    let mut t = tree(
        &wrap(r#"<Parallel success_count="-1"><DoA/><DoB/></Parallel>"#),
        &[("DoA", "R"), ("DoB", "S")],
        ManualClock::new(),
    );
    t.tick_exactly_once().unwrap();
    t.drain_events().for_each(drop);
    t.halt_tree();
    let halted: Vec<u32> = t
        .drain_events()
        .filter_map(|e| {
            if let Event::Halted { uid } = e {
                Some(uid)
            } else {
                None
            }
        })
        .collect();
    assert_eq!(halted, [1, 2]);
    assert!((1..=3).all(|u| t.status(u) == Some(Status::Idle)));
}

#[test]
fn tick_time_errors_name_the_node() {
    let xml = wrap(r#"<Repeat num_cycles="{n}"><DoA/></Repeat>"#);
    let mut t = tree(&xml, &[], ManualClock::new());
    let e = t.tick_exactly_once().unwrap_err();
    assert!(e.to_string().starts_with("t.xml:1:"), "{e}");
    assert!(
        e.to_string().contains("Repeat::1")
            && e.to_string().contains("Missing parameter [num_cycles]"),
        "{e}"
    );
}

#[test]
fn tick_once_reticks_while_a_node_asked_to_wake_up() {
    // Repeat yields after every synchronous cycle; tickOnce hides that, tickExactlyOnce does not.
    let xml = wrap(r#"<Repeat num_cycles="3"><DoPick/></Repeat>"#);
    let mut t = tree(&xml, &[], ManualClock::new());
    assert_eq!(t.tick_once().unwrap(), Status::Success);
    let calls = t
        .drain_events()
        .filter(|e| matches!(e, Event::LeafTick { .. }))
        .count();
    assert_eq!(calls, 3, "three cycles in one tick_once");
    let mut t = tree(&xml, &[], ManualClock::new());
    assert_eq!(t.tick_exactly_once().unwrap(), Status::Running);
    assert!(t.wakeup_requested());
}

/// A leaf that records the `to` input it sees and writes `done` = its uid.
struct PortLeaf(std::sync::Arc<std::sync::Mutex<Vec<Option<String>>>>);

impl moa_console::bt::engine::Leaf for PortLeaf {
    fn start(
        &mut self,
        ctx: &mut moa_console::bt::engine::LeafCtx<'_>,
    ) -> Result<Status, moa_console::bt::engine::LeafError> {
        self.0.lock().unwrap().push(ctx.input("to"));
        ctx.set_output("done", ctx.uid().to_string());
        Ok(Status::Success)
    }
    fn tick(
        &mut self,
        ctx: &mut moa_console::bt::engine::LeafCtx<'_>,
    ) -> Result<Status, moa_console::bt::engine::LeafError> {
        self.start(ctx)
    }
    fn halt(&mut self, _: &mut moa_console::bt::engine::LeafCtx<'_>) {}
}

#[test]
fn subtree_ports_remap_keys_and_literals_and_autoremap_shares_the_parent_blackboard() {
    use moa_console::bt::engine::{build_tree, BuildOptions, Leaf, LeafError, LeafSpec};
    let xml = r#"<root BTCPP_format="4" main_tree_to_execute="Main">
      <BehaviorTree ID="Main"><Sequence>
        <SubTree ID="Go" target="{goal}" result="{out}"/>
        <SubTree ID="Go" target="hall"/>
        <SubTree ID="Auto" _autoremap="true"/>
      </Sequence></BehaviorTree>
      <BehaviorTree ID="Go"><DoGo to="{target}" done="{result}"/></BehaviorTree>
      <BehaviorTree ID="Auto"><DoGo to="{goal}" done="{=}"/></BehaviorTree>
    </root>"#;
    let doc = moa_console::bt::parse_document(xml, "t.xml").unwrap();
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let s2 = seen.clone();
    let mut factory = move |_: &LeafSpec<'_>| -> Result<Box<dyn Leaf>, LeafError> {
        Ok(Box::new(PortLeaf(s2.clone())))
    };
    let (mut t, _) = build_tree(
        &doc,
        &mut factory,
        BuildOptions {
            known_leaves: None,
            clock: Box::new(ManualClock::new()),
        },
    )
    .unwrap();
    t.blackboard_mut().set(0, "goal", "kitchen");
    assert_eq!(t.tick_exactly_once().unwrap(), Status::Success);
    assert_eq!(
        *seen.lock().unwrap(),
        [
            Some("kitchen".to_string()),
            Some("hall".to_string()),
            Some("kitchen".to_string())
        ]
    );
    assert_eq!(
        t.blackboard().get(0, "out").as_deref(),
        Some("3"),
        "the output went back through the remap"
    );
    assert_eq!(
        t.blackboard().get(0, "done").as_deref(),
        Some("7"),
        "autoremap wrote into the parent"
    );
}
