//! policy-openpi: π0 / π0.5 (or any openpi policy) behind openpi's websocket
//! policy server. Each `step` sends the ALOHA observation (`state` f64[14],
//! `images` uint8 [3, 224, 224] per camera, the action's instruction as
//! `prompt`) and turns the reply's `actions` [H, 14] into a chunk.

pub mod client;
mod resize;
pub mod wire;

pub use resize::{resize_bilinear, resize_with_pad_chw};

use client::Client;
use moa_plugin_api::abi_stable::std_types::RVec;
use moa_plugin_api::{
    ActionChunk, ActionRequest, Host, ImageEncoding, PluginError, Policy, Setup, StepRequest,
};
use rmpv::Value;
use serde::Deserialize;
use std::time::Duration;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    /// The server, `ws://host:port`.
    url: String,
    /// An environment variable holding the key sent as `Authorization: Api-Key`.
    api_key_env: Option<String>,
    /// Longest wait for a reply (and for the connection), seconds.
    #[serde(default = "default_timeout")]
    timeout_s: f64,
    /// Connection attempts when the connection is gone, and the first wait between them.
    #[serde(default = "default_reconnects")]
    reconnects: u32,
    #[serde(default = "default_backoff")]
    backoff_s: f64,
    /// openpi camera name → the robot's camera (default: the same names).
    #[serde(default = "default_cameras")]
    cameras: Vec<(String, String)>,
    /// The robot's joints in the order of the policy's state and action vectors.
    #[serde(default = "default_state")]
    state_joints: Vec<String>,
    /// The model's square image size.
    #[serde(default = "default_image_size")]
    image_size: u32,
    /// The most msgpack values one reply may hold (a reply is a few dozen).
    #[serde(default = "default_max_items")]
    max_reply_items: usize,
}

fn default_max_items() -> usize {
    wire::MAX_ITEMS
}

fn default_timeout() -> f64 {
    10.0
}
fn default_reconnects() -> u32 {
    3
}
fn default_backoff() -> f64 {
    0.5
}
fn default_image_size() -> u32 {
    224
}
fn default_cameras() -> Vec<(String, String)> {
    ["cam_high", "cam_left_wrist", "cam_right_wrist"]
        .iter()
        .map(|c| (c.to_string(), c.to_string()))
        .collect()
}
fn default_state() -> Vec<String> {
    moa_plugin_api::aloha_joint_names()
}

/// The most rows a reply may carry.
const MAX_HORIZON: usize = 10_000;

pub struct OpenPi {
    c: Config,
    client: Client,
    host: Host,
    prompt: String,
    /// Per state entry, the robot joint it is.
    joints: Vec<usize>,
}

fn invalid(setup: &Setup, m: impl std::fmt::Display) -> PluginError {
    PluginError::invalid_config(format!("[{}] of policy-openpi: {m}", setup.instance))
}

impl OpenPi {
    pub fn new(setup: &Setup, host: Host) -> Result<OpenPi, PluginError> {
        let c: Config = serde_json::from_str(&setup.config_json).map_err(|e| invalid(setup, e))?;
        for (what, v, max) in [
            ("timeout_s", c.timeout_s, 3600.0),
            ("backoff_s", c.backoff_s, 60.0),
        ] {
            if !(v.is_finite() && v >= 0.001 && v <= max) {
                return Err(invalid(
                    setup,
                    format!("{what} = {v}: give a number from 0.001 to {max}"),
                ));
            }
        }
        if c.reconnects > 100 {
            return Err(invalid(
                setup,
                format!("reconnects = {}: at most 100", c.reconnects),
            ));
        }
        if !(16..=1024).contains(&c.image_size) {
            return Err(invalid(
                setup,
                format!("image_size = {}: give 16 to 1024", c.image_size),
            ));
        }
        let api_key = match &c.api_key_env {
            Some(var) => Some(std::env::var(var).map_err(|_| {
                invalid(setup, format!("api_key_env: the environment has no {var}"))
            })?),
            None => None,
        };
        if !(16..=1 << 24).contains(&c.max_reply_items) {
            return Err(invalid(
                setup,
                format!(
                    "max_reply_items = {}: give 16 to 16777216",
                    c.max_reply_items
                ),
            ));
        }
        let mut client = Client::new(&c.url, api_key, Duration::from_secs_f64(c.timeout_s))
            .map_err(PluginError::backend)?;
        client.max_items = c.max_reply_items;
        client.healthz().map_err(|e| {
            PluginError::backend(format!("openpi server {} is not ready: {e}", c.url))
        })?;
        client
            .connect()
            .map_err(|e| PluginError::backend(format!("openpi server: {e}")))?;
        host.info(&format!(
            "openpi server {} metadata: {}",
            c.url, client.metadata
        ));
        Ok(OpenPi {
            c,
            client,
            host,
            prompt: String::new(),
            joints: Vec::new(),
        })
    }

