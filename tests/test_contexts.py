"""The two-layer context agent: one context is plain PSL; contexts, upper layer, files."""

import gzip
import json
from dataclasses import replace

import numpy as np
import pytest

from psl_gym.agents.contexts import (
    MAX_DURATION_BIN,
    UPPER_START,
    ContextAgent,
    ContextMemory,
    bin_stages,
    duration_bin,
    longest_stand,
    stands,
    travel,
)
from psl_gym.agents.encoding import EventEncoder
from psl_gym.agents.familiarity import forward_score
from psl_gym.agents.loading import load_agent
from psl_gym.agents.psl_agent import PSLAgent, demonstration_events
from psl_gym.data.episodes import run_episode
from psl_gym.envs.registration import make_env
from psl_gym.envs.spaces import observation_space
from psl_gym.errors import FileFormatError
from psl_gym.experiments import benchmark, protocol
from psl_gym.experiments.evaluation import evaluate_policy_on_env, plot_trajectories
from psl_gym.learners import PSL

FAR, NEAR = (0,) * 8, (0, 0, 1, 1, 0, 0, 0, 0)
GO, STOP, SPIN = (10, 10), (0, 0), (-5, 5)


def drive(steps):
    """A behaviour: drive on through open space."""
    events = [FAR]
    for _ in range(steps):
        events += [GO, FAR]
    return events


def wait(steps):
    """Another: stand before something."""
    events = [NEAR]
    for _ in range(steps):
        events += [STOP, NEAR]
    return events


TOY_SWITCH_COST = 10.0  # the toys' segments are short: a switch costs what a few stages lose


def toy_agent(**options):
    composite = drive(12) + wait(30)[1:]
    options.setdefault("switch_cost", TOY_SWITCH_COST)
    return ContextAgent.fit({"drive": [drive(10)], "wait": [wait(10)]}, [composite], **options)


def test_one_context_acts_as_its_psl_agent_stage_for_stage():
    demos = benchmark.demonstrations([(protocol.LOAD, (0, 1))])
    events = demonstration_events(demos)
    single = PSLAgent()
    single.fit(events)
    contexts = ContextAgent.fit({protocol.LOAD: events})
    env = make_env(protocol.LOAD)
    try:
        for seed in (500_000, 500_001):
            mine = run_episode(env, contexts, seed=seed, deterministic=True)
            theirs = run_episode(env, single, seed=seed, deterministic=True)
            assert np.array_equal(np.stack(mine.actions), np.stack(theirs.actions))
    finally:
        env.close()
    assert contexts.no_match_count == single.no_match_count


def test_the_upper_layer_learns_which_behaviour_follows_which():
    agent = toy_agent()
    composite = drive(12) + wait(30)[1:]
    labels = agent.segment(composite)
    assert labels == [0] * 13 + [1] * 30  # one per stage, the reset observation's included
    segments = agent.training["upper"]["segments"]
    assert segments == [["drive", "wait"]] and agent.start == 0
    assert agent.upper.predict(("drive",)) == duration_bin(12 * travel(GO))
    recognized = agent.recognize(composite)  # online: the familiarity needs a few stages
    assert recognized[:13] == labels[:13] and recognized[-5:] == labels[-5:]
    assert sorted(set(recognized)) == [0, 1] and recognized == sorted(recognized)


def test_state_shows_the_active_context_and_familiarity_and_batches():
    agent = toy_agent()
    observations = np.zeros((3, 8))
    actions, state = agent.predict(observations, episode_start=np.ones(3, dtype=bool))
    assert actions.shape == (3, 2) and len(state) == 3
    assert all(isinstance(m, ContextMemory) and m.active == 0 for m in state)
    assert all(len(m.familiarity) == 2 for m in state)
    for _ in range(5):
        actions, state = agent.predict(observations, state=state)
    assert np.allclose(actions, GO[0] / agent.max_speed)
    fresh, _ = agent.predict(np.zeros(8), episode_start=np.array([True]))
    assert fresh.shape == (2,)
    with pytest.raises(ValueError, match="state holds 3 envs"):
        agent.predict(np.zeros((2, 8)), state=state)


def test_the_agent_hands_over_once_the_expected_length_is_driven():
    agent = toy_agent()
    memory = ContextMemory()
    seen = []
    for _ in range(20):
        _, memory = agent.act(memory, np.zeros(8))
        seen.append(memory.active)
    assert seen[0] == 0 and seen[-1] == 1  # it drove the demonstrated way, then waits
    assert memory.next_context == -1  # nothing was shown after waiting: it stays


