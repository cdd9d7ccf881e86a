"""The benchmark's named tracks: each an environment configuration with its suite, its held-out
suite, the classical baselines that are fair on it and the agents trained for it.
Reference: docs/benchmark.md, "Tracks"."""

from __future__ import annotations

import copy
import dataclasses
import pathlib
from typing import Any

from .. import FULL_CAR_ID, HALF_CAR_ID
from ..policies import baselines
from ..policies.agents import SHIPPED_AGENTS, find_shipped_agents
from .preview_mpc import PreviewMpcReference
from .robustness import MR_FORCE_SCALE, SENSOR_NOISE, payload_ranges
from .suite import HELD_OUT_SUITE, TUNED_SUFFIX, Suite

#: The realistic track's measurement delay (control steps of 10 ms): the end of the 10-20 ms of
#: a CAN bus and a suspension ECU's cycle; the control period makes it a whole number of steps.
REALISTIC_DELAY_STEPS = 2

#: The preview track's preview: 15 m ahead of the front axle (0.54 s at 100 km/h, 1.35 s at
#: 40 km/h), every 0.25 m, with 5 mm of noise per sample (a stereo camera's height estimate).
PREVIEW_KWARGS: dict[str, Any] = {"preview_distance": 15.0, "preview_noise": 0.005}


@dataclasses.dataclass(frozen=True)
class Track:
    """One benchmark track. ``env_kwargs`` are its environment's keywords besides each
    condition's road; ``suite`` and ``held_out`` carry them; ``baselines`` are the policy names
    the benchmark runs on it (laws as :func:`~suspension_gym.benchmark.evaluate` takes them, and
    ``preview_mpc``); ``agent_names`` the shipped agents trained for it."""

    name: str
    description: str
    env_id: str
    env_kwargs: dict[str, Any]
    baselines: tuple[str, ...]
    #: Where its recorded report is, relative to the source checkout (its held-out suite's in
    #: :attr:`recorded_held_out`).
    recorded: str
    agent_names: tuple[str, ...] = ()
    #: The observation modes a policy may use on it (None: any).
    observation_modes: tuple[str, ...] | None = None
    #: Whether the benchmark's robustness section (variants of the ideal car) applies.
    robustness: bool = False
    #: Whether its laws have gains of their own, tuned in its environment (an entry of the
    #: tuned-gains file with its ``env_kwargs``); else the model's entry serves (the ideal and
    #: full tracks are the models' default environments; on the preview track only the preview
    #: laws see the preview, tuned with it in the half car's entry).
    own_gains: bool = False

    @property
    def recorded_held_out(self) -> str:
        """Where its recorded held-out report is, relative to the source checkout."""
        return "baselines/results/held_out" if self.name == "ideal" else f"{self.recorded}/held_out"

    @property
    def tuned_laws(self) -> tuple[str, ...]:
        """The laws ``python -m suspension_gym.tune --track NAME`` tunes: those of :attr:`baselines`
        at tuned gains (on the preview track, those that read the preview)."""
        laws = [name.removesuffix(TUNED_SUFFIX) for name in self.baselines if name.endswith(TUNED_SUFFIX)]
        if self.env_kwargs.get("preview_distance") and not self.own_gains:
            laws = [name for name in laws if name in baselines.PREVIEW_NAMES]
        return tuple(laws)

    @property
    def suite(self) -> Suite:
        """The track's suite: the default grid in the track's environment."""
        return Suite(env_id=self.env_id, env_kwargs=copy.deepcopy(self.env_kwargs), track=self._suite_track)

    @property
    def held_out(self) -> Suite:
        """The track's held-out suite: seeds nothing else uses, speeds off the suite's grid."""
        return dataclasses.replace(
            HELD_OUT_SUITE, env_id=self.env_id, env_kwargs=copy.deepcopy(self.env_kwargs), track=self._suite_track
        )

    @property
    def _suite_track(self) -> str | None:
        # The ideal and full tracks are the benchmark's default suites, recorded as they are.
        return None if self.name in ("ideal", "full") else self.name

    @property
    def agents(self) -> tuple[pathlib.Path, ...]:
        """The directories of the track's shipped agents that are in the package data (what
        :func:`~suspension_gym.benchmark.load_agent` takes)."""
        return tuple(find_shipped_agents(self.agent_names))

    def policies(self) -> dict[str, Any]:
        """The baselines as the benchmark evaluates them: a law's name, or the reference object
        (``preview_mpc``)."""
        return {name: PreviewMpcReference() if name == "preview_mpc" else name for name in self.baselines}


def _both_gains(env_kwargs: dict[str, Any]) -> tuple[str, ...]:
    """Every law the env gives something to at the thesis' gains, then at the tuned ones."""
    names = list(baselines.names_for(env_kwargs))
    return tuple(names + [n + TUNED_SUFFIX for n in names])


def _sensor_laws() -> tuple[str, ...]:
    return tuple(n for n in baselines.NAMES if baselines.REGISTRY[n]["needs"] == "sensors")


_REALISTIC_KWARGS: dict[str, Any] = {
    "damper_model": "mr",
    "mr_force_scale": MR_FORCE_SCALE,
    "observation_delay": REALISTIC_DELAY_STEPS,
    "observation_noise": dict(SENSOR_NOISE),
    "param_ranges": {k: list(v) for k, v in payload_ranges(HALF_CAR_ID).items()},
}

_TRACKS = (
    Track(
        "ideal",
        "the thesis' half car: an ideal linear damper, exact sensors, one known car",
        HALF_CAR_ID,
        {},
        _both_gains({}),
        "baselines/results",
        tuple(p.name for p in SHIPPED_AGENTS),
        robustness=True,
    ),
    Track(
        "realistic",
        f"the half car with the MR damper (its voltage the action, forces x {MR_FORCE_SCALE:g}), every measurement "
        f"{10 * REALISTIC_DELAY_STEPS} ms late and noisy (0.1 m/s^2 on the accelerometers, 0.5 mm on the ride-height "
        "sensors, 0.01-0.02 m/s on the velocities), a payload of 0-150 kg drawn per episode; the sensors only",
        HALF_CAR_ID,
        _REALISTIC_KWARGS,
        ("passive", *(n + TUNED_SUFFIX for n in _sensor_laws())),
        "baselines/results/realistic",
        tuple(f"cmaes_residual_lqg_realistic_seed{k}" for k in (1, 2, 3)),
        observation_modes=("sensors",),
        own_gains=True,
    ),
    Track(
        "preview",
        "the half car with 15 m of road preview at 5 mm noise per sample",
        HALF_CAR_ID,
        dict(PREVIEW_KWARGS),
        ("passive", *(n + TUNED_SUFFIX for n in baselines.names_for(PREVIEW_KWARGS)), "preview_mpc"),
        "baselines/results/preview",
        tuple(f"dagger_preview_mpc_seed{k}" for k in (1, 2, 3)),
    ),
    Track(
        "full",
        "the full car on isotropic two-track roads (the left and right tracks of one ISO 8608 surface)",
        FULL_CAR_ID,
        {},
        _both_gains({}),
        "baselines/results/full_car",
        tuple(f"cmaes_residual_lqg_full_car_seed{k}" for k in (1, 2, 3)),
        robustness=True,
    ),
)

#: The track names, in the order of the docs.
NAMES: tuple[str, ...] = tuple(t.name for t in _TRACKS)


def get(name: str) -> Track:
    """The track `name` (one of :data:`NAMES`); ValueError naming the tracks otherwise."""
    for track in _TRACKS:
        if track.name == name:
            return track
    raise ValueError(f"invalid track {name!r}: must be one of {', '.join(NAMES)}")
