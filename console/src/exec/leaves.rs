//! The leaves of an executed tree: an action node runs its policy's control loop
//! one period per tick, a condition node asks its checker about the observations
//! around the last action, InformStaffProblem alerts the operator.

use super::bindings::{table_json, Bindings, OnBudget};
use super::chunking::{Adopted, ChunkPlan, Chunker, Execution};
use super::events::{ActionEnd, ExecEvent};
use super::rig::{lock, CommandError, Pending, Rig, SharedRig, Snapshot, StepInFlight};
use super::safety::Finding;
use crate::bt::engine::{Leaf, LeafCtx, LeafError, LeafFactory, LeafSpec, Status};
use crate::bt::schema::LeafKind;
use crate::plugins::Registry;
use moa_plugin_api::abi_stable::std_types::{RString, RVec, Tuple2};
use moa_plugin_api::{ActionChunk, ActionRequest, CheckRequest, Pair, Setup, StepRequest, Verdict};
use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

/// The action ID the console handles itself: raise an operator alert, succeed.
pub const INFORM_STAFF: &str = "InformStaffProblem";

fn resolve_ports(ports: &[String], ctx: &LeafCtx<'_>) -> RVec<Pair> {
    ports
        .iter()
        .filter_map(|k| {
            ctx.input(k)
                .map(|v| Tuple2(RString::from(k.as_str()), RString::from(v)))
        })
        .collect()
}

struct Active {
    t0: Duration,
    before: moa_plugin_api::Observation,
    chunker: Chunker,
    /// The step asked for, and the step whose observation it was planned from.
    asked: Option<StepInFlight>,
    asked_at: u64,
    /// Open loop: a chunk that came before it was needed.
    ready: Option<(u64, ActionChunk)>,
    /// Control periods since the start; rows sent and periods held.
    step: u64,
    held: u64,
    /// Holding since this step, waiting for a late chunk.
    late_since: Option<u64>,
    /// Targets the robot edge changed, and the joints already reported.
    clamps: u64,
    clamped: BTreeSet<String>,
    /// No chunk adopted yet: the first is waited for, the robot at rest.
    first: bool,
}

pub struct PolicyLeaf {
    uid: u32,
    id: String,
    name: String,
    policy: String,
    instruction: String,
    params_json: String,
    ports: Vec<String>,
    budget: Duration,
    on_budget: OnBudget,
    plan: ChunkPlan,
    /// On a simulated clock: a chunk is waited for when it is needed, so a run
    /// does not depend on how fast the machine thinks.
    simulated: bool,
    rig: SharedRig,
    active: Option<Active>,
}

/// What a control period ended in, besides running on.
enum Ended {
    Done,
    Fault(String),
    Refused(String),
}

impl PolicyLeaf {
    fn t(now: Duration) -> f64 {
        now.as_secs_f64()
    }

    /// Takes the chunk asked for when it has come, or waits for it when it is
    /// needed now and waiting is the rule here.
    fn collect(&self, rig: &mut Rig, a: &mut Active) -> Result<(), String> {
        if a.asked.is_some() {
            let needed = a.chunker.needs(a.step, a.asked_at);
            let wait = needed && (self.simulated || self.plan.prefetch_rows == 0 || a.first);
            if let Some(chunk) = rig.policy_collect(self.uid, &self.policy, &mut a.asked, wait)? {
                if self.plan.execution == Execution::OpenLoop && !needed {
                    a.ready = Some((a.asked_at, chunk));
                } else {
                    self.adopt(a, a.asked_at, chunk);
                }
            }
        }
        if a.chunker.needs(a.step, a.asked_at) {
            if let Some((at, chunk)) = a.ready.take() {
                self.adopt(a, at, chunk);
            }
        }
        Ok(())
    }

    fn adopt(&self, a: &mut Active, at: u64, chunk: ActionChunk) {
        match a.chunker.adopt(at, a.step, chunk) {
            Adopted::Yes { .. } => a.first = false,
            Adopted::Stale => tracing::warn!(
                uid = self.uid,
                policy = %self.policy,
                "a chunk came {} periods late, after all its rows: dropped",
                a.step - at
            ),
        }
    }

