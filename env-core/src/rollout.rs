//! One episode per sub-environment under a policy acting in Rust: the benchmark's evaluation
//! loop (`suspension_gym.benchmark.evaluation.run_episodes`) without a call from Python per
//! control step. Above both the engine ([`crate::env`]) and the policies ([`crate::control`]).

use crate::control::network::NetworkPolicy;
use crate::control::policy::ObservationPolicy;
use crate::env::{ActionMode, EngineBuffers, EnvEngine};
use crate::error::{Error, Result};

/// What [`run_episodes`] measured, one entry per sub-environment (row).
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeRecord {
    /// The sum of each row's rewards over its first episode.
    pub returns: Vec<f64>,
    /// Each row's per-episode values at the end of that episode, N x `info_names().len()`.
    pub infos: Vec<f64>,
    /// The actions stepped, N x `steps` x n_dampers, NaN at the steps after a row's episode
    /// ended (the rows that ended early are stepped on until the last ends); empty unless
    /// recorded.
    pub actions: Vec<f32>,
    /// Control steps taken: until the last row's episode ended.
    pub steps: usize,
    /// The terminated flags of the last step, N.
    pub terminated: Vec<bool>,
    /// The truncated flags of the last step, N.
    pub truncated: Vec<bool>,
}

/// What acts in [`run_episodes`].
#[derive(Debug)]
pub enum Actor<'a> {
    /// A baseline law.
    Law(&'a mut ObservationPolicy),
    /// A trained agent's network, its outputs the actions.
    Network(&'a NetworkPolicy),
    /// A residual agent: the network's outputs correct the law's commands (both in [-1, 1]),
    /// `clip(law + scale * network, -1, 1)` in f64, as `suspension_gym.policies.residual`
    /// combines them.
    Residual {
        /// The law corrected.
        law: &'a mut ObservationPolicy,
        /// The corrections.
        network: &'a NetworkPolicy,
        /// The correction's scale, in (0, 2].
        scale: f64,
    },
}

impl Actor<'_> {
    /// Refuse an actor made for another environment, naming what differs.
    fn check(&self, config: &crate::env::EnvConfig) -> Result<()> {
        let dampers = config.n_dampers();
        let names = config.observation_layout().names();
        let units = |normalised: bool| if normalised { "[-1, 1]" } else { "N*s/m" };
        let law = match self {
            Actor::Law(law) | Actor::Residual { law, .. } => Some(&**law),
            Actor::Network(_) => None,
        };
        if let Some(policy) = law {
            if policy.observation_names() != names.as_slice()
                || policy.n_dampers() != dampers
                || policy.normalize_actions() != config.normalize_actions
            {
                return Err(Error::invalid(
                    "policy",
                    format!(
                        "acts on the observation [{}] with {} dampers in {}; the environment observes [{}] with {} dampers in {}: make the policy for this environment",
                        policy.observation_names().join(", "),
                        policy.n_dampers(),
                        units(policy.normalize_actions()),
                        names.join(", "),
                        dampers,
                        units(config.normalize_actions)
                    ),
                ));
            }
            if config.action_mode != ActionMode::Damping {
                return Err(Error::invalid(
                    "policy",
                    "commands the damping, and the environment takes forces (action_mode=\"force\"): \
                     make the environment with action_mode=\"damping\"",
                ));
            }
        }
        if let Actor::Network(network) | Actor::Residual { network, .. } = self
            && (network.obs_dim() != names.len() || network.action_dim() != dampers)
        {
            return Err(Error::invalid(
                "policy",
                format!(
                    "is a network of {} observations and {} actions; the environment observes {} entries with {} dampers: load the agent for this environment",
                    network.obs_dim(),
                    network.action_dim(),
                    names.len(),
                    dampers
                ),
            ));
        }
        if let Actor::Residual { scale, .. } = self
            && !(*scale > 0.0 && *scale <= 2.0 && config.normalize_actions)
        {
            return Err(Error::invalid(
                "scale",
                format!(
                    "a residual agent's correction scale must be in (0, 2], on an environment with normalize_actions=True; got {scale} on actions in {}",
                    units(config.normalize_actions)
                ),
            ));
        }
        Ok(())
    }

    fn reset(&mut self) {
        if let Actor::Law(law) | Actor::Residual { law, .. } = self {
            law.reset();
        }
    }

    /// The actions for observation rows `obs` into `out`; `scratch` holds the corrections.
    fn act(&mut self, obs: &[f32], out: &mut [f32], scratch: &mut Vec<f32>) -> Result<()> {
        match self {
            Actor::Law(law) => law.act(obs, out),
            Actor::Network(network) => network.act(obs, out),
            Actor::Residual {
                law,
                network,
                scale,
            } => {
                law.act(obs, out)?;
                scratch.resize(out.len(), 0.0);
                network.act(obs, scratch)?;
                for (command, &correction) in out.iter_mut().zip(scratch.iter()) {
                    let value = f64::from(*command) + *scale * f64::from(correction);
                    *command = value.clamp(-1.0, 1.0) as f32;
                }
                Ok(())
            }
        }
    }
}

