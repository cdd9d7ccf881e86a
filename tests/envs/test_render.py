"""Rendering (the ``render`` extra): frames of every model, single and native vector env, the body
moving in the frame as it moves in the state, RecordVideo and SB3's VecVideoRecorder writing
videos, and nothing paid without a render mode."""

from __future__ import annotations

import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # "human" mode without a display
pygame = pytest.importorskip("pygame")

import suspension_gym  # noqa: E402
from suspension_gym import ENV_IDS  # noqa: E402
from suspension_gym.envs import render  # noqa: E402

BUMP = {"road": "bump", "speed_kmh": 30.0, "bump_start": 6.0}


def body_rows(frame: np.ndarray) -> float:
    """Mean row of the body's pixels (its colour) in `frame`."""
    mask = np.all(frame == np.array(render._BODY, dtype=np.uint8), axis=-1)
    rows, _ = np.nonzero(mask)
    assert rows.size > 1000, "the body is drawn"
    return float(rows.mean())


@pytest.mark.parametrize("model", sorted(ENV_IDS))
def test_rgb_array_frames_and_the_body_moves_with_the_state(model):
    # A long bump and stiff dampers: the body rises by centimetres (about 9 px drawn at least).
    env = gym.make(ENV_IDS[model], render_mode="rgb_array", **{**BUMP, "bump_length": 1.5})
    assert env.metadata["render_fps"] == 100 and "rgb_array" in env.metadata["render_modes"]
    env.reset(seed=0)
    rest = env.render()
    assert rest.shape == (render.HEIGHT, render.WIDTH, 3) and rest.dtype == np.uint8
    rest_row, rest_heave = body_rows(rest), env.unwrapped.state[0]
    frames, heaves = [], []
    for _ in range(150):  # over the bump
        env.step(env.action_space.high)
        frames.append(env.render())
        heaves.append(env.unwrapped.state[0])
    k = int(np.argmax(np.abs(np.array(heaves) - rest_heave)))
    moved_pixels = body_rows(frames[k]) - rest_row
    expected = -(heaves[k] - rest_heave) * render.VERTICAL_EXAGGERATION * render.PIXELS_PER_METRE
    assert abs(expected) > 3, "the bump moves the body by pixels"
    # The body's rows move by the heave (pitch tilts it about its middle, roll is not drawn side-on).
    assert abs(moved_pixels - expected) < 0.35 * abs(expected) + 1.5, (moved_pixels, expected)
    assert not np.array_equal(frames[0], frames[-1])
    env.close()


@pytest.mark.parametrize("model", sorted(ENV_IDS))
def test_a_frame_reads_the_road_across_the_frame_the_dampers_the_time_and_the_speed(model):
    """The ground fills the frame's width; each damper is labelled with its corner and its
    damping; the header gives the time and the speed (it changes as time goes on); the full car
    has a rear view of its roll large enough to read."""
    env = gym.make(ENV_IDS[model], render_mode="rgb_array", speed_kmh=72.0)
    env.reset(seed=0)
    first = env.render()
    ground = np.array(render._GROUND, dtype=np.uint8)
    assert np.all(first[-1] == ground), "the ground spans the frame"
    view = env.unwrapped._view
    expected_corners = {"quarter": ["damper"], "half": ["front", "rear"]}.get(
        model, ["front left", "front right", "rear left", "rear right"]
    )
    assert view.corner_labels == expected_corners
    obs, *_ = env.step(env.action_space.high)
    time_s, speed = env.unwrapped.motion()
    assert time_s == pytest.approx(env.unwrapped.control_dt) and speed == pytest.approx(20.0)
    damping = obs[view.damping_index]
    c_min, c_max = env.unwrapped.damping_bounds
    assert view._damping_text(damping, 0) == f"{c_min[0] + damping[0] * (c_max[0] - c_min[0]):,.0f} N*s/m"
    later = env.render()
    assert not np.array_equal(first[:22], later[:22]), "the header's time moves on"
    if model == "full":
        panel = np.all(later == np.array((232, 232, 226), dtype=np.uint8), axis=-1)
        rows, columns = np.nonzero(panel)
        assert rows.max() - rows.min() > 100 and columns.max() - columns.min() > 200, "a rear view to read"
    mr = gym.make(ENV_IDS[model], render_mode="rgb_array", damper_model="mr")
    mr.reset(seed=0)
    mr.render()
    assert mr.unwrapped._view._damping_text(np.array([0.25] * 4), 0) == "25 % of range"


