"""The scripted teachers: a person watching from above, deterministic, with keyboard commands."""

import ast
import inspect
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import psl_gym  # noqa: F401  (registers the envs)
from psl_gym.agents import teachers
from psl_gym.agents.teachers import (
    POSITION_NOISE_MM,
    REACTION_S,
    TURN_AFTER_PLACING_S,
    command_name,
    make_teacher,
)
from psl_gym.data.episodes import run_episode
from psl_gym.envs.commands import COMMANDS
from psl_gym.envs.khepera import native_speeds
from psl_gym.experiments.evaluation import evaluate_policy_on_env
from psl_gym.experiments.protocol import TASKS


@pytest.mark.parametrize("env_id", TASKS)
def test_the_teacher_completes_the_task_on_unseen_layouts(env_id):
    report = evaluate_policy_on_env(env_id, "teacher", episodes=3, seed=500)
    assert report["success_rate"] == 1.0
    assert report["stuck_episodes"] == 0


def _episode(env_id, seed, deterministic=False, max_speed=20):
    env = gym.make(env_id, max_speed=max_speed)
    teacher = make_teacher(env)
    episode = run_episode(env, teacher, seed=seed, deterministic=deterministic)
    env.close()
    return episode, teacher


def _commands(env_id, seed, deterministic=False, max_speed=20):
    episode, _ = _episode(env_id, seed, deterministic, max_speed)
    return [native_speeds(action, max_speed) for action in episode.actions]


def test_the_same_seed_gives_the_same_demonstration_and_another_seed_another():
    first = _commands("KheperaCorridor-v0", seed=3)
    assert first == _commands("KheperaCorridor-v0", seed=3)
    assert first != _commands("KheperaCorridor-v0", seed=4)


@pytest.mark.parametrize("env_id", TASKS)
def test_the_teacher_makes_and_corrects_mistakes_on_every_task_when_recording(env_id):
    mistakes = 0
    for seed in range(4):
        episode, teacher = _episode(env_id, seed)
        assert episode.infos[-1]["is_success"], (env_id, seed)
        mistakes += teacher.mistakes
    assert mistakes > 0
    _, teacher = _episode(env_id, 0, deterministic=True)
    assert teacher.mistakes == 0


@pytest.mark.parametrize("max_speed", [20, 10])
def test_the_teacher_only_sends_the_keyboard_commands(max_speed):
    allowed = {native_speeds(fractions, max_speed) for fractions in COMMANDS.values()}
    used = set(_commands("KheperaDelivery-v0", seed=1, max_speed=max_speed))
    assert used <= allowed
    assert {native_speeds(COMMANDS[name], max_speed) for name in ("forward", "stop")} <= used


def test_the_teacher_never_reads_the_observation():
    # Whatever the robot senses, the teacher's keys are the same: it watches from above.
    class Scrambled(gym.ObservationWrapper):
        def __init__(self, env):
            super().__init__(env)
            self.noise = np.random.default_rng(99)

        def observation(self, observation):
            return self.noise.uniform(0, 1023, 8).astype(np.float32)

    plain = _commands("KheperaLoad-v0", seed=5)
    env = Scrambled(gym.make("KheperaLoad-v0"))
    episode = run_episode(env, make_teacher(env), seed=5)
    env.close()
    assert [native_speeds(action, 20) for action in episode.actions] == plain


def test_the_teacher_module_imports_no_encoder():
    tree = ast.parse(inspect.getsource(teachers))
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not any("encoding" in name for name in imported)
    assert "encoder" not in inspect.signature(make_teacher).parameters


def test_the_teacher_sees_the_pose_a_reaction_time_late_with_a_few_mm_of_error():
    env = gym.make("KheperaCorridor-v0")
    teacher = make_teacher(env)
    observation, _ = env.reset(seed=2)
    errors = []
    for _ in range(60):
        action, _ = teacher.predict(observation, deterministic=True)
        truth = env.unwrapped.world.robot_pose
        errors.append(np.subtract(teacher.views[-1].pose[:2], truth[:2]))
        observation, *_ = env.step(action)
    env.close()
    low, high = (round(s / 0.1) for s in REACTION_S)
    assert low <= teacher.delay_stages <= high
    assert teacher.seen is teacher.views[-1 - teacher.delay_stages]
    spread = float(np.std(errors))
    assert 0.5 * POSITION_NOISE_MM < spread < 2 * POSITION_NOISE_MM


def test_the_turn_key_comes_one_to_two_s_after_placing_with_the_hands_gone():
    for seed in (11, 12):
        episode, _ = _episode("KheperaLoad-v0", seed, deterministic=True)
        names = [command_name(action, 20) for action in episode.actions]
        # infos[k + 1] is the state after action k; the cylinder is on the robot from `loaded`.
        loaded = next(k for k, info in enumerate(episode.infos) if info["carrying"])
        spin = next(k for k in range(loaded, len(names)) if names[k].startswith("spin"))
        low, high = (round(s / 0.1) for s in TURN_AFTER_PLACING_S)
        assert low <= spin - loaded <= high  # stages of 0.1 s from placing to the turn
        assert set(names[loaded - 1 : spin]) == {"stop"}
        assert episode.infos[spin]["hands"] == "idle"
        assert all(name == "spin left" for name in names[spin : names.index("spin left") + 5])


