"""Every registered simulated Khepera env: API checks, determinism, rendering, vectors, tasks."""

import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import psl_gym  # noqa: F401  (registers the envs)
from psl_gym.envs.registration import ENV_SPECS
from psl_gym.envs.world.geometry import angle_difference
from psl_gym.envs.world.layouts import WALL_THICKNESS_MM
from psl_gym.envs.world.robot import ROBOT_RADIUS_MM

SIM_IDS = [env_id for env_id, *_ in ENV_SPECS if env_id != "KheperaSerial-v0"]
INFO_KEYS = {"is_success", "phase", "pose", "carrying", "collision", "command", "reward_terms"}


def random_episode(env_id, seed, steps=60, **kwargs):
    """Observations, rewards and infos of ``steps`` seeded random steps."""
    env = gym.make(env_id, **kwargs)
    observation, info = env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, 2)).astype(np.float32)
    trace = [(observation, 0.0, info)]
    for action in actions:
        observation, reward, terminated, truncated, info = env.step(action)
        trace.append((observation, reward, info))
        if terminated or truncated:
            break
    env.close()
    return trace


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_gymnasium_and_sb3_checkers_pass_without_warnings(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(env_id).unwrapped)
        check_env(gym.make(env_id, render_mode="rgb_array").unwrapped)
        sb3_check_env(gym.make(env_id).unwrapped)


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_same_seed_same_episode(env_id):
    first, second = random_episode(env_id, 7), random_episode(env_id, 7)
    assert len(first) == len(second)
    for (obs_a, reward_a, info_a), (obs_b, reward_b, info_b) in zip(first, second, strict=True):
        assert (obs_a == obs_b).all() and reward_a == reward_b and info_a == info_b


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_different_seeds_different_layouts(env_id):
    env = gym.make(env_id)
    layouts = []
    for seed in (1, 2):
        env.reset(seed=seed)
        layouts.append(env.unwrapped.layout)
    assert layouts[0].walls != layouts[1].walls
    assert layouts[0].start_pose != layouts[1].start_pose
    fixed = gym.make(env_id, vary_layout=False)
    fixed.reset(seed=1)
    nominal = fixed.unwrapped.layout
    fixed.reset(seed=2)
    assert fixed.unwrapped.layout == nominal


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_info_keys_are_there_from_reset_on(env_id):
    trace = random_episode(env_id, 0, steps=5)
    for _, _, info in trace:
        assert set(info) >= INFO_KEYS
        assert set(info) == set(trace[0][2])
    info = trace[0][2]
    assert info["is_success"] is False and info["command"] == (0, 0)
    assert info["phase"] == gym.make(env_id).unwrapped.PHASES[0]
    assert set(info["reward_terms"]) == {
        "progress",
        "approach",
        "success",
        "failure",
        "collision",
        "time",
    }
    assert trace[-1][1] == pytest.approx(sum(trace[-1][2]["reward_terms"].values()))


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_render_modes(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    width, height = env.unwrapped.render_size_px
    assert frame.shape[:2] == (height, width) and len(np.unique(frame.reshape(-1, 3), axis=0)) > 3
    env.close()
    human = gym.make(env_id, render_mode="human")  # SDL's dummy video driver (conftest)
    human.reset(seed=0)
    human.step(np.array([0.5, 0.3], dtype=np.float32))
    assert human.render() is None
    human.close()


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_pickled_env_continues_identically(env_id):
    env = gym.make(env_id)
    env.reset(seed=3)
    for _ in range(5):
        env.step([0.4, 0.5])
    copy = pickle.loads(pickle.dumps(env))
    for _ in range(10):
        a, b = env.step([0.6, 0.3]), copy.step([0.6, 0.3])
        assert (a[0] == b[0]).all() and a[1:] == b[1:]


@pytest.mark.parametrize("env_id", SIM_IDS)
@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(env_id, mode):
    envs = gym.make_vec(env_id, num_envs=2, vectorization_mode=mode)
    observations, infos = envs.reset(seed=[0, 1])
    envs.action_space.seed(0)
    assert observations.shape == (2, 8) and observations.dtype == np.float32
    for _ in range(3):
        observations, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
    assert observations.shape == (2, 8) and rewards.shape == (2,)
    envs.close()


# --- bad input --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "action", [[math.nan, 0.0], [0.0, math.inf], [0.1, 0.2, 0.3], [[0.1, 0.2]], "fast"]
)
def test_bad_actions_raise_value_error_naming_the_action(action):
    env = gym.make(SIM_IDS[0])
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.unwrapped.step(action)


@pytest.mark.parametrize("action", [[5.0, -3.0], [1.0001, 0.0], [0.0, -1.5], [10**30, 0]])
def test_out_of_range_actions_are_refused_and_change_nothing(action):
    """They were clipped: a policy sending [5, -3] drove at full speed with its bug hidden."""
    env = gym.make(SIM_IDS[0], max_speed=30).unwrapped
    env.reset(seed=0)
    before = (env.world.robot_pose, env.world.time_s, env.np_random.bit_generator.state)
    with pytest.raises(ValueError, match=r"within \[-1, 1\]"):
        env.step(action)
    assert (env.world.robot_pose, env.world.time_s, env.np_random.bit_generator.state) == before
    assert env.step([1.0 + 2.0**-24, -1.0])[4]["command"] == (30, -30)  # float32's 1.0


