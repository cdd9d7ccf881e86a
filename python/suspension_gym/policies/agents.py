"""Trained agents as policies: a directory written by ``python -m suspension_gym.train`` (its
``policy.npz``) or an SB3 ``model.zip``, loaded with :func:`load_agent`; the shipped agents are
package data (:func:`find_shipped_agents`)."""

from __future__ import annotations

import json
import pathlib
import pickle
import zipfile
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from .. import MODEL_NAMES, _core, data, extras
from . import baselines, mlp, residual

#: The shipped agents, directories of the package data's ``agents/``: the PPO agent trained from
#: scratch on the sensors, the two CMA-ES residual agents, one on the clipped LQR (the full
#: observation) and one on the clipped LQG (the sensors), the two CMA-ES agents trained from
#: scratch, on the full observation and on the sensors, and the two linear policies with force
#: actions trained from scratch by CMA-ES, on each observation; see its README.md.
SHIPPED_AGENTS = (
    pathlib.Path("ppo_half_car"),
    pathlib.Path("cmaes_residual_lqr_half_car"),
    pathlib.Path("cmaes_residual_lqg_half_car"),
    pathlib.Path("cmaes_full_half_car"),
    pathlib.Path("cmaes_sensors_half_car"),
    pathlib.Path("cmaes_linear_force_full_half_car"),
    pathlib.Path("cmaes_linear_force_sensors_half_car"),
)


#: The first shipped agent (the PPO one).
SHIPPED_AGENT = SHIPPED_AGENTS[0]


#: Environment keywords a training record fixes for its agent: the agent's observations and
#: actions depend on them. (The road and the vehicle are the suite's.)
AGENT_ENV_KEYWORDS = (
    "normalize_actions",
    "action_mode",
    "force_scale",
    "observation_mode",
    "preview_memory",
    "control_dt",
    "physics_dt",
)


#: The suite's keywords that lengthen an agent's observation (the agent's own are
#: :data:`AGENT_ENV_KEYWORDS`).
PREVIEW_KEYWORDS = ("preview_distance", "preview_spacing")


#: Observation modes tried, in order, for an agent without a training record.
OBSERVATION_MODES = ("sensors", "full")


#: Stable-Baselines3 algorithms :func:`load_agent` reads from a ``model.zip``.
SB3_ALGORITHMS = ("PPO", "A2C", "SAC", "TD3")


def import_sb3() -> Any:
    """``stable_baselines3``, or a :class:`~suspension_gym.extras.MissingExtraError` naming the extra."""
    extras.require("a trained agent", "stable_baselines3")
    import stable_baselines3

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
        self._mlp: mlp.MlpPolicy | None = None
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
        self._mlp = mlp.read(path, algorithm=str(self.record.get("algo", "unknown")))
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
        # The size is checked with the training's preview (the suite's keyword, which the
        # benchmark checks against the agent's size).
        trained = self.record.get("env_kwargs", {}) if self.record else {}
        preview = {k: trained[k] for k in PREVIEW_KEYWORDS if k in trained}
        sizes = []
        for kwargs in candidates:
            # Any: gym.make is typed as a bare Env, whose spaces have no shape, low or high.
            env: Any = gym.make(env_id, disable_env_checker=True, **{**preview, **kwargs})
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

    @property
    def network(self) -> mlp.MlpPolicy | None:
        """The network of an agent loaded from a ``policy.npz`` (None for an SB3 model)."""
        return self._mlp

    def __repr__(self) -> str:
        return f"AgentPolicy({self.name!r}, {self.algorithm or 'unknown algorithm'}, {self.path})"


def acting_in(policy: Any, env: Any) -> Any:
    """`policy` acting in `env`: a trained agent bound to it (:meth:`AgentPolicy.bind`), any
    other policy as it is."""
    return policy.bind(env) if isinstance(policy, AgentPolicy) else policy


def native_form(policy: Any) -> tuple[_core.Policy | _core.NetworkPolicy, dict[str, Any]] | None:
    """What the native vector env's ``run_episodes`` steps for `policy` (as :func:`acting_in`
    gives it): the Rust policy and the keywords that go with it (a residual agent's law and
    scale), the same actions as its ``predict``; None for a policy that acts in Python only
    (an SB3 model, anything else with a ``predict``)."""
    # The exact types only: a subclass may act otherwise than its network.
    if type(policy) is baselines.Policy:
        return policy.native, {}
    if type(policy) is AgentPolicy and policy.residual is None and policy.network is not None:
        return policy.network.native, {}
    if (
        type(policy) is residual.ResidualPolicy
        and type(policy.agent) is _Corrections
        and type(policy.agent.agent) is AgentPolicy
        and policy.agent.agent.network is not None
        and type(policy.law) is baselines.Policy
    ):
        return policy.agent.agent.network.native, {"law": policy.law.native, "scale": policy.spec.scale}
    return None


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


def find_shipped_agents(names: Sequence[str | pathlib.Path] = SHIPPED_AGENTS) -> list[pathlib.Path]:
    """The directories of the shipped agents `names` (default :data:`SHIPPED_AGENTS`, the ideal
    track's) that are in the package data."""
    found = []
    for agent in names:
        candidate = data.agents_dir() / agent
        if (candidate / "policy.npz").exists() or (candidate / "model.zip").exists():
            found.append(candidate)
    return found


def find_shipped_agent() -> pathlib.Path | None:
    """The directory of the first shipped agent (:data:`SHIPPED_AGENT`, the PPO one), or None."""
    found = [path for path in find_shipped_agents() if path.name == SHIPPED_AGENT.name]
    return found[0] if found else None