def test_starting_after_the_unloading_hand_left_is_a_reaction_of_a_few_hundred_ms():
    episode, teacher = _episode("KheperaUnload-v0", 2, deterministic=True)
    names = [command_name(action, 20) for action in episode.actions]
    unloaded = next(k for k, info in enumerate(episode.infos) if info["phase"] == "push")
    moved = next(k for k in range(unloaded, len(names)) if names[k] != "stop")
    assert moved - unloaded == teacher.delay_stages


def test_the_teacher_stops_close_to_the_cylinder_without_pushing_it_away():
    for seed in range(4):
        episode, _ = _episode("KheperaLoad-v0", seed, deterministic=True)
        reaching = next(info for info in episode.infos if info["hands"] == "reaching")
        env = gym.make("KheperaLoad-v0")
        env.reset(seed=seed)
        cylinder = env.unwrapped.layout.cylinders[0]
        env.close()
        gap = math.dist(reaching["pose"][:2], cylinder) - 60.0  # robot + cylinder radii
        assert 0.0 <= gap <= 40.0, (seed, gap)


# Demonstration seeds of the protocol (sets 2, 4 and 6) where the cylinder slides off the robot's
# nose towards the wall and the robot passes it: the teacher once drove on into the pile's end
# wall for the rest of the minute (about 480 stages in wall contact).
@pytest.mark.parametrize("seed", [202003, 204005, 206020])
def test_the_teacher_pushes_on_a_cylinder_that_slid_off_the_robot_s_nose(seed):
    episode, teacher = _episode("KheperaUnload-v0", seed)
    assert teacher.slid_off  # it backed up behind the cylinder and pushed it again
    assert episode.infos[-1]["is_success"]
    assert not any(info["collision"] for info in episode.infos)


def test_backing_away_towards_a_wall_the_teacher_first_turns_the_robot_along_the_corridor():
    # seed 202044: backing away straight, the old teacher touched the pile's wall for 5 stages
    episode, teacher = _episode("KheperaUnload-v0", 202044)
    names = [command_name(action, 20) for action in episode.actions]
    backed = names.index("back")
    assert any(name.startswith("spin") for name in names[backed : names.index("stop", backed)])
    assert not teacher.slid_off and episode.infos[-1]["is_success"]
    assert not any(info["collision"] for info in episode.infos)


def test_past_the_cylinder_with_a_wall_behind_the_teacher_turns_along_the_corridor_and_backs():
    # the view it has says the robot passed the cylinder, and backing would bring it near a
    # wall: it turns the robot along the pile corridor, then backs on along it
    env = gym.make("KheperaUnload-v0")
    teacher = make_teacher(env)
    observation, _ = env.reset(seed=0)
    for _ in range(600):  # until the teacher sees the cylinder the hand put down
        observation, *_ = env.step(teacher.predict(observation, deterministic=True)[0])
        if teacher.seen.unloaded is not None:
            break
    teacher._passed = lambda point, off_rad=0.0: True
    teacher._would_touch_wall = lambda *args: True
    teacher.unload_step = "push"
    assert teacher._unload().startswith("spin")  # not yet along the corridor
    assert teacher.unload_step == "behind" and teacher.slid_off
    teacher._spin_towards = lambda *args, **kwargs: None  # now it is
    assert teacher._unload() == "back"
    env.close()


def test_a_teacher_for_a_robot_faster_than_the_default_comes_with_a_warning():
    with pytest.warns(UserWarning, match="max_speed 20"):
        make_teacher(gym.make("KheperaLoad-v0", max_speed=40))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_teacher(gym.make("KheperaLoad-v0", max_speed=20))


def test_predict_takes_one_env_batched_or_not():
    env = gym.make("KheperaUnload-v0")
    teacher = make_teacher(env)
    observation, _ = env.reset(seed=0)
    action, state = teacher.predict(observation[None, :], state="kept", episode_start=[True])
    assert action.shape == (1, 2) and action.dtype == np.float32 and state == "kept"
    assert teacher.predict(observation)[0].shape == (2,)
    with pytest.raises(ValueError, match="one env"):
        teacher.predict(np.stack([observation, observation]))
    env.close()


def test_a_teacher_needs_a_khepera_task_and_a_reset_env():
    with pytest.raises(ValueError, match="no scripted teacher for CartPole-v1"):
        make_teacher(gym.make("CartPole-v1"))
    env = gym.make("KheperaLoad-v0")
    with pytest.raises(RuntimeError, match="reset the env"):
        make_teacher(env).predict(np.zeros(8))
    with pytest.raises(ValueError, match="no teacher command"):
        command_name([0.3, 0.9], 20)
