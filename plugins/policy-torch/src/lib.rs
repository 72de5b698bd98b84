//! policy-torch: Diffusion Policy from a TorchScript noise-prediction network.
//! The checkpoint is the network (`model`, TorchScript) and its config and
//! normalisation stats (`checkpoint`, JSON: LeRobot's min-max for the state and
//! the action). Each `step` normalises the last `n_obs_steps` states, samples
//! a [horizon, action_dim] trajectory with DDPM or DDIM from seeded noise (the
//! loop here, the network through tch), un-normalises it and returns the
//! `n_action_steps` rows LeRobot executes (from `n_obs_steps − 1` on).

mod checkpoint;
mod sampler;

pub use checkpoint::Checkpoint;
pub use sampler::{Sampling, Schedule, Scheduler};

use moa_plugin_api::abi_stable::std_types::RVec;
use moa_plugin_api::{ActionChunk, ActionRequest, Host, PluginError, Policy, Setup, StepRequest};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Deserialize;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use tch::{CModule, Device, Kind, Tensor};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    /// The TorchScript network, relative to the session config.
    model: PathBuf,
    /// Its config and stats (JSON), relative to the session config.
    checkpoint: PathBuf,
    #[serde(default = "default_scheduler")]
    scheduler: Scheduler,
    /// Denoising steps per chunk (DDIM makes 10 enough).
    #[serde(default = "default_steps")]
    inference_steps: usize,
    /// The robot's joints in the order of the state and action vectors.
    #[serde(default = "default_state")]
    state_joints: Vec<String>,
    /// libtorch's intra-op threads (0: its default).
    #[serde(default)]
    threads: i32,
    /// The most the model file's archive may unpack to, MiB: libtorch inflates
    /// every entry in memory, so a small file can claim gigabytes.
    #[serde(default = "default_max_model_mb")]
    max_model_mb: u64,
}

fn default_max_model_mb() -> u64 {
    DEFAULT_MAX_MODEL_MB
}

/// A Diffusion Policy U-Net is some hundreds of MiB unpacked.
pub const DEFAULT_MAX_MODEL_MB: u64 = 1024;

/// What the TorchScript archive at `model` unpacks to, refused over
/// `max_mb` MiB before libtorch reads it (its entries' sizes as the zip's
/// central directory declares them; libtorch inflates into buffers of exactly
/// those sizes).
pub fn check_archive(model: &Path, max_mb: u64) -> Result<u64, String> {
    let at = model.display();
    let file = std::fs::File::open(model).map_err(|e| format!("{at}: {e}"))?;
    let mut zip = zip::ZipArchive::new(std::io::BufReader::new(file))
        .map_err(|e| format!("{at}: not a TorchScript archive (a zip file): {e}"))?;
    let mut total: u64 = 0;
    for i in 0..zip.len() {
        let entry = zip.by_index_raw(i).map_err(|e| format!("{at}: {e}"))?;
        total = total.saturating_add(entry.size());
    }
    if total > max_mb.saturating_mul(1 << 20) {
        return Err(format!(
            "{at}: the archive unpacks to {:.1} MiB, over max_model_mb = {max_mb} (raise it in the policy's config if the model is that large)",
            total as f64 / f64::from(1 << 20)
        ));
    }
    Ok(total)
}

fn default_scheduler() -> Scheduler {
    Scheduler::Ddim
}
fn default_steps() -> usize {
    10
}
fn default_state() -> Vec<String> {
    moa_plugin_api::aloha_joint_names()
}

/// The network and its checkpoint, ready to sample.
pub struct Model {
    net: CModule,
    pub ck: Checkpoint,
    schedule: Schedule,
}

