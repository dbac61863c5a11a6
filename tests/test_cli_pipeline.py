"""psl-gym record -> train -> evaluate, and every bad input as a message with exit status 2."""

import gzip
import json
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
from helpers import FAKE_ID, DriveToWall

from psl_gym.cli import main
from psl_gym.data.datasets import DatasetWriter, dataset_max_speed, load_dataset
from psl_gym.data.episodes import EpisodeRecorder
from psl_gym.experiments import protocol
from psl_gym.experiments.protocol import TASKS as PROTOCOL_TASKS
from psl_gym.experiments.recording import record_dataset


def run_cli(capsys, *argv):
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_train_then_evaluate_then_record_with_the_agent(datasets_path, tmp_path, capsys):
    record_dataset(FAKE_ID, "wall-v0", episodes=3, seed=0, agent=DriveToWall(), progress=False)
    agent_file = tmp_path / "wall.agent.json.gz"
    status, out, _ = run_cli(capsys, "train", "wall-v0", "--out", str(agent_file))
    events = sum(2 * len(episode) + 1 for episode in load_dataset("wall-v0"))  # y0 u1 y1 ...
    assert status == 0 and f"training events   {events}\n" in out and "library size" in out
    assert "mean |h|" in out and agent_file.exists()

    status, out, _ = run_cli(
        capsys, "evaluate", FAKE_ID, "--agent", str(agent_file), "--episodes", "3", "--json"
    )
    report = json.loads(out)
    assert status == 0 and report["env_id"] == FAKE_ID and report["episodes"] == 3
    assert report["success_rate"] == 1.0 and "poses" not in report["per_episode"][0]

    status, out, _ = run_cli(
        capsys, "evaluate", FAKE_ID, "--agent", str(agent_file), "--episodes", "1",
        "--plot", str(tmp_path / "plot.png"), "--dataset", "wall-v0", "--no-progress",
    )  # fmt: skip
    assert status == 0 and "success rate      100 %" in out and (tmp_path / "plot.png").exists()

    status, out, _ = run_cli(
        capsys, "record", FAKE_ID, "--episodes", "2", "--seed", "50", "--dataset", "rep-v0",
        "--agent", str(agent_file), "--no-progress",
    )  # fmt: skip
    assert status == 0 and "recorded 2 episodes" in out
    assert load_dataset("rep-v0").recover_environment().spec.id == FAKE_ID

    # An agent trained at max_speed 40 records at 40: its actions are fractions of its speed.
    record_dataset(
        FAKE_ID, "fast-v0", episodes=2, agent=DriveToWall(), env_kwargs={"max_speed": 40},
        progress=False,
    )  # fmt: skip
    assert main(["train", "fast-v0", "--out", str(tmp_path / "fast.json")]) == 0
    record_dataset(FAKE_ID, "fast-rep-v0", episodes=1, agent=str(tmp_path / "fast.json"),
                   progress=False)  # fmt: skip
    commands = {tuple(c) for c in load_dataset("fast-rep-v0")[0].infos["command"].tolist()}
    assert (40, 40) in commands and dataset_max_speed(load_dataset("fast-rep-v0")) == 40


def test_train_json_reports_table_1(datasets_path, tmp_path, capsys):
    record_dataset(FAKE_ID, "wall-v0", episodes=2, agent=DriveToWall(), progress=False)
    status, out, _ = run_cli(
        capsys, "train", "wall-v0", "--out", str(tmp_path / "a.json"), "--json",
        "--criterion", "actions", "--env", FAKE_ID,
        "--hysteresis", "0",  # DriveToWall switches at the plain thresholds
    )  # fmt: skip
    stats = json.loads(out)
    assert status == 0 and stats["final_action_accuracy"] >= 0.98
    assert {"training_events", "library_size", "mean_length"} <= stats.keys()


def cartpole_dataset():
    env = gym.make("CartPole-v1")
    recorder = EpisodeRecorder(seed=0)
    recorder.start(*env.reset(seed=0))
    recorder.add_step(np.int64(1), *env.step(1))
    DatasetWriter("cartpole-v0", env).add(recorder)


