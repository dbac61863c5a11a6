"""The PSL agent: acting on a learned library, the fallback, SB3's predict, its file."""

import gzip
import json

import gymnasium as gym
import numpy as np
import pytest

from psl_gym.agents import PSLAgent, load_agent
from psl_gym.agents.encoding import EPISODE_START, EventEncoder
from psl_gym.agents.psl_agent import EnvMemory
from psl_gym.envs.khepera import native_speeds
from psl_gym.envs.spaces import action_space, observation_space
from psl_gym.errors import FileFormatError

FAR, NEAR, WALL = [20.0] * 8, [300.0] * 8, [900.0] * 8
Y_FAR, Y_NEAR, Y_WALL = (0,) * 8, (1,) * 8, (2,) * 8


class ReplayEnv(gym.Env):
    """Shows a fixed sequence of IR readings whatever the robot does; records the commands."""

    def __init__(self, readings):
        self.observation_space = observation_space()
        self.action_space = action_space()
        self.readings = np.asarray(readings, dtype=np.float32)
        self.commands = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.stage = 0
        return self.readings[0], {}

    def step(self, action):
        self.commands.append(native_speeds(action, 20))
        self.stage += 1
        done = self.stage == len(self.readings) - 1
        return self.readings[self.stage], 1.0, done, False, {}


def demo_events():
    """Drive at the wall, stop, then the same observation twice: PSL needs the history."""
    return [Y_FAR, (20, 20), Y_NEAR, (10, 10), Y_WALL, (0, 0), Y_WALL, (-10, 10), Y_WALL]


def trained_agent(**kwargs):
    agent = PSLAgent(**kwargs)
    agent.fit([demo_events()], target_accuracy=1.0)
    return agent


def test_the_agent_repeats_a_demonstration_on_the_same_observations():
    agent = trained_agent()
    env = ReplayEnv([FAR, NEAR, WALL, WALL, WALL])
    observation, _ = env.reset(seed=0)
    state, start, done = None, np.array([True]), False
    while not done:
        action, state = agent.predict(observation, state=state, episode_start=start)
        start = np.array([False])
        observation, _, done, _, _ = env.step(action)
    assert env.commands == [(20, 20), (10, 10), (0, 0), (-10, 10)]
    assert agent.no_match_count == 0 and state[0].no_match == 0


def test_table_1_statistics_describe_the_training():
    agent = trained_agent()
    stats = agent.statistics()
    assert stats["training_events"] == len(demo_events())
    assert stats["library_size"] == len(agent.library) > 0
    assert 1 <= stats["mean_length"] <= stats["max_length"]
    assert stats["final_accuracy"] == 1.0 and stats["passes"] >= 1


def test_an_unseen_observation_repeats_the_last_action_and_is_counted():
    agent = trained_agent()
    memory = EnvMemory()
    action, memory = agent.act(memory, FAR)
    assert action == (20, 20)
    unseen = [0, 0, 0, 0, 1023, 1023, 0, 0]
    action, memory = agent.act(memory, unseen)
    assert action == (20, 20)
    assert memory.no_match == 1 and agent.no_match_count == 1


def test_with_nothing_to_repeat_the_fallback_stops():
    action, memory = PSLAgent().act(EnvMemory(), FAR)  # empty library
    assert action == (0, 0) and memory.no_match == 1


def test_a_predicted_observation_is_not_sent_as_an_action():
    agent = PSLAgent()
    agent.fit([[Y_FAR, Y_NEAR]], target_accuracy=1.0)  # (far) => near: not an action
    assert agent.library.predict([Y_FAR]) == Y_NEAR
    action, memory = agent.act(EnvMemory(last_action=(5, 5)), FAR)
    assert action == (5, 5) and memory.no_match == 1


def test_batched_predict_keeps_one_history_per_env():
    agent = trained_agent()
    walls = np.array([WALL, WALL], dtype=np.float32)
    # env 0 has just approached the wall, env 1 has already stopped at it once
    _, state = agent.predict(np.array([FAR, FAR]), episode_start=np.array([True, True]))
    _, state = agent.predict(np.array([NEAR, NEAR]), state=state)
    _, state = agent.predict(walls, state=state)
    actions, state = agent.predict(walls, state=state, episode_start=np.array([False, True]))
    assert actions.shape == (2, 2) and actions.dtype == np.float32
    assert native_speeds(actions[0], 20) == (-10, 10)  # the turn after the stop
    assert state[1].history == (Y_WALL, state[1].last_action)  # env 1 started afresh


