//! A Diffusion Policy checkpoint's config and normalisation stats (JSON),
//! checked when read: every size bounded, the stats the sizes they claim.

use serde::Deserialize;
use std::path::Path;

#[derive(Debug, Clone, Deserialize)]
pub struct MinMax {
    pub min: Vec<f64>,
    pub max: Vec<f64>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct Stats {
    #[serde(rename = "observation.state")]
    pub state: MinMax,
    pub action: MinMax,
}

#[derive(Debug, Clone, Deserialize)]
pub struct Checkpoint {
    pub horizon: usize,
    pub n_obs_steps: usize,
    pub n_action_steps: usize,
    pub state_dim: usize,
    pub action_dim: usize,
    pub num_train_timesteps: usize,
    pub beta_schedule: String,
    pub prediction_type: String,
    pub clip_sample_range: f32,
    pub stats: Stats,
}

/// The largest sizes a checkpoint may name.
const MAX_DIM: usize = 4096;
const MAX_STEPS: usize = 100_000;

impl Checkpoint {
    pub fn load(path: &Path) -> Result<Checkpoint, String> {
        let at = path.display();
        let meta = std::fs::metadata(path).map_err(|e| format!("{at}: {e}"))?;
        if !meta.is_file() || meta.len() > 64 << 20 {
            return Err(format!("{at}: not a checkpoint file under 64 MiB"));
        }
        let text = std::fs::read_to_string(path).map_err(|e| format!("{at}: {e}"))?;
        let ck: Checkpoint = serde_json::from_str(&text).map_err(|e| format!("{at}: {e}"))?;
        ck.check().map_err(|e| format!("{at}: {e}"))?;
        Ok(ck)
    }

    fn check(&self) -> Result<(), String> {
        for (what, v, max) in [
            ("horizon", self.horizon, MAX_DIM),
            ("n_obs_steps", self.n_obs_steps, MAX_DIM),
            ("n_action_steps", self.n_action_steps, MAX_DIM),
            ("state_dim", self.state_dim, MAX_DIM),
            ("action_dim", self.action_dim, MAX_DIM),
            ("num_train_timesteps", self.num_train_timesteps, MAX_STEPS),
        ] {
            if v == 0 || v > max {
                return Err(format!("{what} = {v}: give 1 to {max}"));
            }
        }
        if self.n_obs_steps - 1 + self.n_action_steps > self.horizon {
            return Err(format!(
                "n_action_steps = {} with n_obs_steps = {} does not fit in horizon {}",
                self.n_action_steps, self.n_obs_steps, self.horizon
            ));
        }
        if self.beta_schedule != "squaredcos_cap_v2" || self.prediction_type != "epsilon" {
            return Err(format!(
                "beta_schedule {:?} / prediction_type {:?}: only squaredcos_cap_v2 with epsilon is supported",
                self.beta_schedule, self.prediction_type
            ));
        }
        if !(self.clip_sample_range.is_finite() && self.clip_sample_range > 0.0) {
            return Err("clip_sample_range must be positive".into());
        }
        for (what, mm, n) in [
            ("observation.state", &self.stats.state, self.state_dim),
            ("action", &self.stats.action, self.action_dim),
        ] {
            if mm.min.len() != n || mm.max.len() != n {
                return Err(format!(
                    "stats.{what}: {} min and {} max values for {n} dimensions",
                    mm.min.len(),
                    mm.max.len()
                ));
            }
            if mm.min.iter().chain(&mm.max).any(|v| !v.is_finite()) {
                return Err(format!("stats.{what}: a value is not finite"));
            }
        }
        Ok(())
    }

    /// LeRobot's min-max: to [−1, 1].
    pub fn normalise_state(&self, s: &[f64]) -> Vec<f32> {
        let mm = &self.stats.state;
        s.iter()
            .zip(mm.min.iter().zip(&mm.max))
            .map(|(x, (lo, hi))| ((x - lo) / (hi - lo + 1e-8) * 2.0 - 1.0) as f32)
            .collect()
    }

    pub fn unnormalise_action(&self, a: &[f32]) -> Vec<f64> {
        let mm = &self.stats.action;
        a.iter()
            .zip(mm.min.iter().zip(&mm.max))
            .map(|(x, (lo, hi))| (f64::from(*x) + 1.0) / 2.0 * (hi - lo) + lo)
            .collect()
    }
}
