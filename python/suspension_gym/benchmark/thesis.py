"""The thesis' chapter 6 bump results, and the same quantities from :func:`simulate`.

The thesis reports peak values read off its figures for the half-sine bump (h = 0.1 m,
L = 0.3 m) at 60 km/h with the linear tyre: section 6.2 (quarter car) and 6.3 (half car).
``None`` where the text gives no number.
"""

from __future__ import annotations

from typing import Any

from .. import simulate

#: Metrics compared, with their units: peak heave acceleration, peak pitch acceleration, peak
#: front unsprung acceleration, peak body displacement.
COLUMNS = (
    ("heave_acc_peak", "m/s^2"),
    ("pitch_acc_peak", "rad/s^2"),
    ("wheel_acc_peak_front", "m/s^2"),
    ("heave_peak", "m"),
)

#: Half car, 60 km/h bump (thesis section 6.3; figures 6.14-6.17, 6.19-6.22, 6.24-6.29).
HALF_CAR_BUMP_60: dict[str, dict[str, float | None]] = {
    "passive": {"heave_acc_peak": 7.5, "pitch_acc_peak": 8.0, "wheel_acc_peak_front": 320.0, "heave_peak": 0.009},
    "skyhook_on_off": {"heave_acc_peak": 7.0, "pitch_acc_peak": 8.0, "wheel_acc_peak_front": 380.0, "heave_peak": 0.0014},
    "groundhook_on_off": {"heave_acc_peak": 10.0, "pitch_acc_peak": 11.0, "wheel_acc_peak_front": 270.0, "heave_peak": 0.009},
    "balance_on_off": {"heave_acc_peak": 8.5, "pitch_acc_peak": 11.0, "wheel_acc_peak_front": 380.0, "heave_peak": 0.049},
    "skyhook_continuous": {"heave_acc_peak": 3.75, "pitch_acc_peak": 3.0, "wheel_acc_peak_front": 380.0, "heave_peak": 0.009},
    "groundhook_continuous": {"heave_acc_peak": 3.75, "pitch_acc_peak": 3.0, "wheel_acc_peak_front": 380.0, "heave_peak": 0.009},
    "balance_continuous": {"heave_acc_peak": 3.75, "pitch_acc_peak": 3.0, "wheel_acc_peak_front": 380.0, "heave_peak": 0.008},
    "hybrid_sh_gh": {"heave_acc_peak": None, "pitch_acc_peak": 8.5, "wheel_acc_peak_front": 350.0, "heave_peak": None},
    "hybrid_sh_b": {"heave_acc_peak": None, "pitch_acc_peak": 8.0, "wheel_acc_peak_front": 380.0, "heave_peak": None},
    "hybrid_gh_b": {"heave_acc_peak": None, "pitch_acc_peak": 8.0, "wheel_acc_peak_front": None, "heave_peak": None},
    "hybrid_sh_gh_b": {"heave_acc_peak": None, "pitch_acc_peak": 8.0, "wheel_acc_peak_front": 350.0, "heave_peak": None},
}

#: Quarter car, 60 km/h bump (thesis section 6.2): the text gives the displacements.
QUARTER_CAR_BUMP_60: dict[str, dict[str, float | None]] = {
    "passive": {"heave_peak": 0.009},
    "skyhook_on_off": {"heave_peak": 0.0035},
}

#: The laws of thesis chapter 4, in the order of chapter 6.
THESIS_LAWS = (
    "passive",
    "skyhook_on_off",
    "groundhook_on_off",
    "balance_on_off",
    "skyhook_continuous",
    "groundhook_continuous",
    "balance_continuous",
    "hybrid_sh_gh",
    "hybrid_sh_b",
    "hybrid_gh_b",
    "hybrid_sh_gh_b",
)


def bump_metrics(model: str, law: str, speed_kmh: float = 60.0, **options: Any) -> dict[str, float]:
    """Metrics of ``law`` on the thesis' bump with the thesis' linear tyre."""
    kwargs: dict[str, Any] = dict(
        model=model, road="bump", speed_kmh=speed_kmh, controller=law, duration=10.0, dt=1e-4, tire_liftoff=False
    )
    kwargs.update(options)
    return simulate(**kwargs)["metrics"]


#: Extra comparison row: continuous groundhook with eq 4.46's printed sign, which degenerates to
#: constant c_min and is what the thesis' continuous-groundhook figures show.
PRINTED_GROUNDHOOK = ("groundhook_continuous (eq 4.46 as printed)", "groundhook_continuous", {"printed_sign": 1.0})


def comparison_rows(model: str = "half", speed_kmh: float = 60.0) -> list[dict[str, Any]]:
    """One row per thesis law: our metric and the thesis' value for each column."""
    reference = HALF_CAR_BUMP_60 if model == "half" else QUARTER_CAR_BUMP_60
    rows = []
    cases: list[tuple[str, str, dict[str, float]]] = [(law, law, {}) for law in THESIS_LAWS]
    cases.insert(THESIS_LAWS.index("groundhook_continuous") + 1, PRINTED_GROUNDHOOK)
    for label, law, params in cases:
        ours = bump_metrics(model, law, speed_kmh, controller_params=params)
        row: dict[str, Any] = {"law": label}
        for column, _unit in COLUMNS:
            key = column if model == "half" or not column.endswith("_front") else column[: -len("_front")]
            row[column] = ours.get(key)
            row[column + "_thesis"] = reference.get(law, {}).get(column)
        rows.append(row)
    return rows


def format_comparison(model: str = "half", speed_kmh: float = 60.0) -> str:
    """A text table of :func:`comparison_rows` (ours / thesis), displacements in mm."""
    header = f"{model} car, half-sine bump (h = 0.1 m, L = 0.3 m) at {speed_kmh:g} km/h, linear tyre: ours / thesis"
    titles = ["law", "heave acc (m/s^2)", "pitch acc (rad/s^2)", "front wheel acc (m/s^2)", "body disp (mm)"]
    lines = [header, "  ".join(f"{t:>24}" if i else f"{t:<22}" for i, t in enumerate(titles))]

    def cell(ours: float | None, thesis: float | None, scale: float = 1.0) -> str:
        left = "-" if ours is None else f"{ours * scale:.2f}"
        right = "-" if thesis is None else f"{thesis * scale:.2f}"
        return f"{left + ' / ' + right:>24}"

    for row in comparison_rows(model, speed_kmh):
        cells = [f"{row['law']:<22}"]
        if len(row["law"]) > 22:
            lines.append(row["law"])
            cells = [f"{'':<22}"]
        for column, _unit in COLUMNS:
            scale = 1000.0 if column == "heave_peak" else 1.0
            cells.append(cell(row[column], row[column + "_thesis"], scale))
        lines.append("  ".join(cells))
    return "\n".join(lines)
