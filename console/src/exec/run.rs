//! The executor: builds the tree on the session's plugins, ticks it once per
//! control period (paced by the wall clock, or on a simulated clock), forwards
//! events in order, and halts within one period when the operator stops.

use super::bindings::Bindings;
use super::events::{ExecEvent, LoopStats, NodeRow, ResumedAt, RunItem};
use super::leaves::ExecFactory;
use super::record::{Outcome, RecordLine};
use super::rig::{lock, Budgets, Rig, SharedRig, Snapshot};
use super::time_scale::TimeScale;
use crate::bt::engine::{
    build_tree, BuildError, BuildOptions, Category, Counter, Event as EngineEvent, HookNote,
    ManualClock, Status, TickError, Tree,
};
use crate::bt::Document;
use crate::plugins::{InstanceError, Registry, Worker};
use moa_plugin_api::abi_stable::std_types::RResult;
use moa_plugin_api::{RobotBox, RobotInfo, Setup};
use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[derive(Debug, thiserror::Error)]
pub enum ExecError {
    #[error("{file}: no [robot] section: exec needs a robot")]
    NoRobot { file: String },
    // Not `#[from]`: the message carries the cause already, and a source would
    // have it printed twice ("robot: X: X").
    #[error("robot: {0}")]
    Robot(InstanceError),
    #[error("robot '{plugin}' info: {message}")]
    RobotInfo { plugin: String, message: String },
    #[error(transparent)]
    Build(#[from] BuildError),
    #[error("{0}; the tree was halted and the robot stopped")]
    Tick(TickError),
    /// Nodes no bound plugin can serve, found before anything moved.
    #[error("refused before the robot moved: {}", lines.join("; "))]
    Preflight { lines: Vec<String> },
    #[error(transparent)]
    Platform(#[from] super::safety::SpecError),
    /// Policies would drive a robot with no known limits.
    #[error("refused before the robot moved: robot '{robot}' declares no joint limits and the session gives no exec.platform, so nothing would bound the targets of {}; give a platform spec, or set exec.unbounded = true to run without bounds", nodes.join(", "))]
    Unbounded { robot: String, nodes: Vec<String> },
    /// A setting out of its range, found before anything moved.
    #[error("{0}")]
    Settings(String),
}

impl From<InstanceError> for ExecError {
    fn from(e: InstanceError) -> ExecError {
        ExecError::Robot(e)
    }
}

impl From<TickError> for ExecError {
    fn from(e: TickError) -> ExecError {
        ExecError::Tick(e)
    }
}

/// Asks a running execution to stop; cheap to clone, safe from a signal handler.
/// It also tells whether a run is driving the robot, so that a process about to
/// leave can wait for the safe stop first.
#[derive(Clone, Default)]
pub struct StopHandle {
    flag: Arc<AtomicBool>,
    at: Arc<Mutex<Option<Instant>>>,
    driving: Arc<(Mutex<bool>, std::sync::Condvar)>,
}

impl StopHandle {
    pub fn new() -> Self {
        Self::default()
    }

    /// The flag itself, for waits that must end when a stop comes.
    pub fn flag(&self) -> Arc<AtomicBool> {
        self.flag.clone()
    }

    pub fn stop(&self) {
        if let Ok(mut at) = self.at.try_lock() {
            at.get_or_insert_with(Instant::now);
        }
        self.flag.store(true, Ordering::SeqCst);
    }

    pub fn is_stopped(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }

    fn requested_at(&self) -> Option<Instant> {
        self.at.lock().ok().and_then(|a| *a)
    }

    fn set_driving(&self, on: bool) {
        let (m, cv) = &*self.driving;
        *m.lock().unwrap_or_else(|e| e.into_inner()) = on;
        cv.notify_all();
    }

    /// Whether a run is commanding the robot now (between its first command
    /// and its end, safe stop included).
    pub fn is_driving(&self) -> bool {
        *self.driving.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Waits until no run drives the robot (its safe stop done), at most
    /// `limit`; true when none does.
    pub fn wait_safe(&self, limit: Duration) -> bool {
        let (m, cv) = &*self.driving;
        let g = m.lock().unwrap_or_else(|e| e.into_inner());
        let (g, _) = cv
            .wait_timeout_while(g, limit, |driving| *driving)
            .unwrap_or_else(|e| e.into_inner());
        !*g
    }
}

/// Held while a run drives the robot: however the run is left, a panic
/// included, the robot is safe-stopped unless the run completed, and waiters
/// are told.
struct Driving<'a> {
    stop: &'a StopHandle,
    rig: SharedRig,
    /// The run ended as it should (completed, or stopped and safe-stopped).
    completed: bool,
}

impl<'a> Driving<'a> {
    fn start(stop: &'a StopHandle, rig: SharedRig) -> Driving<'a> {
        stop.set_driving(true);
        Driving {
            stop,
            rig,
            completed: false,
        }
    }
}

impl Drop for Driving<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            // An internal fault: the robot first, the report after.
            lock(&self.rig).safe_stop();
            tracing::error!("internal fault during execution: the robot was safe-stopped");
        } else if !self.completed {
            lock(&self.rig).safe_stop();
        }
        self.stop.set_driving(false);
    }
}

pub struct RunSummary {
    pub status: Status,
    pub stopped: bool,
    pub ticks: u64,
    pub sim_time_s: f64,
    pub outcomes: Vec<Outcome>,
    pub loop_stats: LoopStats,
}

impl RunSummary {
    pub fn record_lines(&self, run: &str, tree: &str, seed: u64) -> Vec<RecordLine> {
        self.outcomes
            .iter()
            .map(|o| RecordLine {
                run: run.into(),
                tree: tree.into(),
                seed,
                outcome: o.clone(),
            })
            .collect()
    }
}

