"""The benchmark's robustness section: every policy of a benchmark run evaluated again with one
realism option on at a time (sensor noise, a measurement delay, a slow damper, an asymmetric
damper, a magnetorheological damper, a randomised payload), so that a reader sees which controllers survive what a real
car adds to the thesis' ideal one.

Each variant changes the environment only; the policies are the benchmark's, as they are (a law
decides a coefficient and commands what makes the damper act with it, through the damper's
documented inverse; an agent's action is read as the damper's command, a normalised action as
the fraction of its range, for the MR damper of its voltage). The roads and seeds are the
benchmark's: a few of its conditions (:func:`conditions`), the same episodes for every policy
and variant, so differences are paired.
"""

from __future__ import annotations

import csv
import dataclasses
import pathlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from ..policies import baselines
from .evaluation import bootstrap_interval, evaluate_cached, law_and_gains, policy_env_kwargs

#: Measurement-noise standard deviations per sensor signal (the signal's unit): an accelerometer
#: of 0.1 m/s^2 RMS noise, ride-height (stroke) sensors of 0.5 mm, and velocities (integrated or
#: differentiated signals) of 0.01 m/s (body, stroke) and 0.02 m/s (wheel).
SENSOR_NOISE = {
    "body_velocity": 0.01,
    "stroke_velocity": 0.01,
    "stroke": 5e-4,
    "wheel_velocity": 0.02,
    "body_acc": 0.1,
}
#: With ``observation_mode="full"`` the state's and the tyre deflections' entries get the noise
#: of their unit (a full-state policy would otherwise see exact states where the sensor policies
#: see noisy ones).
NOISE_BY_UNIT = {"m": 5e-4, "m/s": 0.01, "rad": 5e-4, "rad/s": 0.01}
#: The MR damper's force scale: half the published damper's forces, so that at 2.25 V and
#: 0.5 m/s it exerts about what the thesis' damper does at c_max (1.3 kN against 1.4 kN at the
#: front); at 0 V it exerts 0.57 kN there, where c_min gives 0.13 kN.
MR_FORCE_SCALE = 0.5
#: The randomised payload (kg) of the full car, drawn per episode: none to four passengers' or
#: their luggage's worth, anywhere from the CG to 1.2 m behind it (rear seats and boot), with the
#: shift of the CG and the body's inertia it implies. The half car (half the vehicle) carries
#: half of it, the quarter car a quarter at its corner.
PAYLOAD_KG = (0.0, 300.0)
PAYLOAD_POSITION_M = (0.0, 1.2)


@dataclasses.dataclass(frozen=True)
class Variant:
    """One realism option: its name, what it is, and the environment keywords it adds."""

    name: str
    description: str
    env_kwargs: Callable[[str, str], dict[str, Any]]  # (env_id, observation_mode) -> keywords


def _noise(env_id: str, observation_mode: str) -> dict[str, Any]:
    noise: dict[str, float] = dict(SENSOR_NOISE)
    if observation_mode == "full":
        env: Any = gym.make(env_id, observation_mode="full", disable_env_checker=True).unwrapped
        layout = env.observation_layout
        for name, unit, kind in zip(layout.names, layout.units, layout.kinds, strict=True):
            if kind in ("state", "tyre_deflection"):
                noise[name] = NOISE_BY_UNIT[unit]
    return {"observation_noise": noise}


def payload_ranges(env_id: str) -> dict[str, tuple[float, float]]:
    """The ``param_ranges`` of the payload column for the env `env_id`: :data:`PAYLOAD_KG` on
    the whole car, half of it on the half car, a quarter at the quarter car's corner (which has
    no position)."""
    if "Quarter" in env_id:
        return {"payload": (PAYLOAD_KG[0] / 4, PAYLOAD_KG[1] / 4)}
    share = 0.5 if "HalfCar" in env_id else 1.0
    return {"payload": (PAYLOAD_KG[0] * share, PAYLOAD_KG[1] * share), "payload_position": PAYLOAD_POSITION_M}


def _payload(env_id: str) -> dict[str, Any]:
    return {"param_ranges": payload_ranges(env_id)}


