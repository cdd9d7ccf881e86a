"""Plots of a benchmark run (matplotlib, PNG; labels placed by adjustText). Requires the
``benchmark`` extra."""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np

from .. import ENV_IDS, _core
from ..policies import baselines
from .bounds import frontier_points, frontier_rows

#: Suffix of a law at its tuned gains (as :data:`suspension_gym.benchmark.TUNED_SUFFIX`).
TUNED_SUFFIX = ":tuned"

#: The laws drawn in the time-response and transmissibility plots (the thesis' on-off laws of
#: figures 6.14-6.18), plus every agent.
RESPONSE_LAWS = ("passive", "skyhook_on_off", "groundhook_on_off", "balance_on_off")
COLORS = {"passive": "black", "skyhook_on_off": "tab:blue", "groundhook_on_off": "tab:orange", "balance_on_off": "tab:purple"}


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend (files only, no display), imported on first use:
    the ``benchmark`` extra is optional."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _group(name: str) -> str:
    if name.startswith("agent:"):
        return "trained agent"
    if name == "passive":
        return "passive"
    if name.endswith(TUNED_SUFFIX):
        return "tuned gains"
    return "thesis law" if name in baselines.THESIS_NAMES else "beyond the thesis"


GROUP_STYLE = {
    "passive": ("black", "s"),
    "thesis law": ("tab:blue", "o"),
    "beyond the thesis": ("tab:orange", "D"),
    "tuned gains": ("tab:red", "v"),
    "trained agent": ("tab:green", "*"),
}


#: Iterations of adjustText's label placement in the trade-off plots.
ADJUST_TEXT_ITERATIONS = 300


def tradeoff_figure(rows: list[dict[str, Any]], conditions: str = "", frontier: list[dict[str, Any]] | None = None) -> Any:
    """The comfort / road-holding figure: comfort (ISO Wk heave RMS) against road holding (RMS
    dynamic tyre load ratio), one point per policy, the labels placed apart by adjustText. With
    `frontier` (rows of :func:`suspension_gym.benchmark.frontier_rows`) the clairvoyant optimum
    of each reward weighting is drawn behind the points as the optimal frontier (as in
    Poussot-Vassal et al. 2010); the points must then be of the frontier's condition."""
    from adjustText import adjust_text

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(10, 7))
    seen = set()
    texts = []
    xs = [r["iso_weighted_heave_rms"] for r in rows]
    ys = [r["tyre_load_ratio_rms"] for r in rows]
    if frontier:
        fx = [f["iso_weighted_heave_rms"] for f in frontier]
        fy = [f["tyre_load_ratio_rms"] for f in frontier]
        ax.plot(fx, fy, "-", color="0.35", lw=2.0, zorder=1)
        ax.scatter(fx, fy, color="0.35", marker="o", s=22, zorder=2, label="clairvoyant optimum per reward weighting (frontier)")
        for f, x, y in zip(frontier, fx, fy):
            if f["alpha"] in (0.0, 0.5, 1.0):
                label = {0.0: "comfort only", 0.5: "default reward", 1.0: "road holding only"}[f["alpha"]]
                ax.annotate(
                    f"alpha={f['alpha']:g}\n({label})",
                    (x, y),
                    textcoords="offset points",
                    xytext=(6, -16),
                    fontsize=7,
                    color="0.3",
                    zorder=2,
                )
    for r, x, y in zip(rows, xs, ys):
        group = _group(r["policy"])
        color, marker = GROUP_STYLE[group]
        ax.scatter(
            x,
            y,
            color=color,
            marker=marker,
            s=140 if group == "trained agent" else 60,
            label=None if group in seen else group,
            zorder=3,
        )
        seen.add(group)
        texts.append(ax.text(x, y, r["policy"].replace("agent:", ""), fontsize=8, zorder=4))
    ax.set_xlabel("ISO 2631-1 Wk-weighted heave acceleration, RMS (m/s$^2$)   <- more comfortable")
    ax.set_ylabel("dynamic tyre load / static load, RMS (-)   <- better road holding")
    ax.set_title("Comfort vs road holding" + (f"\n{conditions}" if conditions else ""), fontsize=11)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    ax.margins(0.15)
    fig.tight_layout()
    # A fixed number of iterations, not adjustText's default of one second: the layout is then
    # the same on a fast machine and a loaded one (under load the second ran out with labels
    # still overlapping). 100 iterations clear the quick suite's labels; 300 leave a margin.
    adjust_text(
        texts,
        x=xs,
        y=ys,
        ax=ax,
        iter_lim=ADJUST_TEXT_ITERATIONS,
        expand=(1.15, 1.4),
        ensure_inside_axes=True,
        arrowprops={"arrowstyle": "-", "color": "0.5", "lw": 0.6},
    )
    return fig


