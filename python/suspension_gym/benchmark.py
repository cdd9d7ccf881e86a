"""The benchmark: every baseline law and any trained agents over a declared evaluation suite.

``python -m suspension_gym.benchmark`` (or ``suspension-gym-benchmark``). The default suite is
ISO 8608 classes A-D at 40, 60, 80 and 100 km/h with fixed evaluation seeds that no training
run uses, plus the thesis' half-sine bump at 60, 80 and 100 km/h, each a 10 s episode of the
default half car (``--model quarter`` / ``full``: the quarter / full car). Every law runs at the
thesis' gains and at its tuned ones (``law:tuned``; ``--gains``). Every policy is evaluated by
the same code, :func:`evaluate`, on the native vector environment. The report (terminal,
``report.md``, ``summary.csv``, ``episodes.csv``, ``suite.json``) gives per policy the mean
episode reward with a 95 % interval, the ISO 2631 Wk-weighted heave RMS, the RMS pitch (and
roll) acceleration where the body pitches (rolls), the RMS dynamic tyre load ratio and the peak
stroke, each also as % change against passive; the plots (PNG) show the comfort / road-holding
trade-off, bars per metric, the time responses to the 60 km/h bump and the transmissibility,
and ``bump_clip.mp4`` the bump under the best law and the first agent. Trained agents that do not fit the
model (another environment, another observation layout) are refused before anything runs.
``--quick`` runs a reduced suite in well under a minute.

Unless ``--no-bound``, every episode also gets its clairvoyant optimum (:func:`clairvoyant_bound`:
the best found damping sequence for the road known in advance) and the report opens with each
policy's gap closed, ``(R_policy - R_passive) / (R_bound - R_passive)``, per condition and over
the suite with bootstrap intervals; the comfort / road-holding frontier (the optimum of a sweep of
reward weightings, :data:`FRONTIER_ALPHAS`, on one condition) is drawn behind the policies in
``tradeoff.png``. Bounds are cached in ``OUT/bounds/`` and looked up in the recorded
``baselines/results/bounds/`` first, so a run whose episodes and starts match the recorded ones
computes none; a cold computation of the full suite takes minutes (see the report).

Unless ``--no-robustness``, passive, each law at its tuned gains and every agent run again with
one realism option on at a time (sensor noise, a 20 ms measurement delay, a 20 ms damper lag, an
asymmetric damper, the MR damper) on a few of the suite's conditions
(:mod:`suspension_gym.robustness`): the report's robustness section, ``robustness.csv`` and
``robustness_episodes.csv``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import importlib.metadata
import json
import pathlib
import pickle
import sys
import time
import urllib.parse
import urllib.request
import zipfile
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from . import ENV_IDS, HALF_CAR_ID, baselines, policy_file, residual, robustness, thesis

#: Where the shipped agents live, relative to the repository root: the PPO agent trained from
#: scratch on the sensors, and the two CMA-ES residual agents, one on the clipped LQR (the full
#: observation) and one on the clipped LQG (the sensors); see agents/README.md.
SHIPPED_AGENTS = (
    pathlib.Path("agents") / "ppo_half_car",
    pathlib.Path("agents") / "cmaes_residual_lqr_half_car",
    pathlib.Path("agents") / "cmaes_residual_lqg_half_car",
)
#: The first shipped agent (the PPO one).
SHIPPED_AGENT = SHIPPED_AGENTS[0]
#: The per-episode metrics the report summarises, with their units.
METRICS = (
    ("iso_weighted_heave_rms", "ISO 2631 Wk heave RMS", "m/s^2"),
    ("pitch_acc_rms", "RMS pitch acc", "rad/s^2"),
    ("roll_acc_rms", "RMS roll acc", "rad/s^2"),
    ("tyre_load_ratio_rms", "RMS dyn. tyre load ratio", "-"),
    ("stroke_peak", "peak stroke", "m"),
)
#: What the names of the vehicle models read like in reports.
MODEL_NAMES = {env_id: f"{model} car" for model, env_id in ENV_IDS.items()}
#: First seed of the suite; training uses seeds below it (see suspension_gym.train).
SEED_BASE = 20_000_000
#: Suffix of a classical law's name at its tuned gains (``"clipped_lqr:tuned"``).
TUNED_SUFFIX = ":tuned"
#: The reward weightings of the comfort / road-holding frontier: alpha from comfort only (0) to
#: road holding only (1); the comfort terms (heave, pitch, roll) weigh 2 (1 - alpha) times their
#: defaults, the tyre term 2 alpha times its default, and the travel term keeps its default (the
#: rattle space is a constraint of the car at every weighting). alpha = 0.5 is the default reward.
FRONTIER_ALPHAS = (0.0, 0.05, 0.15, 0.3, 0.5, 0.7, 0.85, 0.95, 1.0)
#: The condition the frontier is computed on (else the suite's first ISO condition).
FRONTIER_CONDITION = "ISO C 60 km/h"
#: Reward terms of comfort and of road holding, for the frontier's weightings.
COMFORT_TERMS = ("heave", "pitch", "roll")
ROAD_HOLDING_TERMS = ("tyre",)


@dataclasses.dataclass(frozen=True)
class Condition:
    """One evaluation condition: a name, the environment keywords, and its seeds."""

    name: str
    env_kwargs: dict[str, Any]
    seeds: tuple[int, ...]
    kind: str  # "iso8608" or "bump"


@dataclasses.dataclass
class Suite:
    """The declared evaluation suite."""

    env_id: str = HALF_CAR_ID
    road_classes: tuple[str, ...] = ("A", "B", "C", "D")
    speeds_kmh: tuple[float, ...] = (40.0, 60.0, 80.0, 100.0)
    bump_speeds_kmh: tuple[float, ...] = (60.0, 80.0, 100.0)
    seeds_per_condition: int = 5
    seed_base: int = SEED_BASE
    episode_duration: float = 10.0
    frontier_alphas: tuple[float, ...] = FRONTIER_ALPHAS

    def conditions(self) -> list[Condition]:
        out = []
        for i, road_class in enumerate(self.road_classes):
            for j, speed in enumerate(self.speeds_kmh):
                first = self.seed_base + 1000 * (i * len(self.speeds_kmh) + j)
                out.append(
                    Condition(
                        f"ISO {road_class} {speed:g} km/h",
                        {
                            "road": "iso8608",
                            "road_class": road_class,
                            "speed_kmh": float(speed),
                            "episode_duration": self.episode_duration,
                        },
                        tuple(first + k for k in range(self.seeds_per_condition)),
                        "iso8608",
                    )
                )
        for speed in self.bump_speeds_kmh:
            # The bump road is deterministic: one episode.
            out.append(
                Condition(
                    f"bump {speed:g} km/h",
                    {"road": "bump", "speed_kmh": float(speed), "episode_duration": self.episode_duration},
                    (self.seed_base,),
                    "bump",
                )
            )
        return out

    def to_json(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "conditions": [dataclasses.asdict(c) for c in self.conditions()]}

    @property
    def model_name(self) -> str:
        """``"half car"`` or ``"quarter car"``."""
        return MODEL_NAMES.get(self.env_id, self.env_id)

    @property
    def has_iso_conditions(self) -> bool:
        return bool(self.road_classes and self.speeds_kmh)

    def describe_iso(self) -> str:
        """The ISO 8608 conditions run, e.g. ``"ISO 8608 classes A, B at 40, 60 km/h"``."""
        if not self.has_iso_conditions:
            return "no ISO 8608 conditions"
        classes = ", ".join(self.road_classes)
        return (
            f"ISO 8608 class{'es' if len(self.road_classes) > 1 else ''} {classes} at "
            f"{', '.join(f'{s:g}' for s in self.speeds_kmh)} km/h"
        )

    def describe(self) -> str:
        """One line naming everything the suite runs: model, roads, speeds, seeds, duration."""
        parts = []
        if self.has_iso_conditions:
            parts.append(
                f"{self.describe_iso()} ({self.seeds_per_condition} seed"
                f"{'s' if self.seeds_per_condition > 1 else ''} each from {self.seed_base})"
            )
        if self.bump_speeds_kmh:
            parts.append(f"the half-sine bump at {', '.join(f'{s:g}' for s in self.bump_speeds_kmh)} km/h")
        return f"{self.model_name}, {' and '.join(parts) or 'no conditions'}, {self.episode_duration:g} s episodes"


#: The reduced suite of ``--quick``.
QUICK_SUITE = Suite(
    road_classes=("C",),
    speeds_kmh=(60.0,),
    bump_speeds_kmh=(60.0,),
    seeds_per_condition=2,
    episode_duration=2.0,
    frontier_alphas=(0.0, 0.5, 1.0),
)
#: First seed of the held-out suite (disjoint from training's < 10,000,000, the validation seeds
#: from 10,000,000, the suite's from 20,000,000 and the tuning's from 30,000,000).
HELD_OUT_SEED_BASE = 40_000_000
#: The held-out suite: seeds nothing else uses, at speeds the suite's grid does not drive (between
#: and beyond it: 30 and 110 km/h are outside the training and tuning range 40-100 km/h too; 50,
#: 70 and 90 lie inside that range, which draws a speed per episode), bumps at speeds the suite
#: does not drive; the classes are the suite's (and training's), A-D.
HELD_OUT_SUITE = Suite(
    speeds_kmh=(30.0, 50.0, 70.0, 90.0, 110.0),
    bump_speeds_kmh=(50.0, 70.0, 90.0),
    seeds_per_condition=3,
    seed_base=HELD_OUT_SEED_BASE,
)


#: Environment keywords a training record fixes for its agent: the agent's observations and
#: actions depend on them. (The road and the vehicle are the suite's.)
AGENT_ENV_KEYWORDS = ("normalize_actions", "observation_mode", "control_dt", "physics_dt")
#: Observation modes tried, in order, for an agent without a training record.
OBSERVATION_MODES = ("sensors", "full")
#: Stable-Baselines3 algorithms :func:`load_agent` reads from a ``model.zip``.
SB3_ALGORITHMS = ("PPO", "A2C", "SAC", "TD3")
#: How to get stable-baselines3 when it is missing.
SB3_INSTALL_HINT = 'install the train extra: pip install "suspension-gym[train]"'


def import_sb3() -> Any:
    """``stable_baselines3``, or an ImportError that says how to install it."""
    try:
        import stable_baselines3
    except ImportError as error:
        raise ImportError(f"stable-baselines3 is not installed ({error}); {SB3_INSTALL_HINT}") from error
    return stable_baselines3


def sb3_algorithm(model_file: str | pathlib.Path) -> str:
    """The Stable-Baselines3 algorithm (one of :data:`SB3_ALGORITHMS`) that saved `model_file`,
    read from the zip itself: its ``data`` JSON names the module of the policy class (SAC's and
    TD3's policies have their own; DDPG, a TD3 variant, saves TD3's), and of the actor-critic
    policy that PPO and A2C share, only PPO saves a ``clip_range``."""
    model_file = pathlib.Path(model_file)
    try:
        with zipfile.ZipFile(model_file) as archive:
            data = json.loads(archive.read("data"))
        module = data["policy_class"]["__module__"]
    except (zipfile.BadZipFile, KeyError, TypeError, json.JSONDecodeError) as error:
        raise ValueError(f"invalid `path`: {model_file} is not a Stable-Baselines3 model.zip ({error!r})") from error
    if module == "stable_baselines3.sac.policies":
        return "SAC"
    if module == "stable_baselines3.td3.policies":
        return "TD3"
    if module == "stable_baselines3.common.policies":
        return "PPO" if "clip_range" in data else "A2C"
    raise ValueError(
        f"invalid `path`: {model_file} holds a policy of {module}; load_agent reads models of {', '.join(SB3_ALGORITHMS)}"
    )


class AgentPolicy:
    """A trained agent with the baselines' ``predict`` signature, observation normalisation
    included. Loaded from the ``policy.npz`` that :mod:`suspension_gym.train` exports (plain
    numpy, no torch needed), or from any Stable-Baselines3 ``model.zip`` of
    :data:`SB3_ALGORITHMS` (the algorithm is read from the zip), with the observation
    normalisation of a ``vecnormalize.pkl`` beside it if there is one.

    A ``training_record.json`` beside the files gives the agent's name, the environment it was
    trained on (``env_id``) and the keywords its observations and actions depend on
    (``env_kwargs``). Without one, the agent's spaces say what they can: actions normalised when
    its action space is Box(-1, 1); the model and observation mode are those whose observation
    and action sizes fit (:meth:`env_kwargs_for`).
    """

    def __init__(self, path: str | pathlib.Path) -> None:
        path = pathlib.Path(path)
        if path.is_dir():
            directory = path
            candidates = [path / "policy.npz", path / "model.zip"]
            policy_path = next((c for c in candidates if c.exists()), None)
            if policy_path is None:
                raise ValueError(
                    f"invalid `path`: {path} holds neither a policy.npz (exported by "
                    "suspension_gym.train) nor a Stable-Baselines3 model.zip"
                )
        else:
            directory, policy_path = path.parent, path
        record_path = directory / "training_record.json"
        #: The training record (empty without one).
        self.record: dict[str, Any] = json.loads(record_path.read_text()) if record_path.exists() else {}
        #: The file the policy was loaded from.
        self.path = policy_path
        self.name = str(self.record.get("name", directory.resolve().name))
        #: The environment id the agent was trained on (None when there is no record of it).
        self.env_id: str | None = self.record.get("env_id")
        self.algorithm: str | None = None
        self._sb3: Any = None
        self._vecnormalize: Any = None
        self._mlp: policy_file.MlpPolicy | None = None
        if policy_path.suffix == ".zip":
            self._load_sb3(policy_path, directory / "vecnormalize.pkl")
        elif policy_path.suffix == ".npz":
            self._load_npz(policy_path)
        else:
            raise ValueError(f"invalid `path`: {policy_path} is neither a policy.npz nor a model.zip")
        self.action_dim = int(self.low.shape[0])
        #: Whether the agent acts in [-1, 1] (normalize_actions=True): read off its action space.
        self.normalize_actions = bool(np.all(self.low == -1.0) and np.all(self.high == 1.0))
        recorded = self.record.get("env_kwargs", {})
        #: The keywords the environment needs for this policy's observations and actions (the
        #: observation mode of an agent without a record is found by :meth:`env_kwargs_for`).
        self.env_kwargs = {k: recorded[k] for k in AGENT_ENV_KEYWORDS if k in recorded}
        self.env_kwargs["normalize_actions"] = self.normalize_actions
        #: The law a residual agent corrects (``residual`` in its record or its policy.npz), else None: such an
        #: agent's outputs are corrections, and :meth:`bind` makes the policy that acts.
        recorded_law = self.record.get("residual") or (self._mlp.residual if self._mlp is not None else None)
        self.residual: residual.ResidualSpec | None = residual.ResidualSpec.from_dict(recorded_law) if recorded_law else None
        self._fitted: dict[str, dict[str, Any]] = {}

    def _load_npz(self, path: pathlib.Path) -> None:
        self._mlp = policy_file.read(path, algorithm=str(self.record.get("algo", "unknown")))
        self.low, self.high = self._mlp.action_low, self._mlp.action_high
        self.observation_dim = self._mlp.observation_dim
        self.algorithm = self._mlp.algorithm

    def _load_sb3(self, model_file: pathlib.Path, vecnormalize_file: pathlib.Path) -> None:
        sb3 = import_sb3()
        self.algorithm = sb3_algorithm(model_file)
        self._sb3 = getattr(sb3, self.algorithm).load(model_file, device="cpu")
        observation_space, action_space = self._sb3.observation_space, self._sb3.action_space
        if not isinstance(observation_space, gym.spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(f"invalid `path`: {model_file} takes observations {observation_space}, not a vector")
        if not isinstance(action_space, gym.spaces.Box) or len(action_space.shape) != 1:
            raise ValueError(f"invalid `path`: {model_file} acts in {action_space}, not in a Box of damping values")
        self.observation_dim = int(observation_space.shape[0])
        self.low = np.asarray(action_space.low, dtype=np.float64)
        self.high = np.asarray(action_space.high, dtype=np.float64)
        if vecnormalize_file.exists():
            with open(vecnormalize_file, "rb") as f:
                self._vecnormalize = pickle.load(f)

    def env_kwargs_for(self, env_id: str) -> dict[str, Any]:
        """The environment keywords under which this agent acts in `env_id`. Raises ValueError
        saying why when the agent does not fit: trained on another environment (its record), or
        observation or action sizes that differ from the environment's."""
        if env_id in self._fitted:
            return dict(self._fitted[env_id])
        if self.env_id is not None and self.env_id != env_id:
            raise ValueError(f"agent {self.name!r} was trained on {self.env_id} (its training_record.json), not on {env_id}")
        if "observation_mode" in self.env_kwargs or self.record:
            candidates = [dict(self.env_kwargs)]
        else:
            candidates = [{**self.env_kwargs, "observation_mode": mode} for mode in OBSERVATION_MODES]
        sizes = []
        for kwargs in candidates:
            # Any: gym.make is typed as a bare Env, whose spaces have no shape, low or high.
            env: Any = gym.make(env_id, disable_env_checker=True, **kwargs)
            observation_dim, action_space = env.observation_space.shape[0], env.action_space
            env.close()
            if action_space.shape != (self.action_dim,):
                raise ValueError(
                    f"agent {self.name!r} outputs {self.action_dim} damping values per step, but "
                    f"{env_id} ({MODEL_NAMES.get(env_id, env_id)}) takes {action_space.shape[0]}"
                )
            if not (np.allclose(action_space.low, self.low) and np.allclose(action_space.high, self.high)):
                raise ValueError(
                    f"agent {self.name!r} acts in [{self.low}, {self.high}], but {env_id} with "
                    f"{kwargs} in [{action_space.low}, {action_space.high}]"
                )
            if observation_dim == self.observation_dim:
                self._fitted[env_id] = kwargs
                return dict(kwargs)
            sizes.append(f"{observation_dim} with observation_mode={kwargs.get('observation_mode', 'sensors')!r}")
        raise ValueError(
            f"agent {self.name!r} takes {self.observation_dim} observations, but {env_id} gives {' or '.join(sizes)}"
        )

    def bind(self, env: Any) -> Any:
        """The policy that acts in `env` (a suspension_gym env, single or vector): the agent
        itself, or for a residual agent a :class:`~suspension_gym.residual.ResidualPolicy` (the
        law built for `env`, corrected by the agent)."""
        if self.residual is None:
            return self
        return residual.ResidualPolicy(_Corrections(self), self.residual, env)

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """Deterministic actions (float32) for ``(obs_dim,)`` or ``(N, obs_dim)``. A residual
        agent's outputs are no actions: ValueError, saying to :meth:`bind` it to the env."""
        if self.residual is not None:
            raise ValueError(
                f"agent {self.name!r} corrects {self.residual.law!r} (a residual agent): act with agent.bind(env).predict(obs)"
            )
        return self.outputs(observation)

    def outputs(self, observation: Any) -> tuple[np.ndarray, None]:
        """The network's deterministic outputs (float32) for ``(obs_dim,)`` or ``(N, obs_dim)``:
        actions, or a residual agent's corrections."""
        obs = np.asarray(observation, dtype=np.float64)
        if self._sb3 is not None:
            if self._vecnormalize is not None:
                obs = self._vecnormalize.normalize_obs(obs)
            action, _ = self._sb3.predict(obs, deterministic=True)
            return np.asarray(action, dtype=np.float32), None
        assert self._mlp is not None  # an agent is loaded from a model.zip (SB3) or a policy.npz
        return self._mlp.act(obs), None

    def __repr__(self) -> str:
        return f"AgentPolicy({self.name!r}, {self.algorithm or 'unknown algorithm'}, {self.path})"