def corrupt_agent(path):
    path.write_bytes(gzip.compress(b'{"format": "psl-agent", "version": 1, "library": 3}'))
    return str(path)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "nothing-v0", "--out", "{tmp}/a.json"], "no dataset 'nothing-v0'"),
        (["train", "cartpole-v0", "--out", "{tmp}/a.json"], "has observation space"),
        (["train", "wall-v0", "--out", "{tmp}/a.json", "--env", "CartPole-v1"], "space"),
        (["train", "--out", "{tmp}/a.json"], "needs at least one DATASET_ID"),
        (["train", "wall", "--out", "{tmp}/a.json"], "bad dataset id 'wall'"),
        (["train", "wall-v0", "--out", "{tmp}/a.json", "--close-threshold", "9"], "thresholds"),
        (["train", "wall-v0", "--out", "{tmp}/a.json", "--max-passes", "0"], "max_passes"),
        (["train", "wall-v0", "--out", "{tmp}/a.json", "--max-length", "0"], "max_length"),
        (["train", "wall-v0", "--out", "{tmp}/a.json", "--target-accuracy", "2"], "target"),
        (["train", "wall-v0", "--out", "{agent}/a.json"], "cannot write {agent}/a.json"),
        (["evaluate", FAKE_ID, "--agent", "{agent}", "--stuck-after", "0"], "--stuck-after"),
        (["evaluate", FAKE_ID, "--agent", "{agent}", "--plot", "{tmp}/p.png", "--dataset",
          "nothing-v0"], "no dataset 'nothing-v0'"),
        (["evaluate", "NoSuchEnv-v0", "--agent", "{agent}"], "unknown env id 'NoSuchEnv-v0'"),
        (["evaluate", FAKE_ID, "--agent", "{corrupt}"], "damaged PSL agent"),
        (["evaluate", FAKE_ID, "--agent", "{tmp}/missing.json"], "no such file"),
        (["evaluate", "CartPole-v1", "--agent", "{agent}"],
         "cannot make CartPole-v1 with max_speed=20: "),
        (["evaluate", "KheperaSerial-v0", "--agent", "{agent}"], "--env-kwarg port=/dev/ttyUSB0)"),
        (["evaluate", "KheperaSerial-v0", "--agent", "{agent}", "--env-kwarg",
          "port=/dev/no-such-khepera"], "could not open port '/dev/no-such-khepera'"),
        (["record", FAKE_ID, "--episodes", "1", "--dataset", "wall-v0", "--agent", "{agent}"],
         "already exists"),
        (["record", FAKE_ID, "--episodes", "1", "--dataset", "x-v0", "--agent", "{corrupt}"],
         "cannot load agent"),
        (["record", FAKE_ID, "--episodes", "1", "--dataset", "x-v0", "--agent", "{agent}",
          "--env-kwarg", "max_speed=40"], "the agent was trained at max_speed=20, not 40"),
    ],
)  # fmt: skip
def test_bad_input_is_a_message_and_status_2(datasets_path, tmp_path, capsys, argv, message):
    record_dataset(FAKE_ID, "wall-v0", episodes=1, agent=DriveToWall(), progress=False)
    cartpole_dataset()
    agent = tmp_path / "good.json"
    assert main(["train", "wall-v0", "--out", str(agent)]) == 0
    capsys.readouterr()
    fill = {"tmp": str(tmp_path), "agent": str(agent), "corrupt": corrupt_agent(tmp_path / "c.gz")}
    status, _, err = run_cli(capsys, *(arg.format(**fill) for arg in argv))
    assert status == 2 and message.format(**fill) in err and "Traceback" not in err
    assert err.startswith(f"psl-gym {argv[0]}: ")


REAL_ENVS = list(PROTOCOL_TASKS)


@pytest.mark.parametrize("env_id", REAL_ENVS)
def test_a_khepera_recording_keeps_spec_infos_and_kwargs(datasets_path, env_id):
    record_dataset(
        env_id,
        "khepera-v0",
        episodes=1,
        agent=lambda env: DriveToWall(),
        env_kwargs={"vary_layout": False, "max_speed": 10},
        progress=False,
    )
    dataset = load_dataset("khepera-v0")
    env = dataset.recover_environment()
    assert env.spec.id == env_id and env.unwrapped.max_speed == 10
    episode = dataset[0]
    assert {"is_success", "phase", "pose", "carrying", "collision", "command"} <= set(episode.infos)
    commands = episode.infos["command"][1:]  # the speeds sent, native units at max_speed 10
    assert set(map(tuple, commands.tolist())) <= {(10, 10), (5, 5), (0, 0)}


def test_record_train_evaluate_a_task_with_the_teacher(datasets_path, tmp_path, capsys):
    agent_file = str(tmp_path / "load.json.gz")
    argv = ["record", "KheperaLoad-v0", "--episodes", "3", "--seed", "0", "--dataset", "load-v0"]
    assert run_cli(capsys, *argv, "--no-progress")[0] == 0
    assert run_cli(capsys, "train", "load-v0", "--out", agent_file)[0] == 0
    status, out, _ = run_cli(
        capsys, "evaluate", "KheperaLoad-v0", "--agent", agent_file, "--episodes", "2", "--json"
    )
    report = json.loads(out)
    assert status == 0 and report["episodes"] == 2 and 0 <= report["success_rate"] <= 1
    assert "approach" in report["phases_reached"]
    # without --seed: the protocol's development layouts, never the demonstrations' seeds
    assert report["seed"] == protocol.layout_seeds("KheperaLoad-v0", 0, 1, kind="development")[0]