    /// Asks for the next chunk when it is due and none is out.
    fn ask(&self, rig: &mut Rig, a: &mut Active) -> Result<Option<Ended>, LeafError> {
        if a.asked.is_some() || a.ready.is_some() || !a.chunker.wants(a.step) {
            return Ok(None);
        }
        let observation = rig.observe()?;
        let playing = a.chunker.covers(a.step);
        let request = StepRequest {
            observation,
            rows_executed: a.step,
            prefetch: playing,
        };
        match rig.policy_submit(self.uid, &self.policy, request) {
            Ok(f) => {
                a.asked = Some(f);
                a.asked_at = a.step;
                Ok(None)
            }
            Err(e) => Ok(Some(Ended::Fault(format!(
                "policy '{}' step: {e}",
                self.policy
            )))),
        }
    }

    /// One control period: collect or ask for chunks, one row (or a hold) to
    /// the robot.
    fn control_step(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        let Some(mut a) = self.active.take() else {
            return Err(LeafError::new("ticked while not started"));
        };
        if ctx.now().saturating_sub(a.t0) >= self.budget {
            self.active = Some(a);
            let status = match self.on_budget {
                OnBudget::Verify => Status::Success,
                OnBudget::Fail => Status::Failure,
            };
            return self.finish(ctx, status, ActionEnd::Budget);
        }
        let rig_handle = self.rig.clone();
        let mut rig = lock(&rig_handle);
        let t = Self::t(ctx.now());
        let ended = self.period(&mut rig, &mut a, t);
        drop(rig);
        self.active = Some(a);
        match ended {
            Ok(None) => Ok(Status::Running),
            Ok(Some(Ended::Done)) => self.finish(ctx, Status::Success, ActionEnd::Done),
            Ok(Some(Ended::Fault(e))) => {
                let mut rig = lock(&self.rig);
                if rig.stopping() {
                    // The stop cut a call short: not a fault of the policy's,
                    // and the action is neither done nor failed. The tree is
                    // halted before the next tick, which ends it as halted.
                    return Ok(Status::Running);
                }
                rig.fault(self.uid, t, e);
                drop(rig);
                self.finish(ctx, Status::Failure, ActionEnd::Fault)
            }
            Ok(Some(Ended::Refused(reason))) => {
                let mut rig = lock(&self.rig);
                rig.emit(
                    self.uid,
                    t,
                    ExecEvent::Refused {
                        uid: self.uid,
                        id: self.id.clone(),
                        reason,
                    },
                );
                drop(rig);
                self.finish(ctx, Status::Failure, ActionEnd::Refused)
            }
            Err(e) => Err(e),
        }
    }

    fn period(&self, rig: &mut Rig, a: &mut Active, t: f64) -> Result<Option<Ended>, LeafError> {
        let fault = |e: String| {
            Ok(Some(Ended::Fault(format!(
                "policy '{}' step: {e}",
                self.policy
            ))))
        };
        if let Err(e) = self.collect(rig, a) {
            return fault(e);
        }
        if let Some(ended) = self.ask(rig, a)? {
            return Ok(Some(ended));
        }
        // What was just asked may be needed now.
        if let Err(e) = self.collect(rig, a) {
            return fault(e);
        }
        if a.chunker.finished(a.step) {
            return Ok(Some(Ended::Done));
        }
        let target = match a.chunker.target(a.step) {
            Ok(t) => t,
            Err(e) => return Ok(Some(Ended::Refused(e.to_string()))),
        };
        match target {
            Some(row) => match rig.command(row) {
                Ok(found) => {
                    for f in found {
                        a.clamps = a.clamps.saturating_add(1);
                        tracing::warn!(uid = self.uid, "robot edge: {f}");
                        let Finding::Clamped {
                            joint,
                            wanted,
                            sent,
                            why,
                        } = f;
                        if a.clamped.insert(joint.clone()) {
                            rig.emit(
                                self.uid,
                                t,
                                ExecEvent::Clamped {
                                    uid: self.uid,
                                    joint,
                                    wanted,
                                    sent,
                                    why: why.to_string(),
                                },
                            );
                        }
                    }
                    if let Some(since) = a.late_since.take() {
                        rig.emit(
                            self.uid,
                            t,
                            ExecEvent::PolicyLate {
                                uid: self.uid,
                                policy: self.policy.clone(),
                                held: a.step - since,
                            },
                        );
                    }
                }
                Err(CommandError::Refused(r)) => return Ok(Some(Ended::Refused(r.to_string()))),
                Err(CommandError::Robot(e)) => return Err(e),
            },
            None => {
                // The chunk is late: the robot holds its last target, and the
                // period is counted, never skipped.
                rig.hold(&a.before.joints)?;
                a.held = a.held.saturating_add(1);
                a.late_since.get_or_insert(a.step);
            }
        }
        a.step += 1;
        if a.chunker.finished(a.step) {
            return Ok(Some(Ended::Done));
        }
        Ok(None)
    }