def test_unbatched_predict_returns_one_action():
    action, state = trained_agent().predict(np.array(FAR))
    assert action.shape == (2,) and native_speeds(action, 20) == (20, 20) and len(state) == 1


def test_the_history_is_capped_at_the_longest_hypothesis():
    agent = trained_agent()
    longest = agent.statistics()["max_length"]
    memory = EnvMemory()
    for _ in range(50):
        _, memory = agent.act(memory, WALL)
    assert len(memory.history) == longest


def test_the_agent_encodes_with_hysteresis_from_its_last_levels_not_the_fallback():
    agent = PSLAgent(encoder=EventEncoder(200, 500, hysteresis=0.1), fallback="nearest")
    agent.fit([[Y_FAR, (20, 20), Y_NEAR, (10, 10), Y_NEAR]], target_accuracy=1.0)
    memory = EnvMemory()
    for reading in (150, 250, 190, 185):  # medium from 250 on: 190 and 185 stay medium
        _, memory = agent.act(memory, [reading] * 8)
        assert memory.levels == (Y_FAR if reading == 150 else Y_NEAR)
    unseen = [250, 250, 250, 250, 900, 900, 250, 250]  # no hypothesis: "nearest" stands in
    action, memory = agent.act(memory, unseen)
    assert action == (10, 10) and memory.no_match == 1  # as after its stand-in, Y_NEAR
    assert memory.levels == (1, 1, 1, 1, 2, 2, 1, 1)
    # 480 stays close after close (it would rise to close only from 550 after Y_NEAR's medium)
    _, memory = agent.act(memory, [250, 250, 250, 250, 480, 480, 250, 250])
    assert memory.levels == (1, 1, 1, 1, 2, 2, 1, 1)


def test_a_state_of_another_batch_size_is_refused():
    _, state = trained_agent().predict(np.array([FAR]))
    with pytest.raises(ValueError, match="state holds 1"):
        trained_agent().predict(np.array([FAR, FAR]), state=state)


def test_save_and_load_keep_library_encoder_speed_and_spaces(tmp_path):
    agent = trained_agent(
        encoder=EventEncoder(150, 450, hysteresis=0.1),
        max_speed=40,
        env_ids=["KheperaLoad-v0"],
        observation_space=observation_space(),
        action_space=action_space(),
    )
    path = tmp_path / "agent.json.gz"
    agent.save(path)
    loaded = PSLAgent.load(path)
    assert loaded.encoder == agent.encoder and loaded.max_speed == 40
    assert loaded.env_ids == ["KheperaLoad-v0"]
    assert loaded.observation_space == observation_space()
    assert loaded.action_space == action_space()
    assert loaded.statistics() == agent.statistics()
    for readings in ([FAR], [FAR, NEAR, WALL, WALL]):
        memory_a, memory_b = EnvMemory(), EnvMemory()
        for observation in readings:
            action_a, memory_a = agent.act(memory_a, observation)
            action_b, memory_b = loaded.act(memory_b, observation)
            assert action_a == action_b
    assert isinstance(load_agent(path), PSLAgent)


def test_a_corrupt_agent_file_is_a_clear_error(tmp_path):
    path = tmp_path / "agent.json.gz"
    trained_agent().save(path)
    document = json.loads(gzip.decompress(path.read_bytes()))
    document["library"]["hypotheses"] = "garbage"
    path.write_bytes(gzip.compress(json.dumps(document).encode()))
    with pytest.raises(FileFormatError, match="damaged PSL agent"):
        PSLAgent.load(path)
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"\x00\x01 not an agent")
    with pytest.raises(FileFormatError, match="junk.bin"):
        load_agent(junk)
    with pytest.raises(FileFormatError, match="no such file"):
        load_agent(tmp_path / "missing.json")


def test_sb3_evaluate_policy_accepts_the_agent():
    evaluation = pytest.importorskip(
        "stable_baselines3.common.evaluation", reason="stable-baselines3 is not installed"
    )
    from stable_baselines3.common.monitor import Monitor

    agent = trained_agent()
    env = Monitor(ReplayEnv([FAR, NEAR, WALL, WALL, WALL]))
    rewards, lengths = evaluation.evaluate_policy(
        agent, env, n_eval_episodes=3, return_episode_rewards=True
    )
    assert lengths == [4, 4, 4] and rewards == [4.0, 4.0, 4.0]
    assert agent.no_match_count == 0