/// Step every sub-environment of `engine`, just reset to the observations `obs` (N x obs_dim),
/// until each has ended one episode, `actor` (reset first: every row starts an episode)
/// choosing every step's actions from the step's observations; `obs` holds the last step's
/// observations on return. An actor made for another observation, action scale or number of
/// dampers is refused before anything changes (a law also on an environment taking forces). The same arithmetic in the same order as the
/// Python loop: returns are summed in f64 step by step, a row's episode values are taken from
/// the step its episode ended in (zeros where the engine flagged none).
pub fn run_episodes(
    engine: &mut dyn EnvEngine,
    mut actor: Actor<'_>,
    obs: &mut [f32],
    record_actions: bool,
) -> Result<EpisodeRecord> {
    let config = engine.config();
    let (n, dampers, info_width) = (
        engine.n_envs(),
        config.n_dampers(),
        config.info_names().len(),
    );
    actor.check(config)?;
    if obs.len() != n * config.obs_dim() {
        return Err(Error::invalid(
            "obs",
            format!("must hold {n} rows of {} entries", config.obs_dim()),
        ));
    }
    // Every row starts its episode: a stateful law (the LQG's filter) forgets earlier calls.
    actor.reset();
    let mut buffers = EngineBuffers::new(config, n);
    buffers.obs.copy_from_slice(obs);
    let mut actions = vec![0.0f32; n * dampers];
    let mut corrections = Vec::new();
    let mut returns = vec![0.0f64; n];
    let mut infos = vec![f64::NAN; n * info_width];
    let mut done = vec![false; n];
    // Step-major while running (steps x N x dampers), row-major on return.
    let mut stepped: Vec<f32> = Vec::new();
    let mut steps = 0;
    while !done.iter().all(|&d| d) {
        actor.act(&buffers.obs, &mut actions, &mut corrections)?;
        if record_actions {
            for (i, row) in actions.chunks(dampers).enumerate() {
                if done[i] {
                    stepped.extend(std::iter::repeat_n(f32::NAN, dampers));
                } else {
                    stepped.extend_from_slice(row);
                }
            }
        }
        engine.step(&actions, buffers.step_buffers())?;
        steps += 1;
        for i in 0..n {
            if done[i] {
                continue;
            }
            returns[i] += buffers.reward[i];
            if buffers.terminated[i] || buffers.truncated[i] {
                let row = &mut infos[i * info_width..(i + 1) * info_width];
                if buffers.info_mask[i] {
                    row.copy_from_slice(&buffers.info[i * info_width..(i + 1) * info_width]);
                } else {
                    row.fill(0.0);
                }
                done[i] = true;
            }
        }
    }
    obs.copy_from_slice(&buffers.obs);
    let mut recorded = Vec::new();
    if record_actions {
        recorded.reserve(stepped.len());
        for i in 0..n {
            for t in 0..steps {
                let at = (t * n + i) * dampers;
                recorded.extend_from_slice(&stepped[at..at + dampers]);
            }
        }
    }
    Ok(EpisodeRecord {
        returns,
        infos,
        actions: recorded,
        steps,
        terminated: buffers.terminated,
        truncated: buffers.truncated,
    })
}