@pytest.mark.parametrize("name", ["contexts.json", "contexts.json.gz"])
def test_save_and_load_keep_every_answer(tmp_path, name):
    agent = toy_agent(tau=10, margin=0.2, lengths="total")
    agent.save(tmp_path / name)
    loaded = load_agent(tmp_path / name)
    assert isinstance(loaded, ContextAgent) and loaded.contexts == agent.contexts
    assert (loaded.tau, loaded.margin, loaded.start) == (10, 0.2, agent.start)
    assert loaded.lengths == "total"
    assert loaded.upper.to_dict() == agent.upper.to_dict()
    observations = np.random.default_rng(0).uniform(0, 600, (25, 8))
    state_a = state_b = None
    for observation in observations:
        a, state_a = agent.predict(observation, state_a)
        b, state_b = loaded.predict(observation, state_b)
        assert np.array_equal(a, b) and state_a[0].active == state_b[0].active


def test_a_version_1_file_loads_and_a_newer_version_is_refused(tmp_path):
    # version 2: the contexts' libraries may hold episode-start events; version 1 had none
    agent = toy_agent()
    agent.save(tmp_path / "two.json")
    document = json.loads((tmp_path / "two.json").read_text())
    assert document["version"] == 2
    for version, loads in ((1, True), (3, False)):
        (tmp_path / "old.json").write_text(json.dumps({**document, "version": version}))
        if loads:
            assert ContextAgent.load(tmp_path / "old.json").contexts == agent.contexts
        else:
            with pytest.raises(FileFormatError, match="version 3 is not supported"):
                ContextAgent.load(tmp_path / "old.json")


def test_load_agent_reads_a_file_once_whichever_agent_it_holds(tmp_path, monkeypatch):
    from psl_gym import fileio

    reads = []
    read_bytes = fileio.read_bytes
    monkeypatch.setattr(
        fileio, "read_bytes", lambda path, **kw: reads.append(path) or read_bytes(path, **kw)
    )
    toy_agent().save(tmp_path / "two.json")
    toy_agent().agents[0].save(tmp_path / "one.json")
    assert isinstance(load_agent(tmp_path / "two.json"), ContextAgent)
    assert isinstance(load_agent(tmp_path / "one.json"), PSLAgent)
    assert len(reads) == 2
    document = json.loads((tmp_path / "one.json").read_text())
    (tmp_path / "one.json").write_text(json.dumps({**document, "version": 99}))
    with pytest.raises(FileFormatError, match="version 99 is not supported") as error:
        load_agent(tmp_path / "one.json")
    assert "baseline" not in str(error.value)  # a PSL agent's file, though a bad one


def test_a_damaged_file_is_named(tmp_path):
    path = tmp_path / "contexts.json"
    toy_agent().save(path)
    document = json.loads(path.read_text())
    document["contexts"][0]["library"]["hypotheses"] = "lost"
    path.write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match="damaged context agent"):
        ContextAgent.load(path)
    (tmp_path / "other.json.gz").write_bytes(gzip.compress(b'{"format": "x", "version": 1}'))
    with pytest.raises(FileFormatError, match="expected a 'psl-contexts-agent' file"):
        ContextAgent.load(tmp_path / "other.json.gz")


@pytest.mark.parametrize(
    "damage",
    [
        lambda d: d.update(start=0.0),  # an index: 0.0 loaded, then failed at the first act
        lambda d: d["contexts"][0].update(observations_after=[[[10, 10], [[10**30] * 8]]]),
        lambda d: d["contexts"][0]["library"]["events"].append([5] * 8),  # levels are 0..2
        lambda d: d.update(env_ids="KheperaLoad-v0"),
        lambda d: d["switching"].update(lengths="miles"),
        lambda d: d["switching"].update(lengths=["total"]),  # unhashable: no TypeError escapes
    ],
)
def test_a_damaged_field_is_refused_at_load_not_at_the_first_act(tmp_path, damage):
    path = tmp_path / "contexts.json"
    toy_agent().save(path)
    document = json.loads(path.read_text())
    damage(document)
    path.write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match="damaged context agent"):
        ContextAgent.load(path)