def _bound(policy: Any, env: Any) -> Any:
    """`policy` acting in `env`: a trained agent bound to it (:meth:`AgentPolicy.bind`), any
    other policy as it is."""
    return policy.bind(env) if isinstance(policy, AgentPolicy) else policy


class _Corrections:
    """A residual agent's outputs with the ``predict`` signature (what the residual policy adds)."""

    def __init__(self, agent: AgentPolicy) -> None:
        self.agent = agent
        self.name = agent.name

    def predict(self, observation: Any, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return self.agent.outputs(observation)

    def __repr__(self) -> str:
        return repr(self.agent)


def load_agent(path: str | pathlib.Path) -> AgentPolicy:
    """A trained agent as a policy with the baselines' ``predict`` signature: a directory
    written by suspension_gym.train (its ``policy.npz``) or holding an SB3 ``model.zip`` (and
    optionally ``vecnormalize.pkl`` and ``training_record.json``), or either file itself."""
    path = pathlib.Path(path)
    if not path.exists():
        raise ValueError(f"invalid `path`: {path} does not exist")
    return AgentPolicy(path)


def repository_roots() -> list[pathlib.Path]:
    """Where this package's source checkout is: the directory two levels above the package
    (a checkout, or an editable install), and the local directory pip installed it from (its
    ``direct_url.json``, PEP 610). Never the working directory."""
    roots = [pathlib.Path(__file__).resolve().parents[2]]
    try:
        text = importlib.metadata.distribution("suspension-gym").read_text("direct_url.json")
    except importlib.metadata.PackageNotFoundError:
        text = None
    if text:
        url = urllib.parse.urlparse(json.loads(text).get("url", ""))
        if url.scheme == "file":
            roots.append(pathlib.Path(urllib.request.url2pathname(url.path)))
    return list(dict.fromkeys(roots))


def find_shipped_agents() -> list[pathlib.Path]:
    """The directories of the shipped agents (:data:`SHIPPED_AGENTS`) that are in the repository
    (the first root holding each)."""
    found = []
    for agent in SHIPPED_AGENTS:
        for root in repository_roots():
            candidate = root / agent
            if (candidate / "policy.npz").exists() or (candidate / "model.zip").exists():
                found.append(candidate)
                break
    return found


def find_shipped_agent() -> pathlib.Path | None:
    """The directory of the first shipped agent (:data:`SHIPPED_AGENT`, the PPO one), or None."""
    found = [path for path in find_shipped_agents() if path.name == SHIPPED_AGENT.name]
    return found[0] if found else None


def _policy_env_kwargs(policy: Any, env_id: str) -> dict[str, Any]:
    if isinstance(policy, baselines.Policy):
        return policy.env_kwargs
    if isinstance(policy, AgentPolicy):
        return policy.env_kwargs_for(env_id)
    return dict(getattr(policy, "env_kwargs", {}))


def law_and_gains(name: str) -> tuple[str, str]:
    """The law and the gains a baseline policy's name in the benchmark means: ``"skyhook_on_off"``
    is the law at the thesis' gains, ``"skyhook_on_off" + TUNED_SUFFIX`` at the tuned ones
    (:func:`suspension_gym.baselines.tuned_gains`). ValueError for anything else."""
    law = name.removesuffix(TUNED_SUFFIX)
    if law not in baselines.NAMES:
        raise ValueError(
            f"invalid policy {name!r}: must be one of {', '.join(baselines.NAMES)}, optionally followed "
            f"by {TUNED_SUFFIX!r} for its tuned gains"
        )
    return law, "tuned" if name.endswith(TUNED_SUFFIX) else "thesis"


def evaluate(
    policy: Any,
    env_id: str,
    env_kwargs: Mapping[str, Any],
    seeds: Sequence[int],
    trace: bool = False,
    record_actions: bool = False,
) -> dict[str, Any]:
    """Run one episode per seed (all at once, on the native vector env) and return
    ``{"return": array, <metric>: array, ...}`` per episode, in seed order.

    ``policy`` is a baseline name, a :class:`~suspension_gym.baselines.Policy`, an
    :class:`AgentPolicy` (refused with ValueError when it does not fit `env_id`), or anything
    with ``predict(obs) -> (actions, _)`` (then ``env_kwargs`` must fit it). With ``trace=True``
    the first episode is also recorded at every physics step (``result["trace"]``). With
    ``record_actions=True`` the actions stepped are returned too: ``result["actions"]`` (seeds x
    steps x dampers, float32 as the environment takes them; NaN after a terminated episode's
    end) and ``result["normalize_actions"]`` (whether they are in [-1, 1]).
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("invalid `seeds`: empty; give at least one seed (one episode per seed)")
    kwargs = dict(env_kwargs)
    if isinstance(policy, str):
        law, gains = law_and_gains(policy)
        kwargs.update(baselines.required_env_kwargs(law))
    else:
        kwargs.update(_policy_env_kwargs(policy, env_id))
    # Any: the native vector env (its trace, one seed per sub-environment), typed as a bare VectorEnv.
    venv: Any = gym.make_vec(env_id, num_envs=len(seeds), vectorization_mode="vector_entry_point", num_threads=1, **kwargs)
    if isinstance(policy, str):
        policy = baselines.make(law, venv, gains=gains)
    else:
        policy = _bound(policy, venv)
    if trace:
        venv.unwrapped.set_trace(0)
    obs, _ = venv.reset(seed=seeds)
    recorded = []

    def record(obs: np.ndarray, actions: Any, done: np.ndarray) -> None:
        step = np.array(actions, dtype=np.float32).reshape(len(seeds), -1)
        step[done] = np.nan
        recorded.append(step)

    result: dict[str, Any] = run_episodes(venv, obs, lambda o: policy.predict(o)[0], record if record_actions else None)
    if trace:
        result["trace"] = venv.unwrapped.take_trace()
    if record_actions:
        result["actions"] = np.stack(recorded, axis=1)
        result["normalize_actions"] = bool(venv.unwrapped.normalize_actions)
    venv.close()
    return result


def run_episodes(
    venv: Any,
    obs: np.ndarray,
    act: Callable[[np.ndarray], Any],
    on_step: Callable[[np.ndarray, Any, np.ndarray], None] | None = None,
) -> dict[str, np.ndarray]:
    """Step every row of the vector env `venv`, just reset to the observations `obs`, until each
    has ended one episode; ``act(obs)`` gives the actions, and ``on_step(obs, actions, done)``
    sees each step before it is taken (`done`: the rows already ended, whose actions count for
    nothing). Returns ``{"return": ...}`` and the env's episode infos, one value per row."""
    rows = len(obs)
    returns = np.zeros(rows)
    done = np.zeros(rows, dtype=bool)
    result: dict[str, np.ndarray] = {}
    while not done.all():
        actions = act(obs)
        if on_step is not None:
            on_step(obs, actions, done)
        obs, rewards, terminated, truncated, info = venv.step(actions)
        returns += np.where(done, 0.0, rewards)
        ended = (terminated | truncated) & ~done
        for key, values in info.items():
            if not key.startswith("_"):
                column = result.setdefault(key, np.full(rows, np.nan))
                column[ended] = values[ended]
        done |= ended
    result["return"] = returns
    return result


def _bootstrap_interval(per_condition: list[np.ndarray], rng: np.random.Generator, resamples: int = 2000) -> tuple[float, float]:
    """95 % interval of the mean over all episodes, resampling seeds within each condition."""
    n_total = sum(len(r) for r in per_condition)
    totals = np.zeros(resamples)
    for r in per_condition:
        totals += r[rng.integers(0, len(r), size=(resamples, len(r)))].sum(axis=1)
    means = totals / n_total
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def default_trace_condition(suite: Suite) -> str | None:
    """The bump condition whose first episode the plots show: 60 km/h (the thesis' figures) if
    the suite runs it, else its first bump; None without bumps."""
    bumps = [c.name for c in suite.conditions() if c.kind == "bump"]
    return "bump 60 km/h" if "bump 60 km/h" in bumps else (bumps[0] if bumps else None)


def run_suite(
    policies: dict[str, Any], suite: Suite, progress: Callable[[str], None] | None = None, trace_condition: str | None = None
) -> dict[str, Any]:
    """Evaluate every policy over every condition of the suite. The first episode of
    `trace_condition` (default: :func:`default_trace_condition`) is recorded for the plots."""
    conditions = suite.conditions()
    if trace_condition is None:
        trace_condition = default_trace_condition(suite)
    episodes: list[dict[str, Any]] = []
    traces: dict[str, dict[str, np.ndarray]] = {}
    actions: dict[str, dict[str, dict[str, Any]]] = {}
    try:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(policies) * len(conditions), desc="benchmark", unit="run", disable=progress is None)
    except ImportError:  # tqdm is in the benchmark and train extras
        bar = None
    for name, policy in policies.items():
        for condition in conditions:
            want_trace = condition.name == trace_condition
            r = evaluate(policy, suite.env_id, condition.env_kwargs, condition.seeds, trace=want_trace, record_actions=True)
            if want_trace:
                traces[name] = r.pop("trace")
            actions.setdefault(name, {})[condition.name] = {
                "actions": r.pop("actions"),
                "normalize_actions": r.pop("normalize_actions"),
            }
            for k, seed in enumerate(condition.seeds):
                row = {
                    "policy": name,
                    "condition": condition.name,
                    "kind": condition.kind,
                    "seed": seed,
                    "return": float(r["return"][k]),
                }
                row.update({key: float(values[k]) for key, values in r.items() if key != "return"})
                episodes.append(row)
            if bar is not None:
                bar.update(1)
            elif progress is not None:
                progress(f"{name}: {condition.name}")
    if bar is not None:
        bar.close()
    trace_speed = next((c.env_kwargs["speed_kmh"] for c in conditions if c.name == trace_condition), None)
    return {
        "suite": suite,
        "episodes": episodes,
        "traces": traces,
        "policies": list(policies),
        "trace_condition": trace_condition,
        "trace_speed_kmh": trace_speed,
        "actions": actions,
    }