def test_bc_and_ppo_go_to_the_baselines_trainers(datasets_path, tmp_path, capsys, monkeypatch):
    import sys

    from psl_gym.experiments import training

    calls = []
    trained = SimpleNamespace(training={"timesteps": 64})  # what a trainer returns, in short
    monkeypatch.setattr(
        training,
        "train_bc",
        lambda ids, out, **opts: calls.append(("bc", ids, out, opts)) or trained,
    )
    monkeypatch.setattr(
        training,
        "train_ppo",
        lambda env_id, out, **opts: calls.append(("ppo", env_id, out, opts)) or trained,
    )
    out = str(tmp_path / "m.zip")
    assert main(["train", "a-v0", "b-v0", "--algo", "bc", "--out", out, "--seed", "3"]) == 0
    argv = ["train", "--algo", "ppo", "--env", FAKE_ID, "--out", out, "--timesteps", "50"]
    assert main([*argv, "--env-kwarg", "max_speed=30"]) == 0
    assert calls == [
        ("bc", ["a-v0", "b-v0"], out, {"seed": 3}),
        (
            "ppo",
            FAKE_ID,
            out,
            {"timesteps": 50, "seed": 0, "env_kwargs": {"max_speed": 30}, "progress": True},
        ),
    ]
    assert "PPO ran 64 env steps: whole rollouts, at least the 50 asked" in capsys.readouterr().out
    assert main(["train", "--algo", "ppo", "--out", out]) == 2
    assert "needs --env" in capsys.readouterr().err
    assert main([*argv, "a-v0"]) == 2  # PPO would ignore the dataset
    assert "--algo ppo learns from the env's reward, not from datasets" in capsys.readouterr().err
    assert main(["train", "a-v0", "--algo", "bc", "--out", out, "--env-kwarg", "max_speed=30"]) == 2
    assert "--env-kwarg is for --algo ppo only" in capsys.readouterr().err
    monkeypatch.undo()
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # not importable
    assert main(["train", "a-v0", "--algo", "bc", "--out", out]) == 2
    assert "need torch, stable-baselines3 and safetensors" in capsys.readouterr().err


def test_evaluate_refuses_a_plot_path_before_any_episode_and_keeps_the_report(
    datasets_path, tmp_path, capsys, monkeypatch
):
    from psl_gym.cli import evaluate
    from psl_gym.errors import InputError

    record_dataset(FAKE_ID, "wall-v0", episodes=1, agent=DriveToWall(), progress=False)
    agent = tmp_path / "good.json"
    assert main(["train", "wall-v0", "--out", str(agent)]) == 0
    capsys.readouterr()
    argv = ["evaluate", FAKE_ID, "--agent", str(agent), "--dataset", "wall-v0", "--no-progress"]
    played = evaluate.evaluate_policy_on_env

    def must_not_play(*args, **kwargs):
        raise AssertionError("an episode was played")

    monkeypatch.setattr(evaluate, "evaluate_policy_on_env", must_not_play)
    status, _, err = run_cli(capsys, *argv, "--plot", str(tmp_path))  # a folder
    assert status == 2 and "is a folder" in err

    def plot_fails(*args, **kwargs):
        raise InputError("the plot failed")

    monkeypatch.setattr(evaluate, "evaluate_policy_on_env", played)
    monkeypatch.setattr(evaluate, "plot_demonstration_and_repetition", plot_fails)
    status, out, err = run_cli(capsys, *argv, "--plot", str(tmp_path / "p.png"))
    assert status == 2 and "the plot failed" in err and "success rate" in out


@pytest.mark.parametrize("command", ["evaluate", "record", "coach", "teleop"])
@pytest.mark.parametrize("count", ["0", "-3", "x", "1000001", "9" * 40])
def test_an_episode_count_outside_1_to_a_million_is_refused_by_argparse(
    tmp_path, capsys, command, count
):
    argv = [command, FAKE_ID, "--episodes", count, "--agent", str(tmp_path / "a.json")]
    argv += ["--dataset", "x-v0", "--out", str(tmp_path / "o.json")]
    if command == "teleop":
        argv = [command, FAKE_ID, "--episodes", count, "--dataset", "x-v0"]
    with pytest.raises(SystemExit) as refused:
        main(argv)
    err = capsys.readouterr().err
    assert refused.value.code == 2 and "--episodes: must be a whole number from 1 to" in err