    fn finish(
        &mut self,
        ctx: &mut LeafCtx<'_>,
        status: Status,
        end: ActionEnd,
    ) -> Result<Status, LeafError> {
        let Some(a) = self.active.take() else {
            return Ok(status);
        };
        let mut rig = lock(&self.rig);
        rig.running_action = None;
        let t = Self::t(ctx.now());
        if matches!(end, ActionEnd::Fault | ActionEnd::Refused) {
            // The robot holds first: the policy's stop may hang.
            rig.safe_stop();
        }
        drop(a.asked);
        if let Err(e) = rig.policy_stop(self.uid, &self.policy) {
            rig.fault(self.uid, t, format!("policy '{}' stop: {e}", self.policy));
        }
        let after = rig.observe()?;
        rig.snapshot = Snapshot {
            before: Some(a.before),
            after: Some(after),
        };
        let duration_s = ctx.now().saturating_sub(a.t0).as_secs_f64();
        rig.settle(None);
        rig.pending = Some(Pending {
            uid: self.uid,
            action_id: self.id.clone(),
            policy: self.policy.clone(),
            status,
            end,
            duration_s,
            t,
        });
        rig.emit(
            self.uid,
            t,
            ExecEvent::ActionEnded {
                uid: self.uid,
                id: self.id.clone(),
                policy: self.policy.clone(),
                status,
                end,
                steps: a.step,
                duration_s,
                held: a.held,
                clamps: a.clamps,
            },
        );
        Ok(status)
    }
}

impl PolicyLeaf {
    /// An ended action is said at once (`STEP_DONE`), unless a stop cut it
    /// short: then it neither finished nor failed, and starts again on resume.
    fn said(&self, ctx: &LeafCtx<'_>, r: Result<Status, LeafError>) -> Result<Status, LeafError> {
        if let Ok(status @ (Status::Success | Status::Failure)) = r {
            let hook = {
                let rig = lock(&self.rig);
                rig.step_done.clone().filter(|_| !rig.stopping())
            };
            if let Some(hook) = hook {
                hook(
                    Self::t(ctx.now()),
                    ExecEvent::StepDone {
                        uid: self.uid,
                        id: self.id.clone(),
                        status,
                    },
                );
            }
        }
        r
    }

