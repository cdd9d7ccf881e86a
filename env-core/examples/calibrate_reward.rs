//! Print the mean reward terms per step of the passive car on the default road.
use env_core::batch::{AnyEngine, AutoresetMode, Seeds, StepBuffers};
use env_core::config;
use env_core::params::ModelKind;

fn main() {
    for model in [ModelKind::Half, ModelKind::Quarter] {
        let settings = config::env(model, vec![], AutoresetMode::NextStep).unwrap();
        let cfg = settings.config;
        let names = cfg.info_names();
        let n = 64;
        let w = cfg.n_dampers();
        let mut engine = AnyEngine::new(cfg.clone(), n, 2, 1).unwrap();
        let obs_dim = cfg.obs_dim();
        let mut obs = vec![0f32; n * obs_dim];
        engine.reset(Seeds::Base(0), None, &mut obs).unwrap();
        let c: Vec<f32> = (0..n)
            .flat_map(|_| (0..w).map(|k| cfg.params.axles[k].c_sky as f32))
            .collect();
        let mut reward = vec![0.0; n];
        let (mut te, mut tr, mut im) = (vec![false; n], vec![false; n], vec![false; n]);
        let mut info = vec![0.0; n * names.len()];
        let mut fo = vec![0f32; n * obs_dim];
        let t = std::time::Instant::now();
        for _ in 0..cfg.episode_steps {
            engine
                .step(
                    &c,
                    StepBuffers {
                        obs: &mut obs,
                        reward: &mut reward,
                        terminated: &mut te,
                        truncated: &mut tr,
                        info: &mut info,
                        info_mask: &mut im,
                        final_obs: &mut fo,
                    },
                )
                .unwrap();
        }
        let el = t.elapsed().as_secs_f64();
        println!(
            "{} car: {:.0} env-steps/s",
            model.name(),
            (n * cfg.episode_steps) as f64 / el
        );
        for (j, name) in names.iter().enumerate() {
            let mean: f64 = (0..n).map(|i| info[i * names.len() + j]).sum::<f64>() / n as f64;
            let per_step = if name.starts_with("reward_") || name == "episode_return" {
                mean / cfg.episode_steps as f64
            } else {
                mean
            };
            println!("  {name:<28} {per_step:.5}");
        }
    }
}
