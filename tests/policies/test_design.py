"""The designs of the clipped LQR, preview LQR and LQG computed in the Rust core in a fixed
order of operations (``_core.lqr_design``, ``_core.kalman_gain``): they are scipy's solutions of
the same equations (to the solvers' accuracy), and they do not depend on the BLAS kernel the
CPU selects, as scipy's do."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import numpy as np
import pytest
from scipy.linalg import expm, solve_continuous_are, solve_discrete_are

from suspension_gym import _core, baselines

MODELS = ("quarter", "half", "full")


def _riccati_weights(model: str) -> list[float]:
    """The cost outputs' weights of the model's default reward (its motions', tyres', travels')."""
    weights = _core.default_reward_weights(model)
    return [
        weights.get(o.removesuffix("_acc") if o.endswith("_acc") else "tyre" if o.startswith("tyre") else "travel", 0.0)
        for o in _core.linear_model(model)[4]
    ]


def scipy_lqr_gain(model: str, force_weight: float = baselines.LQR_FORCE_WEIGHT):
    a, b, c, d, _ = _core.linear_model(model)
    qy = np.diag(_riccati_weights(model))
    big_r = d.T @ qy @ d + force_weight * np.eye(b.shape[1])
    cross = c.T @ qy @ d
    p = solve_continuous_are(a, b, c.T @ qy @ c, big_r, s=cross)
    return np.linalg.solve(big_r, b.T @ p + cross.T), p


def sensor_noise(model: str) -> tuple[list[int], list[float]]:
    """The sensors the filter reads (not the body accelerations) and their noise: each sensor's
    signal is the first of SENSOR_NOISE's names it starts with (stroke_velocity before stroke)."""
    names = _core.sensor_model(model)["sensor_names"]
    used = [i for i, name in enumerate(names) if not name.startswith("body_acc")]
    return used, [baselines.SENSOR_NOISE[next(s for s in baselines.SENSOR_NOISE if names[i].startswith(s))] for i in used]


def scipy_filter_gain(model: str, gd_n0: float, speed_kmh: float = 60.0, control_dt: float = 0.01):
    m = _core.sensor_model(model)
    a, c, e, names = m["a"], m["c"], m["e"], m["sensor_names"]
    used, sigma = sensor_noise(model)
    q = baselines.road_velocity_intensity(gd_n0, speed_kmh)
    n = a.shape[0]
    van_loan = expm(np.block([[-a, q * e @ e.T], [np.zeros((n, n)), a.T]]) * control_dt)
    phi = van_loan[n:, n:].T
    q_d = phi @ van_loan[:n, n:]
    q_d = 0.5 * (q_d + q_d.T)
    r = np.diag(np.array(sigma) ** 2)
    h = c[used]
    p = solve_discrete_are(phi.T, h.T, q_d, r)
    gain = np.zeros((n, len(names)))
    gain[:, used] = np.linalg.solve(h @ p @ h.T + r, h @ p).T
    return gain


def kalman_gain(model: str, gd_n0: float, speed_kmh: float = 60.0, control_dt: float = 0.01) -> np.ndarray:
    """``_core.kalman_gain`` with the sensors and noise of ``baselines.lqg_filter_gain``."""
    used, sigma = sensor_noise(model)
    return _core.kalman_gain(model, used, sigma, baselines.road_velocity_intensity(gd_n0, speed_kmh), control_dt)


@pytest.mark.parametrize("model", MODELS)
def test_the_lqr_design_is_scipys_solution(model):
    want, p = scipy_lqr_gain(model)
    design = _core.lqr_design(model, _riccati_weights(model), baselines.LQR_FORCE_WEIGHT)
    assert np.allclose(design["gain"], want, rtol=1e-7, atol=1e-9 * np.abs(want).max())
    assert np.allclose(design["p"], p, rtol=1e-7, atol=1e-9 * np.abs(p).max())
    assert np.array_equal(design["p"], design["p"].T)


@pytest.mark.parametrize("model", MODELS)
def test_the_filter_design_is_scipys_solution(model):
    gd_n0 = _core.class_gd_n0("C")
    want = scipy_filter_gain(model, gd_n0)
    got = kalman_gain(model, gd_n0)
    # The discrete Riccati equation of the filter is ill-conditioned: scipy's own solution moves
    # by about 2e-6 relative between two BLAS kernels of one CPU.
    assert np.allclose(got, want, rtol=2e-5, atol=1e-7 * np.abs(want).max())
    assert np.array_equal(got == 0, want == 0)


def test_the_preview_design_is_the_integral_it_states():
    """The preview gain of the rear wheel of a half car at 3 samples, against scipy's matrix
    exponentials of the closed loop (docstring of ``baselines.preview_lqr_design``)."""
    speed, spacing, n = 15.0, 0.5, 3
    lags, tracks = baselines.wheel_lags("half", _core.vehicle_params("half", None, None))
    design = _core.lqr_design(
        "half",
        _riccati_weights("half"),
        baselines.LQR_FORCE_WEIGHT,
        speed=speed,
        preview_spacing=spacing,
        preview_samples=n,
        lags=lags,
        tracks=tracks,
    )
    gain, p = scipy_lqr_gain("half")
    a, b, *_ = _core.linear_model("half")
    r = design["r"]
    closed_t = (a - b @ gain).T
    road = -_core.sensor_model("half")["e"]
    front = np.linalg.solve(r, b.T) @ np.linalg.inv(closed_t)
    want = np.zeros((2, n))
    for j in range(2):
        at = [expm(closed_t * (lags[j] + k * spacing) / speed) @ p @ road[:, j] for k in range(n + 1)]
        segment = [speed / spacing * front @ (at[k + 1] - at[k]) for k in range(n)]
        for k in range(1, n + 1):
            want[:, k - 1] += segment[k - 1] - (segment[k] if k < n else 0.0)
    assert np.allclose(design["preview_gain"], want, rtol=1e-7, atol=1e-9 * np.abs(want).max())
    assert np.allclose(design["gain"], gain, rtol=1e-7, atol=1e-9 * np.abs(gain).max())


def test_an_invalid_design_is_refused_by_name():
    with pytest.raises(ValueError, match="force_weight"):
        _core.lqr_design("half", _riccati_weights("half"), 0.0)
    with pytest.raises(ValueError, match="weights"):
        _core.lqr_design("half", [1.0], 1e-6)
    with pytest.raises(ValueError, match="lags"):
        _core.lqr_design("half", _riccati_weights("half"), 1e-6, preview_samples=2, lags=[0.0], tracks=[0])
    with pytest.raises(ValueError, match="sensors"):
        _core.kalman_gain("half", [99], [1.0], 1.0, 0.01)
    with pytest.raises(ValueError, match="measurement_noise_scale"):
        _core.kalman_gain("half", [0], [0.0], 1.0, 0.01)


DESIGNS = """
import json, sys
from suspension_gym import _core
out = {}
for model in ("quarter", "half", "full"):
    q = [1.0] * len(_core.linear_model(model)[4])
    d = _core.lqr_design(model, q, 1e-6, speed=15.0, preview_samples=8, lags=LAGS[model], tracks=TRACKS[model])
    names = _core.sensor_model(model)["sensor_names"]
    used = [i for i, name in enumerate(names) if not name.startswith("body_acc")]
    filter_gain = _core.kalman_gain(model, used, [1e-3] * len(used), 1e-4, 0.01)
    out[model] = [d["gain"].tolist(), d["preview_gain"].tolist(), filter_gain.tolist()]
json.dump(out, sys.stdout)
"""


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="OpenBLAS' x86-64 kernels")
def test_the_designs_do_not_depend_on_the_blas_kernel(tmp_path):
    """Two OpenBLAS kernels every x86-64 CPU runs (numpy's wheels pick one by CPU; forced here)
    give the same designs bit for bit: nothing in them goes through a BLAS (scipy's filter gain
    of the full car moves by 1.7e-6 relative between the Haswell and SkylakeX kernels)."""
    wheels = {m: baselines.wheel_lags(m, _core.vehicle_params(m, None, None)) for m in MODELS}
    script = (
        f"LAGS = { ({m: w[0] for m, w in wheels.items()})!r}\nTRACKS = { ({m: w[1] for m, w in wheels.items()})!r}\n{DESIGNS}"
    )
    runs = []
    for kernel in ("Haswell", "Prescott"):
        env = {**os.environ, "OPENBLAS_CORETYPE": kernel}
        run = subprocess.run([sys.executable, "-c", script], env=env, cwd=tmp_path, capture_output=True, text=True, check=True)
        runs.append(json.loads(run.stdout))
    assert runs[0] == runs[1]