#: The variants, in the report's column order; "nominal" is the benchmark's environment.
VARIANTS = (
    Variant("nominal", "the benchmark's environment", lambda env_id, mode: {}),
    Variant(
        "noise",
        "Gaussian noise on every measurement: 0.1 m/s^2 on the body accelerations, 0.5 mm on the strokes, "
        "0.01 m/s on the body and stroke velocities, 0.02 m/s on the wheel velocities (a full-state "
        "observation: 0.5 mm or mrad, 0.01 m/s or rad/s on every state entry and tyre deflection)",
        _noise,
    ),
    Variant("delay", "every measurement 2 control steps (20 ms) late", lambda env_id, mode: {"observation_delay": 2}),
    Variant(
        "lag",
        "a damper lag of 20 ms (the slowest MR damper response the thesis cites, ref. [17])",
        lambda env_id, mode: {"damper_tau": 0.02},
    ),
    Variant(
        "asymmetric",
        "an asymmetric damper: the commanded coefficient in rebound, half of it in compression",
        lambda env_id, mode: {"damper_model": "asymmetric", "compression_ratio": 0.5},
    ),
    Variant(
        "mr",
        f"the MR damper (Spencer et al. 1997, forces x {MR_FORCE_SCALE:g}, its driver's lag of 1/190 s)",
        lambda env_id, mode: {"damper_model": "mr", "mr_force_scale": MR_FORCE_SCALE},
    ),
    Variant(
        "payload",
        f"a payload drawn per episode, {PAYLOAD_KG[0]:g}-{PAYLOAD_KG[1]:g} kg on the whole car from the CG to "
        f"{PAYLOAD_POSITION_M[1]:g} m behind it (the half car: half of it, the quarter car: a quarter at its corner); "
        "the shift of its CG, the body's inertia and the static sag follow (the bump stops stay where the unladen "
        "car has them); "
        "the policies keep the unladen car's gains",
        lambda env_id, mode: _payload(env_id),
    ),
)
VARIANT_NAMES = tuple(v.name for v in VARIANTS)

#: The road classes the section drives (those of them the suite has): a smooth road, the default
#: and a rough one; each at the suite's speed nearest :data:`SPEED_KMH`, and the bump there too.
CLASSES = ("B", "C", "D")
SPEED_KMH = 60.0


def conditions(suite: Any) -> list[Any]:
    """The suite's conditions the section runs: classes :data:`CLASSES` at the suite's speed
    nearest :data:`SPEED_KMH` (the first of a tie), and the bump at its bump speed nearest it."""
    every = suite.conditions()
    chosen = []
    if suite.speeds_kmh:
        speed = min(suite.speeds_kmh, key=lambda v: abs(v - SPEED_KMH))
        names = {f"ISO {c} {speed:g} km/h" for c in CLASSES if c in suite.road_classes}
        chosen += [c for c in every if c.name in names]
    if suite.bump_speeds_kmh:
        bump = min(suite.bump_speeds_kmh, key=lambda v: abs(v - SPEED_KMH))
        chosen += [c for c in every if c.name == f"bump {bump:g} km/h"]
    return chosen or every[:1]


def policies_of(policies: Mapping[str, Any], tuned_suffix: str) -> dict[str, Any]:
    """The benchmark's policies the section runs: passive, each law once (at its tuned gains where
    the run has them, else at the thesis'), and every agent (not the references that plan their
    episodes with the exact state, ``preview_mpc``: a sensor's noise or delay is nothing to them)."""
    laws = {name: policy for name, policy in policies.items() if isinstance(policy, str)}
    chosen: dict[str, Any] = {}
    for name, policy in laws.items():
        base = name.removesuffix(tuned_suffix)
        if name.endswith(tuned_suffix) or base + tuned_suffix not in laws or base == "passive":
            chosen[name] = policy
    chosen.update(
        {
            name: policy
            for name, policy in policies.items()
            if not isinstance(policy, str) and not callable(getattr(policy, "plan", None))
        }
    )
    return chosen


def observation_mode_of(policy: Any, env_id: str) -> str:
    """The observation mode `policy` (a baseline name or an agent) runs in."""
    if isinstance(policy, str):
        law, _ = law_and_gains(policy)
        kwargs = baselines.required_env_kwargs(law)
    else:
        kwargs = policy_env_kwargs(policy, env_id)
    return str(kwargs.get("observation_mode", "sensors"))


def run(
    policies: Mapping[str, Any],
    suite: Any,
    variants: Sequence[Variant] = VARIANTS,
    progress: Callable[[str], None] | None = None,
    cache: pathlib.Path | None = None,
) -> dict[str, Any]:
    """Evaluate every policy under every variant over :func:`conditions` (finished evaluations
    kept in and reused from `cache`, see :func:`~suspension_gym.benchmark.evaluation.evaluate_cached`). Returns ``{"rows":
    [...], "episodes": [...], "conditions": [...], "variants": [...]}``: a row per policy and
    variant (mean return, its 95 % bootstrap interval over the seeds, the paired change against
    nominal), or with ``"refused"`` the reason the policy cannot run there."""
    chosen = conditions(suite)
    episodes: list[dict[str, Any]] = []
    rows: list[dict[str, Any]] = []
    for name, policy in policies.items():
        mode = observation_mode_of(policy, suite.env_id)
        per_variant: dict[str, list[np.ndarray]] = {}
        for variant in variants:
            extra = variant.env_kwargs(suite.env_id, mode)
            returns: list[np.ndarray] = []
            refused = None
            for condition in chosen:
                try:
                    r = evaluate_cached(cache, policy, suite.env_id, {**condition.env_kwargs, **extra}, condition.seeds)
                except ValueError as error:
                    refused = str(error)
                    break
                returns.append(np.asarray(r["return"], dtype=float))
                for seed, value in zip(condition.seeds, r["return"], strict=True):
                    episode = {"policy": name, "variant": variant.name, "condition": condition.name, "seed": seed}
                    episodes.append({**episode, "return": float(value)})
            if progress is not None:
                progress(f"robustness: {name}, {variant.name}")
            row: dict[str, Any] = {"policy": name, "variant": variant.name}
            if refused is not None:
                rows.append({**row, "refused": refused})
                continue
            per_variant[variant.name] = returns
            pooled = np.concatenate(returns)
            low, high = bootstrap_interval(returns, np.random.default_rng(0))
            row.update(
                {"mean_return": float(pooled.mean()), "ci_low": low, "ci_high": high, "episodes": len(pooled), "refused": ""}
            )
            nominal = per_variant.get("nominal")
            if nominal is not None and variant.name != "nominal":
                base = np.concatenate(nominal)
                # The change of the mean penalty, in % of the nominal one (positive: worse).
                row["change_pct"] = float(100.0 * (base.mean() - pooled.mean()) / abs(base.mean()))
            rows.append(row)
    return {
        "rows": rows,
        "episodes": episodes,
        "conditions": [c.name for c in chosen],
        "variants": [{"name": v.name, "description": v.description} for v in variants],
    }