pub struct Executor {
    tree: Tree,
    rig: SharedRig,
    clock: ManualClock,
    period: Duration,
    time_scale: f64,
    seed: u64,
    robot_name: String,
    /// Nearest RetryUntilSuccessful ancestor of each action node.
    retry_of: HashMap<u32, u32>,
    /// Nearest Repeat ancestor of each action node.
    repeat_of: HashMap<u32, u32>,
    /// The pace a simulated run is watched at (max unless a frontend says).
    watch: super::WatchSpeed,
    /// Monitors and log writers that watch the run.
    observers: Vec<Box<dyn super::Observer>>,
    /// Who sets the tree's breakpoints (said when one holds the robot).
    hooks_by: Option<String>,
    /// The monitor's hooks (Groot2), kept to put on a repaired tree too.
    monitor_hooks: Option<Arc<dyn crate::bt::engine::TickHooks>>,
    /// The longest a monitor's breakpoint may hold the robot.
    hold_max: Duration,
    /// The run's clock when the present monitor's hold began.
    held_since: f64,
    /// A recovery decides on failures at staff fallbacks in this run.
    recovery_on: bool,
    staff: Arc<super::recovery::StaffHold>,
    history: super::recovery::History,
    /// What a repaired tree is built with.
    bindings: Bindings,
    run_id: String,
    /// The clock's start: zero, or where the earlier run this one continues stopped.
    origin: Duration,
    /// Set by `continue_from`: what RUN_STARTED says of the run it goes on with.
    continues: Option<super::events::Continues>,
    /// A step ended (or a repair went in) since the last checkpoint.
    checkpoint_due: bool,
    /// The session's version of the tree (0: none), for RUN_STARTED.
    version: u32,
}

/// Where a run stands with a failure.
enum Recovering {
    No,
    /// A repair is under way for the step at `fallback`, held at `staff`.
    Waiting {
        fallback: u32,
        staff: u32,
    },
}

/// The control rates a robot may ask for, Hz.
pub const RATES_HZ: std::ops::RangeInclusive<f64> = 1.0..=1000.0;

/// How often a real-time run reports its loop timing.
const LOOP_REPORT: Duration = Duration::from_secs(1);

impl Executor {
    /// Creates the robot, then the tree with its leaves (instantiating each
    /// policy and checker the tree uses).
    pub fn prepare(
        doc: &Document,
        config: &Bindings,
        registry: &Registry,
        seed: u64,
        time_scale: TimeScale,
    ) -> Result<Executor, ExecError> {
        let robot_cfg = config.robot.as_ref().ok_or_else(|| ExecError::NoRobot {
            file: config.file.clone(),
        })?;
        let run_id = crate::plugins::new_run_id();
        let (robot, info) = new_robot(config, robot_cfg, registry, &run_id, seed)?;
        let time_scale = time_scale.get();
        let period = Duration::from_secs_f64(1.0 / info.rate_hz);
        let robot_name = info.name.to_string();
        let edge = edge_of(config, robot_cfg, &info)?;
        let unbounded = edge.is_none();
        let rig = new_rig(robot, info, edge, config, registry);
        let clock = ManualClock::new();
        let mut factory = ExecFactory {
            config,
            registry,
            rig: rig.clone(),
            seed,
            simulated: time_scale == 0.0,
            run_id: run_id.clone(),
            unsupported: Vec::new(),
            supported: BTreeMap::new(),
            tree_file: doc.file.clone(),
        };
        let (mut tree, _report) = build_tree(
            doc,
            &mut factory,
            BuildOptions {
                known_leaves: None,
                clock: Box::new(clock.clone()),
            },
        )?;
        if !factory.unsupported.is_empty() {
            return Err(ExecError::Preflight {
                lines: std::mem::take(&mut factory.unsupported),
            });
        }
        if unbounded && !config.exec.unbounded {
            refuse_unbounded(&tree, doc, robot_cfg)?;
        }
        tree.set_recording(true);
        for (key, value) in &config.blackboard {
            tree.blackboard_mut()
                .set(0, key, crate::bt::script::Value::from(value));
        }
        let (retry_of, repeat_of) = nearest_counters(&tree);
        Ok(Executor {
            tree,
            rig,
            clock,
            period,
            time_scale,
            seed,
            robot_name,
            retry_of,
            repeat_of,
            watch: super::WatchSpeed::default(),
            observers: Vec::new(),
            hooks_by: None,
            monitor_hooks: None,
            hold_max: Duration::ZERO,
            held_since: 0.0,
            recovery_on: false,
            staff: Arc::default(),
            history: Default::default(),
            bindings: config.clone(),
            run_id,
            origin: Duration::ZERO,
            continues: None,
            checkpoint_due: false,
            version: 0,
        })
    }

    /// `hook` hears of every action's end the moment it happens (a
    /// `STEP_DONE`), before the tree goes on: the session writes it to the
    /// store before the robot is sent anything else.
    pub fn on_step_done(&mut self, hook: super::rig::StepDoneHook) {
        lock(&self.rig).step_done = Some(hook);
    }

    /// The session's version of the tree it runs, said by RUN_STARTED.
    pub fn set_version(&mut self, version: u32) {
        self.version = version;
    }

    /// Goes on with a run of this tree that stopped: `checkpoint` (its last,
    /// `checkpoint_at` on its clock) restored onto the tree, the clock from
    /// `stopped_at`. The actions under way then start again; every finished
    /// step stays done. Refused, changing nothing, for another tree's checkpoint.
    /// `done`: the actions that ended after the checkpoint (their
    /// `STEP_DONE`s), restored as ended.
    pub fn continue_from(
        &mut self,
        checkpoint: &crate::bt::engine::Checkpoint,
        done: &[(u32, Status)],
        checkpoint_at: f64,
        stopped_at: f64,
    ) -> Result<(), crate::bt::engine::RestoreError> {
        let restarted = self.tree.restore(checkpoint, done)?;
        let at = stopped_at.max(checkpoint_at).max(0.0);
        // Bounded like every clock value: saturate rather than panic.
        self.origin = Duration::try_from_secs_f64(at).unwrap_or(Duration::MAX);
        self.clock.set(self.origin);
        self.continues = Some(super::events::Continues {
            stopped_at: at,
            checkpoint_at,
            restarted: restarted
                .into_iter()
                .filter(|&u| {
                    self.tree
                        .info(u)
                        .is_some_and(|i| i.category == Category::Action)
                })
                .map(|u| {
                    (
                        u,
                        self.tree.info(u).map(|i| i.id.clone()).unwrap_or_default(),
                    )
                })
                .collect(),
        });
        Ok(())
    }

