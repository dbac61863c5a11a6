"""The SB3 baselines: stage inputs, BC and PPO training, safe files, the CLI, the comparison table.

A tiny stand-in env (tests/helpers.py: a corridor with a wall) keeps every test to seconds.
"""

import base64
import gzip
import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from helpers import FAKE_ID, DriveToWall

from psl_gym.agents.baseline import BaselineAgent, StageFeatures, load_baseline, require_sb3
from psl_gym.cli import main
from psl_gym.data.datasets import load_dataset
from psl_gym.data.episodes import run_episode
from psl_gym.envs.registration import make_env
from psl_gym.errors import FileFormatError, InputError
from psl_gym.experiments.baselines import Budget, baseline_table, task_stem
from psl_gym.experiments.recording import record_dataset
from psl_gym.experiments.training import train_bc, train_ppo

pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
pytest.importorskip("torch", reason="torch is not installed")


@pytest.fixture()
def wall_dataset(datasets_path):
    record_dataset(FAKE_ID, "wall-v0", episodes=3, seed=0, agent=DriveToWall(), progress=False)
    return "wall-v0"


@pytest.fixture()
def bc_agent(wall_dataset, tmp_path):
    return train_bc([wall_dataset], tmp_path / "bc.json.gz", seed=0, gradient_steps=400)


def drive(features, observations):
    """The inputs the agent builds stage by stage (push after push)."""
    stages, inputs = features.empty(1), []
    for observation in observations:
        stages = features.push(stages, np.asarray(observation)[None])
        inputs.append(features.flatten(stages)[0])
    return np.stack(inputs)


def test_training_inputs_are_what_the_agent_sees_when_it_drives():
    observations = np.random.default_rng(0).uniform(0, 1023, size=(7, 8)).astype(np.float32)
    for history in (1, 3, 10):
        features = StageFeatures(history)
        inputs = features.episode(observations)
        np.testing.assert_allclose(inputs, drive(features, observations))
        assert inputs.shape == (7, 8 * history) and inputs[0, -8:] @ np.ones(8) > 0
    with pytest.raises(ValueError, match="history"):
        StageFeatures(0)


def test_bc_learns_the_demonstrations_and_drives_like_them(bc_agent):
    assert bc_agent.commands == [(0, 0), (10, 10), (20, 20)]  # the demonstrated speed pairs
    assert bc_agent.training["training_accuracy"] >= 0.95
    assert bc_agent.training["samples"] == sum(len(e) for e in load_dataset("wall-v0"))
    env = gym.make(FAKE_ID)
    episodes = [run_episode(env, bc_agent, seed=seed, deterministic=True) for seed in (100, 101)]
    assert all(episode.infos[-1]["is_success"] for episode in episodes)


def acts_the_same(agent_a, agent_b):
    observations = np.random.default_rng(1).uniform(0, 1023, (20, 8)).astype(np.float32)
    state_a = state_b = None
    for observation in observations:
        action_a, state_a = agent_a.predict(observation, state_a, deterministic=True)
        action_b, state_b = agent_b.predict(observation, state_b, deterministic=True)
        np.testing.assert_array_equal(action_a, action_b)


def read_document(path):
    return json.loads(gzip.decompress(path.read_bytes()))


def write_document(path, document):
    path.write_bytes(gzip.compress(json.dumps(document).encode()))


def as_version_1(document):
    """The document as psl-gym wrote baseline files before safetensors: number lists."""
    from safetensors.torch import load

    tensors = load(base64.b64decode(document.pop("safetensors")))
    document["tensors"] = {
        name: {"shape": list(value.shape), "values": value.reshape(-1).tolist()}
        for name, value in tensors.items()
    }
    return {**document, "version": 1}


