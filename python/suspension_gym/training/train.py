"""Train an agent on the native vector environment: Stable-Baselines3, CMA-ES, or DAgger of
``preview_mpc``. Reference: docs/training.md, "The training CLI"."""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np

from .. import ENV_IDS, HALF_CAR_ID
from ..benchmark import tracks
from ..benchmark.cli import HelpFormatter, positive_int
from ..benchmark.suite import SEED_BASE
from ..policies import baselines, mlp, residual
from ..policies.agents import import_sb3
from . import checkpoint, cmaes, dagger

#: Training conditions: a random ISO class among A-D and a random speed in 40-100 km/h per
#: episode, the ranges of the benchmark suite; actions normalised to [-1, 1] for SB3.
DEFAULT_ENV_KWARGS: dict[str, Any] = {
    "normalize_actions": True,
    "road_class_choices": ["A", "B", "C", "D"],
    "speed_kmh_range": [40.0, 100.0],
}
#: The algorithms of ``--algo``.
ALGORITHMS = ("ppo", "sac", "td3", "cmaes", "dagger")
#: Seeds of the evaluations during training: above the training seeds (--seed onwards, one per
#: environment) and below the benchmark's (from suspension_gym.benchmark.SEED_BASE).
EVAL_SEED = 10_000_000
#: DAgger: the episodes of training seed s are seeded s * DAGGER_SEED_STRIDE onwards.
DAGGER_SEED_STRIDE = 100_000


def validation_seeds(episodes: int) -> list[int]:
    """The seeds of the `episodes` validation episodes of every evaluation during training."""
    return list(range(EVAL_SEED, EVAL_SEED + episodes))


def _parse_kwargs(pairs: list[str]) -> dict[str, Any]:
    """``key=value`` pairs, values parsed as JSON when possible (numbers, lists, bools)."""
    out: dict[str, Any] = {}
    for pair in pairs:
        if "=" not in pair:
            raise ValueError(f"invalid `--env-kwarg`: expected key=value, got {pair!r}")
        key, raw = pair.split("=", 1)
        try:
            out[key] = json.loads(raw)
        except json.JSONDecodeError:
            out[key] = raw
    return out


def _activation_name(modules: list[Any]) -> str:
    """The one activation class between the linear layers of an actor MLP (``Identity`` when it
    has no hidden layer)."""
    import torch

    names = {type(m).__name__ for m in modules if not isinstance(m, torch.nn.Linear)}
    if len(names) > 1:
        raise ValueError(f"invalid `model`: the actor mixes activations {sorted(names)}")
    return names.pop() if names else "Identity"


def actor_layers(model: Any) -> tuple[list[Any], str, bool]:
    """The deterministic actor of an SB3 model as (linear layers, hidden activation, squash):
    its action is ``layers[-1](act(... act(layers[0](obs))))``, through tanh and rescaled from
    [-1, 1] to the action bounds when `squash`, else clipped to them.

    - PPO / A2C (``ActorCriticPolicy``): ``mlp_extractor.policy_net`` then ``action_net``; the
      deterministic action is the Gaussian's mean, clipped.
    - SAC: ``actor.latent_pi`` then ``actor.mu``; the mean goes through tanh.
    - TD3: ``actor.mu``, one Sequential of Linear and activation layers ending in Tanh.
    """
    import torch

    policy = model.policy
    if getattr(policy, "use_sde", False) or getattr(getattr(policy, "actor", None), "use_sde", False):
        raise ValueError("invalid `model`: export of gSDE policies (use_sde=True) is not supported")
    if hasattr(policy, "mlp_extractor"):
        hidden = list(policy.mlp_extractor.policy_net)
        layers = [m for m in hidden if isinstance(m, torch.nn.Linear)] + [policy.action_net]
        return layers, _activation_name(hidden), False
    actor = policy.actor
    if hasattr(actor, "latent_pi"):
        hidden = list(actor.latent_pi)
        layers = [m for m in hidden if isinstance(m, torch.nn.Linear)] + [actor.mu]
        return layers, _activation_name(hidden), True
    modules = list(actor.mu)
    if not isinstance(modules[-1], torch.nn.Tanh):
        raise ValueError(f"invalid `model`: the actor's mu ends in {type(modules[-1]).__name__}, not Tanh")
    modules = modules[:-1]
    layers = [m for m in modules if isinstance(m, torch.nn.Linear)]
    return layers, _activation_name(modules), True


