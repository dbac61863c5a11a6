"""Hostile input a user found, each a clear error (exit status 2, no traceback), and the
command line's conventions: help for every option, ``--version``, Ctrl-C and SIGTERM."""

import argparse
import os
import pathlib
import re
import select
import signal
import subprocess
import sys
import time

import pytest
from helpers import FAKE_ID, DriveToWall

import psl_gym
from psl_gym import cli
from psl_gym.agents.baseline import BaselineAgent, StageFeatures
from psl_gym.agents.loading import check_agent_env
from psl_gym.agents.psl_agent import PSLAgent
from psl_gym.cli import main
from psl_gym.cli.common import MAX_ENV_KWARG_NESTING
from psl_gym.errors import InputError
from psl_gym.experiments.protocol import TASKS as PROTOCOL_TASKS
from psl_gym.experiments.recording import record_dataset

REPO = pathlib.Path(__file__).resolve().parent.parent
TASK_IDS = list(PROTOCOL_TASKS)


def run_cli(capsys, *argv):
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def assert_clear_error(status, err, command, message):
    assert status == 2 and err.startswith(f"psl-gym {command}: ")
    assert message in err and "Traceback" not in err


# ------------------------------------------------------------------ conventions


def subcommand_parsers():
    parser = cli.build_parser()
    (subparsers,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return {"psl-gym": parser, **subparsers.choices}


@pytest.mark.parametrize("command", ["psl-gym", *cli.COMMANDS])
def test_every_option_of_every_subcommand_has_a_help_text(command):
    parser = subcommand_parsers()[command]
    actions = [a for a in parser._actions if not isinstance(a, argparse._HelpAction)]
    assert actions
    for action in actions:
        name = "/".join(action.option_strings) or action.dest
        assert action.help and action.help != argparse.SUPPRESS, f"{command} {name}"
        assert action.help.strip(), f"{command} {name}"


def test_the_command_list_gives_each_commands_first_sentence_whole(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    listing = " ".join(capsys.readouterr().out.split())
    (subparsers,) = [
        a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction)
    ]
    for choice in subparsers._choices_actions:  # cut at a line end, some ended in a comma
        assert choice.help.endswith(".") and choice.help.replace("%%", "%") in listing, choice.dest
    assert "Markov model on event sequences (paper Fig. 3)." in listing


def test_version_prints_the_package_version(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"psl-gym {psl_gym.__version__}"


# ------------------------------------------------------------------ envs and teachers


@pytest.mark.parametrize(
    "argv, message",
    [
        (["evaluate", "CartPole-v1", "--agent", "teacher"], "no scripted teacher for CartPole-v1"),
        (["record", "CartPole-v1", "--episodes", "1", "--dataset", "cp-v0"], "no scripted teacher"),
        (["evaluate", "nosuchmod:Foo-v0", "--agent", "teacher"], "unknown env id 'nosuchmod:Foo"),
        (["record", "nosuchmod:Foo-v0", "--episodes", "1", "--dataset", "x-v0"], "unknown env"),
        (["train", "--algo", "ppo", "--env", "nosuchmod:Foo-v0", "--out", "a.json"], "unknown"),
        (["virtual-robot", "nosuchmod:Foo-v0"], "unknown env id"),
    ],
)
def test_an_env_without_a_teacher_or_a_module_is_a_clear_error(
    datasets_path, capsys, argv, message
):
    status, _, err = run_cli(capsys, *argv)
    assert_clear_error(status, err, argv[0], message)


def test_deeply_nested_env_kwargs_are_refused_before_json_recurses(capsys):
    for depth in (MAX_ENV_KWARG_NESTING + 1, 50_000):
        argv = ["evaluate", "KheperaLoad-v0", "--agent", "teacher", "--env-kwarg"]
        with pytest.raises(SystemExit) as exit_info:
            main([*argv, "x=" + "[" * depth + "]" * depth])
        err = capsys.readouterr().err
        assert exit_info.value.code == 2 and f"more than {MAX_ENV_KWARG_NESTING} deep" in err
    nested = "[" * MAX_ENV_KWARG_NESTING + "]" * MAX_ENV_KWARG_NESTING
    assert cli.common.env_kwarg(f"x={nested}")[0] == "x"  # as deep as allowed: parsed
    assert cli.common.env_kwarg('x="' + "[" * 50_000 + '"') == ("x", "[" * 50_000)  # a string


def test_an_endless_stuck_time_is_a_clear_error(datasets_path, capsys):
    for seconds in ("inf", "nan", "0"):
        argv = ["evaluate", "KheperaLoad-v0", "--agent", "teacher", "--stuck-after", seconds]
        status, _, err = run_cli(capsys, *argv)
        assert_clear_error(status, err, "evaluate", "--stuck-after must be a positive, finite")


def test_a_dataset_given_twice_is_refused(datasets_path, tmp_path, capsys):
    record_dataset(FAKE_ID, "wall-v0", episodes=1, agent=DriveToWall(), progress=False)
    for algo in ("psl", "bc"):
        argv = ["train", "wall-v0", "wall-v0", "--algo", algo, "--out", str(tmp_path / "a.json")]
        status, _, err = run_cli(capsys, *argv)
        assert_clear_error(status, err, "train", "dataset 'wall-v0' given more than once")
    assert not (tmp_path / "a.json").exists()


# ------------------------------------------------------------------ agents and their envs


def psl_agent_file(tmp_path, env_ids):
    path = tmp_path / "agent.json"
    PSLAgent(env_ids=env_ids).save(path)
    return str(path)


def test_an_agent_refuses_a_simulated_task_it_was_not_trained_on(datasets_path, tmp_path, capsys):
    agent = psl_agent_file(tmp_path, ["KheperaLoad-v0"])
    argv = ["evaluate", "KheperaCorridor-v0", "--agent", agent, "--episodes", "1"]
    status, _, err = run_cli(capsys, *argv)
    assert_clear_error(status, err, "evaluate", "trained on ['KheperaLoad-v0'], not on Khepera")
    assert "--any-env" in err
    argv = ["record", "KheperaCorridor-v0", "--episodes", "1", "--dataset", "x-v0"]
    status, _, err = run_cli(capsys, *argv, "--agent", agent)
    assert_clear_error(status, err, "record", "not on KheperaCorridor-v0")
    status, out, _ = run_cli(capsys, "evaluate", FAKE_ID, "--agent", agent, "--episodes", "1")
    assert status == 0 and "success rate" in out  # an env outside psl-gym, the same spaces


def test_any_env_allows_a_transfer_experiment(datasets_path, tmp_path, capsys):
    agent = psl_agent_file(tmp_path, ["KheperaLoad-v0"])
    argv = ["evaluate", "KheperaUnload-v0", "--agent", agent, "--episodes", "1", "--any-env"]
    status, out, _ = run_cli(capsys, *argv, "--stuck-after", "0.5", "--no-progress")
    assert status == 0 and out.startswith("KheperaUnload-v0: ")


def test_which_envs_an_agent_may_drive():
    task4 = PSLAgent(env_ids=TASK_IDS)  # Task 4 learns from every task's demonstrations
    for env_id in TASK_IDS:
        check_agent_env(task4, env_id)
    task1 = PSLAgent(env_ids=["KheperaLoad-v0"])
    check_agent_env(task1, "KheperaSerial-v0")  # the real robot the tasks stand for
    check_agent_env(task1, FAKE_ID)  # not psl-gym's: its spaces decide
    check_agent_env(PSLAgent(), "KheperaCorridor-v0")  # records no envs: nothing to check
    with pytest.raises(InputError, match="not on KheperaDelivery-v0"):
        check_agent_env(task1, "KheperaDelivery-v0")
    features = StageFeatures(1)
    bc = BaselineAgent("bc", None, features=features, commands=[(0, 0)], training=dict(
        env_ids=["KheperaUnload-v0"]))  # fmt: skip
    ppo = BaselineAgent("ppo", None, features=features, commands=None, training=dict(
        env_id="KheperaCorridor-v0"))  # fmt: skip
    assert (bc.env_ids, ppo.env_ids) == (["KheperaUnload-v0"], ["KheperaCorridor-v0"])
    with pytest.raises(InputError, match="trained on \\['KheperaCorridor-v0'\\]"):
        check_agent_env(ppo, "KheperaLoad-v0")


def test_a_bc_file_with_commands_beyond_max_speed_is_refused_by_the_cli(
    datasets_path, tmp_path, capsys
):
    pytest.importorskip("stable_baselines3")
    import base64
    import json

    from safetensors.torch import load, save

    from psl_gym.experiments.training import train_bc

    record_dataset(FAKE_ID, "wall-v0", episodes=1, agent=DriveToWall(), progress=False)
    path = tmp_path / "bc.json"
    train_bc(["wall-v0"], path, gradient_steps=10)
    good = json.loads(path.read_text())
    bad_commands = {**good, "commands": [[1000, -1000]] + good["commands"][1:]}
    tensors = load(base64.b64decode(good["safetensors"]))
    next(iter(tensors.values())).view(-1)[0] = float("inf")
    bad_weights = {**good, "safetensors": base64.b64encode(save(tensors)).decode()}
    for document, message in ((bad_commands, "[1000, -1000]"), (bad_weights, "not finite")):
        path.write_text(json.dumps(document))
        status, _, err = run_cli(capsys, "evaluate", FAKE_ID, "--agent", str(path))
        assert_clear_error(status, err, "evaluate", message)


# ------------------------------------------------------------------ Ctrl-C and SIGTERM


def test_ctrl_c_while_starting_up_exits_130_without_a_traceback(tmp_path, monkeypatch, capsys):
    (tmp_path / "psl_gym_slow_import.py").write_text("raise KeyboardInterrupt\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(cli.COMMANDS, "slow", "psl_gym_slow_import")  # Ctrl-C during its import
    before = signal.getsignal(signal.SIGTERM)
    assert main(["evaluate", "--help"]) == 130
    assert capsys.readouterr().err == "psl-gym: interrupted\n"
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is put back


def test_only_a_terminal_that_hung_up_is_left_for_the_null_device():
    """After SIGHUP, output goes on to a live terminal (``kill -HUP`` from another shell) and
    to pipes and files; only a terminal that hung up, where every write fails, is swapped."""
    from psl_gym.errors import terminal_hung_up as _hung_up

    master, slave = os.openpty()
    try:
        assert not _hung_up(slave)
        os.close(master)
        master = None
        assert _hung_up(slave)  # its attributes no longer read: EIO
    finally:
        os.close(slave)
        if master is not None:
            os.close(master)
    reader, writer = os.pipe()
    assert not _hung_up(writer)
    os.close(reader)
    os.close(writer)


def test_a_write_that_failed_on_a_terminal_that_hung_up_ends_the_command_as_sighup(monkeypatch):
    """Under a shell the SIGHUP comes after the writes began to fail: such a failure is no
    user error (status 2) but the hang-up (129). Any other EIO stays an error."""
    import errno

    from psl_gym import errors
    from psl_gym.cli import common
    from psl_gym.cli.common import CommandError, user_errors

    monkeypatch.setattr(errors, "leave_a_lost_terminal", lambda: None)  # keep pytest's output
    monkeypatch.setattr(common, "terminal_hung_up", lambda fd: fd == 2)
    with pytest.raises(errors.Terminated) as ended, user_errors():
        raise OSError(errno.EIO, "Input/output error")
    assert ended.value.signum == signal.SIGHUP
    monkeypatch.setattr(common, "terminal_hung_up", lambda fd: False)
    with pytest.raises(CommandError, match="Input/output error"), user_errors():
        raise OSError(errno.EIO, "Input/output error")


def test_benchmark_workers_leave_signals_to_the_parent_but_keep_an_ignored_one():
    """``nohup``: the hang-up's SIGHUP would otherwise kill the workers, and the run with them;
    SIGTERM is how the parent stops them, so not even an ignored one stays ignored."""
    code = (
        "import signal, sys\n"
        "from psl_gym.experiments.benchmark import _leave_signals_to_the_parent\n"
        "signal.signal(signal.SIGHUP, signal.SIG_IGN)\n"
        "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
        "_leave_signals_to_the_parent()\n"
        "print(signal.getsignal(signal.SIGINT) == signal.SIG_IGN,"
        " signal.getsignal(signal.SIGHUP) == signal.SIG_IGN,"
        " signal.getsignal(signal.SIGTERM) == signal.SIG_DFL)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.stdout.split() == ["True", "True", "True"], done.stderr


def test_ctrl_c_in_a_command_exits_130(monkeypatch, capsys):
    from psl_gym.cli import evaluate

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(evaluate, "run", interrupted)
    status, _, err = run_cli(capsys, "evaluate", FAKE_ID, "--agent", "teacher")
    assert status == 130 and err == "psl-gym evaluate: interrupted\n"


def start_cli(*argv, env=None):
    code = "import sys; from psl_gym.cli import main; sys.exit(main(sys.argv[1:]))"
    environ = {**os.environ, **(env or {})}
    environ["PYTHONPATH"] = os.pathsep.join([str(REPO), environ.get("PYTHONPATH", "")])
    return subprocess.Popen(
        [sys.executable, "-c", code, *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=environ,
    )


def read_until(process, pattern, timeout_s=120.0):
    """stderr until ``pattern`` (a regex) appears in it (the progress bar: the command runs)."""
    seen = b""
    deadline = time.monotonic() + timeout_s
    while not re.search(pattern.encode(), seen):
        assert time.monotonic() < deadline and process.poll() is None, seen.decode()
        if select.select([process.stderr], [], [], 1.0)[0]:
            seen += os.read(process.stderr.fileno(), 4096)
    return seen.decode()


def test_sigterm_stops_a_long_evaluation_like_ctrl_c():
    argv = ["evaluate", "KheperaLoad-v0", "--agent", "teacher", "--episodes", "100000"]
    process = start_cli(*argv)
    try:
        read_until(process, "KheperaLoad-v0")
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=120)
    finally:
        process.kill()
    err = err.decode()
    assert process.returncode == 143 and "psl-gym evaluate: terminated (SIGTERM)" in err
    assert "Traceback" not in err


def test_sigterm_during_a_recording_keeps_the_completed_episodes(tmp_path, monkeypatch):
    from psl_gym.data.datasets import load_dataset

    datasets = tmp_path / "datasets"
    argv = ["record", "KheperaLoad-v0", "--episodes", "100000", "--dataset", "long-v0"]
    process = start_cli(*argv, env={"MINARI_DATASETS_PATH": str(datasets)})
    try:
        read_until(process, r"\| [1-9][0-9]*/100000")  # an episode is saved
        process.send_signal(signal.SIGTERM)
        out, err = process.communicate(timeout=120)
    finally:
        process.kill()
    out, err = out.decode(), err.decode()
    assert process.returncode == 143 and "terminated (SIGTERM)" in err
    assert "Traceback" not in err
    kept = int(err.split("keeps ")[1].split()[0])  # what the dataset kept, on stderr
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(datasets))
    assert kept >= 1 and load_dataset("long-v0").total_episodes == kept