def with_upper_bins(tmp_path, event):
    """A saved toy agent's file with every length bin of its upper layer replaced by ``event``."""
    path = tmp_path / "contexts.json"
    toy_agent().save(path)
    document = json.loads(path.read_text())
    events = document["upper"]["events"]
    assert UPPER_START in events and any(type(e) is int for e in events)
    document["upper"]["events"] = [event if type(e) is int else e for e in events]
    path.write_text(json.dumps(document))
    return path


@pytest.mark.parametrize("event", [10**18, MAX_DURATION_BIN + 1, -1, 2.5, True, "fly", [3]])
def test_an_upper_event_that_is_no_context_start_or_length_bin_is_refused_at_load(tmp_path, event):
    path = with_upper_bins(tmp_path, event)  # 10**18: loaded, then overflowed at the first act
    with pytest.raises(FileFormatError, match="damaged context agent.*upper event"):
        ContextAgent.load(path)


def test_the_largest_length_bin_loads_and_drives(tmp_path):
    agent = ContextAgent.load(with_upper_bins(tmp_path, MAX_DURATION_BIN))
    _, state = agent.predict(np.zeros(8), episode_start=np.array([True]))
    assert state[0].expected == bin_stages(MAX_DURATION_BIN) == 2.0**1000


def test_an_agent_the_loader_would_refuse_is_not_saved(tmp_path):
    path = tmp_path / "contexts.json"
    agent = toy_agent()
    agent.upper.learn([UPPER_START, "drive", 10**18])
    with pytest.raises(ValueError, match="upper event 1000000000000000000"):
        agent.save(path)
    agent = toy_agent()
    agent.agents[0].library.learn([(), FAR, (0, 500)])
    with pytest.raises(ValueError, match=r"library event \[0, 500\]"):
        agent.save(path)
    assert not path.exists()


def test_a_file_asking_for_a_huge_space_is_refused_before_it_is_built(tmp_path):
    path = tmp_path / "contexts.json"
    toy_agent(observation_space=observation_space()).save(path)
    document = json.loads(path.read_text())
    huge = '{"type": "Box", "shape": [1000000000000], "dtype": "float32", "low": 0, "high": 1}'
    document["observation_space"] = huge
    path.write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match="damaged context agent.*a Box of shape"):
        ContextAgent.load(path)


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="at least one context"):
        ContextAgent({})
    with pytest.raises(ValueError, match="evidence"):
        toy_agent(evidence="hunch")
    with pytest.raises(ValueError, match="tau"):
        toy_agent(tau=0)
    with pytest.raises(ValueError, match="depth_cap"):
        toy_agent(depth_cap=0.5)
    with pytest.raises(ValueError, match="threshold"):
        toy_agent(threshold=0)
    with pytest.raises(ValueError, match="surprise"):
        toy_agent(surprise=0.5)
    with pytest.raises(ValueError, match="lengths"):
        toy_agent(lengths="miles")
    with pytest.raises(ValueError, match="cannot name a context"):
        ContextAgent.fit({UPPER_START: [drive(3)]})
    other = PSLAgent(encoder=EventEncoder(hysteresis=0))  # contexts share one encoder
    with pytest.raises(ValueError, match="one encoder"):
        ContextAgent({"a": PSLAgent(), "b": other})


def test_psl_match_says_how_long_a_body_the_prediction_came_from():
    psl = PSL()
    psl.train_until(["ABCABD"], target_accuracy=1.0)
    assert psl.match("AB") == (psl.predict("AB"), psl.match("AB")[1])
    assert psl.match("CAB")[1] > psl.match("B")[1] >= 1
    assert psl.match("") == (None, 0) and psl.match("Z") == (None, 0)


def test_a_long_match_scores_more_than_a_short_one():
    psl = PSL()
    psl.train_until([drive(10), wait(10)], target_accuracy=1.0)
    history = drive(6)[:-1]  # ends with the action GO
    _, depth = psl.match(history)
    assert forward_score(psl, history, FAR) == 1.0  # 0/1 without depth_cap
    assert forward_score(psl, history, FAR, depth_cap=8) == min(depth, 8) / 8
    assert forward_score(psl, history, NEAR, depth_cap=8) == 0.0
    assert forward_score(psl, history, FAR, "events", depth_cap=1) == 1.0