def test_unknown_reset_options_are_refused():
    env = gym.make(SIM_IDS[0])
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(seed=0, options={"start": (0, 0)})


@pytest.mark.parametrize(
    "kwargs, error",
    [
        ({"colour": "red"}, TypeError),
        ({"max_speed": 0}, ValueError),
        ({"max_speed": 200}, ValueError),
        ({"ir_noise": -0.1}, ValueError),
        ({"wheel_noise": "lots"}, ValueError),
        ({"render_mode": "ascii"}, ValueError),
        ({"vary_layout": "yes"}, ValueError),
    ],
)
def test_bad_constructor_arguments_are_refused(kwargs, error):
    with warnings.catch_warnings(), pytest.raises(error, match="|".join(kwargs)):
        warnings.simplefilter("ignore", UserWarning)  # gym.make's own render_mode warning
        gym.make(SIM_IDS[0], **kwargs)


def test_wheel_noise_changes_the_path_but_stays_seeded():
    def final_pose(**kwargs):
        return random_episode("KheperaCorridor-v0", 4, steps=30, **kwargs)[-1][2]["pose"]

    assert final_pose(wheel_noise=0.2) == final_pose(wheel_noise=0.2)
    assert final_pose(wheel_noise=0.2) != final_pose()


def test_wheel_noise_never_turns_a_wheel_backwards():
    # at wheel_noise 0.9 a slip of 1 + 0.9 N(0, 1) would fall below 0 in 13 % of the draws
    env = gym.make("KheperaCorridor-v0", wheel_noise=0.9)
    env.reset(seed=3)
    drive = env.unwrapped.world.drive
    slips = []
    for _ in range(100):
        env.step(np.array([1.0, 1.0], dtype=np.float32))
        slips += drive.slip
    env.close()
    assert min(slips) == 0.0  # some wheels slipped to a standstill ...
    assert all(slip >= 0.0 for slip in slips)  # ... and none turned backwards


# --- the tasks, driven by a small scripted sequence on privileged state ------------------------


class Driver:
    """Drives an env through way points with the robot's true pose (as a scripted teacher may)."""

    def __init__(self, env_id, seed):
        self.env = gym.make(env_id)
        self.observation, self.info = self.env.reset(seed=seed)
        self.layout = self.env.unwrapped.layout
        self.world = self.env.unwrapped.world
        self.phases = [self.info["phase"]]
        self.done = False
        self.rewards = []

    def step(self, left, right):
        assert not self.done, "stepped past the end of the episode"
        self.observation, reward, terminated, truncated, self.info = self.env.step([left, right])
        self.rewards.append(reward)
        self.done = terminated or truncated
        if self.info["phase"] != self.phases[-1]:
            self.phases.append(self.info["phase"])

    def wait(self, seconds):
        for _ in range(round(seconds * 10)):
            if self.done:
                return
            self.step(0.0, 0.0)

    def face(self, heading):
        for _ in range(100):
            error = angle_difference(heading, self.info["pose"][2])
            if abs(error) < 0.03 or self.done:
                break
            turn = math.copysign(max(min(abs(error) * 1.5, 0.5), 0.08), error)
            self.step(-turn, turn)
        self.wait(0.3)

    def go_to(self, point, tolerance_mm=15.0):
        for _ in range(300):
            x, y, heading = self.info["pose"]
            distance = math.dist((x, y), point)
            if distance < tolerance_mm or self.done:
                break
            error = angle_difference(math.atan2(point[1] - y, point[0] - x), heading)
            if abs(error) > 0.5:
                self.face(math.atan2(point[1] - y, point[0] - x))
                continue
            speed = min(0.6, distance / 100 + 0.1)
            self.step(speed - error, speed + error)
        self.wait(0.3)

    def straight(self, speed, seconds):
        for _ in range(round(seconds * 10)):
            if not self.done:
                self.step(speed, speed)


def test_load_task_succeeds_when_the_robot_waits_at_the_cylinder():
    drive = Driver("KheperaLoad-v0", seed=5)
    spot = drive.layout.load_spot
    short_of_spot = (spot[0], spot[1] - 150.0)
    drive.go_to(short_of_spot)
    drive.wait(5.0)
    assert not drive.info["carrying"] and drive.info["phase"] == "approach"
    drive.go_to(spot)
    drive.face(drive.layout.load_heading)
    drive.wait(4.0)
    assert drive.info["carrying"]
    drive.face(drive.layout.load_heading + math.pi)
    drive.go_to(drive.layout.route[-1])
    assert drive.info["is_success"] and drive.done
    assert drive.phases == ["approach", "loading", "turn", "return", "done"]
    assert drive.info["reward_terms"]["success"] == 10.0