def test_the_actions_criterion_ignores_observations_psl_cannot_predict():
    # after the same history the robot saw NEAR once and WALL once: no pass can predict both
    sequences = [[Y_FAR, (20, 20), Y_NEAR, (0, 0), Y_FAR], [Y_FAR, (20, 20), Y_WALL, (0, 0), Y_FAR]]
    by_events = PSLAgent().fit(sequences, target_accuracy=0.98, max_passes=5)
    by_actions = PSLAgent()
    passes = by_actions.fit(sequences, target_accuracy=0.98, max_passes=5, criterion="actions")
    assert len(by_events) == 5 and by_events[-1].accuracy < 0.98
    assert len(passes) == 2 and by_actions.statistics()["final_action_accuracy"] == 1.0
    with pytest.raises(ValueError, match="criterion"):
        PSLAgent().fit(sequences, criterion="observations")


def test_the_stop_fallback_stops():
    agent = trained_agent(fallback="stop")
    _, memory = agent.act(EnvMemory(), FAR)
    action, memory = agent.act(memory, [0, 0, 0, 0, 1023, 1023, 0, 0])
    assert action == (0, 0) and memory.no_match == 1


def test_the_nearest_fallback_acts_on_the_closest_known_observation():
    agent = trained_agent(fallback="nearest")
    almost_near = [300.0] * 7 + [20.0]  # (1, 1, 1, 1, 1, 1, 1, 0): one level from NEAR
    _, memory = agent.act(EnvMemory(), FAR)
    action, memory = agent.act(memory, almost_near)
    assert action == (10, 10) and memory.no_match == 1  # what the demonstration did at NEAR
    assert memory.history[-2] == Y_NEAR  # the history holds the stand-in, so matching goes on
    action, memory = agent.act(memory, WALL)
    assert action == (0, 0) and memory.no_match == 1


Y_ALMOST_NEAR = (1,) * 7 + (0,)  # one level step from Y_NEAR
ALMOST_NEAR = [300.0] * 7 + [20.0]


def two_context_agent(fallback="nearest"):
    # Y_ALMOST_NEAR is known, but only after a stop; after (20, 20) the robot saw Y_NEAR
    agent = PSLAgent(fallback=fallback)
    agent.fit(
        [
            [Y_FAR, (20, 20), Y_NEAR, (10, 10), Y_WALL],
            [Y_WALL, (0, 0), Y_ALMOST_NEAR, (-10, -10), Y_FAR],
        ],
        target_accuracy=1.0,
    )
    return agent


def test_an_observation_never_seen_after_the_action_stands_in_for_its_one_step_neighbour():
    agent = two_context_agent()
    assert agent.observations_after[(20, 20)] == {Y_NEAR}
    action, memory = agent.act(EnvMemory(), FAR)
    assert action == (20, 20)
    action, memory = agent.act(memory, ALMOST_NEAR)
    assert action == (10, 10) and memory.no_match == 1  # as after (20, 20) at Y_NEAR
    assert memory.levels == Y_ALMOST_NEAR  # the encoder goes on from what it read
    # the paper's robot (no "nearest"): PSL's one-event match, what followed the stop
    _, memory = two_context_agent("repeat").act(EnvMemory(), FAR)
    action, memory = two_context_agent("repeat").act(memory, ALMOST_NEAR)
    assert action == (-10, -10) and memory.no_match == 0


def test_only_a_one_level_neighbour_stands_in():
    agent = two_context_agent()
    _, memory = agent.act(EnvMemory(), FAR)
    action, memory = agent.act(memory, WALL)  # known, never after (20, 20), 8 steps from Y_NEAR
    assert memory.no_match == 0
    assert action == agent.library.predict((Y_FAR, (20, 20), Y_WALL)) == (0, 0)


def test_the_observations_after_each_action_are_saved_and_old_files_load(tmp_path):
    agent = two_context_agent()
    agent.save(tmp_path / "agent.json")
    assert PSLAgent.load(tmp_path / "agent.json").observations_after == agent.observations_after
    document = json.loads((tmp_path / "agent.json").read_text())
    assert document["version"] == 4
    document["version"] = 1  # before the table existed
    del document["observations_after"]
    (tmp_path / "old.json").write_text(json.dumps(document))
    old = PSLAgent.load(tmp_path / "old.json")
    assert old.observations_after == {}
    _, memory = old.act(EnvMemory(), FAR)
    assert old.act(memory, ALMOST_NEAR)[0] == (-10, -10)  # no table, no stand-in
    document["version"], document["observations_after"] = 2, [[[20, 20], [[1, 2]]]]
    (tmp_path / "bad.json").write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match="observations after"):
        PSLAgent.load(tmp_path / "bad.json")