    fn begin(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        let t = Self::t(ctx.now());
        let ports = resolve_ports(&self.ports, ctx);
        let mut rig = lock(&self.rig);
        if rig.stopping() {
            // An operator stop is on its way: nothing new starts; the tree is
            // halted before the next tick.
            return Ok(Status::Running);
        }
        if let Some(other) = rig.running_action.filter(|u| *u != self.uid) {
            return Err(LeafError::new(format!(
                "action uid {other} is still running; one robot runs one action at a time (parallel actions are not supported)"
            )));
        }
        rig.settle(None);
        let before = rig.observe()?;
        if rig.last_target.is_none() {
            rig.last_target = Some(before.joints.to_vec());
        }
        let request = ActionRequest {
            action_id: self.id.as_str().into(),
            node_name: self.name.as_str().into(),
            instruction: self.instruction.as_str().into(),
            ports,
            params_json: self.params_json.as_str().into(),
            robot: rig.robot_info.clone(),
        };
        rig.emit(
            self.uid,
            t,
            ExecEvent::ActionStarted {
                uid: self.uid,
                id: self.id.clone(),
                name: self.name.clone(),
                policy: self.policy.clone(),
                attempt: None,
                cycle: None,
                budget_s: self.budget.as_secs_f64(),
                instruction: self.instruction.clone(),
            },
        );
        if let Err(e) = rig.policy_start(self.uid, &self.policy, request) {
            rig.fault(self.uid, t, format!("policy '{}' start: {e}", self.policy));
            rig.emit(
                self.uid,
                t,
                ExecEvent::ActionEnded {
                    uid: self.uid,
                    id: self.id.clone(),
                    policy: self.policy.clone(),
                    status: Status::Failure,
                    end: ActionEnd::Fault,
                    steps: 0,
                    duration_s: 0.0,
                    held: 0,
                    clamps: 0,
                },
            );
            rig.pending = Some(Pending {
                uid: self.uid,
                action_id: self.id.clone(),
                policy: self.policy.clone(),
                status: Status::Failure,
                end: ActionEnd::Fault,
                duration_s: 0.0,
                t,
            });
            return Ok(Status::Failure);
        }
        rig.running_action = Some(self.uid);
        drop(rig);
        self.active = Some(Active {
            t0: ctx.now(),
            before,
            chunker: Chunker::new(self.plan),
            asked: None,
            asked_at: 0,
            ready: None,
            step: 0,
            held: 0,
            late_since: None,
            clamps: 0,
            clamped: BTreeSet::new(),
            first: true,
        });
        self.control_step(ctx)
    }
}

impl Leaf for PolicyLeaf {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        let r = self.begin(ctx);
        self.said(ctx, r)
    }

    fn tick(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        let r = self.control_step(ctx);
        self.said(ctx, r)
    }

    fn halt(&mut self, ctx: &mut LeafCtx<'_>) {
        let Some(a) = self.active.take() else {
            return;
        };
        let t = Self::t(ctx.now());
        let mut rig = lock(&self.rig);
        rig.running_action = None;
        // The robot first: a safe stop must not wait on a policy that hangs.
        rig.safe_stop();
        drop(a.asked);
        if let Err(e) = rig.policy_stop(self.uid, &self.policy) {
            tracing::error!(uid = self.uid, "policy stop during halt: {e}");
        }
        // A halted attempt says nothing about the policy: it is not recorded.
        let duration_s = ctx.now().saturating_sub(a.t0).as_secs_f64();
        rig.emit(
            self.uid,
            t,
            ExecEvent::ActionEnded {
                uid: self.uid,
                id: self.id.clone(),
                policy: self.policy.clone(),
                status: Status::Idle,
                end: ActionEnd::Halted,
                steps: a.step,
                duration_s,
                held: a.held,
                clamps: a.clamps,
            },
        );
    }
}

pub struct CheckerLeaf {
    uid: u32,
    id: String,
    name: String,
    checker: String,
    ports: Vec<String>,
    rig: SharedRig,
}