def test_load_task_fails_when_the_cylinder_is_knocked_away():
    drive = Driver("KheperaLoad-v0", seed=5)
    drive.straight(0.8, 12.0)
    assert drive.done and drive.info["phase"] == "failed" and not drive.info["is_success"]
    assert drive.info["reward_terms"]["failure"] == -10.0


def test_corridor_task_succeeds_after_a_lap():
    drive = Driver("KheperaCorridor-v0", seed=5)
    for waypoint in drive.layout.route:
        drive.go_to(waypoint, tolerance_mm=30.0)
    assert drive.info["is_success"] and drive.phases == ["drive", "done"]
    assert drive.env.unwrapped.next_waypoint == len(drive.layout.route)
    assert sum(drive.rewards) > len(drive.layout.route)  # a progress reward per way point


def unload_and_push(drive, turn_away):
    drive.face(drive.layout.unload_heading)
    drive.wait(4.0)
    assert not drive.info["carrying"]
    drive.face(drive.layout.unload_heading - math.pi / 2)  # right, towards the cylinder
    drive.straight(0.4, 2.2)  # 64 mm/s: the cylinder moves about 12 cm
    drive.straight(-0.4, 2.0)
    if turn_away:
        drive.face(drive.layout.unload_heading + math.pi / 2 + 0.3)


@pytest.mark.parametrize("env_id", ["KheperaLoad-v0", "KheperaUnload-v0"])
def test_no_wall_stands_behind_the_robot_at_the_start(env_id):
    # Corridors run on behind the start: the rear sensors read only their residual (far).
    env = gym.make(env_id)
    rear = [env.reset(seed=seed)[0][[6, 7]].max() for seed in range(60)]
    env.close()
    assert max(rear) < 200


def test_unload_task_succeeds_after_pushing_backing_and_turning():
    drive = Driver("KheperaUnload-v0", seed=5)
    drive.go_to(drive.layout.unload_spot)
    unload_and_push(drive, turn_away=True)
    assert drive.info["is_success"], drive.phases
    assert drive.phases == ["approach", "unloading", "push", "back_away", "turn_away", "done"]
    pushed = drive.env.unwrapped._pushed_mm()
    assert 70.0 <= pushed <= 160.0


def test_delivery_task_succeeds_along_the_route_of_fig_1():
    drive = Driver("KheperaDelivery-v0", seed=5)
    drive.go_to(drive.layout.load_spot)
    drive.face(drive.layout.load_heading)
    drive.wait(4.0)
    assert drive.info["carrying"]
    drive.face(drive.layout.load_heading + math.pi)
    for waypoint in drive.layout.route[2:5]:
        assert drive.world.carrying  # no unloading at the turn, which looks the same
        drive.go_to(waypoint)
    unload_and_push(drive, turn_away=False)
    assert drive.info["is_success"], drive.phases
    assert drive.phases == [
        "approach_load",
        "loading",
        "deliver",
        "unloading",
        "push",
        "back_away",
        "done",
    ]


def test_delivery_does_not_unload_at_the_turn():
    drive = Driver("KheperaDelivery-v0", seed=6)
    drive.go_to(drive.layout.load_spot)
    drive.face(drive.layout.load_heading)
    drive.wait(4.0)
    drive.face(drive.layout.load_heading + math.pi)
    drive.go_to(drive.layout.route[2])
    drive.go_to(drive.layout.route[3])  # the turn, coming from the left
    drive.face(-math.pi / 2)  # facing south, like in the unload corner
    drive.wait(5.0)
    assert drive.info["carrying"] and drive.info["phase"] == "deliver"


@pytest.mark.parametrize(("env_id", "seed"), [("KheperaLoad-v0", 9), ("KheperaDelivery-v0", 3)])
def test_at_the_top_speed_the_robot_stays_out_of_the_walls(env_id, seed):
    """At 127 units (~1 m/s) 10 ms substeps moved the robot 10 mm each, and against a cylinder
    pushed into a wall it went through the 20 mm wall and out of the arena."""
    env = gym.make(env_id, max_speed=127, max_episode_steps=300).unwrapped
    env.reset(seed=seed)
    x_min, y_min, x_max, y_max = env.layout.bounds
    deepest = 0.0
    for _ in range(300):
        _, _, terminated, truncated, info = env.step(np.array([1.0, 0.9], dtype=np.float32))
        x, y, _ = info["pose"]
        assert x_min < x < x_max and y_min < y < y_max
        for wall in env.layout.walls:  # how far the body reaches into a wall, mm
            nearest_x = min(max(x, wall.x_min), wall.x_max)
            nearest_y = min(max(y, wall.y_min), wall.y_max)
            deepest = max(deepest, ROBOT_RADIUS_MM - math.hypot(x - nearest_x, y - nearest_y))
        if terminated or truncated:
            break
    env.close()
    assert deepest < WALL_THICKNESS_MM
