"""Recognition: contexts from how demonstrations were recorded, phases only for scoring, and
``psl-gym train --algo psl-contexts`` -> ``recognize`` / ``evaluate``."""

import json

import pytest

from psl_gym.agents.contexts import ContextAgent
from psl_gym.agents.psl_agent import demonstration_events
from psl_gym.cli import main
from psl_gym.data.datasets import Demonstrations, load_demonstrations
from psl_gym.experiments import protocol
from psl_gym.experiments.recognition import (
    PHASE_SUB_TASKS,
    recognize_demonstrations,
    split_demonstrations,
    stage_sub_tasks,
)
from psl_gym.experiments.recording import record_dataset


def info(phase, progress=0.0):
    return {"phase": phase, "reward_terms": {"progress": progress}}


def test_task_4_phases_map_to_sub_tasks_with_the_way_points_of_deliver():
    infos = [
        info("approach_load"),
        info("loading", 1.0),  # a new phase: its progress is the phase's, not a way point's
        info("deliver", 1.0),
        info("deliver"),
        info("deliver", 1.0),  # A's bottom corner
        info("deliver", 1.0),  # the turn
        info("deliver"),
        info("deliver", 1.0),  # the unload spot
        info("unloading", 1.0),
        info("done", 11.0),
    ]
    load, corridor, unload = protocol.LOAD, protocol.CORRIDOR, protocol.UNLOAD
    assert stage_sub_tasks(protocol.DELIVERY, infos) == [
        load, load, load, load, corridor, corridor, corridor, unload, unload, unload
    ]  # fmt: skip
    # Minari's layout (a dict of arrays) reads the same
    columns = {
        "phase": [i["phase"] for i in infos],
        "reward_terms": {"progress": [i["reward_terms"]["progress"] for i in infos]},
    }
    assert stage_sub_tasks(protocol.DELIVERY, columns) == stage_sub_tasks(protocol.DELIVERY, infos)
    assert stage_sub_tasks(protocol.LOAD, [info("turn")]) == [load]
    assert stage_sub_tasks("SomethingElse-v0", [info("turn")]) == [None]
    assert set(PHASE_SUB_TASKS[protocol.DELIVERY].values()) == {load, corridor, unload}


def test_contexts_come_from_the_recording_and_a_composite_task_teaches_the_upper_layer():
    tasks = [protocol.LOAD, protocol.LOAD, protocol.CORRIDOR, protocol.UNLOAD, protocol.DELIVERY]
    demos = Demonstrations([None] * 5, [20] * 5, list(dict.fromkeys(tasks)), None, None, tasks)
    groups, composite = split_demonstrations(demos)
    assert groups == {protocol.LOAD: [0, 1], protocol.CORRIDOR: [2], protocol.UNLOAD: [3]}
    assert composite == [4]
    alone = [protocol.DELIVERY, protocol.LOAD]  # without all its parts it is a behaviour too
    demos = Demonstrations([None] * 2, [20] * 2, alone, None, None, alone)
    assert split_demonstrations(demos) == ({protocol.DELIVERY: [0], protocol.LOAD: [1]}, [])


def test_train_recognize_and_evaluate_a_context_agent(datasets_path, tmp_path, capsys):
    for env_id, name in ((protocol.LOAD, "load-v0"), (protocol.UNLOAD, "unload-v0")):
        record_dataset(env_id, name, episodes=2, seed=0, progress=False)
    agent_file = tmp_path / "contexts.json.gz"
    argv = ["train", "load-v0", "unload-v0", "--algo", "psl-contexts", "--out", str(agent_file)]
    assert main(argv) == 0
    printed = capsys.readouterr().out  # as for one library: Table 1's figures, per context
    assert "context load-v0\n  training events" in printed and "upper layer       0" in printed
    agent_file.unlink()
    assert main([*argv, "--json"]) == 0
    trained = json.loads(capsys.readouterr().out)
    assert set(trained["contexts"]) == {"load-v0", "unload-v0"} and trained["upper_size"] == 0
    agent = ContextAgent.load(agent_file)
    assert [context.env_ids for context in agent.agents] == [[protocol.LOAD], [protocol.UNLOAD]]

    out_dir = tmp_path / "labels"
    argv = ["recognize", "load-v0", "unload-v0", "--agent", str(agent_file), "--json"]
    assert main([*argv, "--out", str(out_dir)]) == 0
    report = json.loads(capsys.readouterr().out)
    # two contexts (chance: 0.5); both tasks start with the same corridor drive: 0.80 measured
    assert set(report) == {"accuracy", "stages", "per_context"} and report["accuracy"] > 0.75
    assert set(report["per_context"]) == {protocol.LOAD, protocol.UNLOAD}
    saved = json.loads((out_dir / "recognition.json").read_text())
    assert saved["format"] == "psl-gym-recognition" and len(saved["episodes"]) == 4
    assert sum(len(e["contexts"]) for e in saved["episodes"]) == report["stages"]

    hindsight_dir = tmp_path / "hindsight"
    assert main([*argv, "--offline", "--out", str(hindsight_dir)]) == 0
    offline = json.loads(capsys.readouterr().out)
    assert set(offline) == set(report) and offline["stages"] == report["stages"]
    saved = json.loads((hindsight_dir / "recognition.json").read_text())
    sequences = demonstration_events(load_demonstrations(["load-v0", "unload-v0"]), agent.encoder)
    assert saved["offline"] and [e["contexts"] for e in saved["episodes"]] == [
        [agent.contexts[label] for label in agent.segment(sequence)] for sequence in sequences
    ]

    argv = ["evaluate", protocol.LOAD, "--agent", str(agent_file), "--episodes", "1", "--json"]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 1