impl Leaf for CheckerLeaf {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        let t = ctx.now().as_secs_f64();
        let ports = resolve_ports(&self.ports, ctx);
        let mut rig = lock(&self.rig);
        if rig.stopping() {
            // An operator stop is on its way: no verdict is made up (a false
            // FAILURE would count against the step and have it done again when
            // the run goes on); the tree is halted before the next tick.
            return Ok(Status::Running);
        }
        let (before, after, action_between) = match (&rig.snapshot.before, &rig.snapshot.after) {
            (Some(b), Some(a)) => (b.clone(), a.clone(), true),
            _ => {
                let now = rig.observe()?;
                (now.clone(), now, false)
            }
        };
        let request = CheckRequest {
            predicate_id: self.id.as_str().into(),
            node_name: self.name.as_str().into(),
            ports,
            before,
            after,
            action_between,
        };
        let (verdict, reason) = match rig.check(self.uid, &self.checker, request) {
            Ok(reply) => (reply.verdict, reply.reason.to_string()),
            // A call the stop abandoned has no verdict either (its instance is
            // reported abandoned).
            Err(_) if rig.stopping() => return Ok(Status::Running),
            Err(e) => {
                rig.fault(
                    self.uid,
                    t,
                    format!("checker '{}' check: {e}", self.checker),
                );
                (Verdict::Uncertain, format!("checker failed: {e}"))
            }
        };
        // The paper's bounded error: what cannot be confirmed did not happen.
        let status = if moa_plugin_api::rules::condition_succeeds(verdict) {
            Status::Success
        } else {
            Status::Failure
        };
        if rig.pending.is_some() {
            rig.settle(Some((&self.id, verdict == Verdict::Holds)));
        }
        rig.emit(
            self.uid,
            t,
            ExecEvent::Verdict {
                uid: self.uid,
                id: self.id.clone(),
                checker: self.checker.clone(),
                verdict: verdict.into(),
                reason,
                status,
            },
        );
        Ok(status)
    }

    fn tick(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        self.start(ctx)
    }

    fn halt(&mut self, _ctx: &mut LeafCtx<'_>) {}
}

pub struct AlertLeaf {
    uid: u32,
    name: String,
    rig: SharedRig,
}

impl Leaf for AlertLeaf {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        let mut rig = lock(&self.rig);
        if rig.stopping() {
            return Ok(Status::Running);
        }
        rig.settle(None);
        rig.emit(
            self.uid,
            ctx.now().as_secs_f64(),
            ExecEvent::OperatorAlert {
                uid: self.uid,
                name: self.name.clone(),
            },
        );
        Ok(Status::Success)
    }

    fn tick(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        self.start(ctx)
    }

    fn halt(&mut self, _ctx: &mut LeafCtx<'_>) {}
}

/// Creates leaves from the session config; a policy or checker instance is
/// constructed the first time a node needs it.
pub struct ExecFactory<'a> {
    pub config: &'a Bindings,
    pub registry: &'a Registry,
    pub rig: SharedRig,
    pub seed: u64,
    /// The run is on a simulated clock (time_scale 0).
    pub simulated: bool,
    /// The run's id, given to every constructor (`Setup::run`).
    pub run_id: String,
    /// Preflight: one line per node no bound plugin can run.
    pub unsupported: Vec<String>,
    /// What each (instance, ID) answered, asked once.
    pub supported: BTreeMap<(String, String), Result<(), String>>,
    /// The tree's file, for the preflight lines.
    pub tree_file: String,
}

