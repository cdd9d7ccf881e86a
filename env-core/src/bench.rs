//! Throughput of the engine alone: the stepping loop runs in Rust, no Python per step.

use crate::batch::{AnyEngine, EngineBuffers, EnvConfig, Seeds};
use crate::error::Result;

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
    engine.reset(Seeds::Base(0), None, &mut buffers.obs)?;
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