    /// The node table a live view is built from.
    pub fn node_rows(&self) -> Vec<NodeRow> {
        self.tree
            .infos()
            .iter()
            .map(|i| NodeRow {
                uid: i.uid,
                parent: i.parent,
                kind: i.category,
                id: i.id.clone(),
                name: i.name.clone(),
                line: i.span.line,
                num_cycles: i.literal_cycles(),
            })
            .collect()
    }

    pub fn tree(&self) -> &Tree {
        &self.tree
    }

    /// Adds a watcher of the run (a monitor, a log writer).
    pub fn observe(&mut self, observer: Box<dyn super::Observer>) {
        self.observers.push(observer);
    }

    /// Shows `tap` what the robot observes and is commanded.
    pub fn tap_robot(&mut self, tap: Arc<dyn super::RobotTap>) {
        let mut rig = lock(&self.rig);
        let info = &rig.robot_info;
        let names: Vec<String> = info.joint_names.iter().map(|n| n.to_string()).collect();
        let cameras: Vec<String> = info.cameras.iter().map(|c| c.name.to_string()).collect();
        tap.robot(&names, &cameras);
        rig.tap = Some(tap);
    }

    /// Lets `by` (a monitor: "Groot2") put breakpoints and replace hooks on the
    /// tree's nodes, each said in the stream. While a breakpoint holds, the
    /// robot holds its last target and no policy is asked, for at most
    /// `hold_max` (an action's budget when that is shorter); then the console
    /// lets go.
    pub fn set_hooks(
        &mut self,
        by: &str,
        hooks: Arc<dyn crate::bt::engine::TickHooks>,
        hold_max: Duration,
    ) {
        self.monitor_hooks = Some(hooks);
        self.hooks_by = Some(by.to_string());
        self.hold_max = hold_max;
        self.install_hooks();
    }

    /// The monitor's hooks and the staff hold, on the tree as it is now.
    fn install_hooks(&mut self) {
        let mut hooks: Vec<Arc<dyn crate::bt::engine::TickHooks>> = Vec::new();
        if self.recovery_on {
            self.staff.arm(&self.tree);
            hooks.push(self.staff.clone());
        }
        hooks.extend(self.monitor_hooks.clone());
        let hooks: Option<Arc<dyn crate::bt::engine::TickHooks>> = match hooks.len() {
            0 => None,
            1 => hooks.pop(),
            _ => Some(Arc::new(super::recovery::Chain(hooks))),
        };
        self.tree.set_hooks(hooks);
    }

    /// Whether the run holds at `uid` for a recovery (not a monitor's breakpoint).
    fn recovery_hold(&self, uid: u32) -> bool {
        self.recovery_on && self.staff.is_point(uid)
    }

    pub fn period(&self) -> Duration {
        self.period
    }

    /// Moves the tree's events and the leaves' events to `sink`, interleaved in
    /// the order they happened (a leaf's events come with its engine event).
    fn forward(&mut self, counters: &mut HashMap<u32, Counter>, sink: &mut dyn FnMut(RunItem)) {
        let history = &mut self.history;
        let mut sink = |item: RunItem| {
            if let RunItem::Exec(s) = &item {
                history.push(&s.event);
            }
            sink(item)
        };
        let now = self.clock.now_s();
        let engine: Vec<EngineEvent> = self.tree.drain_events().collect();
        // The leaves' events and the plugins' (emitted during their calls), in
        // the one order they happened; a plugin event outside any node's call
        // goes with the event before it.
        let (own, plugin_events) = {
            let mut rig = lock(&self.rig);
            (std::mem::take(&mut rig.events), rig.plugin_events.drain())
        };
        let mut merged: Vec<(Option<u32>, f64, u64, LeafItem)> = own
            .into_iter()
            .map(|(uid, t, seq, e)| (Some(uid), t, seq, LeafItem::Exec(e)))
            .chain(
                plugin_events
                    .into_iter()
                    .map(|pe| (pe.uid, pe.t, pe.seq, LeafItem::Plugin(pe))),
            )
            .collect();
        merged.sort_by_key(|(_, _, seq, _)| *seq);
        let mut owner_before = merged.iter().find_map(|(u, ..)| *u).unwrap_or(0);
        let mut leaf_events: std::collections::VecDeque<(u32, f64, LeafItem)> = merged
            .into_iter()
            .map(|(u, t, _, item)| {
                let owner = u.unwrap_or(owner_before);
                owner_before = owner;
                (owner, t, item)
            })
            .collect();
        if engine.iter().any(|e| self.tree.marks_step(e)) {
            self.checkpoint_due = true;
        }
        for e in engine {
            let owner = match e {
                EngineEvent::LeafTick { uid, .. } | EngineEvent::Halted { uid } => Some(uid),
                _ => None,
            };
            if let Some(owner) = owner {
                while leaf_events.front().is_some_and(|(u, _, _)| *u == owner) {
                    let Some((_, t, item)) = leaf_events.pop_front() else {
                        break;
                    };
                    let mut event = match item {
                        LeafItem::Exec(e) => e,
                        LeafItem::Plugin(pe) => {
                            sink(RunItem::Plugin(pe));
                            continue;
                        }
                    };
                    if let ExecEvent::ActionStarted {
                        uid,
                        attempt,
                        cycle,
                        ..
                    } = &mut event
                    {
                        // Before its first failure (cycle) a decorator has sent
                        // no counter event.
                        let progress = |of: &HashMap<u32, u32>| {
                            of.get(uid).and_then(|r| {
                                counters
                                    .get(r)
                                    .map(|c| (c.done + 1, c.total))
                                    .or_else(|| self.tree.counter(*r).map(|c| (1, c.total)))
                            })
                        };
                        *attempt = progress(&self.retry_of);
                        *cycle = progress(&self.repeat_of);
                    }
                    sink(RunItem::exec(t, event));
                }
            }
            let event = match e {
                EngineEvent::LeafTick { .. } => continue,
                EngineEvent::Counter { uid, counter } => {
                    counters.insert(uid, counter);
                    ExecEvent::Node(self.tree.describe(&e))
                }
                _ => ExecEvent::Node(self.tree.describe(&e)),
            };
            sink(RunItem::exec(now, event));
        }
        for (_, t, item) in leaf_events {
            match item {
                LeafItem::Exec(e) => sink(RunItem::exec(t, e)),
                LeafItem::Plugin(pe) => sink(RunItem::Plugin(pe)),
            }
        }
    }

