"""The benchmark's suites: conditions (road, speed, seeds) of one model's episodes, the default
grid, the quick one and the held-out one, and the names the reports use."""

from __future__ import annotations

import dataclasses
from typing import Any

from .. import HALF_CAR_ID, MODEL_NAMES

#: The per-episode metrics the report summarises, with their units.
METRICS = (
    ("iso_weighted_heave_rms", "ISO 2631 Wk heave RMS", "m/s^2"),
    ("pitch_acc_rms", "RMS pitch acc", "rad/s^2"),
    ("roll_acc_rms", "RMS roll acc", "rad/s^2"),
    ("tyre_load_ratio_rms", "RMS dyn. tyre load ratio", "-"),
    ("stroke_peak", "peak stroke", "m"),
)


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
    #: Environment keywords of every condition besides the road's (e.g. ``preview_distance``).
    env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    #: The benchmark track the suite belongs to (:mod:`.tracks`; None: the default suites).
    track: str | None = None

    def conditions(self) -> list[Condition]:
        out = self._road_conditions()
        for condition in out:
            condition.env_kwargs.update(self.env_kwargs)
        return out

    def _road_conditions(self) -> list[Condition]:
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
        fields = dataclasses.asdict(self)
        for optional in ("env_kwargs", "track"):
            if not fields[optional]:
                del fields[optional]
        return {**fields, "conditions": [dataclasses.asdict(c) for c in self.conditions()]}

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
        extra = "".join(f", {k}={v!r}" for k, v in self.env_kwargs.items())
        track = f"the {self.track} track: " if self.track else ""
        return f"{track}{self.model_name}, {' and '.join(parts) or 'no conditions'}, {self.episode_duration:g} s episodes{extra}"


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
