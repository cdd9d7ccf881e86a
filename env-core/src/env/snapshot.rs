//! Snapshots of an engine's evolving state (pickling): generators, states, dampers (with the MR
//! damper's hysteresis) and episode
//! accumulators, as bytes. Random roads are replayed from the generator saved at the start of
//! their episode rather than stored.

use super::engine::Engine;
use crate::error::{Error, Result};
use crate::random::{load_rng, save_rng};
use crate::real::Real;
use crate::road::SynthScratch;
use crate::serial::{Reader, Writer};

impl<const W: usize, const S: usize> Engine<W, S> {
    /// Everything that evolves (generators, states, dampers, episode accumulators), as bytes.
    /// Random roads are not stored: they are replayed from the generator state saved at the
    /// start of the episode.
    pub(super) fn snapshot(&mut self) -> Vec<u8> {
        let mut w = Writer::default();
        w.u64(STATE_MAGIC);
        w.u64(self.n_envs as u64);
        w.u64(S as u64);
        for chunk in &mut self.chunks {
            for lane in 0..chunk.slots.len() {
                let slot = &chunk.slots[lane];
                save_rng(&slot.rng, &mut w);
                save_rng(&slot.episode_rng, &mut w);
                w.f64(slot.speed);
                w.f64(slot.gd_n0);
                w.u64(slot.physics_steps);
                w.u64(slot.steps as u64);
                w.f64(slot.episode_return);
                for term in slot.reward_terms {
                    w.f64(term);
                }
                w.bool(slot.pending_reset);
                w.bool(slot.ended);
                w.bool(slot.started);
                for k in 0..S {
                    w.f64(chunk.state[k].lane(lane));
                }
                for k in 0..W {
                    w.f64(chunk.coefficient[k].lane(lane));
                }
                if self.shared.car.options.mr().is_some() {
                    // The MR damper's hysteresis (only then: the other dampers' bytes are as
                    // they always were).
                    for k in 0..W {
                        w.f64(chunk.mr.hysteresis[k].lane(lane));
                        w.f64(chunk.mr.internal_displacement[k].lane(lane));
                    }
                }
                if self.shared.force_action.is_some() {
                    // The force mode's last observed stroke velocities (only then, as above).
                    for k in 0..W {
                        w.f64(chunk.observed_stroke_velocity[k].lane(lane));
                    }
                }
                w.f64s(&chunk.accumulator.lane_values(lane));
                slot.sensors.save(&self.shared.sensing, &mut w);
            }
        }
        w.bytes
    }

    /// Restore [`Engine::snapshot`] output of an engine with the same configuration and size.
    /// On error nothing changes.
    pub(super) fn restore(&mut self, bytes: &[u8]) -> Result<()> {
        let mut r = Reader::new(bytes);
        if r.u64()? != STATE_MAGIC {
            return Err(Error::invalid(
                "state",
                "not a saved suspension_gym environment state",
            ));
        }
        if r.u64()? != self.n_envs as u64 || r.u64()? != S as u64 {
            return Err(Error::invalid(
                "state",
                "saved for a different number of environments or another model",
            ));
        }
        let shared = &self.shared;
        let mut chunks = self.chunks.clone();
        let mut scratch = SynthScratch::default();
        for chunk in &mut chunks {
            for lane in 0..chunk.slots.len() {
                let rng = load_rng(&mut r)?;
                let episode_rng = load_rng(&mut r)?;
                let speed = r.f64()?;
                let gd_n0 = r.f64()?;
                let slot = &mut chunk.slots[lane];
                slot.physics_steps = r.u64()?;
                slot.steps = r.u64()? as usize;
                slot.episode_return = r.f64()?;
                for term in &mut slot.reward_terms {
                    *term = r.f64()?;
                }
                slot.pending_reset = r.bool()?;
                slot.ended = r.bool()?;
                slot.started = r.bool()?;
                if slot.started {
                    // Replay the episode's draws to rebuild its road.
                    slot.rng = episode_rng.clone();
                    slot.draw_episode(shared, &mut scratch);
                    if let Some(car) = shared.drawn_vehicle(&slot.parameter_draws) {
                        chunk.vehicle.set_lane(lane, &car);
                    }
                    if slot.speed.to_bits() != speed.to_bits()
                        || slot.gd_n0.to_bits() != gd_n0.to_bits()
                    {
                        return Err(Error::invalid(
                            "state",
                            "saved state does not match this configuration",
                        ));
                    }
                }
                slot.rng = rng;
                slot.episode_rng = episode_rng;
                for k in 0..S {
                    chunk.state[k].set_lane(lane, r.f64()?);
                }
                for k in 0..W {
                    chunk.coefficient[k].set_lane(lane, r.f64()?);
                }
                if shared.car.options.mr().is_some() {
                    for k in 0..W {
                        chunk.mr.hysteresis[k].set_lane(lane, r.f64()?);
                        chunk.mr.internal_displacement[k].set_lane(lane, r.f64()?);
                    }
                }
                if shared.force_action.is_some() {
                    for k in 0..W {
                        chunk.observed_stroke_velocity[k].set_lane(lane, r.f64()?);
                    }
                }
                if !chunk.accumulator.set_lane_values(lane, &r.f64s()?) {
                    return Err(Error::invalid("state", "saved metrics have the wrong size"));
                }
                chunk.slots[lane].sensors.load(&shared.sensing, &mut r)?;
            }
        }
        r.finish()?;
        self.chunks = chunks;
        Ok(())
    }
}

/// The saved state's format: 2 since the sensors' noise generator is SplitMix64, 3 since their
/// delay line holds `delay` measurements (not `delay + 1`).
const STATE_MAGIC: u64 = 0x5347_594d_0000_0003;