def test_train_passes_the_context_agent_its_settings(datasets_path, tmp_path, capsys):
    record_dataset(protocol.LOAD, "load-v0", episodes=1, seed=0, progress=False)
    record_dataset(protocol.LOAD, "composite-v0", episodes=1, seed=5, progress=False)
    out = tmp_path / "contexts.json"
    argv = ["train", "load-v0", "--algo", "psl-contexts", "--out", str(out)]
    settings = ["--fallback", "repeat", "--lengths", "total", "--fraction", "1.0"]
    # the upper layer's settings without an upper layer would change nothing
    assert main([*argv, *settings]) == 2
    assert "--lengths and --fraction: settings of the upper layer" in capsys.readouterr().err
    assert main([*argv, *settings, "--composite", "composite-v0", "--max-passes", "1"]) == 0
    agent = ContextAgent.load(out)
    assert (agent.lengths, agent.fraction) == ("total", 1.0)
    assert agent.agents[0].fallback == "repeat" and agent.agents[0].training["passes"] == 1
    capsys.readouterr()
    out.unlink()
    for bad, message in (
        (["--fraction", "0"], "must be above 0"),
        (["--fraction", "nan"], "must be above 0"),
        (["--lengths", "miles"], "invalid choice"),
        (["--switch-cost", "-1"], "must be a number from 0 to 1e+06"),
        (["--switch-cost", "nan"], "must be a number from 0 to 1e+06"),
        (["--switch-cost", "inf"], "must be a number from 0 to 1e+06"),
        (["--switch-cost", "1e308"], "must be a number from 0 to 1e+06"),
    ):  # argparse's usage error, before any training
        with pytest.raises(SystemExit) as caught:
            main([*argv, *bad])
        assert caught.value.code == 2 and message in capsys.readouterr().err
    assert main([*argv, "--max-length", "3", "--criterion", "actions", "--max-passes", "2"]) == 0
    capsys.readouterr()
    library = ContextAgent.load(out).agents[0]  # the libraries' training settings arrive too
    assert library.statistics()["max_length"] <= 3 and library.training["criterion"] == "actions"
    plain = ["train", "load-v0", "--out", str(out), "--lengths", "total"]
    assert main(plain) == 2 and "for --algo psl-contexts only" in capsys.readouterr().err
    plain = ["train", "load-v0", "--out", str(out), "--switch-cost", "20"]
    assert main(plain) == 2 and "--switch-cost for --algo psl-contexts" in capsys.readouterr().err
    with_upper = [*argv, "--composite", "composite-v0", "--max-passes", "1"]
    assert main([*with_upper, "--switch-cost", "20"]) == 0
    capsys.readouterr()
    assert ContextAgent.load(out).switch_cost == 20.0
    plain = ["train", "load-v0", "--out", str(out), "--composite", "other-v0"]
    assert (
        main(plain) == 2 and "--composite for --algo psl-contexts only" in capsys.readouterr().err
    )
    out.unlink()
    for bad, message in (  # the PSL options are checked for every context's library too
        (["--max-passes", "0"], "max_passes must be at least 1"),
        (["--max-length", "0"], "max_length must be an integer >= 1"),
        (["--target-accuracy", "nan"], "the target accuracy must be in (0, 1]"),
        (["--target-accuracy", "2"], "the target accuracy must be in (0, 1]"),
        (["--composite", "load-v0"], "dataset 'load-v0' given more than once"),
        (["--env", protocol.LOAD], "--env is for --algo psl and ppo, not --algo psl-contexts"),
    ):
        assert main([*argv, *bad]) == 2 and message in capsys.readouterr().err
        assert not out.exists()