def test_a_saved_agent_is_json_with_safetensors_weights_and_acts_the_same(bc_agent, tmp_path):
    from safetensors.torch import load

    path = tmp_path / "bc.json.gz"
    document = read_document(path)  # JSON: nothing to unpickle
    assert document["format"] == "psl-baseline" and document["version"] == 2
    assert document["algo"] == "bc" and "tensors" not in document
    tensors = load(base64.b64decode(document["safetensors"]))  # what other tools read
    assert tensors.keys() == bc_agent.policy.state_dict().keys()
    loaded = load_baseline(path)
    acts_the_same(bc_agent, loaded)
    from psl_gym.agents import load_agent

    assert isinstance(load_agent(path), BaselineAgent)


def test_version_1_files_still_load_and_are_four_times_larger(bc_agent, tmp_path):
    old, new = tmp_path / "old.json", tmp_path / "new.json"
    bc_agent.save(new)
    old.write_text(json.dumps(as_version_1(json.loads(new.read_text()))))
    acts_the_same(load_baseline(new), load_baseline(old))
    assert new.stat().st_size < 0.35 * old.stat().st_size  # float32 bytes, not decimal text


def test_a_damaged_agent_file_is_a_clear_error(bc_agent, tmp_path):
    path = tmp_path / "bc.json.gz"
    good = read_document(path)
    blob = base64.b64decode(good["safetensors"])
    damaged = [
        {**good, "safetensors": base64.b64encode(blob[:-4]).decode()},  # cut short
        {**good, "safetensors": "not base64!"},
        {**good, "safetensors": None},
        {key: value for key, value in good.items() if key != "safetensors"},
    ]
    old = as_version_1(read_document(path))
    name = next(iter(old["tensors"]))
    old["tensors"][name]["values"] = old["tensors"][name]["values"][:-1]
    damaged += [old, {**old, "tensors": None}]
    for document in damaged:
        write_document(path, document)
        with pytest.raises(FileFormatError, match="damaged baseline agent"):
            load_baseline(path)
    with pytest.raises(FileFormatError, match="expected a 'psl-baseline' file"):
        (tmp_path / "other.json").write_text('{"format": "psl-agent", "version": 1}')
        load_baseline(tmp_path / "other.json")


def test_weights_that_are_not_finite_are_refused_at_load(bc_agent, tmp_path):
    import torch
    from safetensors.torch import save

    path = tmp_path / "bc.json.gz"
    good = read_document(path)
    tensors = {name: value.clone() for name, value in bc_agent.policy.state_dict().items()}
    name = next(iter(tensors))
    for bad in (float("inf"), float("nan")):
        tensors[name].view(-1)[0] = bad
        write_document(path, {**good, "safetensors": base64.b64encode(save(tensors)).decode()})
        with pytest.raises(FileFormatError, match=f"tensor {name} holds weights that are not"):
            load_baseline(path)
    old = as_version_1(dict(good))
    old["tensors"][name]["values"][0] = float("inf")  # json writes Infinity; the reader refuses it
    write_document(path, old)
    with pytest.raises(FileFormatError, match="Infinity is not a JSON number"):
        load_baseline(path)
    tensors[name] = torch.zeros_like(tensors[name], dtype=torch.int32)
    write_document(path, {**good, "safetensors": base64.b64encode(save(tensors)).decode()})
    with pytest.raises(FileFormatError, match="not floating point"):
        load_baseline(path)


@pytest.mark.parametrize(
    "commands", [[[1000, -1000]], [[0, 0], [0, 21]], [[0.5, 0]], [[0]], [[True, 0]], [0], ["ab"]]
)
def test_commands_the_robot_cannot_drive_are_refused_at_load(bc_agent, tmp_path, commands):
    path = tmp_path / "bc.json.gz"
    document = read_document(path)
    commands = commands + document["commands"][len(commands) :]  # as many as the network has
    write_document(path, {**document, "commands": commands})
    with pytest.raises(FileFormatError, match="damaged baseline agent"):
        load_baseline(path)