    /// A simulated run sleeps between ticks at `watch`'s speed (read each
    /// tick); its ticks and results do not change. A wall-clock run ignores it.
    pub fn watch_at(&mut self, watch: super::WatchSpeed) {
        self.watch = watch;
    }

    /// Runs to completion, to a tick error, or until `stop` is set. Every item
    /// goes to the observers, then to `sink`.
    pub fn run(
        &mut self,
        registry: &Registry,
        stop: &StopHandle,
        sink: &mut dyn FnMut(RunItem),
    ) -> Result<RunSummary, ExecError> {
        self.run_with(registry, stop, None, sink)
    }

    /// As `run`, and when a step's retries are spent `recovery` decides: the
    /// run holds before each staff fallback (the robot holding its last
    /// target) until it does.
    pub fn run_recovering(
        &mut self,
        registry: &Registry,
        stop: &StopHandle,
        recovery: &mut dyn super::recovery::Recovery,
        sink: &mut dyn FnMut(RunItem),
    ) -> Result<RunSummary, ExecError> {
        self.recovery_on = true;
        self.install_hooks();
        let r = self.run_with(registry, stop, Some(recovery), sink);
        self.recovery_on = false;
        self.install_hooks();
        r
    }

    fn run_with(
        &mut self,
        registry: &Registry,
        stop: &StopHandle,
        recovery: Option<&mut dyn super::recovery::Recovery>,
        sink: &mut dyn FnMut(RunItem),
    ) -> Result<RunSummary, ExecError> {
        let observers = std::cell::RefCell::new(std::mem::take(&mut self.observers));
        for o in observers.borrow_mut().iter_mut() {
            o.started(&self.tree);
        }
        let result = {
            let mut tee = |item: RunItem| {
                for o in observers.borrow_mut().iter_mut() {
                    o.item(&item);
                }
                sink(item);
            };
            self.run_observed(registry, stop, recovery, &mut tee, &observers)
        };
        let mut observers = observers.into_inner();
        for o in &mut observers {
            o.finished();
        }
        self.observers = observers;
        result
    }

    /// A breakpoint released in the last tick, said before that tick's events
    /// (the released node runs in it); one that began, said after them.
    fn hold_changes(
        &mut self,
        held_before: &mut Option<u32>,
        sink: &mut dyn FnMut(RunItem),
        after_events: bool,
    ) {
        let held = self.tree.held_at().filter(|u| !self.recovery_hold(*u));
        if held == *held_before {
            return;
        }
        let now = self.clock.now_s();
        let by = self.hooks_by.clone().unwrap_or_default();
        match (*held_before, held) {
            (Some(uid), _) if !after_events => {
                sink(RunItem::exec(
                    now,
                    ExecEvent::BreakpointReleased { uid, by, why: None },
                ));
                *held_before = None;
            }
            (None, Some(uid)) if after_events => {
                let id = self
                    .tree
                    .info(uid)
                    .map(|i| i.id.clone())
                    .unwrap_or_default();
                tracing::info!(uid, %id, %by, "breakpoint: the robot holds");
                sink(RunItem::exec(
                    now,
                    ExecEvent::BreakpointHeld { uid, id, by },
                ));
                *held_before = held;
                self.held_since = now;
            }
            _ => {}
        }
    }

    /// How long a monitor's breakpoint may hold `uid`, and what says so: an
    /// action's budget, or the session's most.
    fn hold_limit(&self, uid: u32) -> (f64, &'static str) {
        let most = self.hold_max.as_secs_f64();
        let budget = self
            .tree
            .info(uid)
            .filter(|i| i.category == Category::Action)
            .map(|i| self.bindings.budget_for(&i.id).as_secs_f64());
        match budget {
            Some(b) if b < most => (b, "the action's budget"),
            _ => (most, "the most [monitor] groot2_hold_s allows"),
        }
    }

    /// A monitor's breakpoint that held as long as it may is let go (and
    /// said): the node ticks from the next tick on.
    fn hold_bound(&mut self, held_before: &mut Option<u32>, sink: &mut dyn FnMut(RunItem)) {
        let (Some(uid), Some(hooks)) = (*held_before, self.monitor_hooks.clone()) else {
            return;
        };
        let now = self.clock.now_s();
        let (limit, what) = self.hold_limit(uid);
        if now - self.held_since < limit {
            return;
        }
        let why = format!("held {limit:.1} s, {what}: the console let go");
        tracing::warn!(uid, "breakpoint released: {why}");
        hooks.release_hold(uid, &why);
        let by = self.hooks_by.clone().unwrap_or_default();
        sink(RunItem::exec(
            now,
            ExecEvent::BreakpointReleased {
                uid,
                by,
                why: Some(why),
            },
        ));
        *held_before = None;
    }

    /// What the monitor's hooks did since the last tick, as events.
    fn hook_notes(&mut self, sink: &mut dyn FnMut(RunItem)) {
        let Some(hooks) = self.monitor_hooks.clone() else {
            return;
        };
        let by = self.hooks_by.clone().unwrap_or_default();
        let now = self.clock.now_s();
        for note in hooks.take_notes() {
            let by = by.clone();
            let event = match note {
                HookNote::Set {
                    uid,
                    id,
                    kind,
                    position,
                    status,
                } => {
                    tracing::info!(uid, %id, ?kind, %status, %by, "hook set");
                    ExecEvent::HookSet {
                        uid,
                        id,
                        kind,
                        position,
                        status,
                        by,
                    }
                }
                HookNote::Removed {
                    uid,
                    id,
                    kind,
                    position,
                    why,
                } => {
                    tracing::info!(uid, %id, ?kind, %by, "hook removed: {why}");
                    ExecEvent::HookRemoved {
                        uid,
                        id,
                        kind,
                        position,
                        why,
                        by,
                    }
                }
                HookNote::Applied {
                    uid,
                    id,
                    kind,
                    status,
                    times,
                } => ExecEvent::HookApplied {
                    uid,
                    id,
                    kind,
                    status,
                    by,
                    times,
                },
            };
            sink(RunItem::exec(now, event));
        }
    }

