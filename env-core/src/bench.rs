//! Throughput of the engine alone: the stepping loop runs in Rust, no Python per step.

use crate::batch::{AnyEngine, EnvConfig, Seeds, StepBuffers};
use crate::error::Result;

/// Preallocated buffers of one engine.
pub struct EngineBuffers {
    obs: Vec<f32>,
    reward: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    info: Vec<f64>,
    info_mask: Vec<bool>,
    final_obs: Vec<f32>,
}

impl EngineBuffers {
    /// Buffers for `n` sub-environments of `config`.
    pub fn new(config: &EnvConfig, n: usize) -> Self {
        Self {
            obs: vec![0.0; n * config.obs_dim()],
            reward: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            info: vec![0.0; n * config.info_names().len()],
            info_mask: vec![false; n],
            final_obs: vec![0.0; n * config.obs_dim()],
        }
    }

    /// Observation buffer.
    pub fn obs_mut(&mut self) -> &mut [f32] {
        &mut self.obs
    }

    /// The observations of the last step.
    pub fn obs(&self) -> &[f32] {
        &self.obs
    }

    /// The rewards of the last step.
    pub fn rewards(&self) -> &[f64] {
        &self.reward
    }

    /// The step buffers.
    pub fn step_buffers(&mut self) -> StepBuffers<'_> {
        StepBuffers {
            obs: &mut self.obs,
            reward: &mut self.reward,
            terminated: &mut self.terminated,
            truncated: &mut self.truncated,
            info: &mut self.info,
            info_mask: &mut self.info_mask,
            final_obs: &mut self.final_obs,
        }
    }
}

/// Step `n_envs` sub-environments of `config` over `threads` threads for `steps` control steps
/// under constant mid-range damping (autoresets included) and return env-steps per second.
pub fn engine_throughput(
    config: &EnvConfig,
    n_envs: usize,
    threads: usize,
    steps: usize,
) -> Result<f64> {
    let mut engine = AnyEngine::new(config.clone(), n_envs, threads, 0)?;
    let mut buffers = EngineBuffers::new(config, n_envs);
    engine.reset(Seeds::Base(0), None, buffers.obs_mut())?;
    let w = config.n_dampers();
    let actions: Vec<f32> = (0..n_envs)
        .flat_map(|_| {
            (0..w).map(|k| {
                let a = &config.params.axles[k];
                if config.normalize_actions {
                    0.0
                } else {
                    (0.5 * (a.c_min + a.c_max)) as f32
                }
            })
        })
        .collect();
    // Warm up the pool and the caches.
    for _ in 0..3 {
        engine.step(&actions, buffers.step_buffers())?;
    }
    let start = std::time::Instant::now();
    for _ in 0..steps {
        engine.step(&actions, buffers.step_buffers())?;
    }
    Ok((steps * n_envs) as f64 / start.elapsed().as_secs_f64())
}