def test_the_upper_layer_tells_a_first_segment_from_a_later_one_of_the_same_context():
    # "drive" twice, 15 stages first and 25 at the end: without the start marker the upper
    # layer could not say which length the first one has
    composite = drive(15) + wait(30)[1:] + drive(25)[1:]
    agent = ContextAgent.fit(
        {"drive": [drive(30)], "wait": [wait(10)]}, [composite], switch_cost=TOY_SWITCH_COST
    )
    assert agent.training["upper"]["segments"] == [["drive", "wait", "drive"]]
    memory = agent.step(ContextMemory(), FAR)
    assert memory.upper == (UPPER_START, "drive")
    assert memory.expected == pytest.approx(bin_stages(duration_bin(15 * travel(GO))))
    assert memory.next_context == 1


def test_a_context_that_stands_longer_than_its_demonstrations_did_hands_over():
    standing = [FAR] + [STOP, FAR] * 3 + [GO, FAR] * 3  # it stood 3 stages at most
    composite = standing + drive(40)[1:] + wait(30)[1:]
    agent = ContextAgent.fit({"go": [standing + drive(40)[1:]], "wait": [wait(10)]}, [composite])
    assert agent.agents[0].training["longest_stand"] == 3
    assert agent.training["upper"]["segments"][0][:2] == ["go", "wait"]
    memory = agent.step(ContextMemory(), FAR)
    labels = []
    for _ in range(8):  # the robot stands before open space: "go" explains it as well
        memory = replace(memory, events=(*memory.events, FAR, STOP)[-agent._cap :])
        memory = agent.step(memory, FAR)
        labels.append(memory.active)
    assert labels[:4] == [0] * 4 and labels[-1] == 1  # after 1.5 x 3 stages standing


def test_spinning_on_the_spot_makes_no_way_as_standing_does():
    assert stands(STOP) and stands(SPIN) and not stands(GO) and not stands((0, 10))
    assert not stands(FAR)  # an observation is no action
    assert longest_stand([FAR, GO, FAR, SPIN, FAR, SPIN, FAR, STOP, FAR, GO, FAR]) == 3


def test_a_context_that_spins_longer_than_its_demonstrations_did_hands_over():
    # a library that turns round and then spins on, past what it was shown, has run out as
    # one that stands does; its spinning drives no length, so the length rule never fires
    spinning = [FAR] + [GO, FAR] * 3 + [SPIN, FAR] * 4 + [GO, FAR] * 3  # 4 stages at most
    composite = spinning + drive(40)[1:]
    agent = ContextAgent.fit(
        {"turn": [spinning], "drive": [drive(20)]}, [composite], switch_cost=2.0
    )
    assert agent.agents[0].training["longest_stand"] == 4
    assert agent.training["upper"]["segments"][0][:2] == ["turn", "drive"]
    memory = agent.step(ContextMemory(), FAR)
    labels = []
    for _ in range(10):
        memory = replace(memory, events=(*memory.events, FAR, SPIN)[-agent._cap :])
        memory = agent.step(memory, FAR)
        labels.append(memory.active)
    assert labels[:5] == [0] * 5 and labels[-1] == 1  # after 1.5 x 4 stages spinning


def test_total_lengths_count_from_the_episode_start():
    # "drive" 12 stages, "wait" (no way made), "drive" 25 more: with lengths="total" the
    # upper layer learns where each segment ends counted from the start, so a handover that
    # comes early or late does not move the next one's
    composite = drive(12) + wait(30)[1:] + drive(25)[1:]
    contexts = {"drive": [drive(30)], "wait": [wait(10)]}
    total = ContextAgent.fit(
        contexts, [composite], lengths="total", fraction=1.0, switch_cost=TOY_SWITCH_COST
    )
    segment = ContextAgent.fit(contexts, [composite], switch_cost=TOY_SWITCH_COST)
    assert total.training["upper"]["segments"] == [["drive", "wait", "drive"]]
    first = (UPPER_START, "drive")
    assert total.upper.predict(first) == segment.upper.predict(first) == duration_bin(120)
    last = (*first, duration_bin(120), "wait", duration_bin(120), "drive")
    assert total.upper.predict(last) == duration_bin(37 * travel(GO))
    last_by_segment = (*first, duration_bin(120), "wait", duration_bin(0), "drive")
    assert segment.upper.predict(last_by_segment) == duration_bin(25 * travel(GO))
    memory = total.step(ContextMemory(), FAR)
    for _ in range(13):  # until "drive" has gone its predicted total (a 2 % bin above 120)
        assert memory.active == 0
        memory = replace(memory, events=(*memory.events, FAR, GO)[-total._cap :])
        memory = total.step(memory, FAR)
    assert memory.active == 1 and memory.travelled == 13 * travel(GO)