    /// After a tick: the observers see the tree; while a breakpoint holds, the
    /// robot is sent its last target again.
    fn after_tick(&mut self, observers: &Observers) {
        for o in observers.borrow_mut().iter_mut() {
            o.ticked(&self.tree);
        }
        if self.tree.held() {
            lock(&self.rig).hold_last();
        }
    }

    /// A failure held at a staff fallback: offered to the recovery, and once
    /// it decides, the run goes on with the repaired tree or the staff
    /// fallback. True when the run is to stop.
    fn recovery_step(
        &mut self,
        recovery: &mut dyn super::recovery::Recovery,
        state: &mut Recovering,
        registry: &Registry,
        counters: &mut HashMap<u32, Counter>,
        sink: &mut dyn FnMut(RunItem),
        observers: &Observers,
    ) -> bool {
        let Some(held) = self.tree.held_at().filter(|u| self.recovery_hold(*u)) else {
            return false;
        };
        let now = self.clock.now_s();
        match *state {
            Recovering::No => {
                // A failed step that would end the run is repaired itself; a
                // staff fallback's step is its Fallback.
                let step = if self.staff.is_fatal(held) {
                    Some(held)
                } else {
                    self.tree.info(held).and_then(|i| i.parent)
                };
                let Some(fallback) = step else {
                    return false;
                };
                let images = {
                    let rig = lock(&self.rig);
                    let snap = &rig.snapshot;
                    let mut v = Vec::new();
                    for (phase, obs) in [("before", &snap.before), ("after", &snap.after)] {
                        if let Some(o) = obs {
                            v.extend(super::recovery::ImageRef::of(phase, o));
                        }
                    }
                    v
                };
                let failure = self.history.context(&self.tree, fallback, held, images);
                let file = self.tree.file().to_string();
                let offered = recovery.begin(&failure, &file);
                if offered {
                    tracing::info!(path = %failure.path, "recovery: the robot holds while the plan is repaired");
                    sink(RunItem::exec(now, ExecEvent::RecoveryStarted { failure }));
                    *state = Recovering::Waiting {
                        fallback,
                        staff: held,
                    };
                } else {
                    self.staff.release(held);
                }
                false
            }
            Recovering::Waiting { fallback, staff } => {
                // On the simulated clock nothing else happens meanwhile: wait a
                // little for the decision instead of spinning.
                let wait = if self.time_scale == 0.0 {
                    Duration::from_millis(20)
                } else {
                    Duration::ZERO
                };
                let Some(decision) = recovery.poll(wait) else {
                    return false;
                };
                *state = Recovering::No;
                let at = |t: &Tree, uid| ResumedAt {
                    uid,
                    id: t.info(uid).map(|i| i.id.clone()).unwrap_or_default(),
                    path: t.path(uid),
                };
                // The repaired tree in place, or why the staff fallback runs.
                let swapped = match decision {
                    super::recovery::RecoveryDecision::Stop => return true,
                    super::recovery::RecoveryDecision::Decline { why } => Err(why),
                    super::recovery::RecoveryDecision::Swap { doc, version } => {
                        match self.swap(&doc, fallback, registry) {
                            Ok(resumed) => Ok((doc, version, resumed)),
                            Err(why) => {
                                tracing::warn!("recovery: the repaired tree cannot run: {why}");
                                Err(format!(
                                    "the repaired tree cannot run ({why}): the staff fallback runs"
                                ))
                            }
                        }
                    }
                };
                let resumed = match swapped {
                    Ok((doc, version, resumed)) => {
                        carry_counters(counters, &resumed.uids);
                        for o in observers.borrow_mut().iter_mut() {
                            o.swapped(&doc, &self.tree, &resumed.uids);
                        }
                        ExecEvent::RunResumed {
                            at: at(&self.tree, resumed.first),
                            replaced: Some(fallback),
                            tree: doc.file.clone(),
                            version,
                            nodes: self.node_rows(),
                            note: None,
                        }
                    }
                    Err(note) => {
                        self.staff.release(staff);
                        ExecEvent::RunResumed {
                            at: at(&self.tree, staff),
                            replaced: None,
                            tree: self.tree.file().to_string(),
                            version: 0,
                            nodes: Vec::new(),
                            note: Some(note),
                        }
                    }
                };
                sink(RunItem::exec(now, resumed));
                false
            }
        }
    }

    /// A checkpoint of the tree, when a step ended or a repair went in since
    /// the last one.
    fn checkpoint(&mut self, now: f64, sink: &mut dyn FnMut(RunItem)) {
        if std::mem::take(&mut self.checkpoint_due) {
            sink(RunItem::exec(
                now,
                ExecEvent::Checkpoint {
                    state: self.tree.checkpoint(),
                },
            ));
        }
    }

    /// Builds `doc` (the running tree with the subtree at `fallback` replaced)
    /// on the same robot, clock and plugins, and goes on with it where the old
    /// one stood: the uid it resumes at, and the nodes that kept their state.
    fn swap(
        &mut self,
        doc: &Document,
        fallback: u32,
        registry: &Registry,
    ) -> Result<crate::bt::engine::Resumed, String> {
        let mut factory = ExecFactory {
            config: &self.bindings,
            registry,
            rig: self.rig.clone(),
            seed: self.seed,
            simulated: self.time_scale == 0.0,
            run_id: self.run_id.clone(),
            unsupported: Vec::new(),
            supported: BTreeMap::new(),
            tree_file: doc.file.clone(),
        };
        let (mut tree, _) = build_tree(
            doc,
            &mut factory,
            BuildOptions {
                known_leaves: None,
                clock: Box::new(self.clock.clone()),
            },
        )
        .map_err(|e| e.to_string())?;
        if !factory.unsupported.is_empty() {
            return Err(factory.unsupported.join("; "));
        }
        tree.set_recording(true);
        let resumed = tree
            .resume_from(
                &self.tree,
                crate::bt::engine::Splice {
                    old_target: fallback,
                    new_count: 1,
                },
            )
            .map_err(|e| e.to_string())?;
        self.tree = tree;
        self.checkpoint_due = true;
        self.history.rebase();
        (self.retry_of, self.repeat_of) = nearest_counters(&self.tree);
        self.install_hooks();
        Ok(resumed)
    }

