//! The leaves of an executed tree: an action node runs its policy's control loop
//! one period per tick, a condition node asks its checker about the observations
//! around the last action, InformStaffProblem alerts the operator.

use super::config::{table_json, OnBudget, SessionConfig};
use super::events::{ActionEnd, ExecEvent};
use super::rig::{lock, Pending, SharedRig, Snapshot};
use crate::bt::engine::{Leaf, LeafCtx, LeafError, LeafFactory, LeafSpec, Status};
use crate::bt::schema::LeafKind;
use crate::plugins::Registry;
use moa_plugin_api::abi_stable::std_types::{RString, RVec, Tuple2};
use moa_plugin_api::{ActionChunk, ActionRequest, CheckRequest, Pair, Setup, Verdict};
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
    chunk: Option<ActionChunk>,
    row: usize,
    steps: u64,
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
    rig: SharedRig,
    active: Option<Active>,
}

impl PolicyLeaf {
    fn t(now: Duration) -> f64 {
        now.as_secs_f64()
    }

    /// One control period: a new chunk when the last is used up, one row to the robot.
    fn control_step(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        let Some(a) = self.active.as_mut() else {
            return Err(LeafError("ticked while not started".into()));
        };
        if ctx.now.saturating_sub(a.t0) >= self.budget {
            let status = match self.on_budget {
                OnBudget::Verify => Status::Success,
                OnBudget::Fail => Status::Failure,
            };
            return self.finish(ctx, status, ActionEnd::Budget);
        }
        let mut rig = lock(&self.rig);
        if a.chunk.is_none() {
            let obs = rig.observe()?;
            match rig.policy_step(self.uid, &self.policy, obs) {
                Ok(c) => {
                    a.chunk = Some(c);
                    a.row = 0;
                }
                Err(e) => {
                    rig.fault(
                        self.uid,
                        Self::t(ctx.now),
                        format!("policy '{}' step: {e}", self.policy),
                    );
                    drop(rig);
                    return self.finish(ctx, Status::Failure, ActionEnd::Fault);
                }
            }
        }
        let chunk = a.chunk.as_ref().expect("a chunk was just set");
        let row = chunk.row(a.row).to_vec();
        let horizon = chunk.horizon as usize;
        let done = chunk.done;
        rig.command(row)?;
        a.row += 1;
        a.steps += 1;
        if a.row == horizon {
            a.chunk = None;
            if done {
                drop(rig);
                return self.finish(ctx, Status::Success, ActionEnd::Done);
            }
        }
        Ok(Status::Running)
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
        let t = Self::t(ctx.now);
        if let Err(e) = rig.policy_stop(self.uid, &self.policy) {
            rig.fault(self.uid, t, format!("policy '{}' stop: {e}", self.policy));
        }
        let after = rig.observe()?;
        rig.snapshot = Snapshot {
            before: Some(a.before),
            after: Some(after),
        };
        let duration_s = ctx.now.saturating_sub(a.t0).as_secs_f64();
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
                steps: a.steps,
                duration_s,
            },
        );
        Ok(status)
    }
}

impl Leaf for PolicyLeaf {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        let t = Self::t(ctx.now);
        let ports = resolve_ports(&self.ports, ctx);
        let mut rig = lock(&self.rig);
        if rig.stopping() {
            // An operator stop is on its way: nothing new starts; the tree is
            // halted before the next tick.
            return Ok(Status::Running);
        }
        if let Some(other) = rig.running_action.filter(|u| *u != self.uid) {
            return Err(LeafError(format!(
                "action uid {other} is still running; one robot runs one action at a time (parallel actions are not supported)"
            )));
        }
        rig.settle(None);
        let before = rig.observe()?;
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
            t0: ctx.now,
            before,
            chunk: None,
            row: 0,
            steps: 0,
        });
        self.control_step(ctx)
    }

    fn tick(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
        self.control_step(ctx)
    }

    fn halt(&mut self, ctx: &mut LeafCtx<'_>) {
        let Some(a) = self.active.take() else {
            return;
        };
        let t = Self::t(ctx.now);
        let mut rig = lock(&self.rig);
        rig.running_action = None;
        if let Err(e) = rig.policy_stop(self.uid, &self.policy) {
            tracing::error!(uid = self.uid, "policy stop during halt: {e}");
        }
        rig.safe_stop();
        // A halted attempt says nothing about the policy: it is not recorded.
        let duration_s = ctx.now.saturating_sub(a.t0).as_secs_f64();
        rig.emit(
            self.uid,
            t,
            ExecEvent::ActionEnded {
                uid: self.uid,
                id: self.id.clone(),
                policy: self.policy.clone(),
                status: Status::Idle,
                end: ActionEnd::Halted,
                steps: a.steps,
                duration_s,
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
        let t = ctx.now.as_secs_f64();
        let ports = resolve_ports(&self.ports, ctx);
        let mut rig = lock(&self.rig);
        if rig.stopping() {
            return Ok(Status::Failure);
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
            ctx.now.as_secs_f64(),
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
    pub config: &'a SessionConfig,
    pub registry: &'a Registry,
    pub rig: SharedRig,
    pub seed: u64,
}

impl ExecFactory<'_> {
    fn setup(&self, instance: &str, table: &toml::Table) -> Setup {
        Setup {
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
            LeafError(format!(
                "policy '{name}' is not defined in {}",
                self.config.file
            ))
        })?;
        let budget = Duration::from_secs_f64(self.config.exec.constructor_s);
        let w = self
            .registry
            .new_policy(&inst.plugin, self.setup(name, &inst.config), budget)
            .map_err(|e| LeafError(e.to_string()))?;
        lock(&self.rig).policies.insert(name.to_string(), w);
        Ok(())
    }

    fn ensure_checker(&mut self, name: &str) -> Result<(), LeafError> {
        if lock(&self.rig).checkers.contains_key(name) {
            return Ok(());
        }
        let inst = self.config.checkers.get(name).ok_or_else(|| {
            LeafError(format!(
                "checker '{name}' is not defined in {}",
                self.config.file
            ))
        })?;
        let budget = Duration::from_secs_f64(self.config.exec.constructor_s);
        let w = self
            .registry
            .new_checker(&inst.plugin, self.setup(name, &inst.config), budget)
            .map_err(|e| LeafError(e.to_string()))?;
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
                    return Err(LeafError(format!(
                        "no policy for action {}: add [actions.{}] policy = \"...\" (or default_policy) to {file}",
                        spec.id, spec.id
                    )));
                };
                let policy = policy.to_string();
                self.ensure_policy(&policy)?;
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
                    rig: self.rig.clone(),
                    active: None,
                }))
            }
            LeafKind::Condition => {
                let Some(checker) = self.config.checker_for(spec.id) else {
                    return Err(LeafError(format!(
                        "no checker for condition {}: add [conditions.{}] checker = \"...\" (or default_checker) to {file}",
                        spec.id, spec.id
                    )));
                };
                let checker = checker.to_string();
                self.ensure_checker(&checker)?;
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