    /// Reconnects with doubling waits; the robot holds meanwhile (the host's call
    /// budget bounds the whole step).
    fn ensure_connected(&mut self) -> Result<(), String> {
        let mut wait = Duration::from_secs_f64(self.c.backoff_s);
        let mut last = String::new();
        for attempt in 0..=self.c.reconnects {
            if self.client.is_connected() {
                return Ok(());
            }
            if attempt > 0 {
                std::thread::sleep(wait);
                wait = wait.saturating_mul(2);
            }
            match self.client.connect() {
                Ok(()) => {
                    self.host
                        .warn(&format!("reconnected to the openpi server {}", self.c.url));
                    return Ok(());
                }
                Err(e) => last = e,
            }
        }
        Err(format!(
            "the connection is lost and {} reconnects failed: {last}",
            self.c.reconnects
        ))
    }

    fn observation(&self, request: &StepRequest) -> Result<Value, String> {
        let obs = &request.observation;
        let state: Vec<f64> = self.joints.iter().map(|&i| obs.joints[i]).collect();
        let size = self.c.image_size as usize;
        let mut images = Vec::new();
        for (name, camera) in &self.c.cameras {
            let img = obs.image(camera).ok_or_else(|| {
                let have: Vec<&str> = obs.images.iter().map(|i| i.camera.as_str()).collect();
                format!(
                    "the robot has no camera '{camera}' (it has {})",
                    have.join(", ")
                )
            })?;
            if img.encoding != ImageEncoding::Rgb8 || !img.is_consistent() {
                return Err(format!("camera '{camera}': an RGB image is needed"));
            }
            let chw = resize_with_pad_chw(
                &img.data,
                img.width as usize,
                img.height as usize,
                size,
                size,
            );
            images.push((
                Value::from(name.as_str()),
                wire::ndarray(wire::Dtype::U8, &[3, size, size], chw),
            ));
        }
        Ok(Value::Map(vec![
            (Value::from("state"), wire::f64_array(&state)),
            (Value::from("images"), Value::Map(images)),
            (Value::from("prompt"), Value::from(self.prompt.as_str())),
        ]))
    }

    fn chunk(&self, reply: &Value, current: &[f64]) -> Result<ActionChunk, String> {
        let actions = wire::get(reply, "actions").ok_or("the reply has no `actions`")?;
        let a = wire::floats(actions).map_err(|e| format!("actions: {e}"))?;
        let d = self.joints.len();
        let [h, width] = a.shape[..] else {
            return Err(format!("actions: shape {:?}, expected [H, {d}]", a.shape));
        };
        if h == 0 || h > MAX_HORIZON || width < d {
            return Err(format!(
                "actions: shape {:?}, expected [H ≤ {MAX_HORIZON}, {d}]",
                a.shape
            ));
        }
        let dof = current.len();
        let mut targets = Vec::with_capacity(h * dof);
        for r in 0..h {
            let mut row = current.to_vec();
            for (k, &joint) in self.joints.iter().enumerate() {
                row[joint] = a.values[r * width + k];
            }
            targets.extend(row);
        }
        Ok(ActionChunk {
            horizon: h as u32,
            dof: dof as u32,
            targets: RVec::from(targets),
            done: false,
        })
    }
}

impl Policy for OpenPi {
    fn start(&mut self, request: &ActionRequest) -> Result<(), PluginError> {
        self.joints = request
            .robot
            .joint_indices(&self.c.state_joints)
            .map_err(|e| PluginError::invalid_config(format!("state_joints: {e}")))?;
        // The action node's instruction is the language prompt.
        self.prompt = request.instruction.to_string();
        Ok(())
    }

    fn step(&mut self, request: &StepRequest) -> Result<ActionChunk, PluginError> {
        let url = self.c.url.clone();
        let fail = |e: String| PluginError::backend(format!("openpi server {url}: {e}"));
        let obs = self
            .observation(request)
            .map_err(PluginError::invalid_input)?;
        self.ensure_connected().map_err(fail)?;
        let reply = self.client.infer(&obs).map_err(fail)?;
        self.chunk(&reply, &request.observation.joints)
            .map_err(fail)
    }

    fn stop(&mut self) -> Result<(), PluginError> {
        Ok(())
    }
}

impl Drop for OpenPi {
    fn drop(&mut self) {
        self.client.close();
    }
}

moa_plugin_api::export_plugin! {
    name: "policy-openpi",
    description: "π0 / π0.5 through openpi's websocket policy server (ALOHA observation, [H, 14] chunks)",
    config_example: r#"[policies.pi05]
plugin = "policy-openpi"
config = { url = "ws://127.0.0.1:8000", timeout_s = 10 }"#,
    policy: OpenPi::new,
}
