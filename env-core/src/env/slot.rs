//! The per-sub-environment data outside the vectorised hot loop: its generators, its road,
//! its episode's draws and counters.

use super::shared::Shared;
use super::spec::RoadChoice;
use crate::random::{EnvRng, next_u64, rng_from_seed, uniform_index, uniform_range};
use crate::road::{RoadProfile, SynthScratch};

/// Per-sub-environment data outside the vectorised hot loop.
#[derive(Clone, Debug)]
pub(super) struct Slot {
    pub(super) rng: EnvRng,
    /// The generator as it was before the current episode's reset draws (pickling replays them).
    pub(super) episode_rng: EnvRng,
    pub(super) road: RoadProfile,
    /// The sensors' noise generator and measurement history.
    pub(super) sensors: super::sensors::SensorState,
    pub(super) speed: f64,
    pub(super) gd_n0: f64,
    /// The episode's draws of `param_ranges` (empty without).
    pub(super) parameter_draws: Vec<f64>,
    pub(super) front_start: f64,
    pub(super) physics_steps: u64,
    pub(super) steps: usize,
    pub(super) episode_return: f64,
    pub(super) reward_terms: [f64; 5],
    pub(super) pending_reset: bool,
    pub(super) ended: bool,
    pub(super) started: bool,
}

impl Slot {
    /// A sub-environment that has not been reset yet, its generator `rng`.
    pub(super) fn new(rng: EnvRng, speed: f64, gd_n0: f64) -> Self {
        Self {
            episode_rng: rng.clone(),
            rng,
            road: RoadProfile::Flat,
            sensors: Default::default(),
            speed,
            gd_n0,
            parameter_draws: Vec::new(),
            front_start: 0.0,
            physics_steps: 0,
            steps: 0,
            episode_return: 0.0,
            reward_terms: [0.0; 5],
            pending_reset: false,
            ended: false,
            started: false,
        }
    }

    /// Begin an episode: reseed with `seed` (else continue the stream), draw the episode and
    /// clear the counters.
    pub(super) fn begin_episode<const W: usize, const S: usize>(
        &mut self,
        shared: &Shared<W, S>,
        seed: Option<u64>,
        scratch: &mut SynthScratch,
    ) {
        if let Some(s) = seed {
            self.rng = rng_from_seed(s);
        }
        self.episode_rng = self.rng.clone();
        self.draw_episode(shared, scratch);
        self.physics_steps = 0;
        self.steps = 0;
        self.episode_return = 0.0;
        self.reward_terms = [0.0; 5];
        self.pending_reset = false;
        self.ended = false;
        self.started = true;
    }

    /// The episode's random draws, always the same three in the same order whatever the
    /// configuration (the sensors' noise and the vehicle's parameters come from streams of
    /// their own, derived from the road's key): the road's key (first, so that a reset with seed s drives on the road of
    /// seed s, see [`crate::road::road_key`]), the speed, the road class. The road is the same
    /// function of distance whatever the speed and the episode length; only as much of it is
    /// synthesised as the episode covers.
    pub(super) fn draw_episode<const W: usize, const S: usize>(
        &mut self,
        shared: &Shared<W, S>,
        scratch: &mut SynthScratch,
    ) {
        let slot = self;
        let config = &shared.config;
        let road_key = next_u64(&mut slot.rng);
        slot.sensors.begin_episode(road_key);
        if !config.param_ranges.is_empty() {
            slot.parameter_draws = config.param_ranges.draw(road_key);
        }
        let (lo, hi) = config.speed_range;
        slot.speed = uniform_range(&mut slot.rng, lo, hi);
        let choices: &[f64] = match &config.road {
            RoadChoice::Iso { gd_n0_choices, .. } => gd_n0_choices,
            _ => &[],
        };
        let choice = uniform_index(&mut slot.rng, choices.len().max(1));
        slot.gd_n0 = choices
            .get(choice)
            .copied()
            .unwrap_or(shared.reference_gd_n0);
        let scale = if shared.reference_gd_n0 > 0.0 {
            (slot.gd_n0 / shared.reference_gd_n0).sqrt()
        } else {
            1.0
        };
        let length = config.road_length(slot.speed);
        shared
            .generator
            .realise_into(road_key, length, scratch, scale, &mut slot.road);
        slot.front_start = slot.road.front_start(shared.wheelbase);
    }

    /// Distance (m) the front wheel has travelled since the episode began.
    pub(super) fn travelled(&self, physics_dt: f64) -> f64 {
        self.speed * (self.physics_steps as f64 * physics_dt)
    }
}