impl Model {
    /// Loads both files and runs the network once on zeros: a wrong file or a
    /// wrong shape is refused here, in one line, not at the first tick.
    pub fn load(model: &Path, checkpoint: &Path, max_model_mb: u64) -> Result<Model, String> {
        let ck = Checkpoint::load(checkpoint)?;
        if !model.is_file() {
            return Err(format!("{}: no such file", model.display()));
        }
        check_archive(model, max_model_mb)?;
        let mut net = CModule::load_on_device(model, Device::Cpu).map_err(|e| {
            format!(
                "{}: not a TorchScript module: {}",
                model.display(),
                torch_error(&e)
            )
        })?;
        net.set_eval();
        let schedule = Schedule::squared_cosine(ck.num_train_timesteps);
        let m = Model { net, ck, schedule };
        let zeros = vec![0.0f32; m.ck.horizon * m.ck.action_dim];
        let obs = vec![0.0f32; m.ck.n_obs_steps * m.ck.state_dim];
        let out = m
            .eps(&zeros, 0, &obs)
            .map_err(|e| format!("{}: {e}", model.display()))?;
        if out.len() != zeros.len() {
            return Err(format!(
                "{}: the network answered {} values for a [1, {}, {}] sample",
                model.display(),
                out.len(),
                m.ck.horizon,
                m.ck.action_dim
            ));
        }
        Ok(m)
    }

    /// ε for a sample at timestep `t` given the normalised observation window.
    fn eps(&self, sample: &[f32], t: usize, obs: &[f32]) -> Result<Vec<f32>, String> {
        let ck = &self.ck;
        let x = Tensor::from_slice(sample).view([1, ck.horizon as i64, ck.action_dim as i64]);
        let t = Tensor::from_slice(&[t as i64]).to_kind(Kind::Int64);
        let o = Tensor::from_slice(obs).view([1, ck.n_obs_steps as i64, ck.state_dim as i64]);
        let out = tch::no_grad(|| self.net.forward_ts(&[x, t, o])).map_err(|e| torch_error(&e))?;
        if out.size() != [1, ck.horizon as i64, ck.action_dim as i64] {
            return Err(format!(
                "the network answered shape {:?}, expected [1, {}, {}]",
                out.size(),
                ck.horizon,
                ck.action_dim
            ));
        }
        Vec::<f32>::try_from(out.to_kind(Kind::Float).flatten(0, -1)).map_err(|e| e.to_string())
    }

    /// The executed rows (un-normalised, [n_action_steps, action_dim]) for a
    /// window of raw states, sampling from `noise` (called for the first sample
    /// and for each DDPM step with t > 0).
    pub fn sample(
        &self,
        states: &[Vec<f64>],
        kind: Scheduler,
        steps: usize,
        noise: &mut dyn FnMut() -> Vec<f32>,
    ) -> Result<Vec<f64>, String> {
        let ck = &self.ck;
        let obs: Vec<f32> = states.iter().flat_map(|s| ck.normalise_state(s)).collect();
        let sampling = Sampling {
            kind,
            steps,
            clip: ck.clip_sample_range,
        };
        let mut x = noise();
        for t in self.schedule.timesteps(steps) {
            let eps = self.eps(&x, t, &obs)?;
            x = self.schedule.step(sampling, t, &x, &eps, noise);
        }
        let a = ck.action_dim;
        let start = ck.n_obs_steps - 1;
        Ok(x[start * a..(start + ck.n_action_steps) * a]
            .chunks(a)
            .flat_map(|row| ck.unnormalise_action(row))
            .collect())
    }
}

/// libtorch's errors run to a page (the TorchScript stack, C++ frames); the
/// line that says what went wrong is the Python-style exception line.
fn torch_error(e: &tch::TchError) -> String {
    let text = e.to_string();
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    lines
        .iter()
        .find(|l| l.starts_with("RuntimeError:") || l.contains("Error: "))
        .or(lines.first())
        .map(|l| l.to_string())
        .unwrap_or(text)
}

pub struct DiffusionPolicy {
    c: Config,
    model: Model,
    rng: StdRng,
    /// The last `n_obs_steps` states, oldest first.
    window: VecDeque<Vec<f64>>,
    joints: Vec<usize>,
}

/// Standard normal draws (Box–Muller) from the seeded generator.
fn gaussian(rng: &mut StdRng, n: usize) -> Vec<f32> {
    (0..n)
        .map(|_| {
            let u1: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
            let u2: f64 = rng.gen();
            ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
        })
        .collect()
}