def export_policy(model: Any, vecnormalize: Any, path: pathlib.Path, residual_spec: residual.ResidualSpec | None = None) -> None:
    """Write the deterministic policy of a PPO, A2C, SAC or TD3 model as a ``policy.npz``
    (:mod:`suspension_gym.policies.mlp`): the observation normalisation (identity when
    `vecnormalize` is None or does not normalise observations), the layers of the actor MLP,
    its activation and whether it squashes (:func:`actor_layers`)."""
    layers, activation, squash = actor_layers(model)
    normalisation: dict[str, Any]
    if vecnormalize is not None and vecnormalize.norm_obs:
        rms = vecnormalize.obs_rms
        normalisation = {
            "obs_mean": np.asarray(rms.mean, dtype=np.float64),
            "obs_var": np.asarray(rms.var, dtype=np.float64),
            "clip_obs": float(vecnormalize.clip_obs),
            "epsilon": float(vecnormalize.epsilon),
        }
    else:
        normalisation = mlp.identity_normalisation(int(model.observation_space.shape[0]))
    mlp.write(
        path,
        mlp.MlpPolicy(
            layers=mlp.layer_arrays(layers),
            activation=activation,
            squash=squash,
            action_low=np.asarray(model.action_space.low, dtype=np.float64),
            action_high=np.asarray(model.action_space.high, dtype=np.float64),
            algorithm=type(model).__name__,
            residual=None if residual_spec is None else residual_spec.to_dict(),
            **normalisation,
        ),
    )


def evaluate_model(
    model: Any,
    vecnormalize: Any,
    env_id: str,
    env_kwargs: dict[str, Any],
    episodes: int,
    residual_spec: residual.ResidualSpec | None = None,
) -> dict[str, float]:
    """Mean return and metrics of the deterministic policy over `episodes` held-out episodes
    (the validation seeds from :data:`EVAL_SEED`); a residual agent's outputs correct
    `residual_spec`'s law."""
    from ..integrations.sb3 import SB3VecEnv  # imports stable_baselines3 (the train extra)

    venv: Any = gym.make_vec(env_id, num_envs=episodes, vectorization_mode="vector_entry_point", num_threads=1, **env_kwargs)
    if residual_spec is not None:
        venv = residual.VectorResidualAction(venv, residual_spec)
    env = SB3VecEnv(venv)
    env.seed(EVAL_SEED)
    obs: Any = env.reset()  # Any: SB3's VecEnv.step is typed as returning an array, a dict or a tuple
    returns = np.zeros(episodes)
    done_metrics: list[dict[str, float]] = [{} for _ in range(episodes)]
    finished = np.zeros(episodes, dtype=bool)
    while not finished.all():
        actions, _ = model.predict(vecnormalize.normalize_obs(obs), deterministic=True)
        obs, rewards, dones, infos = env.step(actions)
        returns += np.where(finished, 0.0, rewards)
        for i in np.flatnonzero(dones & ~finished):
            done_metrics[i] = infos[i]["episode_metrics"]
        finished |= dones
    out = {"mean_return": float(returns.mean())}
    for key in cmaes.VALIDATION_METRICS:
        values = [m[key] for m in done_metrics if key in m]
        if values:
            out[key] = float(np.mean(values))
    return out


