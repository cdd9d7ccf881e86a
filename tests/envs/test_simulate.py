"""simulate(): the thesis' chapter 6 bump findings, result layout, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

import suspension_gym
from suspension_gym.benchmark import thesis

ON_OFF = ("skyhook_on_off", "groundhook_on_off", "balance_on_off")
CONTINUOUS = ("skyhook_continuous", "balance_continuous")


@pytest.fixture(scope="module", params=["half", "quarter"])
def bump(request):
    model = request.param
    laws = ("passive",) + ON_OFF + CONTINUOUS
    metrics = {law: thesis.bump_metrics(model, law) for law in laws}
    metrics["groundhook_continuous_printed"] = thesis.bump_metrics(
        model, "groundhook_continuous", controller_params={"printed_sign": 1.0}
    )
    return model, metrics


def wheel_key(model: str) -> str:
    return "wheel_acc_peak_front" if model == "half" else "wheel_acc_peak"


def test_on_off_skyhook_has_the_smallest_body_displacement_well_under_half_of_passive(bump):
    _, m = bump
    sky = m["skyhook_on_off"]["heave_peak"]
    assert sky == min(m[law]["heave_peak"] for law in ON_OFF)
    assert sky < 0.5 * m["passive"]["heave_peak"]


def test_on_off_balance_increases_body_displacement_drastically(bump):
    _, m = bump
    assert m["balance_on_off"]["heave_peak"] > 4.0 * m["passive"]["heave_peak"]


def test_on_off_groundhook_has_the_lowest_unsprung_acceleration(bump):
    model, m = bump
    key = wheel_key(model)
    ground = m["groundhook_on_off"][key]
    assert ground < m["passive"][key]
    assert ground == min(m[law][key] for law in ON_OFF)


def test_continuous_laws_roughly_halve_the_peak_body_acceleration(bump):
    _, m = bump
    passive = m["passive"]["heave_acc_peak"]
    for law in CONTINUOUS + ("groundhook_continuous_printed",):
        ratio = m[law]["heave_acc_peak"] / passive
        assert 0.3 < ratio < 0.65, f"{law}: {ratio:.2f} of passive"


def test_half_car_passive_peaks_are_in_the_thesis_range():
    m = thesis.bump_metrics("half", "passive")
    for key, reference in [("heave_acc_peak", 7.5), ("pitch_acc_peak", 8.0), ("wheel_acc_peak_front", 320.0)]:
        assert abs(m[key] - reference) / reference < 0.2, (key, m[key], reference)
    # Body displacement: thesis about 9 mm.
    assert 0.006 < m["heave_peak"] < 0.011


def test_on_off_balance_peak_displacement_matches_the_thesis():
    # Thesis section 6.3.1.4: "drastically increased to 0.049 m".
    m = thesis.bump_metrics("half", "balance_on_off")
    assert abs(m["heave_peak"] - 0.049) < 0.005


def test_result_layout_and_consistency():
    res = suspension_gym.simulate(model="half", road="bump", controller="passive", duration=2.0, dt=1e-3)
    n = len(res["t"])
    assert n == 2001 and res["t"][-1] == pytest.approx(2.0)
    for key in ("heave", "heave_acc", "pitch", "pitch_acc"):
        assert res[key].shape == (n,)
    for key in ("wheel_acc", "body_acc", "deflection", "stroke_velocity", "damping", "damper_force", "tire_force", "road"):
        assert res[key].shape == (n, 2), key
    m = res["metrics"]
    assert m["heave_acc_peak"] == pytest.approx(np.abs(res["heave_acc"]).max())
    assert m["heave_acc_rms"] == pytest.approx(np.sqrt(np.mean(res["heave_acc"] ** 2)))
    assert m["stroke_peak"] == pytest.approx(np.abs(res["deflection"]).max())
    np.testing.assert_allclose(res["damping"][:, 0], 1290.0)
    np.testing.assert_allclose(res["damping"][:, 1], 1620.0)
    # The rear wheel meets the bump wheelbase / speed later.
    delay = 2.814 / (60 / 3.6)
    first = [res["t"][np.argmax(res["road"][:, w] > 0)] for w in range(2)]
    assert first[1] - first[0] == pytest.approx(delay, abs=2e-3)
    # The damper power is never negative.
    assert np.all(res["damper_force"] * res["stroke_velocity"] >= 0)
    q = suspension_gym.simulate(model="quarter", road="flat", duration=0.5)
    assert "pitch" not in q and q["wheel_acc"].shape == (5001, 1)


def test_iso_road_and_seed_determinism():
    a = suspension_gym.simulate(road="iso8608", road_class="D", seed=3, duration=2.0, dt=1e-3)
    b = suspension_gym.simulate(road="iso8608", road_class="D", seed=3, duration=2.0, dt=1e-3)
    c = suspension_gym.simulate(road="iso8608", road_class="D", seed=4, duration=2.0, dt=1e-3)
    np.testing.assert_array_equal(a["heave_acc"], b["heave_acc"])
    assert not np.array_equal(a["heave_acc"], c["heave_acc"])


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"road_class": "Z"}, "road_class"),
        ({"controller": "fuzzy"}, "controller"),
        ({"speed_kmh": 0}, "speed_kmh"),
        ({"speed_kmh": -10.0}, "speed_kmh"),
        ({"dt": 0}, "dt"),
        ({"dt": -1e-3}, "dt"),
        ({"dt": 0.5}, "dt"),
        ({"duration": 0}, "duration"),
        ({"duration": -1}, "duration"),
        ({"model": "sedan"}, "model"),
        ({"road": "gravel"}, "road"),
        ({"params": {"sprung_mass": -1.0}}, "sprung_mass"),
        ({"params": {"c_min_front": 5000.0}}, "c_min_front"),
        ({"params": {"no_such": 1.0}}, "no_such"),
        ({"controller": "hybrid_sh_gh", "controller_params": {"alpha": 2.0}}, "alpha"),
        ({"damper_tau": -0.01}, "damper_tau"),
        ({"tire_liftoff": "yes"}, "tire_liftoff"),
        ({"speed_kmh": "fast"}, "speed_kmh"),
        ({"seed": 1.5}, "seed"),
        ({"unknown_keyword": 1}, "unknown_keyword"),
        ({"road": "bump", "road_class": "A"}, "road_class"),
        ({"thesis_k": 12}, "thesis_k"),
        ({"road_dx": 1.0}, "road_dx"),
        ({"preset": "thesis_quarter"}, "preset"),
    ],
)
def test_bad_input_raises_value_error_naming_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        suspension_gym.simulate(**{"duration": 0.1, **kwargs})


def test_the_preview_law_in_simulate_is_the_clipped_lqr_without_preview_and_uses_the_road_ahead():
    road = {"road_class": "C", "speed_kmh": 60.0, "duration": 3.0, "dt": 1e-3, "seed": 5}
    lqr = suspension_gym.simulate(controller="clipped_lqr", **road)
    none = suspension_gym.simulate(controller="clipped_preview_lqr", **road)
    for key in ("heave_acc", "damping", "tire_force"):
        np.testing.assert_array_equal(none[key], lqr[key])
    seen = suspension_gym.simulate(controller="clipped_preview_lqr", preview_distance=5.0, **road)

    def cost(run):
        """The design's terms at the default reward weights (heave Wk-weighted, pitch, tyre)."""
        m = run["metrics"]
        return m["iso_weighted_heave_rms"] ** 2 + 0.5 * m["pitch_acc_rms"] ** 2 + 5.0 * m["tyre_load_ratio_rms"] ** 2

    assert cost(seen) < 0.95 * cost(lqr), (cost(seen), cost(lqr))
    assert seen["metrics"]["stroke_peak"] < lqr["metrics"]["stroke_peak"]
    full = {**road, "model": "full"}
    both = suspension_gym.simulate(controller="clipped_preview_lqr", preview_distance=5.0, **full)
    assert cost(both) < 0.95 * cost(suspension_gym.simulate(controller="clipped_lqr", **full))


@pytest.mark.parametrize(
    ("kwargs", "keyword"),
    [
        ({"controller": "skyhook_on_off", "preview_distance": 5.0}, "preview_distance"),
        ({"controller": "skyhook_on_off", "preview_gain": [1.0, 2.0]}, "preview_gain"),
        (
            {"controller": "clipped_preview_lqr", "preview_distance": 1.0, "lqr_gain": [0.0] * 16, "preview_gain": [0.0] * 6},
            "preview_gain",
        ),
        ({"controller": "clipped_preview_lqr", "lqr_gain": [0.0] * 16}, "preview_gain"),
        ({"controller": "clipped_preview_lqr", "preview_distance": 1.0, "preview_spacing": 0.0}, "preview_spacing"),
        ({"controller": "clipped_preview_lqr", "preview_distance": -1.0}, "preview_distance"),
    ],
)
def test_the_preview_keywords_of_simulate_name_themselves(kwargs, keyword):
    with pytest.raises(ValueError, match=keyword):
        suspension_gym.simulate(duration=0.1, **kwargs)