def test_a_switch_counts_its_stage_to_the_new_context_as_the_upper_layers_segments_do():
    """fit_upper gives the switching stage's action to the new segment; acting gave it to the
    old one, so every length the upper layer was asked about was a stage long (a review)."""
    creep = [NEAR] + [(5, 5), NEAR] * 30  # a behaviour that makes way, slowly, before something
    composite = drive(12) + creep[1:]
    agent = ContextAgent.fit({"drive": [drive(10)], "creep": [creep]}, [composite])
    assert agent.training["upper"]["segments"] == [["drive", "creep"]]
    memory, events = ContextMemory(), composite
    for k in range((len(events) + 1) // 2):
        before = memory
        memory = agent.step(memory, events[2 * k])
        if k and memory.active != before.active:
            break
        seen = (*memory.events, events[2 * k], *events[2 * k + 1 : 2 * k + 2])
        memory = replace(memory, events=seen[-agent._cap :])
    actions = events[1 : 2 * k : 2]  # u_1 .. u_k: u_k came before the switching stage's view
    assert actions[-1] == (5, 5) and memory.active == 1
    assert memory.upper[-2] == duration_bin(sum(map(travel, actions[:-1])))
    assert memory.since == travel(actions[-1]) == 5


def test_a_demonstration_is_segmented_by_its_actions_too():
    # in a recorded demonstration the actions are the teacher's: evidence of the behaviour, as
    # the observations are (online the agent's own actions are not). Here both behaviours see
    # the same after each action, so only the actions tell them apart.
    mostly_go = [GO, FAR, GO, FAR, GO, FAR, STOP, FAR]  # 4 stages each
    mostly_stop = [STOP, FAR, STOP, FAR, STOP, FAR, GO, FAR]
    agent = ContextAgent.fit(
        {"go": [[FAR] + mostly_go * 15], "stop": [[FAR] + mostly_stop * 10]}, depth_cap=None
    )
    composite = [FAR] + mostly_go * 10 + mostly_stop * 10
    assert agent.evidence == "observations"
    assert set(agent.segment(composite, evidence="observations")) == {0}  # all alike
    labels = agent.segment(composite, switch_cost=TOY_SWITCH_COST)
    assert labels == agent.segment(composite, switch_cost=TOY_SWITCH_COST, evidence="events")
    assert labels == [0] * 40 + [1] * 41  # the reset observation's stage included


def test_a_sub_task_alone_is_recognized_though_the_upper_layer_expects_another():
    agent = ContextAgent.fit(
        {"drive": [drive(10)], "wait": [wait(10)], "turn": [[FAR] + [(-5, 5), NEAR] * 10]},
        [drive(12) + wait(30)[1:]],
        switch_cost=TOY_SWITCH_COST,
    )
    alone = [NEAR] + [(-5, 5), NEAR] * 40  # "turn" never came in the composite
    labels = agent.recognize(alone)
    assert labels[0] == 0 and labels[-1] == 2


def test_evaluation_records_the_active_context_and_the_plot_colours_by_it(tmp_path):
    demos = benchmark.demonstrations([(protocol.LOAD, (0,)), (protocol.UNLOAD, (0,))])
    events = demonstration_events(demos)
    agent = ContextAgent.fit({"load": [events[0]], "unload": [events[1]]})
    result = evaluate_policy_on_env(protocol.LOAD, agent, 1, seed=500_000, any_env=True)
    episode = result["per_episode"][0]
    assert len(episode["contexts"]) == episode["steps"] == len(episode["poses"]) - 1
    assert set(episode["contexts"]) <= {"load", "unload"}
    single = evaluate_policy_on_env(protocol.LOAD, agent.agents[0], 1, seed=500_000)
    assert single["per_episode"][0]["contexts"] is None
    poses = episode["poses"]
    half = len(poses) // 2
    names = ["load"] * half + ["unload"] * (len(poses) - 1 - half)
    path = plot_trajectories([("a", poses, None, names), ("b", poses, None)], tmp_path / "c.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
