"""Golden records: 1,000 steps of observations and rewards for a fixed set of configurations,
hashed, must stay bit for bit what they were recorded as. A refactor that changes any number
fails here; a deliberate change of behaviour re-records them with
``python tests/envs/test_golden.py --record`` and says why in its commit."""

from __future__ import annotations

import hashlib
import json
import pathlib
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import suspension_gym  # noqa: F401  (registers the ids)

RECORD = pathlib.Path(__file__).with_name("golden.json")
STEPS = 1000

#: name -> (env id, keyword arguments of the native vector env); 3 sub-environments each.
CONFIGURATIONS = {
    "half default": ("suspension_gym/SemiActiveHalfCar-v0", {}),
    "quarter default": ("suspension_gym/SemiActiveQuarterCar-v0", {}),
    "half lag liftoff bumpstop class E": (
        "suspension_gym/SemiActiveHalfCar-v0",
        {
            "road_class": "E",
            "speed_kmh": 90,
            "damper_tau": 0.008,
            "tire_liftoff": True,
            "bump_stop_stiffness": 2e5,
            "travel_limit": 0.05,
        },
    ),
    "quarter linear tyre bump": (
        "suspension_gym/SemiActiveQuarterCar-v0",
        {"road": "bump", "tire_liftoff": False, "episode_duration": 3.0},
    ),
    "half same_step random classes and speeds full obs": (
        "suspension_gym/SemiActiveHalfCar-v0",
        {
            "autoreset_mode": AutoresetMode.SAME_STEP,
            "road_class_choices": ["A", "C", "D"],
            "speed_kmh_range": [40.0, 110.0],
            "episode_duration": 2.5,
            "observation_mode": "full",
        },
    ),
    "half next_step normalized 2 threads": (
        "suspension_gym/SemiActiveHalfCar-v0",
        {"normalize_actions": True, "num_threads": 2, "episode_duration": 1.5, "control_dt": 0.005, "physics_dt": 0.0005},
    ),
    "quarter 1 thread short episodes": (
        "suspension_gym/SemiActiveQuarterCar-v0",
        {"num_threads": 1, "max_episode_steps": 77, "road_class": "B", "speed_kmh": 30},
    ),
    "full default": ("suspension_gym/SemiActiveFullCar-v0", {}),
    "half sensor noise and delay, same_step": (
        "suspension_gym/SemiActiveHalfCar-v0",
        {
            "observation_noise": {"body_acc": 0.4, "stroke_velocity": 0.02, "stroke_rear": 1e-3},
            "observation_delay": 3,
            "autoreset_mode": AutoresetMode.SAME_STEP,
            "episode_duration": 2.0,
        },
    ),
    "full anti-roll bars, lag, bump stops, random classes and speeds, full obs, 2 threads": (
        "suspension_gym/SemiActiveFullCar-v0",
        {
            "params": {"anti_roll_stiffness_front": 2e4, "anti_roll_stiffness_rear": 1e4},
            "track_coherence": "independent",
            "damper_tau": 0.008,
            "bump_stop_stiffness": 2e5,
            "travel_limit": 0.05,
            "road_class_choices": ["B", "D"],
            "speed_kmh_range": [30.0, 120.0],
            "episode_duration": 2.0,
            "observation_mode": "full",
            "num_threads": 2,
        },
    ),
    "half randomised payload, stiffnesses and unsprung masses, bump stops": (
        "suspension_gym/SemiActiveHalfCar-v0",
        {
            "param_ranges": {
                "payload": (0.0, 150.0),
                "payload_position": (-0.2, 1.0),
                "spring_stiffness": (0.9, 1.1),
                "tire_stiffness": (0.9, 1.1),
                "unsprung_mass": (0.9, 1.1),
            },
            "bump_stop_stiffness": 2e5,
            "episode_duration": 2.0,
        },
    ),
    "half mr damper, normalized, bump stops": (
        "suspension_gym/SemiActiveHalfCar-v0",
        {"damper_model": "mr", "normalize_actions": True, "bump_stop_stiffness": 2e5, "episode_duration": 2.0},
    ),
    "quarter asymmetric damper, lag": (
        "suspension_gym/SemiActiveQuarterCar-v0",
        {"damper_model": "asymmetric", "compression_ratio": 0.4, "damper_tau": 0.008, "episode_duration": 2.0},
    ),
    "full bump on the left, same_step": (
        "suspension_gym/SemiActiveFullCar-v0",
        {"road": "bump", "bump_side": "left", "autoreset_mode": AutoresetMode.SAME_STEP, "episode_duration": 3.0},
    ),
}


def digest(env_id: str, kwargs: dict) -> str:
    """SHA-256 of every observation, reward, flag and episode info of `STEPS` steps."""
    venv = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", **kwargs)
    rng = np.random.default_rng(1234)
    low, high = venv.single_action_space.low, venv.single_action_space.high
    h = hashlib.sha256()
    obs, _ = venv.reset(seed=[5, 6, 7])
    h.update(obs.tobytes())
    for _ in range(STEPS):
        # Within and beyond the bounds (saturation is part of the behaviour).
        actions = rng.uniform(low - 0.2 * (high - low), high + 0.2 * (high - low), size=(3, len(low)))
        obs, reward, terminated, truncated, info = venv.step(actions.astype(np.float32))
        for array in (obs, reward, terminated, truncated):
            h.update(np.ascontiguousarray(array).tobytes())
        episode = info.get("final_info", info)
        for key in sorted(k for k in episode if not k.startswith("_")):
            h.update(key.encode())
            h.update(np.ascontiguousarray(episode[key]).tobytes())
    venv.close()
    return h.hexdigest()


@pytest.mark.parametrize("name", sorted(CONFIGURATIONS))
def test_golden_rollouts_are_unchanged(name):
    recorded = json.loads(RECORD.read_text())
    env_id, kwargs = CONFIGURATIONS[name]
    assert digest(env_id, kwargs) == recorded[name], f"{name}: the engine's numbers changed"


def test_every_configuration_is_recorded():
    assert sorted(json.loads(RECORD.read_text())) == sorted(CONFIGURATIONS)


if __name__ == "__main__" and "--record" in sys.argv:
    RECORD.write_text(json.dumps({name: digest(*config) for name, config in sorted(CONFIGURATIONS.items())}, indent=2) + "\n")
    print(f"wrote {RECORD}")