def test_recognize_refuses_what_is_no_context_agent(datasets_path, tmp_path, capsys):
    record_dataset(protocol.LOAD, "load-v0", episodes=1, seed=0, progress=False)
    assert main(["train", "load-v0", "--out", str(tmp_path / "psl.json")]) == 0
    capsys.readouterr()
    assert main(["recognize", "load-v0", "--agent", str(tmp_path / "psl.json")]) == 2
    assert "expected a 'psl-contexts-agent' file" in capsys.readouterr().err
    assert main(["recognize", "missing-v0", "--agent", str(tmp_path / "psl.json")]) == 2
    argv = ["train", "--algo", "psl-contexts", "--out", str(tmp_path / "x.json")]
    assert main(argv) == 2 and "needs at least one DATASET_ID" in capsys.readouterr().err
    agent = ["--agent", str(tmp_path / "psl.json")]
    assert main(["recognize", "load-v0", "load-v0", *agent]) == 2  # its stages counted twice
    assert "given more than once" in capsys.readouterr().err
    assert main(["recognize", "load-v0", *agent, "--out", ""]) == 2
    assert "--out needs a folder" in capsys.readouterr().err


def test_the_benchmark_has_the_two_layer_agent_without_its_fallback_too():
    from psl_gym.experiments import benchmark

    demos = benchmark.demonstrations([(protocol.LOAD, (0,)), (protocol.UNLOAD, (0,))])
    for name, fallback in (("psl-contexts", "nearest"), ("psl-contexts-repeat", "repeat")):
        agent = benchmark.TRAINED_AGENTS[name](demos, criterion="events")
        assert isinstance(agent, ContextAgent) and len(agent.contexts) == 2
        assert {context.fallback for context in agent.agents} == {fallback}
    assert benchmark.check_agent("psl-contexts-repeat") == "psl-contexts-repeat"
    # the PSL family's options (reproduce's --hysteresis, --max-passes) and its own arrive
    settings = {"encoder": {"hysteresis": 0.0}, "max_passes": 1, "lengths": "total"}
    agent = benchmark.TRAINED_AGENTS["psl-contexts"](demos, **settings)
    assert agent.encoder.hysteresis == 0.0 and agent.lengths == "total"
    assert {context.training["passes"] for context in agent.agents} == {1}
    with pytest.raises(TypeError, match="miles"):
        benchmark.TRAINED_AGENTS["psl-contexts"](demos, miles=3)


def test_recognition_scores_after_the_first_seconds_only():
    from psl_gym.experiments import benchmark
    from psl_gym.experiments.recognition import fit_contexts, recognize_demonstrations

    demos = benchmark.demonstrations([(protocol.LOAD, (0,)), (protocol.UNLOAD, (0,))])
    agent = fit_contexts(demos)
    every = recognize_demonstrations(agent, demos)
    later = recognize_demonstrations(agent, demos, after_s=2.0)
    assert later["stages"] == every["stages"] - 2 * 20  # 2 s: 20 stages of each episode
    assert later["episodes"] == every["episodes"]  # labelled all the same
    with pytest.raises(ValueError, match="after_s"):
        recognize_demonstrations(agent, demos, after_s=-1)


def _stages(actions_and_views):
    """A stage sequence (y0, u1, y1, ...) from a start view and (action, view) pairs."""
    events = [(0,) * 8]
    for action, view in actions_and_views:
        events += [action, view]
    return events


def test_offline_recognition_labels_an_episode_with_hindsight():
    # both behaviours begin alike; only later does the episode show it is "b"'s
    shared = [((5, 5), (0,) * 8)] * 6
    a = _stages([*shared, *[((5, 5), (1,) * 8)] * 40])
    b = _stages([*shared, *[((0, 0), (2,) * 8)] * 40])
    agent = ContextAgent.fit({"a": [a] * 3, "b": [b] * 3})
    online, offline = agent.recognize(b), agent.segment(b)
    assert offline == [1] * len(offline)  # "b" from the first stage: hindsight
    assert online[:7] == [0] * 7 and online[-1] == 1  # the start context until "b" shows
    demos = Demonstrations([], [], [], None, None)
    for flag in (False, True):  # no episodes: nothing scored either way
        assert recognize_demonstrations(agent, demos, offline=flag)["stages"] == 0
