"""The benchmark's clip of the bump: the best law and the first agent drawn one above the other."""

from __future__ import annotations

import pathlib
from typing import Any

import gymnasium as gym
import numpy as np

from ..envs import render
from ..policies import baselines
from ..policies.agents import acting_in
from .evaluation import law_and_gains, policy_env_kwargs
from .suite import Suite

#: Length (s) and frame rate of the benchmark's bump clip.
CLIP_SECONDS, CLIP_FPS = 3.0, 25


def bump_clip(
    results: dict[str, Any], rows: list[dict[str, Any]], policies: dict[str, Any], path: pathlib.Path
) -> pathlib.Path | None:
    """A short video (``bump_clip.mp4``) of the first episode of the trace condition (the
    60 km/h bump) under the best classical law of the run (by mean reward; not a planning
    reference) and the best trained
    agent (else the passive car), one above the other: :data:`CLIP_SECONDS` s at
    :data:`CLIP_FPS` frames per second, drawn by :mod:`suspension_gym.envs.render`. None without a
    bump condition."""
    suite: Suite = results["suite"]
    condition = next((c for c in suite.conditions() if c.name == results.get("trace_condition")), None)
    if condition is None:
        return None
    reward = {r["policy"]: r["mean_reward"] for r in rows}
    # A reference that plans each episode whole (preview_mpc) is no policy to drive step by step.
    laws = [n for n in results["policies"] if not n.startswith("agent:") and not callable(getattr(policies[n], "plan", None))]
    agents = [n for n in results["policies"] if n.startswith("agent:")]
    shown = [max(laws, key=reward.__getitem__), max(agents, key=reward.__getitem__) if agents else "passive"]
    frames: list[list[np.ndarray]] = []
    for name in shown:
        policy = policies[name]
        kwargs = dict(condition.env_kwargs)
        if isinstance(policy, str):
            law, gains = law_and_gains(policy)
            kwargs.update(baselines.required_env_kwargs(law))
        else:
            kwargs.update(policy_env_kwargs(policy, suite.env_id))
        env: Any = gym.make(suite.env_id, disable_env_checker=True, **kwargs)
        actor = baselines.make(law, env, gains=gains) if isinstance(policy, str) else acting_in(policy, env)
        view = render.SideView(env.unwrapped.facts)
        obs, _ = env.reset(seed=condition.seeds[0])
        every = max(1, round(1.0 / (CLIP_FPS * env.unwrapped.control_dt)))
        mine = []
        for step in range(round(CLIP_SECONDS / env.unwrapped.control_dt)):
            if step % every == 0:
                heights, travelled = env.unwrapped.road_around(view.road_offsets())
                motion = env.unwrapped.motion()
                view.draw(env.unwrapped.state, obs, heights, travelled, motion, caption=name.removeprefix("agent:"))
                mine.append(view.rgb_array())
            action, _ = actor.predict(obs)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        env.close()
        frames.append(mine)
    count = min(len(f) for f in frames)
    render.write_video([np.concatenate([f[k] for f in frames], axis=0) for k in range(count)], path, CLIP_FPS)
    return path
