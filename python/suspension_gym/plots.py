"""Plots of a benchmark run (matplotlib, PNG). Requires the ``plots`` extra."""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np

from . import _core, baselines

#: The laws drawn in the time-response and transmissibility plots (the thesis' on-off laws of
#: figures 6.14-6.18), plus every agent.
RESPONSE_LAWS = ("passive", "skyhook_on_off", "groundhook_on_off", "balance_on_off")
COLORS = {"passive": "black", "skyhook_on_off": "tab:blue", "groundhook_on_off": "tab:orange",
          "balance_on_off": "tab:purple"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _group(name: str) -> str:
    if name.startswith("agent:"):
        return "trained agent"
    if name == "passive":
        return "passive"
    return "thesis law" if name in baselines.THESIS_NAMES else "beyond the thesis"


GROUP_STYLE = {
    "passive": ("black", "s"),
    "thesis law": ("tab:blue", "o"),
    "beyond the thesis": ("tab:orange", "D"),
    "trained agent": ("tab:green", "*"),
}


def tradeoff(rows: list[dict[str, Any]], path: pathlib.Path, conditions: str = "") -> pathlib.Path:
    """Comfort (ISO Wk heave RMS) against road holding (RMS dynamic tyre load ratio)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 6.5))
    seen = set()
    for r in rows:
        group = _group(r["policy"])
        color, marker = GROUP_STYLE[group]
        ax.scatter(r["iso_weighted_heave_rms"], r["tyre_load_ratio_rms"], color=color, marker=marker,
                   s=140 if group == "trained agent" else 60, label=None if group in seen else group, zorder=3)
        seen.add(group)
        ax.annotate(r["policy"].replace("agent:", ""), (r["iso_weighted_heave_rms"], r["tyre_load_ratio_rms"]),
                    textcoords="offset points", xytext=(5, 4), fontsize=8)
    ax.set_xlabel("ISO 2631-1 Wk-weighted heave acceleration, RMS (m/s$^2$)   <- more comfortable")
    ax.set_ylabel("dynamic tyre load / static load, RMS (-)   <- better road holding")
    ax.set_title(f"Comfort vs road holding over the ISO 8608 conditions ({conditions})" if conditions
                 else "Comfort vs road holding over the ISO 8608 conditions")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def metric_bars(rows: list[dict[str, Any]], path: pathlib.Path) -> pathlib.Path:
    """Each metric (and the reward) as % change against passive, one bar per policy."""
    plt = _pyplot()
    panels = [("mean_reward", "mean reward: penalty reduction (%)\n(higher is better)", True),
              ("iso_weighted_heave_rms", "ISO Wk heave RMS (%)\n(lower is better)", False),
              ("pitch_acc_rms", "RMS pitch acceleration (%)\n(lower is better)", False),
              ("tyre_load_ratio_rms", "RMS dynamic tyre load (%)\n(lower is better)", False),
              ("stroke_peak", "peak stroke (%)\n(lower is better)", False)]
    names = [r["policy"].replace("agent:", "agent ") for r in rows]
    fig, axes = plt.subplots(1, len(panels), figsize=(20, 0.42 * len(rows) + 2.2), sharey=True)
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
    fig.suptitle("Every policy against the passive car (ISO conditions; reward over the whole suite)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _response_policies(traces: dict[str, Any]) -> list[str]:
    return [n for n in RESPONSE_LAWS if n in traces] + [n for n in traces if n.startswith("agent:")]


def bump_response(traces: dict[str, Any], path: pathlib.Path, speed_kmh: float = 60.0, t_max: float = 4.0) -> pathlib.Path:
    """Time responses to the half-sine bump in the style of thesis figures 6.14-6.17."""
    plt = _pyplot()
    panels = [("heave_acc", None, "body heave acceleration (m/s$^2$)", 1.0),
              ("pitch_acc", None, "pitch acceleration (rad/s$^2$)", 1.0),
              ("wheel_acc", 0, "front unsprung acceleration (m/s$^2$)", 1.0),
              ("heave", None, "body displacement (mm)", 1000.0)]
    fig, axes = plt.subplots(2, 2, figsize=(13, 8.5), sharex=True)
    for ax, (key, wheel, label, scale) in zip(axes.flat, panels):
        for name in _response_policies(traces):
            tr = traces[name]
            t = tr["t"]
            values = tr[key] if wheel is None else tr[key][:, wheel]
            keep = t <= t_max
            agent = name.startswith("agent:")
            ax.plot(t[keep], scale * values[keep], lw=1.6 if agent else 1.0,
                    color="tab:green" if agent else COLORS.get(name), label=name.replace("agent:", "agent "))
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    fig.suptitle(f"Half car over the half-sine bump (h = 0.1 m, L = 0.3 m) at {speed_kmh:g} km/h, "
                 "environment at 100 Hz control, 1 ms physics, tyre lift-off on")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def transmissibility(traces: dict[str, Any], path: pathlib.Path, wheel: int = 1, f_max: float = 25.0) -> pathlib.Path:
    """Transmissibility of acceleration, body (at the mount) over wheel, as thesis figure 6.18
    (rear suspension)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 5.5))
    for name in _response_policies(traces):
        tr = traces[name]
        dt = float(tr["t"][1] - tr["t"][0])
        freq, ratio = _core.transmissibility(list(tr["body_acc"][:, wheel]), list(tr["wheel_acc"][:, wheel]), dt, f_max)
        agent = name.startswith("agent:")
        ax.plot(freq, ratio, lw=1.6 if agent else 1.0, color="tab:green" if agent else COLORS.get(name),
                label=name.replace("agent:", "agent "))
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|A_body(f)| / |A_wheel(f)| (-)")
    ax.set_yscale("log")
    ax.set_title(f"Transmissibility of acceleration, {'rear' if wheel == 1 else 'front'} suspension, 60 km/h bump")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def all_plots(results: dict[str, Any], rows: list[dict[str, Any]], out: pathlib.Path, conditions: str = "") -> list[pathlib.Path]:
    """Every plot of a benchmark run, written into `out`."""
    files = [tradeoff(rows, out / "tradeoff.png", conditions), metric_bars(rows, out / "metrics.png")]
    traces = results.get("traces") or {}
    if traces:
        first = next(iter(traces.values()))
        wheel = 1 if first["wheel_acc"].shape[1] > 1 else 0
        files.append(bump_response(traces, out / "bump_response.png"))
        files.append(transmissibility(traces, out / "transmissibility.png", wheel=wheel))
    return files