def tradeoff(
    rows: list[dict[str, Any]], path: pathlib.Path, conditions: str = "", frontier: list[dict[str, Any]] | None = None
) -> pathlib.Path:
    """:func:`tradeoff_figure` written to `path` (PNG)."""
    plt = pyplot()
    fig = tradeoff_figure(rows, conditions, frontier)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


#: The panels of :func:`metric_bars`: key, title, whether higher is better.
METRIC_PANELS = (
    ("mean_reward", "mean reward: penalty reduction (%)\n(higher is better)", True),
    ("iso_weighted_heave_rms", "ISO Wk heave RMS (%)\n(lower is better)", False),
    ("pitch_acc_rms", "RMS pitch acceleration (%)\n(lower is better)", False),
    ("tyre_load_ratio_rms", "RMS dynamic tyre load (%)\n(lower is better)", False),
    ("stroke_peak", "peak stroke (%)\n(lower is better)", False),
)


def metric_panels(rows: list[dict[str, Any]]) -> list[tuple[str, str, bool]]:
    """The panels of :data:`METRIC_PANELS` the rows have (the quarter car has no pitch)."""
    return [p for p in METRIC_PANELS if all(p[0] + "_vs_passive_pct" in r for r in rows)]


def metric_bars(rows: list[dict[str, Any]], path: pathlib.Path, conditions: str = "") -> pathlib.Path:
    """Each metric (and the reward) as % change against passive, one bar per policy."""
    plt = pyplot()
    panels = metric_panels(rows)
    names = [r["policy"].replace("agent:", "agent ") for r in rows]
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 0.42 * len(rows) + 2.6), sharey=True, squeeze=False)
    axes = axes[0]
    y = np.arange(len(rows))
    for ax, (key, title, higher_better) in zip(axes, panels):
        values = np.array([r[key + "_vs_passive_pct"] for r in rows])
        good = values > 0 if higher_better else values < 0
        ax.barh(y, values, color=np.where(good, "tab:green", "tab:red"))
        ax.axvline(0, color="black", lw=0.8)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("change against passive (%)")
        ax.grid(True, axis="x", alpha=0.3)
    axes[0].set_yticks(y, names, fontsize=9)
    axes[0].invert_yaxis()
    fig.suptitle(
        "Every policy against the passive car (metrics over the ISO conditions; reward over the whole suite)"
        + (f"\n{conditions}" if conditions else "")
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _response_policies(traces: dict[str, Any]) -> list[str]:
    return [n for n in RESPONSE_LAWS if n in traces] + [n for n in traces if n.startswith("agent:")]


def bump_response(
    traces: dict[str, Any], path: pathlib.Path, speed_kmh: float = 60.0, t_max: float = 4.0, model: str = "half"
) -> pathlib.Path:
    """Time responses to the half-sine bump in the style of thesis figures 6.14-6.17 (`model`
    ``"half"`` or ``"quarter"``; the quarter car has no pitch panel)."""
    plt = pyplot()
    half = model == "half"
    panels: list[tuple[str, int | None, str, float]] = [("heave_acc", None, "body heave acceleration (m/s$^2$)", 1.0)]
    if half:
        panels.append(("pitch_acc", None, "pitch acceleration (rad/s$^2$)", 1.0))
    panels += [
        ("wheel_acc", 0, f"{'front ' if half else ''}unsprung acceleration (m/s$^2$)", 1.0),
        ("heave", None, "body displacement (mm)", 1000.0),
    ]
    fig, axes = plt.subplots(2, 2, figsize=(13, 8.5)) if half else plt.subplots(3, 1, figsize=(10, 9.5))
    axes = list(np.ravel(axes))
    for ax, (key, wheel, label, scale) in zip(axes, panels):
        for name in _response_policies(traces):
            tr = traces[name]
            t = tr["t"]
            values = tr[key] if wheel is None else tr[key][:, wheel]
            keep = t <= t_max
            agent = name.startswith("agent:")
            ax.plot(
                t[keep],
                scale * values[keep],
                lw=1.6 if agent else 1.0,
                color="tab:green" if agent else COLORS.get(name),
                label=name.replace("agent:", "agent "),
            )
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    for ax in axes[-2:] if half else axes[-1:]:
        ax.set_xlabel("time (s)")
    axes[0].legend(loc="upper right", fontsize=8)
    fig.suptitle(
        f"{'Half' if half else 'Quarter'} car over the half-sine bump (h = 0.1 m, L = 0.3 m) at "
        f"{speed_kmh:g} km/h\n(environment at 100 Hz control, 1 ms physics, tyre lift-off on)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def transmissibility(
    traces: dict[str, Any], path: pathlib.Path, wheel: int = 1, f_max: float = 25.0, speed_kmh: float = 60.0, model: str = "half"
) -> pathlib.Path:
    """Transmissibility of acceleration, body (at the mount) over wheel, as thesis figure 6.18
    (the half car's rear suspension by default)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 5.5))
    for name in _response_policies(traces):
        tr = traces[name]
        dt = float(tr["t"][1] - tr["t"][0])
        freq, ratio = _core.transmissibility(list(tr["body_acc"][:, wheel]), list(tr["wheel_acc"][:, wheel]), dt, f_max)
        agent = name.startswith("agent:")
        ax.plot(
            freq,
            ratio,
            lw=1.6 if agent else 1.0,
            color="tab:green" if agent else COLORS.get(name),
            label=name.replace("agent:", "agent "),
        )
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|A_body(f)| / |A_wheel(f)| (-)")
    ax.set_yscale("log")
    where = f"half car, {'rear' if wheel == 1 else 'front'} suspension" if model == "half" else "quarter car"
    ax.set_title(f"Transmissibility of acceleration, {where}, {speed_kmh:g} km/h bump")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def all_plots(
    results: dict[str, Any], rows: list[dict[str, Any]], out: pathlib.Path, conditions: str | None = None
) -> list[pathlib.Path]:
    """Every plot of a benchmark run, written into `out`. `conditions` (default: the suite's
    description) goes into the titles of the summary plots."""
    suite = results.get("suite")
    model = next((m for m, env_id in ENV_IDS.items() if suite is not None and suite.env_id == env_id), "half")
    if conditions is None:
        conditions = suite.describe() if suite is not None else ""
    frontier = frontier_rows(results)
    if frontier:
        # The frontier and every policy on the frontier's condition; the suite means beside.
        where = (
            f"{frontier[0]['condition']}, {frontier[0]['seeds']} seeds (means): every policy and the "
            "clairvoyant optimum of each reward weighting"
        )
        files = [
            tradeoff(frontier_points(results), out / "tradeoff.png", where, frontier),
            tradeoff(rows, out / "tradeoff_suite.png", f"{conditions} (means over the ISO conditions)"),
        ]
    else:
        files = [tradeoff(rows, out / "tradeoff.png", conditions)]
    files.append(metric_bars(rows, out / "metrics.png", conditions))
    traces = results.get("traces") or {}
    if traces:
        speed = results.get("trace_speed_kmh") or 60.0
        wheel = 1 if model == "half" else 0
        files.append(bump_response(traces, out / "bump_response.png", speed_kmh=speed, model=model))
        files.append(transmissibility(traces, out / "transmissibility.png", wheel=wheel, speed_kmh=speed, model=model))
    return files