def ranks(rows: Sequence[Mapping[str, Any]]) -> dict[tuple[str, str], int]:
    """Each (policy, variant)'s rank among the policies under that variant (1: best return)."""
    out: dict[tuple[str, str], int] = {}
    for variant in dict.fromkeys(r["variant"] for r in rows):
        ran = sorted((r for r in rows if r["variant"] == variant and not r["refused"]), key=lambda r: -r["mean_return"])
        for k, r in enumerate(ran, start=1):
            out[(r["policy"], variant)] = k
    return out


def format_table(result: Mapping[str, Any], markdown: bool = True) -> str:
    """One row per policy: the nominal mean return, then per variant the mean return, its change of
    the penalty against nominal (%) and the policy's rank under it."""
    rows = result["rows"]
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    rank = ranks(rows)
    by = {(r["policy"], r["variant"]): r for r in rows}
    head = ["policy"] + [v if v == "nominal" else f"{v} (change, rank)" for v in variants]
    body = []
    for policy in dict.fromkeys(r["policy"] for r in rows):
        line = [policy]
        for variant in variants:
            r = by[(policy, variant)]
            if r["refused"]:
                line.append("n/a")
            elif variant == "nominal":
                line.append(f"{r['mean_return']:.1f} (#{rank[(policy, variant)]})")
            else:
                line.append(f"{r['mean_return']:.1f} ({r['change_pct']:+.1f} %, #{rank[(policy, variant)]})")
        body.append(line)
    if not markdown:
        widths = [max(len(x[i]) for x in [head, *body]) for i in range(len(head))]
        return "\n".join("  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)) for line in [head, *body])
    return "\n".join(
        ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + ["| " + " | ".join(line) + " |" for line in body]
    )


def section(result: Mapping[str, Any]) -> list[str]:
    """The report's section."""
    lines = [
        "## Robustness to realism",
        "",
        "Every policy again with one realism option on at a time, over "
        f"{', '.join(result['conditions'])} (the benchmark's seeds: the same episodes for every policy and variant). "
        "Mean return over those episodes; in brackets the change of the penalty against the policy's own nominal "
        "return (positive: worse) and its rank among the policies under that variant. Every policy keeps the gains "
        "or weights it has at nominal (none is retuned for a variant). An agent's action is read as the damper's "
        "command (for the MR damper, a normalised action is the fraction of its voltage range); a law commands what "
        "makes the damper act with the coefficient it wants (the passive law: one command). The MR column changes "
        "several things at once: the damper's force range (at 0 V it exerts more than the thesis' c_min, so laws "
        "that command soft damping can gain), its driver's lag, its hysteresis and, for the agents, what their "
        "action means. The clipped LQG's filter models the damper and the delay the environment declares (on the MR "
        "damper, the coefficient its inverse aims at), and so does the LQG inside the residual agents built on it. "
        "n/a: the policy refuses the variant. The payload column draws a vehicle per episode from the episode's seed, "
        "the same for every policy; a laden car rides better on the comfort terms (the heavier body accelerates "
        "less) and its dynamic tyre load is over a larger static one, while its sag brings the bump stops closer, "
        "so that column is read for the order of the policies as much as for their change. "
        "The intervals of robustness.csv are of each mean, not of the paired change.",
        "",
    ]
    lines += [f"- `{v['name']}`: {v['description']}" for v in result["variants"]]
    lines += ["", format_table(result), ""]
    return lines


def write(result: Mapping[str, Any], out: pathlib.Path) -> list[pathlib.Path]:
    """``robustness.csv`` (a row per policy and variant) and ``robustness_episodes.csv``."""
    files = []
    for file_name, rows in (("robustness.csv", result["rows"]), ("robustness_episodes.csv", result["episodes"])):
        keys = list(dict.fromkeys(k for r in rows for k in r))
        path = out / file_name
        with open(path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=keys)
            writer.writeheader()
            writer.writerows(rows)
        files.append(path)
    return files
