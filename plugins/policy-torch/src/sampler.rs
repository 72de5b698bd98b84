//! The diffusion sampler of Diffusion Policy, in Rust: the squared-cosine noise
//! schedule, and the DDPM and DDIM updates as diffusers computes them
//! (ε-prediction, x₀ clipped, "leading" timestep spacing, DDIM with η = 0 and
//! ᾱ₋₁ = 1, DDPM with the "fixed small" variance). The network is called
//! through a closure, so this file knows nothing of libtorch.

use serde::Deserialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scheduler {
    Ddpm,
    Ddim,
}

/// How a chunk is sampled: the update, its number of steps, x₀'s clip.
#[derive(Debug, Clone, Copy)]
pub struct Sampling {
    pub kind: Scheduler,
    pub steps: usize,
    pub clip: f32,
}

pub struct Schedule {
    /// ᾱ_t, in f32 as diffusers keeps it.
    alphas_cumprod: Vec<f32>,
}

impl Schedule {
    /// `squaredcos_cap_v2` over `train_steps` steps.
    pub fn squared_cosine(train_steps: usize) -> Schedule {
        let alpha_bar = |t: f64| {
            ((t + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2)
                .cos()
                .powi(2)
        };
        let mut cum = 1.0f32;
        let alphas_cumprod = (0..train_steps)
            .map(|i| {
                let t1 = i as f64 / train_steps as f64;
                let t2 = (i + 1) as f64 / train_steps as f64;
                let beta = (1.0 - alpha_bar(t2) / alpha_bar(t1)).min(0.999) as f32;
                cum *= 1.0 - beta;
                cum
            })
            .collect();
        Schedule { alphas_cumprod }
    }

    pub fn train_steps(&self) -> usize {
        self.alphas_cumprod.len()
    }

    /// The timesteps of an `n`-step sampling, last first ("leading" spacing).
    pub fn timesteps(&self, n: usize) -> Vec<usize> {
        let ratio = self.train_steps() / n.max(1);
        (0..n).rev().map(|i| i * ratio).collect()
    }

    fn alpha(&self, t: isize) -> f32 {
        if t >= 0 {
            self.alphas_cumprod[t as usize]
        } else {
            1.0
        }
    }

    /// x₀ from ε, clipped to ±`clip`.
    fn x0(&self, t: usize, sample: &[f32], eps: &[f32], clip: f32) -> Vec<f32> {
        let a = self.alphas_cumprod[t];
        let (sa, sb) = (a.sqrt(), (1.0 - a).sqrt());
        sample
            .iter()
            .zip(eps)
            .map(|(x, e)| ((x - sb * e) / sa).clamp(-clip, clip))
            .collect()
    }

    /// One update from `t` to `t − ratio`; `noise` is drawn for DDPM when t > 0.
    pub fn step(
        &self,
        s: Sampling,
        t: usize,
        sample: &[f32],
        eps: &[f32],
        noise: &mut dyn FnMut() -> Vec<f32>,
    ) -> Vec<f32> {
        let (kind, clip) = (s.kind, s.clip);
        let prev = t as isize - (self.train_steps() / s.steps.max(1)) as isize;
        let a_t = self.alphas_cumprod[t];
        let a_prev = self.alpha(prev);
        let x0 = self.x0(t, sample, eps, clip);
        match kind {
            Scheduler::Ddim => {
                let dir = (1.0 - a_prev).sqrt();
                x0.iter()
                    .zip(eps)
                    .map(|(x, e)| a_prev.sqrt() * x + dir * e)
                    .collect()
            }
            Scheduler::Ddpm => {
                let beta_t = 1.0 - a_t;
                let beta_prev = 1.0 - a_prev;
                let cur_alpha = a_t / a_prev;
                let cur_beta = 1.0 - cur_alpha;
                let c0 = a_prev.sqrt() * cur_beta / beta_t;
                let c1 = cur_alpha.sqrt() * beta_prev / beta_t;
                let mut out: Vec<f32> = x0
                    .iter()
                    .zip(sample)
                    .map(|(x, s)| c0 * x + c1 * s)
                    .collect();
                if t > 0 {
                    let variance = (beta_prev / beta_t * cur_beta).max(1e-20);
                    let z = noise();
                    for (o, z) in out.iter_mut().zip(z) {
                        *o += variance.sqrt() * z;
                    }
                }
                out
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schedule_is_diffusers_squared_cosine() {
        let s = Schedule::squared_cosine(100);
        assert_eq!(s.timesteps(10), vec![90, 80, 70, 60, 50, 40, 30, 20, 10, 0]);
        // ᾱ falls from near 1 to near 0.
        assert!(s.alphas_cumprod[0] > 0.999 && s.alphas_cumprod[99] < 1e-4);
        assert!(s.alphas_cumprod.windows(2).all(|w| w[1] < w[0]));
    }

    #[test]
    fn a_perfect_noise_prediction_recovers_the_clean_sample() {
        // x_t = √ᾱ x₀ + √(1−ᾱ) ε; told ε exactly, DDIM lands on x₀ at the last step.
        let s = Schedule::squared_cosine(100);
        let x0 = [0.3f32, -0.7];
        let eps = [0.5f32, -1.2];
        let a = s.alphas_cumprod[0];
        let xt: Vec<f32> = x0
            .iter()
            .zip(&eps)
            .map(|(x, e)| a.sqrt() * x + (1.0 - a).sqrt() * e)
            .collect();
        let ddim = Sampling {
            kind: Scheduler::Ddim,
            steps: 10,
            clip: 1.0,
        };
        let out = s.step(ddim, 0, &xt, &eps, &mut || vec![0.0; 2]);
        assert!(
            (out[0] - 0.3).abs() < 1e-5 && (out[1] + 0.7).abs() < 1e-5,
            "{out:?}"
        );
    }
}
