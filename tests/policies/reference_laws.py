"""Scalar restatements of the control laws, written from the thesis' equations for the tests
(an independent oracle; the package itself evaluates the laws in Rust)."""

from __future__ import annotations

EPS = 1e-6  # |V_rel| below this counts as zero in the continuous laws


def clip(c: float, lo: float, hi: float) -> float:
    return max(lo, min(c, hi))


def on_off(condition: bool, lo: float, hi: float) -> float:
    return hi if condition else lo


def damping(law: str, v: float, vr: float, d: float, v2: float, a: float, k: dict, params: dict | None = None) -> float:
    """Damping coefficient of `law` for body velocity v, stroke velocity vr, stroke d, wheel
    velocity v2 and body acceleration a at one damper with constants k (c_min, c_max, c_sky,
    c_gnd, k_s)."""
    params = params or {}
    lo, hi = k["c_min"], k["c_max"]
    sh = on_off(v * vr >= 0, lo, hi)  # eq 4.9 / 4.14-4.15
    gh = on_off(-v2 * vr >= 0, lo, hi)  # eq 4.48 / 4.49-4.50
    b = on_off(d * vr <= 0, lo, hi)  # eq 4.28 / 4.34-4.35
    tiny = abs(vr) <= EPS
    if law == "passive":
        return clip(params.get("c_passive", k["c_sky"]), lo, hi)
    if law == "skyhook_on_off":
        return sh
    if law == "groundhook_on_off":
        return gh
    if law == "balance_on_off":
        return b
    if law == "skyhook_continuous":  # eq 4.7 / 4.20-4.21
        return clip(k["c_sky"] * v / vr, lo, hi) if v * vr >= 0 and not tiny else lo
    if law == "groundhook_continuous":  # eq 4.46 / 4.55-4.56, force -c_gnd * v2 on the wheel
        if params.get("printed_sign"):
            return lo
        return clip(-k["c_gnd"] * v2 / vr, lo, hi) if -v2 * vr >= 0 and not tiny else lo
    if law == "balance_continuous":  # eq 4.31 / 4.38-4.39
        return clip(-k["k_s"] * d / vr, lo, hi) if d * vr <= 0 and not tiny else lo
    if law == "hybrid_sh_gh":  # eq 4.57
        alpha = params.get("alpha", 0.85)
        return clip(alpha * sh + (1 - alpha) * gh, lo, hi)
    if law == "hybrid_sh_b":  # eq 4.58
        beta = params.get("beta", 0.4)
        return clip(beta * sh + (1 - beta) * b, lo, hi)
    if law == "hybrid_gh_b":  # eq 4.59
        gamma = params.get("gamma", 0.45)
        return clip(gamma * gh + (1 - gamma) * b, lo, hi)
    if law == "hybrid_sh_gh_b":  # eq 4.60 as printed
        delta, mu = params.get("delta", 0.65), params.get("mu", 0.15)
        return clip(delta * sh - mu * gh + (1 - delta - mu) * b, lo, hi)
    if law == "add":
        return on_off(a * vr > 0, lo, hi)
    if law == "mixed_sh_add":
        alpha = params.get("alpha", 0.05)
        region = v * v - a * a * (alpha * alpha)
        return on_off((region <= 0 and a * vr > 0) or (region > 0 and v * vr > 0), lo, hi)
    raise KeyError(law)