def clairvoyant_bound(
    env_id: str, env_kwargs: dict[str, Any], seeds: Sequence[int], start_policies: Any = (), **options: Any
) -> dict[str, Any]:
    """The clairvoyant optimum of each seed's episode: the best found upper estimate of what any
    policy, even one that knows the road in advance, can score on it (a local optimum of a
    non-convex problem, never worse than any start); see :func:`suspension_gym.bound.clairvoyant_bound`.

    Returns ``{"return": per seed, "actions": seeds x steps x dampers (float32, the env's action
    units), ...optimiser diagnostics}``. Keywords: ``cache_dir``, ``workers``."""
    from . import bound

    return bound.clairvoyant_bound(env_id, env_kwargs, seeds, start_policies, **options)


def frontier_condition(suite: Suite) -> Condition | None:
    """The condition of the trade-off frontier: :data:`FRONTIER_CONDITION` if the suite runs it,
    else its first ISO condition; None without ISO conditions or weightings."""
    iso = [c for c in suite.conditions() if c.kind == "iso8608"]
    if not iso or not suite.frontier_alphas:
        return None
    return next((c for c in iso if c.name == FRONTIER_CONDITION), iso[0])


def frontier_weights(defaults: dict[str, float], alpha: float) -> dict[str, float]:
    """The reward weights of frontier weighting `alpha` (see :data:`FRONTIER_ALPHAS`)."""
    out = {}
    for term, weight in defaults.items():
        if term in COMFORT_TERMS:
            out[term] = 2.0 * (1.0 - alpha) * weight
        elif term in ROAD_HOLDING_TERMS:
            out[term] = 2.0 * alpha * weight
        else:
            out[term] = weight
    return out