def test_batched_predict_keeps_each_envs_history(bc_agent):
    rng = np.random.default_rng(2)
    a, b = rng.uniform(0, 1023, (2, 6, 8)).astype(np.float32)
    single_a = single_b = None
    state = None
    for step in range(6):
        start = np.array([step == 0, step in (0, 3)])  # env b starts over at stage 3
        actions, state = bc_agent.predict(np.stack([a[step], b[step]]), state, start, True)
        action_a, single_a = bc_agent.predict(a[step], single_a, start[:1], True)
        action_b, single_b = bc_agent.predict(b[step], single_b, start[1:], True)
        np.testing.assert_array_equal(actions, np.stack([action_a, action_b]))
    assert state.shape == (2, 20, 8)
    with pytest.raises(ValueError, match="does not fit 1 envs"):
        bc_agent.predict(a[0], state)


@pytest.mark.parametrize("reading", [np.nan, np.inf])
def test_a_reading_that_is_not_finite_is_a_clear_error(bc_agent, reading):
    observation = np.full(8, 100.0)
    observation[3] = reading
    with pytest.raises(ValueError, match="IR readings must be finite"):
        bc_agent.predict(observation)


def test_train_and_evaluate_bc_and_ppo_through_the_cli(wall_dataset, tmp_path, capsys):
    bc_file, ppo_file = str(tmp_path / "bc.json.gz"), str(tmp_path / "ppo.json.gz")
    assert main(["train", wall_dataset, "--algo", "bc", "--out", bc_file, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["algo"] == "bc"
    argv = ["train", "--algo", "ppo", "--env", FAKE_ID, "--timesteps", "300", "--out", ppo_file]
    assert main([*argv, "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["algo"] == "ppo" and printed["timesteps"] >= 300 and printed["out"] == ppo_file
    for path in (bc_file, ppo_file):
        assert main(["evaluate", FAKE_ID, "--agent", path, "--episodes", "2", "--json"]) == 0
        report = json.loads(capsys.readouterr().out)
        assert report["episodes"] == 2 and 0 <= report["success_rate"] <= 1
    ppo = load_baseline(ppo_file)
    assert ppo.algo == "ppo" and ppo.commands is None and ppo.training["timesteps"] >= 300


def test_ppo_sees_what_the_agent_builds(datasets_path, tmp_path):
    from psl_gym.agents.ppo import StageFeatureWrapper

    features = StageFeatures(3)
    env = StageFeatureWrapper(make_env(FAKE_ID), features)
    raw = make_env(FAKE_ID)
    seen, observations = [env.reset(seed=5)[0]], [raw.reset(seed=5)[0]]
    for action in [np.array([0.73, 0.2], np.float32), np.array([1.0, -0.6], np.float32)] * 3:
        seen.append(env.step(action)[0])
        observations.append(raw.step(action)[0])
    assert env.observation_space.contains(seen[-1])
    np.testing.assert_allclose(np.stack(seen), drive(features, observations))


def test_bad_input_is_a_clear_error(wall_dataset, tmp_path, capsys):
    with pytest.raises(InputError, match="timesteps"):
        train_ppo(FAKE_ID, tmp_path / "p.json", timesteps=0)
    with pytest.raises(InputError, match="unknown env id"):
        train_ppo("NoSuchEnv-v0", tmp_path / "p.json", timesteps=10)
    with pytest.raises(InputError, match="gradient_steps"):
        train_bc([wall_dataset], tmp_path / "b.json", gradient_steps=0)
    assert main(["train", "missing-v0", "--algo", "bc", "--out", str(tmp_path / "b")]) == 2
    assert "no dataset 'missing-v0'" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()


def test_missing_sb3_says_how_to_install_it(wall_dataset, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # not importable
    with pytest.raises(InputError, match=r"pip install 'psl-gym\[sb3\]'"):
        require_sb3()
    assert main(["train", wall_dataset, "--algo", "bc", "--out", str(tmp_path / "b")]) == 2
    assert "pip install" in capsys.readouterr().err


def test_the_core_package_imports_neither_torch_nor_sb3():
    code = (
        "import sys, psl_gym, psl_gym.agents, psl_gym.agents.baseline, psl_gym.cli;"
        "psl_gym.cli.build_parser();"
        "print(sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


def test_the_comparison_table_has_psl_bc_and_ppo(wall_dataset, tmp_path):
    budget = Budget(bc_gradient_steps=200, ppo_timesteps=256, eval_episodes=2)
    table = baseline_table({FAKE_ID: [wall_dataset]}, tmp_path / "out", budget=budget)
    lines = [line for line in table.splitlines() if line.startswith(f"| {FAKE_ID} |")]
    assert [line.split("|")[2].strip() for line in lines] == ["PSL", "BC", "PPO"]
    assert "3 demos" in lines[0] and "env steps" in lines[2]
    rows = json.loads((tmp_path / "out" / "baselines.json").read_text())
    assert rows[0]["success_rate"] == 1.0  # PSL repeats the wall task
    assert all(row["seconds"] > 0 and row["episodes"] == 2 for row in rows)
    for method in ("psl", "bc", "ppo"):
        assert (tmp_path / "out" / f"{task_stem(FAKE_ID)}.{method}.json.gz").is_file()


def test_the_baselines_command_writes_the_table(wall_dataset, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["baselines", "--tasks", FAKE_ID, "--dataset", f"{FAKE_ID}={wall_dataset}"]
    argv += ["--bc-steps", "100", "--ppo-timesteps", "128", "--episodes", "1"]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    text = (out / "baselines.md").read_text()
    assert text.count(f"| {FAKE_ID} |") == 3 and "PPO: 128 env steps" in text
    capsys.readouterr()
    assert main([*argv[:3], "--dataset", "Other-v0=x-v0", "--out", str(out)]) == 2
    assert "--dataset for ['Other-v0']" in capsys.readouterr().err
    assert main([*argv, "--bc-steps", "0", "--out", str(out)]) == 2
    with pytest.raises(SystemExit):  # argparse refuses the count
        main([*argv, "--episodes", "0", "--out", str(out)])
    capsys.readouterr()
    assert main(["baselines", "--tasks", FAKE_ID, "--out", str(out)]) == 2
    assert "no teacher demonstrations" in capsys.readouterr().err


def test_ppo_options_reach_sb3_and_the_file_rebuilds_the_network(datasets_path, tmp_path):
    import torch

    path = tmp_path / "ppo.json"
    options = {
        "n_steps": 32,
        "batch_size": 32,
        "policy_kwargs": {"net_arch": {"pi": [16], "vf": [8]}},
    }
    agent = train_ppo(FAKE_ID, path, timesteps=64, n_envs=2, ppo_options=options)
    assert agent.training["ppo_options"]["n_steps"] == 32 and agent.training["timesteps"] == 64
    loaded = load_baseline(path)
    assert loaded.policy.net_arch == {"pi": [16], "vf": [8]}
    observation = np.full(8, 300.0, np.float32)
    np.testing.assert_array_equal(
        agent.predict(observation, deterministic=True)[0],
        loaded.predict(observation, deterministic=True)[0],
    )
    with pytest.raises(InputError, match="activation_fn"):
        options = {"policy_kwargs": {"activation_fn": torch.nn.ReLU}}
        train_ppo(FAKE_ID, path, timesteps=64, ppo_options=options)


def test_teacher_datasets_are_recorded_once_at_the_papers_scale(datasets_path):
    from psl_gym.experiments.baselines import teacher_datasets
    from psl_gym.experiments.protocol import PAPER_SCALE

    assert teacher_datasets(["KheperaLoad-v0"], progress=False) == {
        "KheperaLoad-v0": ["psl-gym/baselines/load-v0"]
    }
    dataset = load_dataset("psl-gym/baselines/load-v0")
    assert dataset.total_episodes == PAPER_SCALE.demonstrations["KheperaLoad-v0"]
    stamp = (datasets_path / "psl-gym" / "baselines" / "load-v0").stat().st_mtime_ns
    teacher_datasets(["KheperaLoad-v0"], progress=False)  # reused, not recorded again
    assert (datasets_path / "psl-gym" / "baselines" / "load-v0").stat().st_mtime_ns == stamp
    with pytest.raises(InputError, match="no teacher demonstrations"):
        teacher_datasets([FAKE_ID])


def test_an_interrupted_teacher_dataset_is_refused_not_reused(datasets_path):
    from psl_gym.experiments import protocol
    from psl_gym.experiments.baselines import teacher_datasets
    from psl_gym.experiments.recording import record_dataset

    first = protocol.demonstration_seeds("KheperaLoad-v0", 0, 1, 0)[0]
    # what Ctrl-C in the third episode leaves
    record_dataset("KheperaLoad-v0", "psl-gym/baselines/load-v0", episodes=2, seed=first)
    with pytest.raises(InputError, match="holds 2 episodes, not the 13 .*--overwrite"):
        teacher_datasets(["KheperaLoad-v0"], progress=False)
    teacher_datasets(["KheperaLoad-v0"], overwrite=True, progress=False)
    assert load_dataset("psl-gym/baselines/load-v0").total_episodes == 13


def test_ppo_training_shows_a_progress_bar_unless_asked_not_to(datasets_path, tmp_path, capsys):
    out = str(tmp_path / "ppo.json")
    argv = ["train", "--algo", "ppo", "--env", FAKE_ID, "--timesteps", "100", "--out", out]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert f"PPO {FAKE_ID}" in err and "1024/1024" in err  # one rollout: 4 envs x 256 steps
    assert main([*argv, "--no-progress"]) == 0
    assert f"PPO {FAKE_ID}" not in capsys.readouterr().err


@pytest.mark.parametrize(
    ("field", "value"),
    [("history", 10**9), ("net_arch", [10**9]), ("net_arch", [64] * 100), ("history", True)],
)
def test_a_file_cannot_ask_for_a_huge_network(bc_agent, tmp_path, field, value):
    path = tmp_path / "bc.json.gz"
    bc_agent.save(path)
    write_document(path, {**read_document(path), field: value})
    with pytest.raises(FileFormatError, match="history must be|net_arch must be"):
        load_baseline(path)


@pytest.mark.parametrize(
    "training",
    [
        {"env_ids": 5},  # loaded, then psl-gym evaluate ended in a TypeError
        {"env_ids": "KheperaLoad-v0"},  # would have been read as 14 one-letter env ids
        {"env_ids": ["KheperaLoad-v0", 3]},
        {"env_id": ["KheperaLoad-v0"]},
        [["env_ids", ["KheperaLoad-v0"]]],
    ],
)
def test_env_ids_that_are_not_strings_are_refused_at_load(tmp_path, training):
    from psl_gym.agents.baseline import make_policy_network

    features, commands = StageFeatures(2), [(20, 20), (0, 0)]
    agent = BaselineAgent(
        "bc", make_policy_network(features, commands, [4]), features=features, commands=commands
    )
    path = tmp_path / "bc.json.gz"
    agent.save(path)
    document = read_document(path)
    write_document(path, {**document, "training": {"env_ids": ["KheperaLoad-v0"]}})
    assert load_baseline(path).env_ids == ["KheperaLoad-v0"]
    write_document(path, {**document, "training": {"env_id": "KheperaLoad-v0"}})
    assert load_baseline(path).env_ids == ["KheperaLoad-v0"]
    write_document(path, {**document, "training": training})
    with pytest.raises(FileFormatError, match="damaged baseline agent.*('env_ids?'|'training')"):
        load_baseline(path)
    agent.training = training  # and an agent holding them is not saved: the old file stays
    before = path.read_bytes()
    with pytest.raises(ValueError, match="'env_ids?'|'training'"):
        agent.save(path)
    assert path.read_bytes() == before