impl DiffusionPolicy {
    pub fn new(setup: &Setup, host: Host) -> Result<DiffusionPolicy, PluginError> {
        let invalid = |m: String| {
            PluginError::invalid_config(format!("[{}] of policy-torch: {m}", setup.instance))
        };
        let c: Config =
            serde_json::from_str(&setup.config_json).map_err(|e| invalid(e.to_string()))?;
        if !(1..=1000).contains(&c.inference_steps) {
            return Err(invalid(format!(
                "inference_steps = {}: give 1 to 1000",
                c.inference_steps
            )));
        }
        if !(0..=256).contains(&c.threads) {
            return Err(invalid(format!("threads = {}: give 0 to 256", c.threads)));
        }
        if c.threads > 0 {
            tch::set_num_threads(c.threads);
        }
        let base = Path::new(setup.base_dir.as_str());
        let model = Model::load(
            &base.join(&c.model),
            &base.join(&c.checkpoint),
            c.max_model_mb,
        )
        .map_err(invalid)?;
        if c.inference_steps > model.ck.num_train_timesteps {
            return Err(invalid(format!(
                "inference_steps = {}: the model was trained with {} timesteps",
                c.inference_steps, model.ck.num_train_timesteps
            )));
        }
        if c.state_joints.len() != model.ck.state_dim || model.ck.action_dim != model.ck.state_dim {
            return Err(invalid(format!(
                "state_joints names {} joints; the model's state has {} and its action {}",
                c.state_joints.len(),
                model.ck.state_dim,
                model.ck.action_dim
            )));
        }
        host.info(&format!(
            "policy-torch: {} (horizon {}, {} of it executed, {:?} with {} steps)",
            c.model.display(),
            model.ck.horizon,
            model.ck.n_action_steps,
            c.scheduler,
            c.inference_steps
        ));
        Ok(DiffusionPolicy {
            rng: StdRng::seed_from_u64(setup.seed),
            c,
            model,
            window: VecDeque::new(),
            joints: Vec::new(),
        })
    }
}

impl Policy for DiffusionPolicy {
    fn start(&mut self, request: &ActionRequest) -> Result<(), PluginError> {
        self.joints = request
            .robot
            .joint_indices(&self.c.state_joints)
            .map_err(|e| PluginError::invalid_config(format!("state_joints: {e}")))?;
        self.window.clear();
        Ok(())
    }

    fn step(&mut self, request: &StepRequest) -> Result<ActionChunk, PluginError> {
        let obs = &request.observation;
        let state: Vec<f64> = self.joints.iter().map(|&i| obs.joints[i]).collect();
        let n = self.model.ck.n_obs_steps;
        // LeRobot fills the first window with copies of the first state.
        while self.window.len() < n.saturating_sub(1) {
            self.window.push_back(state.clone());
        }
        self.window.push_back(state);
        while self.window.len() > n {
            self.window.pop_front();
        }
        let states: Vec<Vec<f64>> = self.window.iter().cloned().collect();
        let size = self.model.ck.horizon * self.model.ck.action_dim;
        let rng = &mut self.rng;
        let rows = self
            .model
            .sample(
                &states,
                self.c.scheduler,
                self.c.inference_steps,
                &mut || gaussian(rng, size),
            )
            .map_err(|e| PluginError::backend(format!("policy-torch: {e}")))?;
        let dof = obs.joints.len();
        let a = self.model.ck.action_dim;
        let mut targets = Vec::with_capacity(rows.len() / a * dof);
        for row in rows.chunks(a) {
            let mut full = obs.joints.to_vec();
            for (k, &j) in self.joints.iter().enumerate() {
                full[j] = row[k];
            }
            targets.extend(full);
        }
        Ok(ActionChunk {
            horizon: self.model.ck.n_action_steps as u32,
            dof: dof as u32,
            targets: RVec::from(targets),
            done: false,
        })
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        self.window.clear();
        Ok(())
    }
}

moa_plugin_api::export_plugin! {
    name: "policy-torch",
    description: "Diffusion Policy: a TorchScript noise network through libtorch, DDPM/DDIM sampling in Rust",
    config_example: r#"[policies.dp]
plugin = "policy-torch"
config = { model = "dp.pt", checkpoint = "dp.json", scheduler = "ddim", inference_steps = 10 }"#,
    policy: DiffusionPolicy::new,
}

#[cfg(test)]
mod tests;
