//! A tree's checkpoint, restored onto the same tree built anew, goes on as the
//! run that never stopped would have: over the differential test's random
//! trees (every control and decorator kind, scripts, pre/post conditions and
//! the blackboard), for a checkpoint after each tick, the leaf calls and the
//! root's statuses from there on are those of the uninterrupted run, and no
//! leaf that had completed is called again for the same step.
//!
//! The leaves answer from a shared world (how often each was called so far),
//! as a robot's world outlives the console process that stopped.

use moa_console::bt::engine::{
    build_tree, BuildOptions, Clock, Event, Leaf, LeafCtx, LeafError, LeafFactory, LeafSpec,
    ManualClock, Status, Tree,
};
use moa_e2e_tests::{random_case, scripted::random_scripted_case, Case};
use rand::SeedableRng;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How often each leaf (by uid) was called: what its script answers next.
type World = Arc<Mutex<HashMap<u32, usize>>>;

struct WorldLeaf {
    uid: u32,
    script: Vec<Status>,
    world: World,
}

impl WorldLeaf {
    fn next(&mut self) -> Status {
        let mut w = self.world.lock().unwrap();
        let n = w.entry(self.uid).or_insert(0);
        let s = self.script[(*n).min(self.script.len() - 1)];
        *n += 1;
        s
    }
}

impl Leaf for WorldLeaf {
    fn start(&mut self, _: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        Ok(self.next())
    }
    fn tick(&mut self, _: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        Ok(self.next())
    }
    fn halt(&mut self, _: &mut LeafCtx<'_>) {}
}

struct Factory<'c> {
    case: &'c Case,
    world: World,
}

impl LeafFactory for Factory<'_> {
    fn create(&mut self, spec: &LeafSpec<'_>) -> Result<Box<dyn Leaf>, LeafError> {
        let script = self
            .case
            .scripts
            .get(&spec.uid)
            .map(|s| {
                s.iter()
                    .map(|c| match c.as_str() {
                        "S" => Status::Success,
                        "F" => Status::Failure,
                        _ => Status::Running,
                    })
                    .collect()
            })
            .unwrap_or_else(|| vec![Status::Success]);
        Ok(Box::new(WorldLeaf {
            uid: spec.uid,
            script,
            world: self.world.clone(),
        }))
    }
}

/// One tick: the leaves called (uid, what each returned), then the root's
/// status or the tick's error.
type Tick = (Vec<(u32, Status)>, Result<Status, String>);

fn build(case: &Case, world: &World, clock: &ManualClock) -> Option<Tree> {
    let doc = moa_console::bt::parse_document(&case.xml, "case.xml").ok()?;
    let mut f = Factory {
        case,
        world: world.clone(),
    };
    let opts = BuildOptions {
        known_leaves: None,
        clock: Box::new(clock.clone()),
    };
    let (mut tree, _) = build_tree(&doc, &mut f, opts).ok()?;
    tree.set_recording(true);
    Some(tree)
}

fn tick(tree: &mut Tree, clock: &ManualClock) -> Tick {
    let r = tree.tick_exactly_once().map_err(|e| e.to_string());
    let calls = tree
        .drain_events()
        .filter_map(|e| match e {
            Event::LeafTick { uid, returns, .. } => Some((uid, returns)),
            _ => None,
        })
        .collect();
    clock.advance(Duration::from_millis(10));
    (calls, r)
}

/// Ticks until the root completes, a tick fails, or `max` ticks.
fn run_on(tree: &mut Tree, clock: &ManualClock, max: usize) -> Vec<Tick> {
    let mut out = Vec::new();
    for _ in 0..max {
        let t = tick(tree, clock);
        let done = !matches!(t.1, Ok(Status::Running));
        out.push(t);
        if done {
            break;
        }
    }
    out
}

/// Checks every checkpoint of `case`'s run; the number of checkpoints tried.
fn check(i: usize, case: &Case) -> usize {
    let max = case.ticks.max(1) as usize;
    let (world, clock) = (World::default(), ManualClock::new());
    let Some(mut tree) = build(case, &world, &clock) else {
        return 0;
    };
    let full = run_on(&mut tree, &clock, max);
    for k in 0..full.len().saturating_sub(1) {
        // A run stopped after tick k: its checkpoint, and the world as it left it.
        let (world, clock) = (World::default(), ManualClock::new());
        let mut first = build(case, &world, &clock).unwrap();
        let before = run_on(&mut first, &clock, k + 1);
        assert_eq!(
            before[..],
            full[..=k],
            "case {i}: the run is not deterministic"
        );
        if before
            .last()
            .is_some_and(|t| !matches!(t.1, Ok(Status::Running)))
        {
            break;
        }
        let cp = first.checkpoint();
        // Through the stream's JSON, as the store keeps it.
        let cp = serde_json::from_str(&serde_json::to_string(&cp).unwrap()).unwrap();
        let at = clock.now();
        drop(first);
        let clock = ManualClock::new();
        clock.set(at);
        let mut second = build(case, &world, &clock).unwrap();
        second
            .restore(&cp, &[])
            .unwrap_or_else(|e| panic!("case {i}: {e}"));
        second.drain_events().for_each(drop);
        let after = run_on(&mut second, &clock, max - k - 1);
        assert_eq!(
            after[..],
            full[k + 1..],
            "case {i}, checkpoint after tick {k}:\n{}\nscripts {:?}",
            case.xml,
            case.scripts
        );
    }
    full.len()
}