def test_without_a_render_mode_nothing_is_imported_or_drawn():
    code = (
        "import gymnasium as gym, sys, suspension_gym\n"
        "env = gym.make('suspension_gym/SemiActiveHalfCar-v0')\n"
        "env.reset(seed=0); env.step(env.action_space.sample())\n"
        "assert env.render() is None\n"
        "assert 'pygame' not in sys.modules and 'suspension_gym.envs.render' not in sys.modules, sorted(sys.modules)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_invalid_render_modes_are_refused():
    with pytest.raises(ValueError, match="render_mode"):
        gym.make(suspension_gym.HALF_CAR_ID, render_mode="ascii")
    with pytest.raises(ValueError, match="render_mode"):
        gym.make_vec(suspension_gym.HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", render_mode="ascii")


def test_human_mode_draws_in_a_window_after_every_step():
    env = gym.make(suspension_gym.FULL_CAR_ID, render_mode="human", **BUMP)
    env.reset(seed=1)
    for _ in range(3):
        env.step(env.action_space.sample())
    assert env.render() is None
    assert pygame.display.get_surface() is not None
    env.close()
    assert not pygame.display.get_init()


@pytest.mark.parametrize("model", ["quarter", "half"])
def test_the_native_vector_env_renders_each_sub_environment(model):
    venv = gym.make_vec(ENV_IDS[model], num_envs=3, vectorization_mode="vector_entry_point", render_mode="rgb_array", **BUMP)
    venv.reset(seed=[4, 5, 6])
    for _ in range(80):
        venv.step(venv.action_space.sample())
    frames = venv.render()
    assert len(frames) == 3 and all(f.shape == (render.HEIGHT, render.WIDTH, 3) for f in frames)
    single = gym.make(ENV_IDS[model], render_mode="rgb_array", **BUMP)
    # The same sub-environment alone, stepped with the same actions, draws the same frame.
    venv.reset(seed=[4, 5, 6])
    single.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(80):
        actions = rng.uniform(
            venv.single_action_space.low, venv.single_action_space.high, size=(3, venv.single_action_space.shape[0])
        ).astype(np.float32)
        venv.step(actions)
        single.step(actions[0])
    assert np.array_equal(venv.render()[0], single.render())


def test_record_video_writes_a_file(tmp_path):
    pytest.importorskip("moviepy")
    env = gym.wrappers.RecordVideo(
        gym.make(suspension_gym.HALF_CAR_ID, render_mode="rgb_array", **BUMP),
        str(tmp_path),
        episode_trigger=lambda k: k == 0,
        disable_logger=True,
    )
    env.reset(seed=0)
    for _ in range(60):
        env.step(env.action_space.sample())
    env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000


def test_sb3_vec_video_recorder_writes_a_file(tmp_path):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("moviepy")
    from stable_baselines3.common.vec_env import VecVideoRecorder

    from suspension_gym.sb3 import SB3VecEnv

    venv = SB3VecEnv(
        gym.make_vec(
            suspension_gym.HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", render_mode="rgb_array", **BUMP
        )
    )
    recorder = VecVideoRecorder(venv, str(tmp_path), record_video_trigger=lambda step: step == 0, video_length=30)
    recorder.reset()
    for _ in range(35):
        recorder.step(np.stack([venv.action_space.sample() for _ in range(2)]))
    recorder.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000