impl ExecFactory<'_> {
    /// Asks the instance once per ID whether it can serve the node, and notes
    /// a refusal with the node's place.
    fn preflight(&mut self, spec: &LeafSpec<'_>, kind: &str, instance: &str) {
        let key = (format!("{kind} {instance}"), spec.id.to_string());
        let answer = match self.supported.get(&key) {
            Some(a) => a.clone(),
            None => {
                let mut rig = lock(&self.rig);
                let a = if kind == "policy" {
                    rig.policy_supports(instance, spec.id)
                } else {
                    rig.checker_supports(instance, spec.id)
                };
                drop(rig);
                self.supported.insert(key, a.clone());
                a
            }
        };
        if let Err(why) = answer {
            let plugin = match kind {
                "policy" => self.config.policies.get(instance),
                _ => self.config.checkers.get(instance),
            }
            .map(|i| i.plugin.as_str())
            .unwrap_or("?");
            let does = if kind == "policy" { "run" } else { "judge" };
            self.unsupported.push(format!(
                "{}:{}:{}: {}: {kind} '{instance}' ({plugin}) cannot {does} it: {why}",
                self.tree_file, spec.span.line, spec.span.col, spec.id
            ));
        }
    }

    fn setup(&self, instance: &str, table: &toml::Table) -> Setup {
        Setup {
            run: self.run_id.as_str().into(),
            instance: instance.into(),
            config_json: table_json(table).into(),
            seed: self.seed,
            base_dir: self.config.base_dir.display().to_string().into(),
        }
    }

    fn ensure_policy(&mut self, name: &str) -> Result<(), LeafError> {
        if lock(&self.rig).policies.contains_key(name) {
            return Ok(());
        }
        let inst = self.config.policies.get(name).ok_or_else(|| {
            LeafError::new(format!(
                "policy '{name}' is not defined in {}",
                self.config.file
            ))
        })?;
        let budget = Duration::from_secs_f64(self.config.exec.constructor_s);
        let w = self
            .registry
            .new_policy(&inst.plugin, self.setup(name, &inst.config), budget)
            .map_err(|e| LeafError::new(e.to_string()))?;
        lock(&self.rig).policies.insert(name.to_string(), w);
        Ok(())
    }

    fn ensure_checker(&mut self, name: &str) -> Result<(), LeafError> {
        if lock(&self.rig).checkers.contains_key(name) {
            return Ok(());
        }
        let inst = self.config.checkers.get(name).ok_or_else(|| {
            LeafError::new(format!(
                "checker '{name}' is not defined in {}",
                self.config.file
            ))
        })?;
        let budget = Duration::from_secs_f64(self.config.exec.constructor_s);
        let w = self
            .registry
            .new_checker(&inst.plugin, self.setup(name, &inst.config), budget)
            .map_err(|e| LeafError::new(e.to_string()))?;
        lock(&self.rig).checkers.insert(name.to_string(), w);
        Ok(())
    }
}

impl LeafFactory for ExecFactory<'_> {
    fn create(&mut self, spec: &LeafSpec<'_>) -> Result<Box<dyn Leaf>, LeafError> {
        let ports: Vec<String> = spec.ports.iter().map(|(k, _)| k.clone()).collect();
        let name = spec.display_name().to_string();
        let file = &self.config.file;
        match spec.kind {
            LeafKind::Action => {
                let bound = self.config.policy_for(spec.id);
                if spec.id == INFORM_STAFF && !self.config.actions.contains_key(spec.id) {
                    return Ok(Box::new(AlertLeaf {
                        uid: spec.uid,
                        name,
                        rig: self.rig.clone(),
                    }));
                }
                let Some((policy, binding)) = bound else {
                    return Err(LeafError::new(format!(
                        "no policy for action {}: add [actions.{}] policy = \"...\" (or default_policy) to {file}",
                        spec.id, spec.id
                    )));
                };
                let policy = policy.to_string();
                self.ensure_policy(&policy)?;
                self.preflight(spec, "policy", &policy);
                Ok(Box::new(PolicyLeaf {
                    uid: spec.uid,
                    id: spec.id.to_string(),
                    instruction: binding
                        .and_then(|b| b.instruction.clone())
                        .unwrap_or_else(|| name.clone()),
                    name,
                    params_json: binding
                        .map(|b| table_json(&b.params))
                        .unwrap_or_else(|| "{}".into()),
                    policy,
                    ports,
                    budget: self.config.budget_for(spec.id),
                    on_budget: self.config.exec.on_budget,
                    plan: self.config.chunk_plan_for(spec.id),
                    simulated: self.simulated,
                    rig: self.rig.clone(),
                    active: None,
                }))
            }
            LeafKind::Condition => {
                let Some(checker) = self.config.checker_for(spec.id) else {
                    return Err(LeafError::new(format!(
                        "no checker for condition {}: add [conditions.{}] checker = \"...\" (or default_checker) to {file}",
                        spec.id, spec.id
                    )));
                };
                let checker = checker.to_string();
                self.ensure_checker(&checker)?;
                self.preflight(spec, "checker", &checker);
                Ok(Box::new(CheckerLeaf {
                    uid: spec.uid,
                    id: spec.id.to_string(),
                    name,
                    checker,
                    ports,
                    rig: self.rig.clone(),
                }))
            }
        }
    }
}
