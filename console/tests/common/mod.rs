//! Helpers shared by the integration tests of the bt core.

use moa_console::bt::dry_run::{Script, ScriptedFactory};
use moa_console::bt::engine::{build_tree, BuildOptions, Event, ManualClock, Status, Tree};
use moa_console::bt::known_leaves::KnownLeaves;
use moa_console::bt::schema::LeafKind;

/// Conditions are the IDs starting with `Is`, as in the paper's trees.
pub fn known(xml: &str) -> KnownLeaves {
    let mut ids = Vec::new();
    for word in xml.split(|c: char| !c.is_alphanumeric() && c != '_') {
        if word.starts_with("Is") {
            ids.push((word.to_string(), Some(LeafKind::Condition)));
        } else if word.starts_with("Do") {
            ids.push((word.to_string(), Some(LeafKind::Action)));
        }
    }
    KnownLeaves::from_ids(ids)
}

pub fn tree(xml: &str, behave: &[(&str, &str)], clock: ManualClock) -> Tree {
    let doc = moa_console::bt::parse_document(xml, "t.xml").expect("test XML parses");
    let scripts: Vec<(String, Script)> = behave
        .iter()
        .map(|(k, s)| (k.to_string(), s.parse().unwrap()))
        .collect();
    let mut f = ScriptedFactory::new(scripts);
    let k = known(xml);
    let (t, _) = build_tree(
        &doc,
        &mut f,
        BuildOptions {
            known_leaves: Some(&k),
            clock: Box::new(clock),
        },
    )
    .unwrap_or_else(|e| panic!("test tree builds: {e}"));
    t
}

/// One tick: the leaf calls as "name:start=S" / "name:tick=R" / "name:halt", and the root status.
pub fn tick(t: &mut Tree) -> (Vec<String>, Status) {
    let s = t.tick_exactly_once().expect("tick");
    let events: Vec<Event> = t.drain_events().collect();
    let calls = events
        .into_iter()
        .filter_map(|e| {
            let name = |uid: u32| t.info(uid).unwrap().display_name().to_string();
            match e {
                Event::LeafTick {
                    uid,
                    started,
                    returns,
                } => Some(format!(
                    "{}:{}={}",
                    name(uid),
                    if started { "start" } else { "tick" },
                    &returns.as_str()[..1]
                )),
                Event::Halted { uid } if t.infos()[uid as usize - 1].children.is_empty() => {
                    Some(format!("{}:halt", name(uid)))
                }
                _ => None,
            }
        })
        .collect();
    (calls, s)
}

/// Ticks until the root completes (at most `max` ticks); every tick's calls.
pub fn run(t: &mut Tree, max: usize) -> (Vec<Vec<String>>, Status) {
    let mut all = Vec::new();
    for _ in 0..max {
        let (c, s) = tick(t);
        all.push(c);
        if s.is_completed() {
            return (all, s);
        }
    }
    (all, Status::Running)
}

pub fn wrap(body: &str) -> String {
    format!("<root BTCPP_format=\"4\"><BehaviorTree ID=\"Main\">{body}</BehaviorTree></root>")
}