def shipped_bounds_dirs() -> list[pathlib.Path]:
    """The recorded bounds shipped with the repository: ``baselines/results/bounds`` (the half
    car's report) and ``baselines/results/*/bounds`` (the other models' reports)."""
    dirs = []
    for root in repository_roots():
        results = root / "baselines" / "results"
        dirs += [d for d in [results / "bounds", *sorted(results.glob("*/bounds"))] if d.is_dir()]
    return dirs


def compute_bounds(
    results: dict[str, Any],
    cache_dir: str | pathlib.Path | None,
    lookup_dirs: Sequence[str | pathlib.Path] = (),
    progress: Callable[[str], None] | None = None,
    workers: int | None = None,
) -> None:
    """The clairvoyant optimum of every episode of the suite run in `results` (from
    :func:`run_suite`) and the comfort / road-holding frontier, added to `results` as
    ``"bounds"`` (per condition: the entries of :func:`suspension_gym.bound.bound_episode`, their
    returns, and the metrics of their actions replayed through the environment) and
    ``"frontier"``. Starts: the actions every policy of the run stepped with (and every classical
    law, run here if the suite did not), each episode's own; the frontier starts from the
    classical laws and, along the weightings of one seed, from the previous weighting's optimum.
    Bounds are looked up in `cache_dir` and `lookup_dirs` before anything is computed."""
    from . import bound

    suite: Suite = results["suite"]
    conditions = suite.conditions()
    recorded = results["actions"]
    started = time.time()
    laws = [n for n in baselines.NAMES]
    starters = list(dict.fromkeys(laws + list(results["policies"])))
    for name in starters:
        if name in recorded:
            continue
        for condition in conditions:
            r = evaluate(name, suite.env_id, condition.env_kwargs, condition.seeds, record_actions=True)
            recorded.setdefault(name, {})[condition.name] = {"actions": r["actions"], "normalize_actions": r["normalize_actions"]}

    def starts_of(condition: Condition, names: Sequence[str]) -> list[dict[str, np.ndarray]]:
        env: Any = gym.make(suite.env_id, disable_env_checker=True, **condition.env_kwargs)
        low, high = env.unwrapped.damping_bounds
        normalized = bool(env.unwrapped.normalize_actions)
        steps = env.unwrapped.episode_steps
        env.close()
        per_seed: list[dict[str, np.ndarray]] = [{} for _ in condition.seeds]
        for name in names:
            rec = recorded[name][condition.name]
            if rec["actions"].shape[1] == steps:
                bound.add_starts(per_seed, name, rec, normalized, low, high)
        return per_seed

    jobs, owners = [], []
    for condition in conditions:
        for seed, starts in zip(condition.seeds, starts_of(condition, starters)):
            jobs.append({"env_kwargs": condition.env_kwargs, "seed": seed, "starts": starts})
            owners.append(condition.name)
    entries = bound.episode_bounds(suite.env_id, jobs, cache_dir, lookup_dirs, workers=workers, progress=progress)
    bounds: dict[str, dict[str, Any]] = {}
    for condition in conditions:
        mine = [e for e, owner in zip(entries, owners) if owner == condition.name]
        actions = np.stack([e["actions"] for e in mine])
        replayed = bound.replay(suite.env_id, condition.env_kwargs, condition.seeds, actions)
        returns = np.array([e["return"] for e in mine])
        bounds[condition.name] = {
            "entries": mine,
            "return": returns,
            "metrics": replayed,
            "replay_error": float(np.max(np.abs(replayed["return"] - returns) / np.abs(returns))),
        }
    results["bounds"] = bounds

    frontier: list[dict[str, Any]] = []
    frontier_cond = frontier_condition(suite)
    if frontier_cond is not None:
        env: Any = gym.make(suite.env_id, disable_env_checker=True, **frontier_cond.env_kwargs)
        defaults = dict(env.unwrapped.reward_weights)
        env.close()
        law_starts = starts_of(frontier_cond, laws)
        weightings = [frontier_weights(defaults, a) for a in suite.frontier_alphas]
        chains = [
            [
                {"env_kwargs": {**frontier_cond.env_kwargs, "reward_weights": w}, "seed": seed, "starts": starts}
                for w in weightings
            ]
            for seed, starts in zip(frontier_cond.seeds, law_starts)
        ]
        chained = bound.chained_bounds(suite.env_id, chains, cache_dir, lookup_dirs, workers=workers, progress=progress)
        for k, (alpha, weights) in enumerate(zip(suite.frontier_alphas, weightings)):
            mine = [chain[k] for chain in chained]
            kwargs = {**frontier_cond.env_kwargs, "reward_weights": weights}
            replayed = bound.replay(suite.env_id, kwargs, frontier_cond.seeds, np.stack([e["actions"] for e in mine]))
            frontier.append(
                {
                    "alpha": float(alpha),
                    "weights": weights,
                    "condition": frontier_cond.name,
                    "seeds": list(frontier_cond.seeds),
                    "entries": mine,
                    "metrics": replayed,
                    "return": np.array([e["return"] for e in mine]),
                }
            )
    results["frontier"] = frontier
    results["bound_seconds"] = time.time() - started