    fn run_observed(
        &mut self,
        registry: &Registry,
        stop: &StopHandle,
        mut recovery: Option<&mut dyn super::recovery::Recovery>,
        sink: &mut dyn FnMut(RunItem),
        observers: &Observers,
    ) -> Result<RunSummary, ExecError> {
        let wall0 = Instant::now();
        let mut driving = Driving::start(stop, self.rig.clone());
        lock(&self.rig).set_interrupt(stop.flag());
        let plugin_events = registry.events().clone();
        let t_start = self.origin.as_secs_f64();
        plugin_events.set_time(t_start);
        // Until the run ends, plugin events wait to be merged with the engine's.
        plugin_events.hold(true);
        let _release = Release(plugin_events.clone());
        self.announce(t_start, sink);
        let mut lp = Loop::new(wall0, self.period, self.time_scale);
        // A continued run: the restored statuses and counters, as events.
        self.forward(&mut lp.counters, sink);
        self.checkpoint_due = false;
        lp.timing.deadline = Instant::now();
        // In real time, a stalled loop must not leave the robot on its last
        // command: the watchdog holds it after two silent periods.
        let watchdog = lp.timing.pace.map(|p| {
            let rig = lock(&self.rig);
            super::watchdog::Watchdog::start(rig.fed.clone(), rig.robot.poster(), p)
        });
        loop {
            if stop.is_stopped() {
                self.halt_for_stop(stop, &mut lp.counters, sink);
                lp.stopped = true;
                break;
            }
            lp.timing.tick_starts(self.clock.now_s(), sink);
            lp.ticks += 1;
            match self.tick(&plugin_events, &mut lp, sink, observers) {
                Ok(s) => lp.status = s,
                Err(e) => {
                    self.tree.halt_tree();
                    lock(&self.rig).safe_stop();
                    driving.completed = true;
                    self.forward(&mut lp.counters, sink);
                    return Err(e.into());
                }
            }
            let was_waiting = matches!(lp.recovering, Recovering::Waiting { .. });
            if let Some(r) = recovery.as_deref_mut() {
                let Loop {
                    recovering,
                    counters,
                    ..
                } = &mut lp;
                if self.recovery_step(r, recovering, registry, counters, sink, observers) {
                    stop.stop();
                    continue;
                }
                // A repair that went in is kept by a checkpoint of the new tree.
                self.checkpoint(self.clock.now_s(), sink);
            }
            let waiting = matches!(lp.recovering, Recovering::Waiting { .. });
            if was_waiting && !waiting {
                // The loop stood while the repair was made: its timing starts again.
                lp.timing.restart();
            }
            if stop.is_stopped() {
                // A stop that came during this tick (a plugin call it abandoned)
                // is handled at the top, even if the tree just completed.
                continue;
            }
            if lp.status.is_completed() {
                break;
            }
            self.wait_for_next_tick(&mut lp.timing, waiting, stop);
        }
        // Stopped, the robot was safe-stopped above; completed, it holds its
        // last target as the tree left it.
        driving.completed = true;
        drop(driving);
        Ok(self.finish(lp, watchdog.as_ref(), sink))
    }

    /// RUN_STARTED, and a monitor that can change results, said before
    /// anything runs.
    fn announce(&self, t_start: f64, sink: &mut dyn FnMut(RunItem)) {
        sink(RunItem::exec(
            t_start,
            ExecEvent::RunStarted {
                tree: self.tree.file().to_string(),
                seed: self.seed,
                robot: self.robot_name.clone(),
                rate_hz: 1.0 / self.period.as_secs_f64(),
                time_scale: self.time_scale,
                nodes: self.node_rows(),
                version: self.version,
                continues: self.continues.clone(),
            },
        ));
        if self.monitor_hooks.is_some() {
            sink(RunItem::exec(
                t_start,
                ExecEvent::MonitorHooks {
                    by: self.hooks_by.clone().unwrap_or_default(),
                    hold_s: self.hold_max.as_secs_f64(),
                },
            ));
        }
    }

    /// The operator's stop: the tree halted, the robot safe-stopped, and how
    /// long that took said.
    fn halt_for_stop(
        &mut self,
        stop: &StopHandle,
        counters: &mut HashMap<u32, Counter>,
        sink: &mut dyn FnMut(RunItem),
    ) {
        self.tree.halt_tree();
        lock(&self.rig).safe_stop();
        self.forward(counters, sink);
        let latency_ms = stop
            .requested_at()
            .map(|t| t.elapsed().as_secs_f64() * 1e3)
            .unwrap_or(0.0);
        tracing::info!(latency_ms, "operator stop: tree halted, robot stopped");
        sink(RunItem::exec(
            self.clock.now_s(),
            ExecEvent::Stopped { latency_ms },
        ));
    }

    /// One tick of the tree at the clock's time, and what came of it as
    /// events (breakpoints, hooks, the tree's and the leaves' events), the
    /// observers told; a checkpoint where a step ended in it.
    fn tick(
        &mut self,
        plugin_events: &crate::plugins::PluginEvents,
        lp: &mut Loop,
        sink: &mut dyn FnMut(RunItem),
        observers: &Observers,
    ) -> Result<Status, TickError> {
        let now = self.clock.now_s();
        plugin_events.set_time(now);
        lock(&self.rig).now_s = now;
        let interrupted = lock(&self.rig).interrupted_calls;
        let result = self.tree.tick_exactly_once();
        self.hold_changes(&mut lp.held_before, sink, false);
        self.hook_notes(sink);
        self.forward(&mut lp.counters, sink);
        self.hold_changes(&mut lp.held_before, sink, true);
        self.hold_bound(&mut lp.held_before, sink);
        self.after_tick(observers);
        // A tick whose plugin call a stop abandoned has no true result to keep.
        if result.is_ok() && lock(&self.rig).interrupted_calls == interrupted {
            self.checkpoint(now, sink);
        }
        result
    }

