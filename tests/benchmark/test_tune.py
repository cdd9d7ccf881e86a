"""The tuner (python -m suspension_gym.tune) and the tuned gains it ships."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

from suspension_gym import ENV_IDS, HALF_CAR_ID, QUARTER_CAR_ID, baselines, tune


@pytest.fixture(scope="module")
def tiny_file(tmp_path_factory):
    """A tuned-gains file written end-to-end by the CLI at a tiny budget."""
    out = tmp_path_factory.mktemp("tune") / "gains.json"
    args = [
        "--model",
        "quarter",
        "--laws",
        "passive,hybrid_sh_gh,clipped_lqg",
        "--budget",
        "1",
        "--search-seeds",
        "1",
        "--validation-seeds",
        "1",
        "--episode-duration",
        "0.5",
        "--out",
        str(out),
    ]
    assert tune.main(args) == 0
    return out


def test_the_cli_writes_a_valid_file(tiny_file):
    data = json.loads(tiny_file.read_text())
    assert data["format"] == tune.FILE_FORMAT and len(data["entries"]) == 1
    entry = data["entries"][0]
    assert entry["model"] == "quarter" and baselines.same_weights(
        entry["reward_weights"], gym.make(QUARTER_CAR_ID).unwrapped.reward_weights
    )
    assert list(entry["laws"]) == ["passive", "hybrid_sh_gh", "clipped_lqg"]
    recipe = entry["recipe"]
    assert "--budget 1" in recipe["command"] and "Powell" in recipe["optimiser"]["method"]
    assert "30000000" in recipe["search"]["seeds"] and "31000000" in recipe["validation"]["seeds"]
    assert recipe["validation"]["episodes"] == 16 and recipe["search"]["episode_duration_s"] == 0.5
    assert entry["versions"]["scipy"] and entry["vehicle_params"]["c_max"] == 2838.0
    for name, law in entry["laws"].items():
        assert set(law["gains"]) == set(baselines.law_gains(name, "quarter")) == set(law["thesis_gains"])
        ranges = law["search"]["ranges"]
        for gain, r in ranges.items():
            assert r["low"] <= law["gains"][gain] <= r["high"], (name, gain)
        assert law["search"]["tuned_objective"] >= law["search"]["thesis_objective"]  # the best point is kept
        v = law["validation"]
        assert v["episodes"] == 16 and all(math.isfinite(v[k]) for k in ("thesis_return", "tuned_return"))
        assert set(v["per_class"]) == set(tune.ROAD_CLASSES)


def test_rerunning_a_law_updates_its_entry_and_keeps_the_others(tiny_file, tmp_path):
    out = tmp_path / "gains.json"
    out.write_text(tiny_file.read_text())
    assert (
        tune.main(
            [
                "--model",
                "half",
                "--laws",
                "add",
                "--budget",
                "1",
                "--search-seeds",
                "1",
                "--validation-seeds",
                "1",
                "--episode-duration",
                "0.3",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert (
        tune.main(
            [
                "--model",
                "quarter",
                "--laws",
                "passive",
                "--budget",
                "1",
                "--search-seeds",
                "1",
                "--validation-seeds",
                "1",
                "--episode-duration",
                "0.3",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    entries = {e["model"]: e for e in json.loads(out.read_text())["entries"]}
    assert list(entries["quarter"]["laws"]) == ["passive", "hybrid_sh_gh", "clipped_lqg"]
    assert "0.3" in entries["quarter"]["laws"]["passive"]["command"]
    assert "0.5" in entries["quarter"]["laws"]["clipped_lqg"]["command"]
    assert list(entries["half"]["laws"]) == ["add"]


def test_gains_tuned_applies_the_files_values(tiny_file, tmp_path):
    data = json.loads(tiny_file.read_text())
    laws = data["entries"][0]["laws"]
    # Distinctive values, so that applying them is visible.
    laws["passive"]["gains"] = {"c_sky": 777.0}
    laws["hybrid_sh_gh"]["gains"] = {"alpha": 0.25, "c_on": 2000.0}
    laws["clipped_lqg"]["gains"] = {**laws["clipped_lqg"]["gains"], "process_noise_scale": 3.0, "weight_tyre": 20.0}
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(data))
    env = gym.make(QUARTER_CAR_ID)
    obs, _ = env.reset(seed=0)
    a, _ = baselines.make("passive", env, gains="tuned", gains_file=path).predict(obs)
    assert a[0] == np.float32(777.0)
    hybrid = baselines.make("hybrid_sh_gh", env, gains="tuned", gains_file=path)
    assert hybrid.params == {"alpha": 0.25, "c_on": 2000.0}
    # Skyhook on, groundhook off: alpha * c_on + (1 - alpha) * c_min.
    names = env.unwrapped.observation_names
    on = np.zeros(len(names), np.float32)
    for k, v in {"body_velocity": 0.1, "stroke_velocity": 0.1, "wheel_velocity": 0.2}.items():
        on[names.index(k)] = v
    assert hybrid.predict(on)[0][0] == np.float32(0.25 * 2000.0 + 0.75 * 258.0)
    # Overrides still apply on top.
    assert baselines.make("passive", env, gains="tuned", gains_file=path, c_sky=900.0).predict(obs)[0][0] == 900.0
    lqg = baselines.make("clipped_lqg", env, gains="tuned", gains_file=path)
    reference = baselines.make(
        "clipped_lqg",
        env,
        process_noise_scale=3.0,
        weight_tyre=20.0,
        force_weight=laws["clipped_lqg"]["gains"]["force_weight"],
        weight_heave=laws["clipped_lqg"]["gains"]["weight_heave"],
        weight_travel=laws["clipped_lqg"]["gains"]["weight_travel"],
    )
    np.testing.assert_array_equal(lqg.filter_gain, reference.filter_gain)
    np.testing.assert_array_equal(lqg.gain, reference.gain)
    table = baselines.tuned_gains("quarter", path=path)
    assert table["gains"]["passive"] == {"c_sky": 777.0} and table["recipe"]["command"]
    assert table["thesis_gains"]["passive"] == {"c_sky": 1290.0}
    assert set(table["validation"]["clipped_lqg"]) >= {"thesis_return", "tuned_return"}


def test_gains_tuned_refuses_what_was_not_tuned(tiny_file):
    env = gym.make(QUARTER_CAR_ID)
    with pytest.raises(ValueError, match="no gains were tuned for the quarter car with reward weights"):
        baselines.make("passive", gym.make(QUARTER_CAR_ID, reward_weights={"heave": 1.0}), gains="tuned", gains_file=tiny_file)
    with pytest.raises(ValueError, match="no tuned gains of 'add'"):
        baselines.make("add", env, gains="tuned", gains_file=tiny_file)
    with pytest.raises(ValueError, match="half car"):
        baselines.make("passive", gym.make(HALF_CAR_ID), gains="tuned", gains_file=tiny_file)
    with pytest.raises(ValueError, match="another vehicle"):
        baselines.make("passive", gym.make(QUARTER_CAR_ID, params={"sprung_mass": 300.0}), gains="tuned", gains_file=tiny_file)
    with pytest.raises(ValueError, match="does not exist"):
        baselines.make("passive", env, gains="tuned", gains_file=tiny_file.with_name("missing.json"))


def test_cli_usage_errors(capsys):
    for args in (
        ["--laws", "fuzzy"],
        ["--budget", "0"],
        ["--reward-weights", "heave"],
        ["--reward-weights", "heave=1,wobble=2"],
        ["--episode-duration", "-1"],
        ["--preview-noise", "0.005"],
        ["--preview-distance", "-1"],
    ):
        with pytest.raises(SystemExit) as e:
            tune.main(args)
        assert e.value.code == 2, args
    assert "wobble" in capsys.readouterr().err


def test_the_preview_law_is_tuned_on_a_preview_and_says_so(tmp_path):
    out = tmp_path / "gains.json"
    argv = ["--model", "quarter", "--budget", "1", "--search-seeds", "1", "--validation-seeds", "1"]
    argv += ["--episode-duration", "0.5", "--preview-distance", "5", "--preview-noise", "0.005", "--out", str(out)]
    assert tune.main([*argv, "--laws", "clipped_preview_lqr"]) == 0
    entry = json.loads(out.read_text())["entries"][0]
    record = entry["laws"]["clipped_preview_lqr"]
    assert record["env_kwargs"] == {"preview_distance": 5.0, "preview_noise": 0.005}
    assert record["recipe"]["env_kwargs"] == record["env_kwargs"] and "--preview-distance" in record["recipe"]["command"]
    # A preview run records its recipe with its laws and leaves the entry's (the first run's) alone.
    assert tune.main([*argv[:-2], "--out", str(out), "--laws", "clipped_preview_lqr"]) == 0
    entry = json.loads(out.read_text())["entries"][0]
    assert entry["recipe"]["laws_last_tuned"] == ["clipped_preview_lqr"]
    plain = [a for a in argv if a not in ("--preview-distance", "5", "--preview-noise", "0.005")]
    assert tune.main([*plain, "--laws", "passive"]) == 0
    entry = json.loads(out.read_text())["entries"][0]
    assert entry["recipe"]["laws_last_tuned"] == ["passive"] and "env_kwargs" not in entry["recipe"]
    assert entry["laws"]["clipped_preview_lqr"]["recipe"]["env_kwargs"] == {"preview_distance": 5.0, "preview_noise": 0.005}
    assert set(record["gains"]) == set(baselines.law_gains("clipped_preview_lqr", "quarter"))
    env = gym.make(QUARTER_CAR_ID, observation_mode="full", preview_distance=5.0)
    assert baselines.make("clipped_preview_lqr", env, gains="tuned", gains_file=out).params == record["gains"]


def test_search_coordinates_round_trip():
    for g in (tune.Gain("c", 258.0, 2838.0), tune.Gain("f", 1e-11, 1e-5, log=True)):
        for value in (g.low, g.high, math.sqrt(g.low * g.high) if g.log else (g.low + g.high) / 2):
            assert g.from_unit(g.to_unit(value)) == pytest.approx(value, rel=1e-12)
    params = gym.make(HALF_CAR_ID).unwrapped.params
    thesis = baselines.thesis_gains("clipped_lqr", gym.make(HALF_CAR_ID))
    names = [g.name for g in tune.search_space("clipped_lqr", "half", params, thesis)]
    assert names == ["force_weight", "weight_pitch", "weight_tyre", "weight_travel"]  # heave fixed: scale


@pytest.mark.parametrize("model", ["half", "quarter", "full"])
def test_the_shipped_gains_cover_every_law_of_the_default_rewards(model):
    table = baselines.tuned_gains(model)
    env_id = ENV_IDS[model]
    env = gym.make(env_id)
    assert baselines.same_weights(table["reward_weights"], env.unwrapped.reward_weights)
    assert tuple(table["gains"]) == baselines.NAMES
    for name in baselines.NAMES:
        assert set(table["gains"][name]) == set(baselines.law_gains(name, model)), name
        assert table["thesis_gains"][name] == baselines.thesis_gains(name, env), name
        v = table["validation"][name]
        assert v["episodes"] >= 128 and math.isfinite(v["tuned_return"]) and math.isfinite(v["thesis_return"])
        e = gym.make(env_id, **baselines.required_env_kwargs(name))
        obs, _ = e.reset(seed=0)
        for _ in range(5):
            action, _ = baselines.make(name, e, gains="tuned").predict(obs)
            assert e.action_space.contains(action), name
            obs, *_ = e.step(action)


def test_the_default_out_is_the_checkouts_shipped_file_and_is_asked_for_elsewhere(tmp_path, monkeypatch, capsys):
    # Outside a checkout there is no shipped file to update: --out is required (and nothing runs).
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        tune.main(["--laws", "passive", "--budget", "1"])
    assert e.value.code == 2
    assert "--out is required outside the source checkout" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
    # In a checkout, its shipped file is the default: the help says so.
    with pytest.raises(SystemExit):
        tune.main(["--help"])
    assert str(tune.CHECKOUT_GAINS_FILE) in " ".join(capsys.readouterr().out.split())