def bound_timing(results: dict[str, Any]) -> dict[str, Any]:
    """What computing the bounds cost: CPU seconds per episode (as recorded when computed, on
    one core), gradient evaluations, iterations, how many were looked up."""
    entries = [e for b in results.get("bounds", {}).values() for e in b["entries"]]
    frontier = [e for f in results.get("frontier", []) for e in f["entries"]]

    def stats(es: list[dict[str, Any]]) -> dict[str, Any]:
        if not es:
            return {}
        seconds = np.array([e["seconds"] for e in es])
        return {
            "episodes": len(es),
            "cached": int(sum(e["cached"] for e in es)),
            "cpu_seconds_total": float(seconds.sum()),
            "cpu_seconds_median": float(np.median(seconds)),
            "cpu_seconds_max": float(seconds.max()),
            "gradient_ms_median": 1e3 * float(np.median([e["gradient_seconds"] for e in es])),
            "iterations_median": float(np.median([e["iterations"] for e in es])),
            "evaluations_median": float(np.median([e["evaluations"] for e in es])),
        }

    return {"bounds": stats(entries), "frontier": stats(frontier)}


def gap_closed(results: dict[str, Any], resamples: int = 2000) -> dict[str, Any]:
    """Each policy's ``gap_closed = (R_policy - R_passive) / (R_bound - R_passive)`` (0 =
    passive, 1 = the clairvoyant optimum), per condition (from the condition's mean returns)
    and over the suite: the mean over the conditions (each condition weighs the same) and pooled
    (the sums over every episode: conditions weigh by their reward scale). 95 % bootstrap
    intervals resample the seeds within each condition, the same seeds for the policy, the
    passive car and the bound (paired). Returns ``{"per_condition": rows, "suite": {policy:
    {...}}}``."""
    rng = np.random.default_rng(12)
    suite: Suite = results["suite"]
    bounds = results["bounds"]
    episodes = results["episodes"]
    conditions = [c for c in suite.conditions() if c.name in bounds]

    def returns(policy: str, condition: Condition) -> np.ndarray:
        by_seed = {e["seed"]: e["return"] for e in episodes if e["policy"] == policy and e["condition"] == condition.name}
        return np.array([by_seed[s] for s in condition.seeds])

    resampled = {c.name: rng.integers(0, len(c.seeds), size=(resamples, len(c.seeds))) for c in conditions}
    per_condition, suite_stats = [], {}
    for policy in results["policies"]:
        gaps, gap_draws, num_draws, den_draws = [], [], np.zeros(resamples), np.zeros(resamples)
        num_total = den_total = 0.0
        for c in conditions:
            r, r0, rb = returns(policy, c), returns("passive", c), bounds[c.name]["return"]
            num, den = r - r0, rb - r0
            gap = float(num.mean() / den.mean()) if den.mean() > 0 else float("nan")
            idx = resampled[c.name]
            draws = num[idx].mean(axis=1) / den[idx].mean(axis=1)
            gaps.append(gap)
            gap_draws.append(draws)
            num_draws += num[idx].sum(axis=1)
            den_draws += den[idx].sum(axis=1)
            num_total += num.sum()
            den_total += den.sum()
            per_condition.append(
                {
                    "policy": policy,
                    "condition": c.name,
                    "gap_closed": gap,
                    "ci_low": float(np.percentile(draws, 2.5)),
                    "ci_high": float(np.percentile(draws, 97.5)),
                    "mean_return": float(r.mean()),
                    "passive_return": float(r0.mean()),
                    "bound_return": float(rb.mean()),
                    "episodes": len(r),
                }
            )
        mean_draws = np.mean(gap_draws, axis=0)
        pooled_draws = num_draws / den_draws
        suite_stats[policy] = {
            "gap_closed": float(np.mean(gaps)),
            "gap_closed_ci_low": float(np.percentile(mean_draws, 2.5)),
            "gap_closed_ci_high": float(np.percentile(mean_draws, 97.5)),
            "gap_closed_pooled": float(num_total / den_total) if den_total > 0 else float("nan"),
            "gap_closed_pooled_ci_low": float(np.percentile(pooled_draws, 2.5)),
            "gap_closed_pooled_ci_high": float(np.percentile(pooled_draws, 97.5)),
        }
    return {"per_condition": per_condition, "suite": suite_stats}


def reported_metrics(rows: list[dict[str, Any]]) -> list[tuple[str, str, str]]:
    """The entries of :data:`METRICS` the rows have (the quarter car has no pitch, only the full
    car rolls)."""
    return [m for m in METRICS if rows and all(m[0] in r for r in rows)]