def test_the_first_action_of_an_episode_is_learned_where_its_view_means_stop_elsewhere(
    tmp_path,
):
    # Task 3's failure: every demonstration drives off at once, but the same view later means
    # "wait" more often. Without the start event the first prediction rests on the view alone,
    # and a wrong one could never be made longer: there is no event before it.
    go, wait = (20, 20), (0, 0)
    demo = [Y_FAR, go, Y_NEAR, wait, Y_FAR, wait, Y_FAR, wait, Y_FAR, wait, Y_FAR]
    agent = PSLAgent()
    agent.fit([demo, demo], target_accuracy=1.0)
    assert agent.library.predict([Y_FAR]) == wait  # the view alone: wait
    assert agent.act(EnvMemory(), FAR)[0] == go
    assert agent.library.predict([EPISODE_START, Y_FAR]) == go
    assert agent.act(EnvMemory(history=(Y_NEAR, wait)), FAR)[0] == wait  # mid-episode
    assert agent.training["training_events"] == 2 * len(demo)  # the start is no event counted
    agent.save(tmp_path / "agent.json")
    assert PSLAgent.load(tmp_path / "agent.json").act(EnvMemory(), FAR)[0] == go


def test_an_agent_file_of_before_the_start_event_acts_as_it_did(tmp_path):
    agent = PSLAgent()
    go, wait = (20, 20), (0, 0)
    demo = [Y_FAR, go, Y_NEAR, wait, Y_FAR, wait, Y_FAR, wait, Y_FAR]
    agent.library.train_until([demo, demo], target_accuracy=1.0)  # as version 2 learned
    agent.save(tmp_path / "agent.json")
    document = json.loads((tmp_path / "agent.json").read_text())
    assert [] not in document["library"]["events"]
    document["version"] = 2
    (tmp_path / "old.json").write_text(json.dumps(document))
    old = PSLAgent.load(tmp_path / "old.json")
    assert old.act(EnvMemory(), FAR)[0] == wait  # the view alone decides, as before


def test_an_unknown_fallback_is_refused_and_the_fallback_is_saved(tmp_path):
    with pytest.raises(ValueError, match="fallback"):
        PSLAgent(fallback="guess")
    trained_agent(fallback="nearest").save(tmp_path / "a.json")
    assert PSLAgent.load(tmp_path / "a.json").fallback == "nearest"


def test_load_agent_hands_other_files_to_the_baselines(tmp_path, monkeypatch):
    import sys
    import types

    zip_file = tmp_path / "ppo.zip"
    zip_file.write_bytes(b"PK\x03\x04 an SB3 model")
    baselines = types.ModuleType("psl_gym.agents.baseline")
    baselines.load_baseline = lambda path, document=None: ("baseline", str(path))
    monkeypatch.setitem(sys.modules, "psl_gym.agents.baseline", baselines)
    assert load_agent(zip_file) == ("baseline", str(zip_file))

    def refuse(path, document=None):
        raise ValueError("not an SB3 archive")

    baselines.load_baseline = refuse
    with pytest.raises(FileFormatError, match="neither a PSL agent .* nor a baseline"):
        load_agent(zip_file)


@pytest.mark.parametrize(
    ("sequence", "named"),
    [
        ([Y_FAR, (200, 200), Y_NEAR], r"\[200, 200\]"),  # beyond the robot's 127
        ([Y_FAR, (5, 5), (3,) * 8], r"\[3, 3, 3, 3, 3, 3, 3, 3\]"),  # levels are 0..2
        (["start", (5, 5), Y_NEAR], "'start'"),
    ],
)
def test_an_agent_the_loader_would_refuse_is_not_saved_and_the_old_file_is_kept(
    tmp_path, sequence, named
):
    path = tmp_path / "agent.json"
    trained_agent().save(path)
    good = path.read_bytes()
    agent = PSLAgent()
    agent.fit([sequence])  # fit takes any events; a file holds only an agent's
    with pytest.raises(ValueError, match=f"library event {named} is no observation or action"):
        agent.save(path)
    assert path.read_bytes() == good
    assert [p.name for p in tmp_path.iterdir()] == ["agent.json"]  # no half-written file
    PSLAgent.load(path)


