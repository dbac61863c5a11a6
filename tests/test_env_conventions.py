"""Gymnasium conventions of the simulated envs: fixed frames, video, pickling, play, bad input."""

import copy
import math
import os
import pickle
import subprocess
import sys
import warnings
from fractions import Fraction
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import load_env_creator
from gymnasium.error import DependencyNotInstalled, ResetNeeded

import psl_gym  # noqa: F401  (registers the envs)
from psl_gym.envs.base import TaskStatus
from psl_gym.envs.commands import COMMANDS, KEY_COMMANDS
from psl_gym.envs.registration import ENV_SPECS

SIM_IDS = [env_id for env_id, *_ in ENV_SPECS if env_id != "KheperaSerial-v0"]
FLOOR = (235, 235, 225)  # psl_gym.envs.world.render.FLOOR


def rollout(env, seed, steps, frames=None):
    """The reset and the steps of ``steps`` seeded random actions; each step's frame is appended
    to ``frames`` if given."""
    trace = [env.reset(seed=seed)]
    for action in np.random.default_rng(seed).uniform(-1, 1, (steps, 2)):
        trace.append(env.step(action))
        if frames is not None:
            frames.append(env.render())
        if trace[-1][2]:  # terminated
            break
    return trace


def assert_same_trace(first, second):
    assert len(first) == len(second)
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:] == b[1:]


# --- rendering --------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_every_frame_has_the_envs_fixed_even_size_and_shows_the_whole_arena(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    width, height = env.unwrapped.render_size_px
    assert width % 2 == 0 and height % 2 == 0
    for seed in range(8):
        env.reset(seed=seed)
        env.step(np.array([0.5, 0.4], dtype=np.float32))
        frame = env.render()
        assert frame.shape == (height, width, 3) and frame.dtype == np.uint8
        border = np.concatenate([frame[0], frame[-1], frame[:, 0], frame[:, -1]])
        assert (border == FLOOR).all()  # no wall cut off at the frame's edge
    fixed = gym.make(env_id, render_mode="rgb_array", vary_layout=False)
    fixed.reset(seed=0)
    assert fixed.render().shape == (height, width, 3)
    env.close()
    fixed.close()


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_the_manual_names_the_frame_size_and_scale(env_id):
    task = load_env_creator(gym.spec(env_id).entry_point)
    manual = " ".join(task.__doc__.split())
    width, height = task.render_size_px
    assert f"frames are always {width} x {height} px" in manual
    assert f"at {task.render_px_per_mm} px per mm" in manual


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_rendering_changes_neither_the_physics_nor_the_random_numbers(env_id):
    frames = []
    rendered = rollout(gym.make(env_id, render_mode="rgb_array"), seed=5, steps=30, frames=frames)
    assert_same_trace(rollout(gym.make(env_id), seed=5, steps=30), rendered)
    assert len(frames) == len(rendered) - 1


def test_record_video_writes_a_clip_of_the_frame_size(tmp_path):
    from moviepy import VideoFileClip

    env = gym.wrappers.RecordVideo(
        gym.make("KheperaLoad-v0", render_mode="rgb_array"),
        str(tmp_path / "videos"),
        episode_trigger=lambda episode: True,
        disable_logger=True,
    )
    env.reset(seed=0)
    for _ in range(15):
        env.step(np.array([0.6, 0.6], dtype=np.float32))
    env.close()
    (clip_path,) = (tmp_path / "videos").glob("*.mp4")
    assert clip_path.stat().st_size > 1000
    with VideoFileClip(str(clip_path)) as clip:
        assert tuple(clip.size) == env.unwrapped.render_size_px
        assert clip.duration == pytest.approx(16 / 10, abs=0.15)  # reset + 15 steps at 10 fps