    /// Until the next tick: on the simulated clock, a period on (watched at
    /// `watch`'s speed); on the wall clock, the next deadline, the clock set
    /// to the scaled time since the start.
    fn wait_for_next_tick(&mut self, timing: &mut Timing, waiting: bool, stop: &StopHandle) {
        match timing.pace {
            // While a repair is made the simulated clock stands still
            // (`poll` waited for it instead).
            None if waiting => {}
            None => {
                self.clock.advance(self.period);
                if let Some(at) = timing.pacer.next(&self.watch, self.period) {
                    sleep_until(at, stop);
                }
            }
            Some(p) => {
                timing.deadline += p;
                sleep_until(timing.deadline, stop);
                let scaled = timing.wall0.elapsed().as_secs_f64() * self.time_scale;
                // Bounded by the time scale's range; saturate rather than panic.
                let scaled = Duration::try_from_secs_f64(scaled).unwrap_or(Duration::MAX);
                self.clock.set(self.origin.saturating_add(scaled));
            }
        }
    }

    /// The run's end, the robot no longer driven: the rig settled, what is
    /// left forwarded, RUN_ENDED said.
    fn finish(
        &mut self,
        mut lp: Loop,
        watchdog: Option<&super::watchdog::Watchdog>,
        sink: &mut dyn FnMut(RunItem),
    ) -> RunSummary {
        let mut rig = lock(&self.rig);
        rig.settle(None);
        let outcomes = std::mem::take(&mut rig.outcomes);
        drop(rig);
        // What the last tick and the settling left, plugins' events included.
        self.forward(&mut lp.counters, sink);
        let loop_stats = lp.timing.stats(watchdog);
        let sim_time_s = self.clock.now_s();
        sink(RunItem::exec(
            sim_time_s,
            ExecEvent::RunEnded {
                status: lp.status,
                stopped: lp.stopped,
                ticks: lp.ticks,
                sim_time_s,
                wall_time_s: lp.timing.wall0.elapsed().as_secs_f64(),
                loop_stats: loop_stats.clone(),
            },
        ));
        RunSummary {
            status: lp.status,
            stopped: lp.stopped,
            ticks: lp.ticks,
            sim_time_s,
            outcomes,
            loop_stats,
        }
    }
}

/// The counters seen above a repair go on in the new tree's uids.
fn carry_counters(counters: &mut HashMap<u32, Counter>, uids: &[(u32, u32)]) {
    let old = std::mem::take(counters);
    for (from, to) in uids {
        if let Some(c) = old.get(from) {
            counters.insert(*to, *c);
        }
    }
}

/// Where a run's loop stands: the breakpoint holding, the recovery, the
/// counters seen, the ticks so far and the last status, and its timing.
struct Loop {
    held_before: Option<u32>,
    recovering: Recovering,
    counters: HashMap<u32, Counter>,
    ticks: u64,
    status: Status,
    stopped: bool,
    timing: Timing,
}

impl Loop {
    fn new(wall0: Instant, period: Duration, time_scale: f64) -> Loop {
        Loop {
            held_before: None,
            recovering: Recovering::No,
            counters: HashMap::new(),
            ticks: 0,
            status: Status::Idle,
            stopped: false,
            timing: Timing::new(wall0, period, time_scale),
        }
    }
}

/// A run's loop timing: its pace on the wall clock (none on the simulated
/// one), the periods measured, and the window of them reported every
/// `LOOP_REPORT`.
struct Timing {
    wall0: Instant,
    period: Duration,
    time_scale: f64,
    /// Wall-clock pacing: the tick deadline advances by period / time_scale.
    pace: Option<Duration>,
    deadline: Instant,
    pacer: super::watch::Pacer,
    periods: Vec<f64>,
    window: Vec<f64>,
    last_start: Option<Instant>,
    last_report: Instant,
}

impl Timing {
    fn new(wall0: Instant, period: Duration, time_scale: f64) -> Timing {
        let pace =
            (time_scale > 0.0).then(|| Duration::from_secs_f64(period.as_secs_f64() / time_scale));
        Timing {
            wall0,
            period,
            time_scale,
            pace,
            deadline: Instant::now(),
            pacer: super::watch::Pacer::new(),
            periods: Vec::new(),
            window: Vec::new(),
            last_start: None,
            last_report: Instant::now(),
        }
    }

    /// A tick starts (the clock at `now`): in real time its period is
    /// measured, and once a `LOOP_REPORT` the loop's timing is said.
    fn tick_starts(&mut self, now: f64, sink: &mut dyn FnMut(RunItem)) {
        let start = Instant::now();
        if let Some(prev) = self.last_start.replace(start) {
            if self.pace.is_some() {
                let p = (start - prev).as_secs_f64();
                self.periods.push(p);
                self.window.push(p);
            }
        }
        if self.pace.is_some()
            && self.last_report.elapsed() >= LOOP_REPORT
            && !self.window.is_empty()
        {
            let nominal = self.period.as_secs_f64() / self.time_scale;
            let s = LoopStats::from_periods(nominal, &self.window);
            sink(RunItem::exec(
                now,
                ExecEvent::Loop {
                    rate_hz: s.rate_hz,
                    jitter_p99_ms: s.jitter_p99_ms,
                    periods: s.periods,
                },
            ));
            self.window.clear();
            self.last_report = Instant::now();
        }
    }

    /// The loop stood (a repair was made): its timing starts again.
    fn restart(&mut self) {
        self.deadline = Instant::now();
        self.last_start = None;
        self.window.clear();
    }

    /// The whole run's loop timing (on the simulated clock, only its period).
    fn stats(&self, watchdog: Option<&super::watchdog::Watchdog>) -> LoopStats {
        let loop_stats = LoopStats::from_periods(
            self.period.as_secs_f64() / self.time_scale.max(f64::MIN_POSITIVE),
            &self.periods,
        );
        if self.pace.is_some() {
            LoopStats {
                watchdog_holds: watchdog.map_or(0, |w| w.holds()),
                ..loop_stats
            }
        } else {
            LoopStats {
                nominal_period_ms: self.period.as_secs_f64() * 1e3,
                ..LoopStats::default()
            }
        }
    }
}