class _ZeroCorrection:
    """A model whose every correction is zero: the residual law alone."""

    def __init__(self, width: int) -> None:
        self.width = width

    def predict(self, observation: Any, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return np.zeros((np.asarray(observation).shape[0], self.width), dtype=np.float32), None


def default_out(algo: str, env_id: str, root: pathlib.Path = pathlib.Path("runs")) -> pathlib.Path:
    """A new run directory ``runs/<algo>_<model>_<timestamp>`` (suffixed -2, -3, ... when one
    of that name exists), never an existing directory."""
    model = next(name for name, known in ENV_IDS.items() if known == env_id)
    stem = f"{algo}_{model}_{time.strftime('%Y%m%d-%H%M%S')}"
    candidate, k = root / stem, 1
    while candidate.exists():
        k += 1
        candidate = root / f"{stem}-{k}"
    return candidate


def _net(text: str) -> list[int]:
    try:
        sizes = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        sizes = [0]
    if any(size < 1 for size in sizes):
        raise argparse.ArgumentTypeError(f"expected comma-separated layer sizes >= 1, e.g. 64,64; got {text!r}")
    return sizes


def _population(text: str) -> int:
    value = _non_negative_int(text)
    if value == 1:
        raise argparse.ArgumentTypeError("must be 0 (CMA-ES's default) or at least 2 (CMA-ES ranks candidates), got 1")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="suspension-gym-train", description=__doc__, formatter_class=HelpFormatter)
    parser.add_argument(
        "--env-id", default=None, choices=tuple(ENV_IDS.values()), help=f"environment (default: {HALF_CAR_ID}, or the track's)"
    )
    parser.add_argument(
        "--track",
        choices=tracks.NAMES,
        default=None,
        help="train for a benchmark track: its environment and keywords under the training roads (default: none, "
        "the --env-id's default environment)",
    )
    parser.add_argument(
        "--env-kwarg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"environment keyword (JSON values), overriding the training defaults {json.dumps(DEFAULT_ENV_KWARGS)}; repeatable",
    )
    parser.add_argument(
        "--algo",
        choices=ALGORITHMS,
        default="ppo",
        help="algorithm: PPO, SAC, TD3 (Stable-Baselines3), cmaes (evolution strategy over the network's weights, "
        "suspension_gym.training.cmaes; no torch) or dagger (imitation of --teacher, suspension_gym.training.dagger; "
        "torch)",
    )
    parser.add_argument("--timesteps", type=positive_int, default=24_000_000, help="environment steps to train")
    parser.add_argument("--n-envs", type=positive_int, default=64, help="environments stepped together")
    parser.add_argument("--num-threads", type=positive_int, default=1, help="engine threads (the learner uses the rest)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the training environments and the learner")
    parser.add_argument("--eval-every", type=_non_negative_int, default=2_000_000, help="timesteps between evaluations (0: none)")
    parser.add_argument("--eval-episodes", type=positive_int, default=16, help="episodes per evaluation")
    parser.add_argument("--gamma", type=float, default=0.95, help="discount factor")
    parser.add_argument("--learning-rate", type=float, default=3e-4, help="learning rate")
    parser.add_argument("--n-steps", type=positive_int, default=256, help="PPO: steps per environment per update")
    parser.add_argument("--batch-size", type=positive_int, default=2048, help="PPO and dagger: minibatch size")
    parser.add_argument(
        "--n-epochs", type=positive_int, default=10, help="PPO: epochs per update; dagger: epochs of each round's fit"
    )
    parser.add_argument("--ent-coef", type=float, default=0.0, help="PPO: entropy coefficient")
    parser.add_argument("--log-std-init", type=float, default=-1.0, help="PPO: initial log std of the actions")
    parser.add_argument(
        "--learning-starts",
        type=_non_negative_int,
        default=10_000,
        help="SAC/TD3: environment steps (summed over the environments) collected before the first gradient update",
    )
    parser.add_argument(
        "--off-policy-batch-size", type=positive_int, default=256, help="SAC/TD3: minibatch size of each gradient update"
    )
    parser.add_argument("--buffer-size", type=positive_int, default=1_000_000, help="SAC/TD3: replay buffer size")
    parser.add_argument(
        "--population",
        type=_population,
        default=0,
        help="cmaes: candidates per generation, at least 2 (0: CMA-ES's 4 + 3 ln(n))",
    )
    parser.add_argument(
        "--episodes-per-candidate", type=positive_int, default=32, help="cmaes: episodes each candidate drives per generation"
    )
    parser.add_argument("--sigma", type=float, default=0.02, help="cmaes: initial step size of the search")
    parser.add_argument("--teacher", choices=dagger.TEACHERS, default="preview_mpc", help="dagger: the planner imitated")
    parser.add_argument("--rounds", type=positive_int, default=3, help="dagger: rounds (the first driven by the teacher)")
    parser.add_argument(
        "--first-round-episodes", type=positive_int, default=48, help="dagger: episodes the teacher drives in round 0"
    )
    parser.add_argument(
        "--episodes-per-round", type=positive_int, default=24, help="dagger: episodes the agent drives in each later round"
    )
    parser.add_argument(
        "--workers", type=positive_int, default=dagger.default_workers(), help="dagger: processes labelling episodes"
    )
    parser.add_argument("--net", type=_net, default="64,64", help="hidden layer sizes, comma separated")
    parser.add_argument(
        "--residual-law",
        choices=baselines.NAMES,
        default=None,
        help="train a correction of this baseline law's command (suspension_gym.residual): "
        "command = clip(law + scale * action, -1, 1); its needs (e.g. observation_mode=full) are added "
        "(default: none, the agent's action is the command)",
    )
    parser.add_argument("--residual-gains", choices=baselines.GAINS, default="tuned", help="the residual law's gains")
    parser.add_argument(
        "--residual-scale",
        type=float,
        default=0.5,
        help=f"how far the correction may move the command, in (0, {residual.MAX_SCALE}]",
    )
    parser.add_argument(
        "--keep-best",
        action="store_true",
        help="save the policy of the best evaluation (validation seeds, never the benchmark's) instead of the last",
    )
    parser.add_argument(
        "--out",
        type=pathlib.Path,
        default=None,
        help="directory for the artefacts (default: a new runs/<algo>_<model>_<timestamp> in the working directory)",
    )
    parser.add_argument("--overwrite", action="store_true", help="replace a model.zip already in --out")
    parser.add_argument(
        "--checkpoint-every",
        type=_non_negative_int,
        default=1_000_000,
        help="PPO/SAC/TD3: timesteps between checkpoints in --out (model, normalisation statistics, replay buffer, "
        "evaluations so far), each written whole before it replaces the last (0: none)",
    )
    parser.add_argument(
        "--resume",
        type=pathlib.Path,
        metavar="DIR",
        help="continue the run in DIR from its last checkpoint to its --timesteps, with its own arguments "
        "(give no other but --no-progress); the episodes restart on new training seeds (default: none, a new run)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    resumed: dict[str, Any] | None = None
    if args.resume is not None:
        args, resumed = _resumed_arguments(parser, args)
        argv = resumed["argv"]
    track = tracks.get(args.track) if args.track is not None else None
    if track is not None and args.env_id is not None and args.env_id != track.env_id:
        parser.error(f"argument --env-id: the {track.name} track is of {track.env_id}")
    args.env_id = track.env_id if track is not None else args.env_id or HALF_CAR_ID
    try:
        given = _parse_kwargs(args.env_kwarg)
    except ValueError as error:
        parser.error(str(error))
    if track is not None and set(given) & set(track.env_kwargs):
        changed = ", ".join(sorted(set(given) & set(track.env_kwargs)))
        parser.error(f"argument --env-kwarg: the {track.name} track sets {changed}; leave it out with --track")
    env_kwargs = {**DEFAULT_ENV_KWARGS, **(track.env_kwargs if track else {}), **given}
    if env_kwargs.get("normalize_actions") is not True:
        parser.error("argument --env-kwarg: training needs normalize_actions=true")
    residual_spec = None
    if args.residual_law is not None:
        try:
            residual_spec = residual.ResidualSpec(args.residual_law, args.residual_gains, args.residual_scale)
        except ValueError as error:
            parser.error(f"argument --residual-scale: {error}")
        for key, value in residual_spec.env_kwargs().items():
            if key in env_kwargs and env_kwargs[key] != value:
                parser.error(f"argument --env-kwarg: --residual-law {args.residual_law} needs {key}={value!r}")
            env_kwargs[key] = value
    mode = env_kwargs.get("observation_mode", "sensors")
    if track is not None and track.observation_modes is not None and mode not in track.observation_modes:
        parser.error(
            f"argument --track: the {track.name} track observes {' or '.join(track.observation_modes)} only, not {mode!r}"
        )
    if args.keep_best and not args.eval_every:
        parser.error("argument --keep-best: needs evaluations (--eval-every > 0)")
    if not 0 <= args.seed <= EVAL_SEED - args.n_envs:
        parser.error(
            f"argument --seed: the training seeds --seed ... --seed + --n-envs - 1 must lie in "
            f"[0, {EVAL_SEED}), below the held-out evaluation seeds"
        )
    if EVAL_SEED + args.eval_episodes > SEED_BASE:
        parser.error(
            f"argument --eval-episodes: at most {SEED_BASE - EVAL_SEED}, so that evaluation seeds stay below the benchmark's"
        )
    if args.out is None:
        out = default_out(args.algo, args.env_id)
    else:
        out = args.out
        held = next((name for name in ("model.zip", "policy.npz") if (out / name).exists()), None)
        if held is not None and not args.overwrite and resumed is None:
            parser.error(f"argument --out: {out} already holds a {held}; give --overwrite to replace it, or another --out")
    if args.algo == "cmaes":
        if resumed is not None:
            parser.error("argument --resume: cmaes runs do not checkpoint (a generation takes seconds; rerun it)")
        return _train_cmaes(args, argv, env_kwargs, residual_spec, out, parser)
    if args.algo == "dagger":
        if resumed is not None:
            parser.error("argument --resume: dagger runs do not checkpoint")
        return _train_dagger(args, argv, env_kwargs, residual_spec, out, parser)
    try:
        sb3 = import_sb3()
        import torch
    except ImportError as error:
        parser.error(str(error))
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from ..integrations.sb3 import SB3VecEnv  # imports stable_baselines3 (the train extra)

    try:
        venv = gym.make_vec(
            args.env_id, num_envs=args.n_envs, vectorization_mode="vector_entry_point", num_threads=args.num_threads, **env_kwargs
        )
    except ValueError as error:
        parser.error(f"argument --env-kwarg: {error}")
    if residual_spec is not None:
        try:
            venv = residual.VectorResidualAction(venv, residual_spec)
        except ValueError as error:
            parser.error(f"argument --residual-gains: {error}")
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(max(1, (os.cpu_count() or 2) - args.num_threads))
    sb3_env = SB3VecEnv(venv)
    resumes = [] if resumed is None else resumed["resumes"]
    if resumed is None:
        sb3_env.seed(args.seed)
        env = VecNormalize(VecMonitor(sb3_env), norm_obs=True, norm_reward=True, gamma=args.gamma)
    else:
        # New training seeds for the restarted episodes: the next block of n_envs (the first
        # episodes' seeds stay below the evaluation seeds, as --seed's are checked to).
        seed = args.seed + (len(resumes) + 1) * args.n_envs
        if seed + args.n_envs > EVAL_SEED:
            seed = args.seed
        resumes = [*resumes, {"timesteps": resumed["timesteps"], "seed": seed}]
        sb3_env.seed(seed)
        env = VecNormalize.load(str(resumed["directory"] / "vecnormalize.pkl"), VecMonitor(sb3_env))

    try:
        import tensorboard  # noqa: F401

        tensorboard_log = str(out / "tensorboard")
    except ImportError:
        tensorboard_log = None
    algorithm = {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[args.algo]
    if resumed is not None:
        model = algorithm.load(resumed["directory"] / "model.zip", env=env, device="cpu", tensorboard_log=tensorboard_log)
        if (resumed["directory"] / "replay_buffer.pkl").exists():
            model.load_replay_buffer(resumed["directory"] / "replay_buffer.pkl")
    elif args.algo == "ppo":
        model = sb3.PPO(
            "MlpPolicy",
            env,
            n_steps=args.n_steps,
            batch_size=args.batch_size,
            n_epochs=args.n_epochs,
            learning_rate=args.learning_rate,
            gamma=args.gamma,
            gae_lambda=0.95,
            clip_range=0.2,
            ent_coef=args.ent_coef,
            policy_kwargs={"net_arch": args.net, "log_std_init": args.log_std_init},
            seed=args.seed,
            device="cpu",
            tensorboard_log=tensorboard_log,
            verbose=0,
        )
    else:
        model = algorithm(
            "MlpPolicy",
            env,
            learning_starts=args.learning_starts,
            batch_size=args.off_policy_batch_size,
            buffer_size=args.buffer_size,
            train_freq=1,
            gradient_steps=1,
            learning_rate=args.learning_rate,
            gamma=args.gamma,
            policy_kwargs={"net_arch": args.net},
            seed=args.seed,
            device="cpu",
            tensorboard_log=tensorboard_log,
            verbose=0,
        )

    evaluations: list[dict[str, Any]] = [] if resumed is None else resumed["evaluations"]
    best_dir = out / "best"
    previous_wall = 0.0 if resumed is None else float(resumed["wall_time_s"])

    def save(directory: pathlib.Path) -> None:
        directory.mkdir(parents=True, exist_ok=True)
        model.save(directory / "model.zip")
        env.save(str(directory / "vecnormalize.pkl"))
        export_policy(model, env, directory / "policy.npz", residual_spec)

    def write_checkpoint(at: int, state: dict[str, Any]) -> None:
        def fill(directory: pathlib.Path) -> None:
            model.save(directory / "model.zip")
            env.save(str(directory / "vecnormalize.pkl"))
            if args.algo != "ppo":
                model.save_replay_buffer(directory / "replay_buffer.pkl")

        checkpoint.write(out, at, fill, state)

    class Evaluate(BaseCallback):
        """The evaluations on validation seeds and the checkpoints, every so many timesteps."""

        def __init__(self) -> None:
            super().__init__()
            self.next_at = args.eval_every if resumed is None else resumed["next_eval"]
            self.best = -np.inf if resumed is None else resumed["best"]
            self.next_checkpoint = (args.checkpoint_every if resumed is None else resumed["next_checkpoint"]) or None

        def _on_step(self) -> bool:
            self._evaluate()
            if self.next_checkpoint is not None and self.num_timesteps >= self.next_checkpoint:
                while self.next_checkpoint <= self.num_timesteps:
                    self.next_checkpoint += args.checkpoint_every
                state = {
                    "argv": list(argv if argv is not None else sys.argv[1:]),
                    "evaluations": evaluations,
                    "best": self.best,
                    "next_eval": self.next_at,
                    "next_checkpoint": self.next_checkpoint,
                    "wall_time_s": previous_wall + time.time() - start,
                    "resumes": resumes,
                }
                write_checkpoint(int(self.num_timesteps), state)
            return True

        def _evaluate(self) -> None:
            if args.eval_every and self.num_timesteps >= self.next_at:
                self.next_at += args.eval_every
                result = {
                    "timesteps": int(self.num_timesteps),
                    **evaluate_model(self.model, env, args.env_id, env_kwargs, args.eval_episodes, residual_spec),
                }
                result["wall_time_s"] = round(previous_wall + time.time() - start, 1)
                evaluations.append(result)
                print(f"eval at {result['timesteps']}: mean return {result['mean_return']:.1f}", file=sys.stderr, flush=True)
                if args.keep_best and result["mean_return"] > self.best:
                    self.best = result["mean_return"]
                    save(best_dir)

    start = time.time()
    law_evaluation = None
    if residual_spec is not None:
        # The law alone (a zero correction) on the same validation episodes: where training starts.
        zero = _ZeroCorrection(int(np.prod(env.action_space.shape or (1,))))
        law_evaluation = evaluate_model(zero, env, args.env_id, env_kwargs, args.eval_episodes, residual_spec)
        print(f"the law alone: mean return {law_evaluation['mean_return']:.1f}", file=sys.stderr, flush=True)
    remaining = args.timesteps - int(model.num_timesteps)
    # SB3 adds total_timesteps to the steps done when reset_num_timesteps is False.
    progress_bar = not args.no_progress
    model.learn(total_timesteps=remaining, callback=Evaluate(), progress_bar=progress_bar, reset_num_timesteps=resumed is None)
    wall = previous_wall + time.time() - start
    final = evaluate_model(model, env, args.env_id, env_kwargs, args.eval_episodes, residual_spec)
    selected = "last"
    if args.keep_best and evaluations and max(e["mean_return"] for e in evaluations) > final["mean_return"]:
        best = max(evaluations, key=lambda e: e["mean_return"])
        selected = f"best evaluation, at {best['timesteps']} timesteps"
        final = {k: v for k, v in best.items() if k not in ("timesteps", "wall_time_s")}

    warnings = []
    gradient_updates = int(getattr(model, "_n_updates", 0))
    if gradient_updates == 0:
        why = (
            f" (--learning-starts {args.learning_starts} >= --timesteps {args.timesteps})"
            if args.algo != "ppo" and args.learning_starts >= model.num_timesteps
            else ""
        )
        warnings.append(
            f"the run ended after {int(model.num_timesteps)} steps without any gradient update{why}: "
            "the saved policy is its random initialisation"
        )
    for warning in warnings:
        print(f"suspension-gym-train: warning: {warning}", file=sys.stderr, flush=True)

    if selected == "last":
        save(out)
    else:
        for name in ("model.zip", "vecnormalize.pkl", "policy.npz"):
            (best_dir / name).replace(out / name)
    if args.keep_best and best_dir.exists():
        for name in ("model.zip", "vecnormalize.pkl", "policy.npz"):
            (best_dir / name).unlink(missing_ok=True)
        if not any(best_dir.iterdir()):
            best_dir.rmdir()
    record = {
        "command": [sys.executable, "-m", "suspension_gym.train", *(argv if argv is not None else sys.argv[1:])],
        "algo": args.algo,
        "env_id": args.env_id,
        "track": args.track,
        "env_kwargs": env_kwargs,
        "n_envs": args.n_envs,
        "seed": args.seed,
        "arguments": _recorded_arguments(args, out),
        "timesteps": int(model.num_timesteps),
        "gradient_updates": gradient_updates,
        "wall_time_s": round(wall, 1),
        "versions": _versions(stable_baselines3=sb3.__version__, torch=torch.__version__),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
        "evaluations": evaluations,
        "final_evaluation": final,
        "selected": selected,
        "residual": None if residual_spec is None else residual_spec.to_dict(),
        "law_evaluation": law_evaluation,
        "warnings": warnings,
        "resumed": resumes,
    }
    (out / "training_record.json").write_text(json.dumps(record, indent=2) + "\n")
    checkpoint.clear(out)
    print(
        f"wrote {out}/model.zip, vecnormalize.pkl, policy.npz, training_record.json "
        f"({record['timesteps']} steps, {gradient_updates} gradient updates in {wall:.0f} s; "
        f"final mean return {final['mean_return']:.1f})"
    )
    return 0


def _resumed_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[argparse.Namespace, dict[str, Any]]:
    """The arguments of the run `args.resume` continues (its own, stored in its checkpoint) and
    what the checkpoint holds; usage errors for other arguments or a run without checkpoint."""
    defaults = vars(parser.parse_args([]))
    given = [k for k, v in vars(args).items() if k not in ("resume", "no_progress") and v != defaults[k]]
    if given:
        parser.error(f"argument --resume: the run keeps its own arguments; give no other (got --{given[0].replace('_', '-')})")
    run = args.resume
    if (run / "training_record.json").exists() and not (run / checkpoint.POINTER).exists():
        parser.error(f"argument --resume: the run in {run} has finished (its training_record.json is written)")
    try:
        directory, state = checkpoint.latest(run)
    except ValueError as error:
        parser.error(f"argument --resume: {error}")
    stored = [*state["argv"], "--out", str(run)]
    resumed_args = parser.parse_args([*stored, "--no-progress"] if args.no_progress else stored)
    return resumed_args, {**state, "directory": directory}


def _versions(**extra: str) -> dict[str, str]:
    return {
        "python": platform.python_version(),
        "suspension_gym": __import__("suspension_gym").__version__,
        **extra,
        "gymnasium": gym.__version__,
        "numpy": np.__version__,
    }


def _record_head(args: argparse.Namespace, argv: list[str] | None, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The first fields of a policy.npz run's training record: the command and the environment."""
    return {
        "command": [sys.executable, "-m", "suspension_gym.train", *(argv if argv is not None else sys.argv[1:])],
        "algo": args.algo,
        "env_id": args.env_id,
        "track": args.track,
        "env_kwargs": env_kwargs,
    }


def _recorded_arguments(args: argparse.Namespace, out: pathlib.Path) -> dict[str, Any]:
    """The parsed arguments as a record holds them (paths as strings, ``out`` resolved)."""
    return {k: (str(v) if isinstance(v, pathlib.Path) else v) for k, v in vars(args).items()} | {"out": str(out.resolve())}


def _write_npz_run(out: pathlib.Path, policy: mlp.MlpPolicy, record: dict[str, Any]) -> None:
    """Write a run without an SB3 model: its policy.npz and record, removing an earlier run's SB3 files."""
    mlp.write(out / "policy.npz", policy)
    for stale in ("model.zip", "vecnormalize.pkl"):
        if (out / stale).exists():
            (out / stale).unlink()
    (out / "training_record.json").write_text(json.dumps(record, indent=2) + "\n")


def _train_cmaes(
    args: argparse.Namespace,
    argv: list[str] | None,
    env_kwargs: dict[str, Any],
    residual_spec: residual.ResidualSpec | None,
    out: pathlib.Path,
    parser: argparse.ArgumentParser,
) -> int:
    """``--algo cmaes``: :func:`suspension_gym.training.cmaes.search`, then the policy.npz and the record."""
    try:
        cma = cmaes.import_cma()
    except ImportError as error:
        parser.error(str(error))
    if not args.sigma > 0 or not np.isfinite(args.sigma):
        parser.error(f"argument --sigma: must be a positive number, got {args.sigma}")
    try:
        probe = cmaes.Rollouts(args.env_id, env_kwargs, 1, 1, residual_spec)  # the env and the law, checked
    except ValueError as error:
        parser.error(f"argument --env-kwarg or --residual-law: {error}")
    probe.close()
    out.mkdir(parents=True, exist_ok=True)
    bar = None
    if not args.no_progress:
        try:
            from tqdm.auto import tqdm

            bar = tqdm(total=args.timesteps, unit="step", desc="cmaes")
        except ImportError:  # tqdm is in the train extra
            bar = None

    def log(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    start = time.time()
    eval_seeds = validation_seeds(args.eval_episodes)
    result = cmaes.search(
        args.env_id,
        env_kwargs,
        residual_spec,
        hidden=args.net,
        episodes=args.episodes_per_candidate,
        population=args.population or None,
        sigma=args.sigma,
        timesteps=args.timesteps,
        seed=args.seed,
        num_threads=args.num_threads,
        eval_every=args.eval_every,
        eval_seeds=eval_seeds,
        train_seed_limit=EVAL_SEED,
        keep_best=args.keep_best,
        progress=None if bar is None else bar.update,
        log=log,
    )
    wall = time.time() - start
    if bar is not None:
        bar.close()
    record = {
        **_record_head(args, argv, env_kwargs),
        "n_envs": result.population * args.episodes_per_candidate,
        "seed": args.seed,
        "arguments": _recorded_arguments(args, out),
        "timesteps": result.timesteps,
        "generations": result.generations,
        "population": result.population,
        "parameters": result.network.parameter_count,
        "gradient_updates": 0,
        "wall_time_s": round(wall, 1),
        "versions": _versions(cma=cma.__version__),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
        "evaluations": result.evaluations,
        "final_evaluation": result.final_evaluation,
        "selected": result.selected,
        "residual": None if residual_spec is None else residual_spec.to_dict(),
        "law_evaluation": None if residual_spec is None else result.initial_evaluation,
        "warnings": [],
    }
    _write_npz_run(out, result.policy, record)
    print(
        f"wrote {out}/policy.npz, training_record.json ({result.timesteps} steps, {result.generations} generations of "
        f"{result.population} in {wall:.0f} s; {result.selected}: mean return {result.final_evaluation['mean_return']:.1f})"
    )
    return 0


def _train_dagger(
    args: argparse.Namespace,
    argv: list[str] | None,
    env_kwargs: dict[str, Any],
    residual_spec: residual.ResidualSpec | None,
    out: pathlib.Path,
    parser: argparse.ArgumentParser,
) -> int:
    """``--algo dagger``: :func:`suspension_gym.training.dagger.train`, then the policy.npz and the record."""
    if residual_spec is not None:
        parser.error("argument --residual-law: dagger imitates --teacher's commands, not a correction of a law")
    if not env_kwargs.get("preview_distance"):
        parser.error("argument --algo: dagger's teacher preview_mpc needs a preview: give --track preview or preview_distance")
    if env_kwargs.get("action_mode", "damping") != "damping":
        parser.error("argument --env-kwarg: dagger's teacher plans damping commands: action_mode must be damping")
    total = args.first_round_episodes + (args.rounds - 1) * args.episodes_per_round
    if args.seed * DAGGER_SEED_STRIDE + total > EVAL_SEED:
        parser.error(f"argument --seed: dagger's episodes are seeded --seed * {DAGGER_SEED_STRIDE} onwards, below {EVAL_SEED}")
    if total > DAGGER_SEED_STRIDE:
        parser.error(f"argument --rounds: at most {DAGGER_SEED_STRIDE} episodes in all")
    try:
        import torch
    except ImportError as error:
        parser.error(f"{error}; dagger fits its network with torch (the train extra)")
    try:
        gym.make(args.env_id, disable_env_checker=True, **env_kwargs).close()
    except ValueError as error:
        parser.error(f"argument --env-kwarg: {error}")
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(os.cpu_count() or 1)
    first = args.seed * DAGGER_SEED_STRIDE

    def seeds(round_: int, count: int) -> list[int]:
        start = first if round_ == 0 else first + args.first_round_episodes + (round_ - 1) * args.episodes_per_round
        return list(range(start, start + count))

    def log(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    start = time.time()
    result = dagger.train(
        args.env_id,
        env_kwargs,
        hidden=args.net,
        rounds=args.rounds,
        first_round_episodes=args.first_round_episodes,
        episodes_per_round=args.episodes_per_round,
        epochs=args.n_epochs,
        batch_size=args.batch_size,
        learning_rate=args.learning_rate,
        seeds=seeds,
        eval_seeds=validation_seeds(args.eval_episodes),
        workers=args.workers,
        keep_best=args.keep_best,
        log=log,
        clock=time.time,
    )
    wall = time.time() - start
    record = {
        **_record_head(args, argv, env_kwargs),
        "teacher": args.teacher,
        "seed": args.seed,
        "arguments": _recorded_arguments(args, out),
        "timesteps": result.timesteps,
        "rounds": args.rounds,
        "parameters": result.parameters,
        "wall_time_s": round(wall, 1),
        "versions": _versions(torch=torch.__version__),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
        "evaluations": result.evaluations,
        "final_evaluation": result.final_evaluation,
        "selected": result.selected,
        "residual": None,
        "warnings": [],
    }
    _write_npz_run(out, result.policy, record)
    print(
        f"wrote {out}/policy.npz, training_record.json ({result.timesteps} labelled steps in {args.rounds} rounds in "
        f"{wall:.0f} s; {result.selected}: mean return {result.final_evaluation['mean_return']:.1f})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