def test_make_clip_writes_a_small_gif_of_a_teacher_episode(tmp_path):
    from PIL import Image

    out = tmp_path / "clip.gif"
    script = Path(__file__).parents[1] / "scripts" / "make_clip.py"
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy"}
    command = [sys.executable, str(script), "KheperaUnload-v0", "--every", "4", "--out", str(out)]
    result = subprocess.run(command, capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "frames of 416 x 600 px" in result.stdout
    with Image.open(out) as clip:
        assert clip.size == (416, 600) and clip.n_frames > 10
    assert out.stat().st_size < 2e6


def test_render_without_pygame_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)  # import pygame raises ImportError
    env = gym.make("KheperaLoad-v0", render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(DependencyNotInstalled, match=r"pip install 'psl-gym\[render\]'"):
        env.render()
    with pytest.raises(DependencyNotInstalled, match="pygame"):
        env.unwrapped.get_keys_to_action()
    env.step(np.zeros(2, dtype=np.float32))  # the env goes on without rendering
    with pytest.raises(DependencyNotInstalled, match="render"):
        gym.make("KheperaLoad-v0", render_mode="human").reset(seed=0)


def test_render_before_reset_asks_for_reset():
    env = gym.make("KheperaLoad-v0", render_mode="rgb_array").unwrapped
    with pytest.raises(ResetNeeded, match="reset"):
        env.render()


# --- pickle and deepcopy ---------------------------------------------------------------------


def clones_after_render(env_id, mode, steps):
    """The env after ``steps`` steps and a render(), its pickled copy and its deep copy."""
    env = gym.make(env_id, render_mode=mode)
    env.reset(seed=3)
    for _ in range(steps):
        env.step(np.array([0.4, 0.5], dtype=np.float32))
    env.render()
    clones = [pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    assert env.unwrapped._renderer is not None  # the original keeps its own
    for clone in clones:
        assert clone.unwrapped._renderer is None  # made anew by the next render()
    return [env, *clones]


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_pickle_and_deepcopy_after_render_step_identically(env_id):
    envs = clones_after_render(env_id, "rgb_array", steps=5)
    frames = [env.render() for env in envs]
    for frame in frames[1:]:
        np.testing.assert_array_equal(frame, frames[0])
    actions = np.random.default_rng(0).uniform(-1, 1, (20, 2))
    traces = [[env.step(action) for action in actions] for env in envs]
    for trace in traces[1:]:
        assert_same_trace(trace, traces[0])
    for env in envs:
        env.close()


def test_pickle_and_deepcopy_after_a_human_render_open_their_own_window():
    envs = clones_after_render("KheperaLoad-v0", "human", steps=1)  # 10 fps: few steps
    traces = [[env.step(action) for action in ([0.5, 0.5], [0.2, 0.7])] for env in envs]
    for env, trace in zip(envs, traces, strict=True):
        assert_same_trace(trace, traces[0])
        assert env.unwrapped._renderer.window is not None
        env.close()


# --- gymnasium.utils.play ------------------------------------------------------------------


def test_every_key_maps_to_its_commands_action():
    import pygame

    env = gym.make("KheperaLoad-v0")
    keys = env.unwrapped.get_keys_to_action()
    assert len(keys) == len(KEY_COMMANDS)
    for name, command in KEY_COMMANDS.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # key_code warns before pygame.init()
            code = pygame.key.key_code(name)
        assert pygame.key.name(code) == name
        action = keys[(code,)]
        assert action in env.action_space
        np.testing.assert_array_equal(action, np.asarray(COMMANDS[command], dtype=np.float32))


def test_play_drives_the_robot_headless(monkeypatch):
    import matplotlib
    import pygame

    backend = matplotlib.get_backend()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # no TkAgg once pyplot is loaded: it warns
        from gymnasium.utils.play import play  # switches matplotlib to TkAgg

    matplotlib.use(backend)
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    commands = []

    def press(event_type, key):
        pygame.event.post(pygame.event.Event(event_type, key=key))

    def callback(obs_t, obs_tp1, action, reward, terminated, truncated, info):
        commands.append(info["command"])
        if len(commands) == 2:
            press(pygame.KEYDOWN, pygame.K_UP)
        elif len(commands) == 4:
            press(pygame.KEYUP, pygame.K_UP)
            press(pygame.KEYDOWN, pygame.K_a)
        elif len(commands) == 6:
            pygame.event.post(pygame.event.Event(pygame.QUIT))

    env = gym.make("KheperaLoad-v0", render_mode="rgb_array")
    play(env, fps=1000, callback=callback, seed=3, noop=np.zeros(2, dtype=np.float32))
    assert commands == [(0, 0), (0, 0), (20, 20), (20, 20), (-10, 10), (-10, 10)]
    env.close()


# --- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "action, kind",
    [
        (["0.5", "0.5"], "strings"),
        ([b"1", b"1"], "bytes"),
        ([0.5 + 1j, 0.5], "complex"),
        (np.array([1j, 0]), "complex"),
        ([True, False], "bools"),
        ([None, 0.5], "real numbers"),
        ([object(), 0.5], "real numbers"),
        ({"left": 0.5, "right": 0.5}, "real numbers"),
        ([[0.1], [0.2, 0.3]], "two numbers"),
        (None, "real numbers"),
    ],
)
def test_actions_that_are_not_real_numbers_are_refused(action, kind):
    env = gym.make("KheperaLoad-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=kind):
        env.step(action)


@pytest.mark.parametrize(
    "action, command",
    [
        ([1, -1], (20, -20)),
        (np.array([1, 0], dtype=np.int8), (20, 0)),
        (np.array([0.5, 0.25], dtype=np.float16), (10, 5)),
        ((0.5, -0.5), (10, -10)),
        ([Fraction(1, 2), 0.0], (10, 0)),
        ([Fraction(1), -1], (20, -20)),
        ([np.int64(-1), np.uint8(1)], (-20, 20)),
    ],
)
def test_real_numbers_of_any_numeric_type_are_actions(action, command):
    env = gym.make("KheperaLoad-v0").unwrapped
    env.reset(seed=0)
    assert env.step(action)[4]["command"] == command


@pytest.mark.parametrize("action", [[math.nan, 0.0], [0.0, -math.inf], [10**30, math.nan]])
def test_nan_and_inf_actions_are_refused(action):
    env = gym.make("KheperaLoad-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(action)


def ended_env(env_id):
    """``env_id``'s env whose task succeeds at the first step."""
    task = load_env_creator(gym.spec(env_id).entry_point)
    ended = type("Ended", (task,), {"_task_update": lambda self: TaskStatus("done", success=True)})
    return ended()


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_stepping_after_the_episode_terminated_asks_for_reset(env_id):
    env = ended_env(env_id)
    env.reset(seed=0)
    assert env.step([0.5, 0.5])[2]
    with pytest.raises(ResetNeeded, match=r"call reset\(\)"):
        env.step([0.5, 0.5])
    env.reset(seed=0)
    assert env.step([0.5, 0.5])[2]


def test_stepping_after_a_real_failure_asks_for_reset():
    env = gym.make("KheperaLoad-v0")
    env.reset(seed=5)
    for _ in range(600):  # straight on: the robot knocks the cylinder away
        terminated = env.step([0.8, 0.8])[2]
        if terminated:
            break
    assert terminated
    with pytest.raises(ResetNeeded, match="has ended"):
        env.step([0.8, 0.8])
    with pytest.raises(ResetNeeded, match="before step"):
        gym.make("KheperaLoad-v0").unwrapped.step([0.0, 0.0])


@pytest.mark.parametrize("render_mode", [3, 2.5, ["human"], b"human", "rgb"])
def test_a_bad_render_mode_is_refused_naming_the_modes(render_mode):
    with warnings.catch_warnings(), pytest.raises(ValueError, match="'human', 'rgb_array'"):
        warnings.simplefilter("ignore", UserWarning)  # gym.make's own warning for a string
        gym.make("KheperaLoad-v0", render_mode=render_mode)


def test_rgb_array_list_still_collects_frames():
    env = gym.make("KheperaLoad-v0", render_mode="rgb_array_list")
    env.reset(seed=0)
    env.step([0.5, 0.5])
    frames = env.render()
    assert len(frames) == 2 and frames[0].shape == (600, 160, 3)


@pytest.mark.parametrize("options", ["str", ["r"], 3, ("a", 1)])
def test_reset_options_must_be_a_dict_and_a_refused_reset_changes_nothing(options):
    env = gym.make("KheperaLoad-v0")
    env.reset(seed=1)
    env.step([0.5, 0.5])
    twin = copy.deepcopy(env)
    with pytest.raises(ValueError, match="reset options must be a dict or None, got"):
        env.reset(seed=2, options=options)
    assert_same_trace([env.step([0.3, 0.6])], [twin.step([0.3, 0.6])])
    assert env.reset(seed=2, options={})[1]["phase"] == "approach"