#[test]
fn a_restored_checkpoint_goes_on_as_the_run_that_never_stopped() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x5eed_c4ec);
    let mut tried = 0;
    for i in 0..300 {
        let case = if i % 2 == 0 {
            random_case(&mut rng)
        } else {
            random_scripted_case(&mut rng)
        };
        tried += check(i, &case);
    }
    // Most cases load and run several ticks: the property was exercised.
    assert!(tried > 600, "only {tried} ticks were checked");
}

#[test]
fn a_checkpoint_is_refused_by_another_tree_and_changes_nothing() {
    let case = |xml: &str| Case {
        xml: xml.to_string(),
        scripts: Default::default(),
        ticks: 5,
        blackboard: false,
    };
    let a = case(
        r#"<root BTCPP_format="4"><BehaviorTree ID="M"><Sequence><A0/><A1/></Sequence></BehaviorTree></root>"#,
    );
    let b = case(
        r#"<root BTCPP_format="4"><BehaviorTree ID="M"><Sequence><A0/><A2/></Sequence></BehaviorTree></root>"#,
    );
    let (world, clock) = (World::default(), ManualClock::new());
    let mut ta = build(&a, &world, &clock).unwrap();
    ta.tick_exactly_once().unwrap();
    let cp = ta.checkpoint();
    let mut tb = build(&b, &world, &clock).unwrap();
    let e = tb.restore(&cp, &[]).unwrap_err().to_string();
    assert!(e.starts_with("the checkpoint is of another tree"), "{e}");
    assert!(tb
        .infos()
        .iter()
        .all(|i| tb.status(i.uid) == Some(Status::Idle)));
}

#[test]
fn a_leaf_that_was_running_starts_again_and_a_finished_one_is_not_called() {
    let case = Case {
        xml: r#"<root BTCPP_format="4"><BehaviorTree ID="M">
          <Repeat num_cycles="2"><Sequence><A0/><A1/></Sequence></Repeat>
        </BehaviorTree></root>"#
            .to_string(),
        // uid 3 = A0 succeeds at once; uid 4 = A1 runs a tick, then succeeds.
        scripts: [(4, vec!["R".to_string(), "S".to_string()])]
            .into_iter()
            .collect(),
        ticks: 10,
        blackboard: false,
    };
    let (world, clock) = (World::default(), ManualClock::new());
    let mut first = build(&case, &world, &clock).unwrap();
    // Tick 1: A0 succeeds, A1 runs. Tick 2: A1 succeeds, the cycle ends, the
    // second one's A0 succeeds and its A1 runs (A1's script repeats S now).
    let _ = tick(&mut first, &clock);
    let cp = first.checkpoint();
    let mut second = build(&case, &world, &clock).unwrap();
    let restarted = second.restore(&cp, &[]).unwrap();
    assert_eq!(restarted, vec![4], "A1 was under way");
    second.drain_events().for_each(drop);
    let (calls, root) = tick(&mut second, &clock);
    // A0 is not called again in the first cycle; A1 starts again, succeeds,
    // and the second cycle runs to the end.
    assert_eq!(
        calls,
        vec![
            (4, Status::Success),
            (3, Status::Success),
            (4, Status::Success)
        ]
    );
    assert_eq!(root, Ok(Status::Success));
}

/// An action that completed after the last checkpoint (recorded as it ended,
/// before the process was killed) is restored with its status: it is not
/// called again, and the tree goes on after it.
#[test]
fn an_action_recorded_done_after_the_checkpoint_is_not_done_again() {
    let case = Case {
        xml: r#"<root BTCPP_format="4"><BehaviorTree ID="M">
          <Sequence><A0/><A1/><A2/></Sequence>
        </BehaviorTree></root>"#
            .to_string(),
        // A0 (uid 2) runs a tick, then succeeds.
        scripts: [(2, vec!["R".to_string(), "S".to_string()])]
            .into_iter()
            .collect(),
        ticks: 10,
        blackboard: false,
    };
    let (world, clock) = (World::default(), ManualClock::new());
    let mut first = build(&case, &world, &clock).unwrap();
    let _ = tick(&mut first, &clock);
    let cp = first.checkpoint();
    // A0 ended in the next tick and the process was killed before its checkpoint.
    let mut second = build(&case, &world, &clock).unwrap();
    let restarted = second.restore(&cp, &[(2, Status::Success)]).unwrap();
    assert!(restarted.is_empty(), "{restarted:?}");
    second.drain_events().for_each(drop);
    let (calls, root) = tick(&mut second, &clock);
    assert_eq!(calls, vec![(3, Status::Success), (4, Status::Success)]);
    assert_eq!(root, Ok(Status::Success));
    // A status that is not an end, or a node the tree lacks, is refused.
    let mut third = build(&case, &world, &clock).unwrap();
    assert!(third.restore(&cp, &[(2, Status::Running)]).is_err());
    assert!(third.restore(&cp, &[(99, Status::Success)]).is_err());
}