def test_save_checks_the_demonstrations_and_observations_after_as_load_does(tmp_path):
    agent = trained_agent()
    agent.demonstrations.append([EPISODE_START, Y_FAR, (500, 0)])
    with pytest.raises(ValueError, match=r"demonstration event \[500, 0\]"):
        agent.save(tmp_path / "a.json")
    agent = trained_agent()
    agent.observations_after[(20, 20)].add((7,) * 8)
    with pytest.raises(ValueError, match="observations after"):
        agent.save(tmp_path / "a.json")
    assert not (tmp_path / "a.json").exists()


def test_a_learned_takeover_the_loader_would_refuse_is_not_saved(tmp_path):
    agent = trained_agent()
    agent.learn_stages([Y_FAR], [(0, 300), Y_NEAR])
    with pytest.raises(ValueError, match=r"\[0, 300\]"):
        agent.save(tmp_path / "a.json")
    assert not (tmp_path / "a.json").exists()


@pytest.mark.parametrize("where", ["library", "observations after", "demonstrations"])
def test_an_action_faster_than_the_agents_max_speed_is_refused_at_save_and_at_load(tmp_path, where):
    """It was loaded, sent clipped, and kept in the history at speeds never driven (a review)."""
    agent = trained_agent()
    fast = (agent.max_speed + 1, 0)
    if where == "library":
        agent.learn_stages([Y_FAR], [fast, Y_NEAR])
    elif where == "observations after":
        agent.observations_after[fast] = {Y_NEAR}
    else:
        agent.demonstrations.append([EPISODE_START, Y_FAR, fast, Y_NEAR])
    message = rf"action event \[{fast[0]}, 0\] is faster than the agent's max_speed"
    with pytest.raises(ValueError, match=message):
        agent.save(tmp_path / "a.json")
    assert not (tmp_path / "a.json").exists()
    # a file of an agent slower than 20 whose one place holds a speed of 20
    slow = PSLAgent(max_speed=10)
    slow.fit([[Y_FAR, (10, 10), Y_NEAR, (0, 0), Y_WALL]])
    slow.save(tmp_path / "slow.json")
    document = json.loads((tmp_path / "slow.json").read_text())
    if where == "library":
        document["library"]["events"].append([20, 0])
    elif where == "observations after":
        document["observations_after"].append([[20, 0], [list(Y_NEAR)]])
    else:
        demonstrations = document["demonstrations"]
        demonstrations["events"].append([20, 0])
        last_view = demonstrations["sequences"][0][-1]
        demonstrations["sequences"][0] += [len(demonstrations["events"]) - 1, last_view]
    (tmp_path / "fast.json").write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match=r"\[20, 0\] is faster than the agent's max_speed 10"):
        PSLAgent.load(tmp_path / "fast.json")
    PSLAgent.load(tmp_path / "slow.json")


def test_a_version_1_file_of_before_the_fallback_existed_loads_and_repeats(tmp_path):
    # the first agent files (before "fallback" and "help", "observations_after",
    # "demonstrations" and the encoder's hysteresis): the agent then repeated its last action
    document = {
        "format": "psl-agent",
        "version": 1,
        "library": {
            "learner": "PSL",
            "max_length": None,
            "confidence_update": "authors",
            "clock": 8,
            "events": [[0] * 8, [5, 5], [1] * 8, [0, 0]],
            "nodes": [[0, 0], [0, 1], [0, 2], [0, 3]],
            "hypotheses": [[4, 0, 2, 0, 8], [3, 3, 2, 0, 7], [2, 2, 2, 0, 6], [1, 1, 2, 0, 5]],
        },
        "encoder": {"medium_threshold": 200.0, "close_threshold": 500.0},
        "max_speed": 20,
        "env_ids": [],
        "observation_space": None,
        "action_space": None,
        "training": {"training_events": 5, "passes": 2, "final_accuracy": 1.0},
    }
    (tmp_path / "v1.json").write_text(json.dumps(document))
    old = PSLAgent.load(tmp_path / "v1.json")
    assert old.fallback == "repeat"
    action, memory = old.act(EnvMemory(), FAR)
    assert action == (5, 5)
    assert old.act(memory, [900.0] * 8)[0] == (5, 5)  # never seen: repeated
    for version in (2, 3, 4):  # later files always hold it: missing, they are damaged
        (tmp_path / "new.json").write_text(json.dumps({**document, "version": version}))
        with pytest.raises(FileFormatError, match="KeyError: 'fallback'"):
            PSLAgent.load(tmp_path / "new.json")
    (tmp_path / "stop.json").write_text(json.dumps({**document, "fallback": "stop"}))
    assert PSLAgent.load(tmp_path / "stop.json").fallback == "stop"  # a file's own is kept