/// The session's robot, created, and what it says of itself (its control
/// rate checked).
fn new_robot(
    config: &Bindings,
    robot_cfg: &super::bindings::Instance,
    registry: &Registry,
    run_id: &str,
    seed: u64,
) -> Result<(Worker<RobotBox>, RobotInfo), ExecError> {
    let budget = Duration::from_secs_f64(config.exec.constructor_s);
    let setup = Setup {
        run: run_id.into(),
        instance: "robot".into(),
        config_json: super::bindings::table_json(&robot_cfg.config).into(),
        seed,
        base_dir: config.base_dir.display().to_string().into(),
    };
    let mut robot = registry.new_robot(&robot_cfg.plugin, setup, budget)?;
    let info_err = |message: String| ExecError::RobotInfo {
        plugin: robot_cfg.plugin.clone(),
        message,
    };
    let info = match robot.call("info", budget, |r| r.info()) {
        Ok(RResult::ROk(i)) => i,
        Ok(RResult::RErr(e)) => return Err(info_err(e.to_string())),
        Err(e) => return Err(info_err(e.to_string())),
    };
    if !RATES_HZ.contains(&info.rate_hz) {
        return Err(info_err(format!(
            "control rate {} Hz is not in [{}, {}]",
            moa_plugin_api::diagnostics::number(info.rate_hz),
            RATES_HZ.start(),
            RATES_HZ.end()
        )));
    }
    Ok((robot, info))
}

/// The bounds the robot's targets are held to: the session's platform spec,
/// else the joint limits the robot declares, else none.
fn edge_of(
    config: &Bindings,
    robot_cfg: &super::bindings::Instance,
    info: &RobotInfo,
) -> Result<Option<super::safety::Edge>, ExecError> {
    let names: Vec<String> = info.joint_names.iter().map(|n| n.to_string()).collect();
    Ok(match &config.exec.platform {
        Some(p) => Some(super::safety::Edge::load(
            &config.base_dir.join(p),
            &names,
            info.rate_hz,
            config.exec.on_limit,
        )?),
        None if !info.joint_bounds.is_empty() => Some(super::safety::Edge::declared(
            &robot_cfg.plugin,
            &info.joint_bounds,
            &names,
            info.rate_hz,
            config.exec.on_limit,
        )?),
        None => None,
    })
}

/// What the leaves of one run share, before any of them is built.
fn new_rig(
    robot: Worker<RobotBox>,
    info: RobotInfo,
    edge: Option<super::safety::Edge>,
    config: &Bindings,
    registry: &Registry,
) -> SharedRig {
    Arc::new(Mutex::new(Rig {
        robot,
        robot_info: info,
        policies: BTreeMap::new(),
        checkers: BTreeMap::new(),
        budgets: Budgets::from(&config.exec),
        snapshot: Snapshot::default(),
        events: Vec::new(),
        plugin_events: registry.events().clone(),
        pending: None,
        outcomes: Vec::new(),
        running_action: None,
        now_s: 0.0,
        stop_flag: None,
        edge,
        last_target: None,
        fed: Arc::default(),
        tap: None,
        interrupted_calls: 0,
        step_done: None,
    }))
}

/// A tree whose actions would drive a robot with no bounds, refused (the
/// staff action drives nothing).
fn refuse_unbounded(
    tree: &Tree,
    doc: &Document,
    robot_cfg: &super::bindings::Instance,
) -> Result<(), ExecError> {
    let driven: Vec<String> = tree
        .infos()
        .iter()
        .filter(|i| i.category == Category::Action && i.id != super::INFORM_STAFF)
        .map(|i| format!("{} ({}:{}:{})", i.id, doc.file, i.span.line, i.span.col))
        .collect();
    if driven.is_empty() {
        return Ok(());
    }
    Err(ExecError::Unbounded {
        robot: robot_cfg.plugin.clone(),
        nodes: driven,
    })
}

/// Each action's nearest RetryUntilSuccessful and Repeat ancestors.
fn nearest_counters(tree: &Tree) -> (HashMap<u32, u32>, HashMap<u32, u32>) {
    let nearest = |id: &str| -> HashMap<u32, u32> {
        tree.infos()
            .iter()
            .filter(|i| i.category == Category::Action)
            .filter_map(|i| {
                let mut p = i.parent;
                while let Some(u) = p {
                    let info = tree.info(u)?;
                    if info.id == id {
                        return Some((i.uid, u));
                    }
                    p = info.parent;
                }
                None
            })
            .collect()
    };
    (nearest("RetryUntilSuccessful"), nearest("Repeat"))
}

/// The run's watchers, lent to the sink and to each tick in turn.
type Observers = std::cell::RefCell<Vec<Box<dyn super::Observer>>>;

/// Sleeps to `deadline` (the last stretch spinning, for a steady period), waking
/// early when a stop is requested.
fn sleep_until(deadline: Instant, stop: &StopHandle) {
    const SPIN: Duration = Duration::from_micros(300);
    loop {
        let now = Instant::now();
        if now >= deadline || stop.is_stopped() {
            return;
        }
        let left = deadline - now;
        if left > SPIN {
            std::thread::sleep((left - SPIN).min(Duration::from_millis(5)));
        } else {
            std::thread::yield_now();
        }
    }
}

trait NowSeconds {
    fn now_s(&self) -> f64;
}

impl NowSeconds for ManualClock {
    fn now_s(&self) -> f64 {
        use crate::bt::engine::Clock;
        self.now().as_secs_f64()
    }
}

/// An event of the leaves' queue: the executor's own or a plugin's.
enum LeafItem {
    Exec(ExecEvent),
    Plugin(crate::plugins::PluginEvent),
}

/// Plugin events go straight to the session again when the run ends, however it ends.
struct Release(Arc<crate::plugins::PluginEvents>);

impl Drop for Release {
    fn drop(&mut self) {
        self.0.hold(false);
    }
}