def summarise(results: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per policy: mean return with its 95 % interval, mean metrics over the ISO
    conditions (bumps are reported by their return only; a suite without ISO conditions gives
    the bumps' metrics), and % changes against passive. Metrics the model does not have (the
    quarter car's pitch) are left out."""
    rng = np.random.default_rng(0)
    rows = []
    episodes = results["episodes"]
    for name in results["policies"]:
        mine = [e for e in episodes if e["policy"] == name]
        by_condition: dict[str, list[float]] = {}
        for e in mine:
            by_condition.setdefault(e["condition"], []).append(e["return"])
        per_condition = [np.array(v) for v in by_condition.values()]
        returns = np.concatenate(per_condition)
        lo, hi = _bootstrap_interval(per_condition, rng)
        row: dict[str, Any] = {
            "policy": name,
            "mean_reward": float(returns.mean()),
            "ci_low": lo,
            "ci_high": hi,
            "episodes": len(returns),
        }
        iso = [e for e in mine if e["kind"] == "iso8608"] or mine
        for key, _, _ in METRICS:
            values = [e[key] for e in iso if key in e]
            if len(values) == len(iso):
                row[key] = float(np.mean(values))
        rows.append(row)
    metrics = reported_metrics(rows)
    passive = next((r for r in rows if r["policy"] == "passive"), None)
    for row in rows:
        for key in ["mean_reward"] + [m[0] for m in metrics]:
            if passive is None or passive[key] == 0:
                row[key + "_vs_passive_pct"] = float("nan")
            elif key == "mean_reward":
                # Rewards are penalties: a positive change is a smaller penalty, an improvement.
                row[key + "_vs_passive_pct"] = 100.0 * (row[key] - passive[key]) / abs(passive[key])
            else:
                row[key + "_vs_passive_pct"] = 100.0 * (row[key] - passive[key]) / passive[key]
    if results.get("bounds") and passive is not None:
        gaps = gap_closed(results)
        results["gap_closed"] = gaps
        for row in rows:
            row.update(gaps["suite"][row["policy"]])
    return rows


def format_table(rows: list[dict[str, Any]], markdown: bool = True) -> str:
    """The summary as a Markdown table (or aligned text), with the metrics the rows have."""
    metrics = reported_metrics(rows)
    head = ["policy", "mean reward [95% CI]", "vs passive"]
    for _, title, unit in metrics:
        head += [f"{title} ({unit})", "vs passive"]
    body = []
    for r in rows:
        line = [
            r["policy"],
            f"{r['mean_reward']:.1f} [{r['ci_low']:.1f}, {r['ci_high']:.1f}]",
            f"{r['mean_reward_vs_passive_pct']:+.1f}%",
        ]
        for key, _, _ in metrics:
            line += [f"{r[key]:.4g}", f"{r[key + '_vs_passive_pct']:+.1f}%"]
        body.append(line)
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
        lines += ["| " + " | ".join(b) + " |" for b in body]
        return "\n".join(lines)
    widths = [max(len(x[i]) for x in [head] + body) for i in range(len(head))]
    return "\n".join("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(x, widths))) for x in [head] + body)


def _duration(seconds: float) -> str:
    return f"{seconds / 60:.1f} min" if seconds >= 120 else f"{seconds:.0f} s"


def _pct(x: float) -> str:
    return f"{100.0 * x:.1f} %" if np.isfinite(x) else "n/a"


def format_gap_table(rows: list[dict[str, Any]], markdown: bool = True) -> str:
    """Gap closed per policy, best first: over the suite (the mean over the conditions, and
    pooled over the episodes) with 95 % intervals, beside the mean reward."""
    head = ["policy", "gap closed, suite mean [95% CI]", "pooled over episodes [95% CI]", "mean reward"]
    ordered = sorted(rows, key=lambda r: -r["gap_closed"] if np.isfinite(r["gap_closed"]) else np.inf)
    body = [
        [
            r["policy"],
            f"{_pct(r['gap_closed'])} [{_pct(r['gap_closed_ci_low'])}, {_pct(r['gap_closed_ci_high'])}]",
            f"{_pct(r['gap_closed_pooled'])} [{_pct(r['gap_closed_pooled_ci_low'])}, {_pct(r['gap_closed_pooled_ci_high'])}]",
            f"{r['mean_reward']:.1f}",
        ]
        for r in ordered
    ]
    return _render(head, body, markdown)


def _render(head: list[str], body: list[list[str]], markdown: bool = True) -> str:
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
        return "\n".join(lines + ["| " + " | ".join(b) + " |" for b in body])
    widths = [max(len(x[i]) for x in [head] + body) for i in range(len(head))]
    return "\n".join("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(x, widths))) for x in [head] + body)


def _short(condition: str) -> str:
    return condition.replace(" km/h", "").replace("ISO ", "")


def format_condition_gaps(results: dict[str, Any]) -> str:
    """Gap closed (%) per policy (rows) and condition (columns)."""
    per = results["gap_closed"]["per_condition"]
    conditions = list(dict.fromkeys(r["condition"] for r in per))
    head = ["policy"] + [_short(c) for c in conditions]
    value = {(r["policy"], r["condition"]): r["gap_closed"] for r in per}
    body = [[p] + [f"{100 * value[(p, c)]:.0f}" for c in conditions] for p in results["policies"]]
    return _render(head, body)


def bound_rows(results: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per episode of the suite: its bound, the passive car's and the best start's
    returns, the optimiser's work, and the metrics of the bound's actions replayed."""
    rows = []
    for condition, b in results["bounds"].items():
        for k, e in enumerate(b["entries"]):
            row = {
                "condition": condition,
                "seed": e["seed"],
                "bound_return": e["return"],
                "passive_return": e["start_returns"].get("passive", float("nan")),
                "best_start": e["best_start"],
                "best_start_return": e["best_start_return"],
                "source": e["source"],
                "iterations": e["iterations"],
                "evaluations": e["evaluations"],
            }
            for key, _, _ in METRICS + (("liftoff_fraction", "", ""),):
                if key in b["metrics"]:
                    row[key] = float(b["metrics"][key][k])
            rows.append(row)
    return rows


def frontier_rows(results: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per weighting of the frontier: the weights and the means over the seeds of the
    clairvoyant optimum's return (under those weights) and metrics."""
    rows = []
    for f in results.get("frontier", []):
        row: dict[str, Any] = {"alpha": f["alpha"], "condition": f["condition"], "seeds": len(f["seeds"])}
        row.update({f"weight_{term}": w for term, w in f["weights"].items()})
        row["mean_return"] = float(np.mean(f["return"]))
        for key in ("iso_weighted_heave_rms", "pitch_acc_rms", "tyre_load_ratio_rms", "stroke_peak", "liftoff_fraction"):
            if key in f["metrics"]:
                row[key] = float(np.mean(f["metrics"][key]))
        row["iterations_mean"] = float(np.mean([e["iterations"] for e in f["entries"]]))
        rows.append(row)
    return rows


def frontier_points(results: dict[str, Any]) -> list[dict[str, Any]]:
    """Each policy's mean metrics on the frontier's condition (the points drawn beside it)."""
    frontier = results.get("frontier") or []
    if not frontier:
        return []
    condition = frontier[0]["condition"]
    points = []
    for name in results["policies"]:
        mine = [e for e in results["episodes"] if e["policy"] == name and e["condition"] == condition]
        row = {"policy": name}
        for key in ("iso_weighted_heave_rms", "tyre_load_ratio_rms", "return"):
            row[key] = float(np.mean([e[key] for e in mine]))
        points.append(row)
    return points


def _write_csv(path: pathlib.Path, rows: list[dict[str, Any]]) -> pathlib.Path:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    return path


def bound_section(results: dict[str, Any]) -> list[str]:
    """The report's text on the bounds: what they are, what they cost, per condition."""
    timing = bound_timing(results)
    b, fr = timing["bounds"], timing.get("frontier") or {}
    from . import bound

    text = [
        "## The clairvoyant optimum (the bound)",
        "",
        "For every episode (an environment configuration and a seed: the road is known in advance) the damping "
        "sequence per control step and damper within [c_min, c_max] that maximises the episode's return under "
        "exactly the environment's dynamics and reward, found by SciPy's L-BFGS-B on the exact gradient (the "
        "discrete adjoint of the engine's step, env-core `env/adjoint.rs`), multi-started from the actions of every "
        f"policy of this run; the {bound.N_OPTIMISED_STARTS - 1} best starts and the passive car are optimised "
        f"({bound.LBFGSB_OPTIONS['maxiter']} iterations at most each) and the best result (or start) is kept. It "
        "is the best found upper estimate of what any policy, even one that knows the road, can score: the problem "
        "is non-convex, so it is a local optimum, not a proof of optimality; it is never below any policy of the run "
        "on its episode. The bound's actions replayed open-loop through the environment score its return "
        f"(largest relative difference {max(v['replay_error'] for v in results['bounds'].values()):.1e}).",
        "",
    ]
    if b:
        text += [
            f"Cost: {b['episodes']} episodes, {b['cached']} of them looked up in the cache (`bounds/`); as computed, "
            f"{b['cpu_seconds_median']:.1f} s of one core per episode (median; at most {b['cpu_seconds_max']:.1f} s; "
            f"{_duration(b['cpu_seconds_total'])} of CPU in all), {b['evaluations_median']:.0f} return-and-gradient "
            f"evaluations of {b['gradient_ms_median']:.2f} ms each and {b['iterations_median']:.0f} L-BFGS-B "
            "iterations per episode (medians)"
            + (f"; the frontier {_duration(fr['cpu_seconds_total'])} of CPU for {fr['episodes']} optima" if fr else "")
            + ".",
            "",
        ]
    head = [
        "condition",
        "passive",
        "best policy of the run",
        "bound",
        "bound: Wk heave RMS (m/s^2)",
        "bound: RMS tyre load ratio",
    ]
    body = []
    for condition, bd in results["bounds"].items():
        mine = [e for e in results["episodes"] if e["condition"] == condition]
        means = {p: np.mean([e["return"] for e in mine if e["policy"] == p]) for p in results["policies"]}
        best = max(means, key=means.__getitem__)
        body.append(
            [
                condition,
                f"{means.get('passive', float('nan')):.1f}",
                f"{best} {means[best]:.1f}",
                f"{bd['return'].mean():.1f}",
                f"{np.mean(bd['metrics']['iso_weighted_heave_rms']):.3f}",
                f"{np.mean(bd['metrics']['tyre_load_ratio_rms']):.3f}",
            ]
        )
    text += ["Mean episode reward per condition:", "", _render(head, body), ""]
    return text


def frontier_section(results: dict[str, Any]) -> list[str]:
    """The report's text on the trade-off frontier."""
    rows = frontier_rows(results)
    if not rows:
        return []
    f0 = results["frontier"][0]
    terms = [k.removeprefix("weight_") for k in rows[0] if k.startswith("weight_")]
    head = ["alpha"] + [f"w_{t}" for t in terms] + ["Wk heave RMS (m/s^2)", "RMS tyre load ratio", "mean return"]
    body = [
        [f"{r['alpha']:g}"]
        + [f"{r['weight_' + t]:g}" for t in terms]
        + [f"{r['iso_weighted_heave_rms']:.4f}", f"{r['tyre_load_ratio_rms']:.4f}", f"{r['mean_return']:.1f}"]
        for r in rows
    ]
    comfort = [t for t in terms if t in COMFORT_TERMS]
    comfort_text = " and ".join(comfort)
    return [
        "## The comfort / road-holding frontier",
        "",
        f"The clairvoyant optimum of each of {len(rows)} reward weightings on {f0['condition']} ({len(f0['seeds'])} "
        f"seeds, the suite's): alpha = 0 is comfort only (the {comfort_text} term{'s' if len(comfort) > 1 else ''}), "
        "alpha = 1 road holding only (the tyre term); the comfort terms weigh 2 (1 - alpha) times their defaults and "
        "the tyre term 2 alpha "
        "times its default; the travel term keeps its default weight throughout (the rattle space is a constraint "
        "of the car whatever the weighting), and alpha = 0.5 is the default reward. Each optimum starts from the "
        "classical laws and from the previous weighting's optimum of the same seed. One point per weighting: the "
        "means over the seeds of its ISO Wk heave RMS and RMS dynamic tyre load ratio (`tradeoff.png` draws it "
        "behind every policy's point on the same condition).",
        "",
        _render(head, body),
        "",
    ]


def write_outputs(
    results: dict[str, Any],
    rows: list[dict[str, Any]],
    out: pathlib.Path,
    plots: bool = True,
    thesis_table: bool = True,
    policies: dict[str, Any] | None = None,
    robustness_result: dict[str, Any] | None = None,
) -> list[pathlib.Path]:
    """Write the report, CSVs, the suite and the plots into `out`; return the files. With
    `plots` and the run's `policies` (name -> what :func:`run_suite` evaluated), also the bump
    clip (:func:`bump_clip`); with `robustness_result` (:func:`suspension_gym.robustness.run`),
    its section and tables."""
    out.mkdir(parents=True, exist_ok=True)
    files = []
    suite: Suite = results["suite"]
    (out / "suite.json").write_text(json.dumps(suite.to_json(), indent=2) + "\n")
    files.append(out / "suite.json")
    with open(out / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    files.append(out / "summary.csv")
    episode_keys = list(dict.fromkeys(k for e in results["episodes"] for k in e))
    with open(out / "episodes.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=episode_keys)
        writer.writeheader()
        writer.writerows(results["episodes"])
    files.append(out / "episodes.csv")
    has_bounds = "gap_closed" in results
    if has_bounds:
        files.append(_write_csv(out / "gap_closed.csv", results["gap_closed"]["per_condition"]))
        files.append(_write_csv(out / "bounds.csv", bound_rows(results)))
        if results.get("frontier"):
            files.append(_write_csv(out / "frontier.csv", frontier_rows(results)))
    n_iso = sum(c.kind == "iso8608" for c in suite.conditions())
    scope = "the ISO episodes" if n_iso else "the bump episodes"
    text = [
        f"# Benchmark of semi-active suspension policies: {suite.model_name}",
        "",
        f"Environment `{suite.env_id}`. Suite: {suite.describe()}, at the default physics (100 Hz "
        f"control, 1 ms RK4 substeps); {len(suite.conditions())} conditions, {n_iso} of them ISO 8608.",
        "",
    ]
    if has_bounds:
        text += [
            "## Gap closed",
            "",
            "How much of the possible improvement over the passive car each policy achieves: gap closed = "
            "(R_policy - R_passive) / (R_bound - R_passive), 0 % for the passive car, 100 % for the clairvoyant "
            "optimum of the episode (below). Per condition from the mean returns over its seeds; over the suite the "
            "mean over the conditions (each weighs the same) and, pooled over every episode, the ratio of the summed "
            "differences (rough roads, with the largest rewards, weigh most); 95 % bootstrap intervals resample the "
            "seeds within each condition, paired (the same seeds for the policy, the passive car and the bound).",
            "",
            format_gap_table(rows),
            "",
        ]
    text += [
        "## Reward and metrics",
        "",
        f"Mean reward over all episodes with a bootstrap 95 % interval; metrics are means over {scope}; % against "
        "passive (for the reward, the reduction of the penalty).",
        "",
        format_table(rows),
        "",
    ]
    if has_bounds:
        text += ["## Gap closed per condition (%)", "", format_condition_gaps(results), ""]
        text += bound_section(results)
        text += frontier_section(results)
    if robustness_result is not None:
        text += robustness.section(robustness_result)
        files += robustness.write(robustness_result, out)
    if plots:
        from . import plots as plotting

        for path in plotting.all_plots(results, rows, out):
            files.append(path)
            text.append(f"![{path.stem}]({path.name})")
        text.append("")
        clip = bump_clip(results, rows, policies, out / "bump_clip.mp4") if policies else None
        if clip is not None:
            files.append(clip)
            text += [f"The first {CLIP_SECONDS:g} s of the {results['trace_condition']} episode: [{clip.name}]({clip.name}).", ""]
    if thesis_table and suite.env_id == HALF_CAR_ID:
        text += [
            "## The thesis' chapter 6 bump findings reproduced with `simulate()`",
            "",
            "```",
            thesis.format_comparison("half"),
            "",
            thesis.format_comparison("quarter"),
            "```",
            "",
        ]
    (out / "report.md").write_text("\n".join(text))
    files.insert(0, out / "report.md")
    return files


#: Length (s) and frame rate of the benchmark's bump clip.
CLIP_SECONDS, CLIP_FPS = 3.0, 25


def bump_clip(
    results: dict[str, Any], rows: list[dict[str, Any]], policies: dict[str, Any], path: pathlib.Path
) -> pathlib.Path | None:
    """A short video (``bump_clip.mp4``) of the first episode of the trace condition (the
    60 km/h bump) under the best classical law of the run (by mean reward) and the first trained
    agent (else the passive car), one above the other: :data:`CLIP_SECONDS` s at
    :data:`CLIP_FPS` frames per second, drawn by :mod:`suspension_gym.render`. None without a
    bump condition."""
    from . import render

    suite: Suite = results["suite"]
    condition = next((c for c in suite.conditions() if c.name == results.get("trace_condition")), None)
    if condition is None:
        return None
    reward = {r["policy"]: r["mean_reward"] for r in rows}
    laws = [n for n in results["policies"] if not n.startswith("agent:")]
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
            kwargs.update(_policy_env_kwargs(policy, suite.env_id))
        env: Any = gym.make(suite.env_id, disable_env_checker=True, **kwargs)
        actor = baselines.make(law, env, gains=gains) if isinstance(policy, str) else _bound(policy, env)
        view = render.SideView(
            env.unwrapped.model, env.unwrapped.state_names, env.unwrapped.observation_names, env.unwrapped.params
        )
        obs, _ = env.reset(seed=condition.seeds[0])
        every = max(1, round(1.0 / (CLIP_FPS * env.unwrapped.control_dt)))
        mine = []
        for step in range(round(CLIP_SECONDS / env.unwrapped.control_dt)):
            if step % every == 0:
                heights, travelled = env.unwrapped.road_around(view.road_offsets())
                view.draw(env.unwrapped.state, obs, heights, travelled, caption=name.removeprefix("agent:"))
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


def _float_list(text: str) -> tuple[float, ...]:
    """Comma-separated numbers, e.g. ``40,60,80``; empty for an empty string."""
    try:
        return tuple(float(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers (km/h), got {text!r}") from None


def _class_list(text: str) -> tuple[str, ...]:
    """Comma-separated ISO 8608 road classes, e.g. ``A,B,C`` (checked by the environment)."""
    return tuple(c.strip().upper() for c in text.split(",") if c.strip())


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """The module docstring as it is written, and every option's default (options whose default
    is None say in their help what they default to)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None:
            return action.help
        return super()._get_help_string(action)


def build_parser() -> argparse.ArgumentParser:
    full, quick = Suite(), QUICK_SUITE
    parser = argparse.ArgumentParser(prog="suspension-gym-benchmark", description=__doc__, formatter_class=HelpFormatter)
    parser.add_argument("--out", default="results", help="directory for the report files")
    parser.add_argument("--quick", action="store_true", help="reduced suite (class C 60 km/h, bump 60 km/h, 2 s)")
    parser.add_argument(
        "--held-out",
        action="store_true",
        help="the held-out suite: classes A-D at 30, 50, 70, 90, 110 km/h and bumps at 50, 70, 90 km/h, "
        f"3 seeds each from {HELD_OUT_SEED_BASE} (seeds nothing else uses, speeds off the suite's grid)",
    )
    parser.add_argument(
        "--agent",
        action="append",
        default=None,
        metavar="PATH",
        help=f"trained agent to include (repeatable; default: the repository's {', '.join(map(str, SHIPPED_AGENTS))} "
        "that are there and fit the model)",
    )
    parser.add_argument("--no-agent", action="store_true", help="classical laws only")
    parser.add_argument(
        "--gains",
        choices=("thesis", "tuned", "both"),
        default="both",
        help="the classical laws at the thesis' gains, at the gains tuned for the reward "
        f"(python -m suspension_gym.tune; named law{TUNED_SUFFIX}), or both; passive (the "
        "reference of every comparison) is always in",
    )
    parser.add_argument("--policies", help="comma-separated baseline laws (default: all)")
    parser.add_argument("--model", choices=tuple(ENV_IDS), default="half", help="vehicle model")

    def default(field: str) -> str:
        values = [getattr(full, field), getattr(quick, field)]
        values = [
            ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in x)
            if isinstance(x, tuple)
            else f"{x:g}"
            if isinstance(x, float)
            else str(x)
            for x in values
        ]
        return f"(default: {values[0]}; --quick: {values[1]})"

    parser.add_argument("--classes", type=_class_list, help=f"ISO 8608 road classes, e.g. A,B {default('road_classes')}")
    parser.add_argument("--speeds", type=_float_list, help=f"speeds in km/h, e.g. 40,60 {default('speeds_kmh')}")
    parser.add_argument(
        "--bump-speeds", type=_float_list, help=f"bump speeds in km/h, empty for none {default('bump_speeds_kmh')}"
    )
    parser.add_argument("--seeds", type=_positive_int, help=f"seeds per ISO condition {default('seeds_per_condition')}")
    parser.add_argument("--seed-base", type=int, help=f"first evaluation seed {default('seed_base')}")
    parser.add_argument("--duration", type=_positive_float, help=f"episode duration (s) {default('episode_duration')}")
    parser.add_argument("--no-plots", action="store_true", help="tables only")
    parser.add_argument(
        "--no-robustness",
        action="store_true",
        help="no robustness section (else passive, each law at its tuned gains and every agent again with sensor "
        "noise, a measurement delay, a damper lag, an asymmetric and an MR damper)",
    )
    parser.add_argument(
        "--no-bound",
        action="store_true",
        help="no clairvoyant bounds, gap-closed tables or frontier (else cached under OUT/bounds and "
        "looked up in the recorded baselines/results/bounds first)",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)

    if args.quick and args.held_out:
        parser.error("argument --held-out: not allowed with --quick")
    suite = dataclasses.replace(QUICK_SUITE) if args.quick else dataclasses.replace(HELD_OUT_SUITE) if args.held_out else Suite()
    suite.env_id = ENV_IDS[args.model]
    if args.classes is not None:
        if not args.classes:
            parser.error("argument --classes: give at least one road class")
        suite.road_classes = args.classes
    if args.speeds is not None:
        if not args.speeds:
            parser.error("argument --speeds: give at least one speed")
        suite.speeds_kmh = args.speeds
    if args.bump_speeds is not None:
        suite.bump_speeds_kmh = args.bump_speeds
    if args.seeds is not None:
        suite.seeds_per_condition = args.seeds
    if args.seed_base is not None:
        suite.seed_base = args.seed_base
    if args.duration is not None:
        suite.episode_duration = args.duration
    # Every condition must make an environment: the environment's own checks (speeds, seeds,
    # durations) become usage errors before anything runs.
    for condition in suite.conditions():
        try:
            gym.make(suite.env_id, disable_env_checker=True, **condition.env_kwargs).close()
        except ValueError as error:
            parser.error(f"condition {condition.name!r}: {error}")

    names = baselines.NAMES if not args.policies else tuple(p.strip() for p in args.policies.split(",") if p.strip())
    for name in names:
        if name not in baselines.NAMES:
            parser.error(f"argument --policies: unknown policy {name!r}; known: {', '.join(baselines.NAMES)}")
    if "passive" not in names:
        names = ("passive",) + tuple(names)
    policies: dict[str, Any] = {}
    if args.gains in ("thesis", "both"):
        policies.update({name: name for name in names})
    if args.gains in ("tuned", "both"):
        model = baselines.env_facts(gym.make(suite.env_id, disable_env_checker=True).unwrapped)["model"]
        try:
            baselines.tuned_gains(model)
        except ValueError as error:
            if args.gains == "tuned":
                parser.error(f"argument --gains: {error}")
            print(f"benchmark: the laws at their thesis gains only: {error}", file=sys.stderr)
        else:
            policies.update({name + TUNED_SUFFIX: name + TUNED_SUFFIX for name in names})
    if "passive" not in policies:
        policies = {"passive": "passive", **policies}

    if args.no_agent:
        print("benchmark: no trained agents (--no-agent)", file=sys.stderr)
    elif args.agent:
        for path in args.agent:
            try:
                agent = load_agent(path)
                agent.env_kwargs_for(suite.env_id)
            except (ValueError, ImportError) as error:
                parser.error(f"argument --agent: cannot benchmark {path} on the {suite.model_name}: {error}")
            _add_agent(policies, agent, path)
    else:
        shipped_agents = find_shipped_agents()
        if not shipped_agents:
            print(
                f"benchmark: no trained agent found (looked for {', '.join(map(str, SHIPPED_AGENTS))} in "
                f"{', '.join(str(r) for r in repository_roots())}); classical laws only",
                file=sys.stderr,
            )
        for shipped in shipped_agents:
            try:
                agent = load_agent(shipped)
                agent.env_kwargs_for(suite.env_id)
            except (ValueError, ImportError) as error:
                print(f"benchmark: not including the shipped agent {shipped}: {error}", file=sys.stderr)
            else:
                _add_agent(policies, agent, shipped)

    start = time.time()
    print(f"benchmark: {len(policies)} policies x {len(suite.conditions())} conditions: {suite.describe()}", file=sys.stderr)
    results = run_suite(policies, suite, progress=lambda m: print(m, file=sys.stderr))
    out = pathlib.Path(args.out)
    if not args.no_bound:
        print(
            f"benchmark: clairvoyant bounds (cached in {out / 'bounds'}, looked up in the recorded ones first)", file=sys.stderr
        )
        compute_bounds(results, out / "bounds", shipped_bounds_dirs(), progress=lambda m: print(m, file=sys.stderr))
    robustness_result = None
    if not args.no_robustness:
        chosen = robustness.policies_of(policies, TUNED_SUFFIX)
        print(
            f"benchmark: robustness, {len(chosen)} policies x {len(robustness.VARIANTS)} variants x "
            f"{len(robustness.conditions(suite))} conditions",
            file=sys.stderr,
        )
        robustness_result = robustness.run(chosen, suite, progress=lambda m: print(m, file=sys.stderr))
    rows = summarise(results)
    if "gap_closed" in results:
        print(format_gap_table(rows, markdown=False))
        print()
    print(format_table(rows, markdown=False))
    if robustness_result is not None:
        print()
        print(robustness.format_table(robustness_result, markdown=False))
    files = write_outputs(results, rows, out, plots=not args.no_plots, policies=policies, robustness_result=robustness_result)
    print(f"\n{time.time() - start:.0f} s; wrote:")
    for path in files:
        print(f"  {path}")
    return 0


def _add_agent(policies: dict[str, Any], agent: AgentPolicy, path: str | pathlib.Path) -> None:
    """Add `agent` under a name no other policy has, and say so."""
    key = f"agent:{agent.name}"
    if key in policies:
        key = next(f"agent:{agent.name}#{k}" for k in range(2, len(policies) + 2) if f"agent:{agent.name}#{k}" not in policies)
    policies[key] = agent
    print(
        f"benchmark: including agent {key.removeprefix('agent:')!r} ({agent.algorithm or 'unknown algorithm'}) from {path}",
        file=sys.stderr,
    )


if __name__ == "__main__":
    # Run the package's module, not this __main__ copy of it, so that its classes (AgentPolicy)
    # are the ones the rest of the package (suspension_gym.robustness) checks against.
    from suspension_gym import benchmark as _benchmark

    sys.exit(_benchmark.main())
