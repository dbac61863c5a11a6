"""The benchmark protocol and its runners: seed ranges, pooled metrics, executors, bad input."""

import json
import math
import os
import signal
import socket
import sys

import pytest
from hypothesis import given
from hypothesis import strategies as st

from psl_gym.agents.encoding import EventEncoder
from psl_gym.cli import main
from psl_gym.errors import InputError, interrupt_for
from psl_gym.experiments import benchmark as bench
from psl_gym.experiments import protocol

SMALL = {"sets": 2, "rollouts": 2}  # Task 3 runs are short: the whole plan takes seconds


def direct_wilson(k: int, n: int) -> tuple[float, float]:
    """The Wilson bounds as the two roots of |p - k/n| = z sqrt(p (1 - p) / n)."""
    z2, rate = bench.Z_95**2, k / n
    a = 1 + z2 / n
    b = -(2 * rate + z2 / n)
    c = rate * rate
    root = math.sqrt(max(b * b - 4 * a * c, 0.0))
    return ((-b - root) / (2 * a), (-b + root) / (2 * a))


@given(st.integers(1, 500).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_the_wilson_interval_solves_its_defining_equation(case):
    k, n = case
    low, high = bench.wilson_interval(k, n)
    expected = direct_wilson(k, n)
    assert low == pytest.approx(expected[0], abs=1e-9)
    assert high == pytest.approx(expected[1], abs=1e-9)
    assert 0.0 <= low <= k / n <= high <= 1.0


def test_the_seed_ranges_never_overlap_and_the_run_seed_moves_them():
    seen: dict[int, str] = {}
    for kind in ("demonstrations", "development", "test"):
        for env_id in protocol.TASKS:
            for set_index in (0, protocol.MAX_SETS - 1):
                for seed in protocol._seeds(kind, env_id, set_index, protocol.MAX_PER_SET, 0):
                    assert seen.setdefault(seed, kind) == kind
    shifted = protocol.layout_seeds(protocol.LOAD, 0, 1, run_seed=1)[0]
    assert shifted == protocol.layout_seeds(protocol.LOAD, 0, 1)[0] + protocol.RUN_STRIDE
    assert max(protocol.seed_ranges(protocol.MAX_RUN_SEED)["test"]) < 2**32
    with pytest.raises(ValueError, match="never demonstrations"):
        protocol.layout_seeds(protocol.LOAD, 0, 1, kind="demonstrations")


def test_task_4_learns_from_every_sub_task_and_one_demonstration_of_its_own():
    sources = dict(protocol.training_demonstrations(protocol.DELIVERY))
    assert list(sources) == list(protocol.TASKS)
    assert sources[protocol.DELIVERY] == 1
    jobs = bench.plan([protocol.DELIVERY, protocol.LOAD], ["psl"], sets=1, rollouts=1)
    delivery, load = jobs
    # the same set's Task 1 demonstrations, whichever task the agent is for
    assert (
        dict(delivery.demonstration_seeds)[protocol.LOAD]
        == dict(load.demonstration_seeds)[protocol.LOAD]
    )


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"env_ids": ["CartPole-v1"]}, "not a benchmark task"),
        ({"agents": ["nobody"]}, "unknown agent"),
        ({"agents": ["no_such_module_of_psl_gym:train"]}, "cannot import"),
        ({"agents": ["json:no_such_trainer"]}, "has no function 'no_such_trainer'"),
        ({"agents": ["json:__doc__"]}, "has no function"),
        ({"agents": ["_private:train"]}, "unknown agent"),
        ({"sets": 0}, "--sets must be from 1"),
        ({"rollouts": 100_000}, "--rollouts must be from 1"),
        ({"seed": -1}, "run's seed"),
        ({"seed": protocol.MAX_RUN_SEED + 1}, "run's seed"),
    ],
)
def test_bad_plans_are_clear_errors(kwargs, message, monkeypatch):
    monkeypatch.setattr(sys, "path", list(sys.path))  # a trainer's import may extend it
    arguments = {"env_ids": [protocol.UNLOAD], "agents": ["teacher"], "sets": 1, "rollouts": 1}
    arguments.update(kwargs)
    env_ids, agents = arguments.pop("env_ids"), arguments.pop("agents")
    with pytest.raises(InputError, match=message):
        bench.plan(env_ids, agents, **arguments)


def test_bc_is_seeded_differently_for_every_set_and_run_unless_told():
    """BC's weights and minibatches were drawn with seed 0 for every set and run seed."""
    seeds = {
        dict(job.options)["seed"]
        for run in (0, 1)
        for job in bench.plan(
            [protocol.LOAD, protocol.UNLOAD], ["bc"], sets=3, rollouts=1, seed=run
        )
    }
    assert len(seeds) == 2 * 2 * 3
    (job,) = bench.plan([protocol.LOAD], ["bc"], sets=1, rollouts=1, options={"bc": {"seed": 7}})
    assert dict(job.options)["seed"] == 7
    assert all(not job.options for job in bench.plan([protocol.LOAD], ["psl"], sets=2, rollouts=1))


def test_the_psl_trainer_takes_the_encoders_fields():
    """A development sweep measures an encoder exactly as the benchmark trains with it."""
    (job,) = bench.plan([protocol.LOAD], ["psl"], sets=1, rollouts=1)
    demos = bench.demonstrations(
        [(protocol.LOAD, dict(job.demonstration_seeds)[protocol.LOAD][:1])]
    )
    fields = {"medium_threshold": 170.0, "close_threshold": 400.0}
    agent = bench.TRAINED_AGENTS["psl"](demos, encoder=fields, max_passes=2)
    assert agent.encoder == EventEncoder(**fields) and agent.training["passes"] <= 2
    assert bench.TRAINED_AGENTS["psl"](demos, max_passes=1).encoder == EventEncoder()
    with pytest.raises(ValueError, match="thresholds"):
        bench.TRAINED_AGENTS["psl"](demos, encoder={"medium_threshold": 600.0})


@pytest.fixture(scope="module")
def one_worker():
    return bench.benchmark([protocol.UNLOAD], ["teacher", "psl"], workers=1, **SMALL)[0]


def test_the_summary_pools_every_rollout_with_intervals(one_worker):
    assert not one_worker["partial"]
    rows = {row["agent"]: row for row in one_worker["results"]}
    assert set(rows) == {"teacher", "psl"}
    for row in rows.values():
        assert row["rollouts"] == SMALL["sets"] * SMALL["rollouts"]
        assert row["sets"] == SMALL["sets"] and len(row["success_by_set"]) == SMALL["sets"]
        assert 0 <= row["clean_success_rate"] <= row["success_rate"] <= 1
        low, high = row["clean_ci95"]
        assert low <= row["clean_success_rate"] <= high
        assert row["contact_per_min"] >= 0
    assert rows["teacher"]["fallback_rate"] is None
    assert rows["psl"]["fallback_rate"] is not None


def test_the_same_seed_gives_the_same_json_with_two_workers(one_worker):
    two = bench.benchmark([protocol.UNLOAD], ["teacher", "psl"], workers=2, **SMALL)[0]
    assert json.dumps(two) == json.dumps(one_worker)


def test_a_local_ray_instance_gives_the_same_json(one_worker):
    pytest.importorskip("ray")
    on_ray = bench.benchmark([protocol.UNLOAD], ["teacher", "psl"], use_ray=True, **SMALL)[0]
    assert json.dumps(on_ray) == json.dumps(one_worker)


def test_a_ray_address_that_does_not_answer_is_a_clear_error_and_writes_nothing(tmp_path):
    pytest.importorskip("ray")
    with socket.socket() as probe:  # a loopback port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    out = tmp_path / "out"
    argv = ["benchmark", protocol.UNLOAD, "--agent", "teacher", "--sets", "1", "--rollouts", "1"]
    assert main([*argv, "--ray", f"127.0.0.1:{port}", "--out", str(out)]) == 2
    assert not out.exists()


def test_ray_auto_with_no_cluster_says_what_psl_gym_takes(monkeypatch, tmp_path, capsys):
    ray = pytest.importorskip("ray")

    def no_cluster(**options):  # what ray.init(address="auto") raises where none runs
        raise ConnectionError(
            "Could not find any running Ray instance. Please specify the one "
            "to connect to by setting `--address` flag"
        )

    monkeypatch.setattr(ray, "init", no_cluster)
    argv = ["benchmark", protocol.UNLOAD, "--agent", "teacher", "--sets", "1", "--rollouts", "1"]
    assert main([*argv, "--ray", "auto", "--no-progress"]) == 2
    assert "start one with `ray start --head`, or give --ray alone" in capsys.readouterr().err


def test_an_interrupted_run_keeps_what_finished_and_says_it_is_partial(monkeypatch, tmp_path):
    real_run_job = bench.run_job
    calls = []

    def interrupted_after_one(job):
        calls.append(job)
        if len(calls) > 1:
            raise KeyboardInterrupt
        return real_run_job(job)

    monkeypatch.setattr(bench, "run_job", interrupted_after_one)
    argv = ["benchmark", protocol.UNLOAD, "--agent", "teacher", "--sets", "3", "--rollouts", "1"]
    out = tmp_path / "out"
    assert main([*argv, "--workers", "1", "--out", str(out), "--json"]) == 130
    summary = json.loads((out / "results.json").read_text())
    assert summary["partial"] and summary["jobs_done"] == 1 and summary["jobs"] == 3
    assert summary["results"][0]["rollouts"] == 1
    assert (out / "rollouts.csv").read_text().count("\n") == 2  # header and the one rollout


def job_that_fails(job):
    """A worker's job (module level: the pool pickles it by name)."""
    if job == "stop":
        raise KeyboardInterrupt
    if job == "bad":
        raise ValueError("a job failed")
    return job


@pytest.mark.parametrize("failing", ["stop", "bad"])
def test_a_job_failing_in_a_worker_process_stops_the_run_with_its_own_error(failing):
    # the pool's processes are gone once it shuts down: this once raised AttributeError
    jobs = ["ok", failing, "ok"]
    kwargs = dict(workers=2, run=job_that_fails, cost=lambda job: 1)
    if failing == "bad":
        with pytest.raises(ValueError, match="a job failed"):
            bench.run_jobs(jobs, **kwargs)
        return
    results, interrupt = bench.run_jobs(jobs, **kwargs)
    assert isinstance(interrupt, KeyboardInterrupt) and set(results) <= {"ok"}


def test_the_cli_prints_one_json_object_and_writes_its_files(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["benchmark", protocol.UNLOAD, "--agent", "teacher", "--sets", "1", "--rollouts", "2"]
    assert main([*argv, "--workers", "1", "--json", "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    row = summary["results"][0]
    for key in (
        "env_id",
        "agent",
        "sets",
        "rollouts",
        "success_rate",
        "clean_success_rate",
        "success_ci95",
        "clean_ci95",
        "stuck_rate",
        "contact_per_min",
    ):
        assert key in row
    assert row["max_speeds"] == [20]  # the teacher's: the speed every rollout drove at
    assert summary["protocol"]["seed_ranges"]["test"][0] == protocol.SEED_RANGES["test"]
    assert {p.name for p in out.iterdir()} == {"results.json", "rollouts.csv", "benchmark.png"}


@pytest.mark.parametrize(
    ("signum", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGHUP, 129)]
)
def test_an_interrupt_before_any_set_finished_still_writes_a_consistent_partial_run(
    monkeypatch, tmp_path, signum, status
):
    def interrupted(job):
        raise interrupt_for(signum)

    monkeypatch.setattr(bench, "run_job", interrupted)
    out = tmp_path / "out"
    argv = ["benchmark", protocol.UNLOAD, "--agent", "teacher", "--sets", "2", "--rollouts", "1"]
    assert main([*argv, "--workers", "1", "--out", str(out)]) == status
    summary = json.loads((out / "results.json").read_text())
    assert summary["partial"] and summary["jobs_done"] == 0 and summary["results"] == []
    assert summary["terminated"] == (signum != signal.SIGINT)
    assert summary["signal"] == (None if signum == signal.SIGINT else signal.Signals(signum).name)
    assert (out / "benchmark.png").stat().st_size > 0


def test_ctrl_c_while_the_files_are_written_waits_until_all_three_are(monkeypatch, tmp_path):
    import signal

    from psl_gym.experiments import benchmark_files

    real, written = benchmark_files.write_bytes_atomic, []

    def write(path, data):
        if not written:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C as the first file is written
        written.append(path.name)
        real(path, data)

    monkeypatch.setattr(benchmark_files, "write_bytes_atomic", write)
    jobs = bench.plan([protocol.UNLOAD], ["teacher"], sets=1, rollouts=1)
    results, _ = bench.run_jobs(jobs, workers=1)
    summary = bench.summary_of(results, 1, layouts="test", seed=0, sets=1, rollouts=1)
    with pytest.raises(KeyboardInterrupt):
        benchmark_files.write_outputs(tmp_path, summary, results)
    assert written == ["rollouts.csv", "benchmark.png", "results.json"]


FORWARD_TRAINER = """
import numpy as np

seen = []


class Forward:
    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        return np.ones(np.shape(observation)[:-1] + (2,), dtype=np.float32) * 0.5, state


def train(demos, **options):
    seen.append((len(demos.episodes), sorted(options)))
    infos.update(key for episode in demos.episodes for info in episode.infos for key in info)
    return Forward()


infos = set()
"""


def test_a_trainer_of_your_own_learns_from_each_set_and_is_measured_as_any_agent(
    tmp_path, monkeypatch
):
    """``MODULE:FUNCTION`` from the working directory: trained on each set's demonstrations."""
    (tmp_path / "my_forward_learner.py").write_text(FORWARD_TRAINER)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    monkeypatch.delitem(sys.modules, "my_forward_learner", raising=False)
    agent = "my_forward_learner:train"
    jobs = bench.plan([protocol.LOAD], [agent], sets=2, rollouts=1)
    assert [job.set_index for job in jobs] == [0, 1] and all(j.demonstration_seeds for j in jobs)
    summary, results = bench.benchmark([protocol.LOAD], [agent], sets=2, rollouts=1, workers=1)
    (row,) = summary["results"]
    assert row["agent"] == agent and row["rollouts"] == 2 and row["sets"] == 2
    assert row["success_rate"] == 0  # it drives straight into the cylinder and on
    paper_scale = protocol.PAPER_SCALE.demonstrations[protocol.LOAD]
    assert sys.modules["my_forward_learner"].seen == [(paper_scale, [])] * 2
    assert sys.modules["my_forward_learner"].infos == set()  # no pose or phase to learn from
    assert row["max_speeds"] == [20]  # a policy without a max_speed drives at the env's default
    assert all(result.training["episodes"] == paper_scale for result in results)


def test_a_trainer_of_your_own_that_fails_is_a_clear_error(tmp_path, monkeypatch):
    """Its module's own error at import, or a trainer that returns no policy, named."""
    (tmp_path / "my_broken_learner.py").write_text("raise RuntimeError('no GPU here')\n")
    (tmp_path / "my_empty_learner.py").write_text("def train(demos):\n    return None\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    for name in ("my_broken_learner", "my_empty_learner"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    with pytest.raises(InputError, match="RuntimeError: no GPU here"):
        bench.plan([protocol.LOAD], ["my_broken_learner:train"], sets=1, rollouts=1)
    assert sys.path[-1] == str(tmp_path) and sys.path[0] != str(tmp_path)  # hides no package
    (job,) = bench.plan([protocol.LOAD], ["my_empty_learner:train"], sets=1, rollouts=1)
    with pytest.raises(InputError, match="returned NoneType for set 0, not a policy"):
        bench.run_job(job)


def test_an_agent_file_is_evaluated_as_it_is_on_set_0s_layouts(tmp_path):
    from psl_gym.agents import PSLAgent

    path = tmp_path / "agent.json.gz"
    PSLAgent().save(path)
    jobs = bench.plan([protocol.UNLOAD], [str(path), "teacher"], sets=3, rollouts=2)
    files = [job for job in jobs if job.agent == str(path)]
    assert len(files) == 1 and files[0].layout_seeds == tuple(
        protocol.layout_seeds(protocol.UNLOAD, 0, 2)
    )
    assert len([job for job in jobs if job.agent == "teacher"]) == 3


def job_that_kills_its_worker(job):
    """A worker's job that dies as an out-of-memory kill would end it."""
    if job == "die":
        os._exit(9)
    return job


def test_a_worker_that_dies_stops_the_run_and_keeps_the_finished_jobs():
    jobs = ["ok", "ok", "die"]  # the cost puts the two quick ones first
    results, stopped = bench.run_jobs(
        jobs, workers=2, run=job_that_kills_its_worker, cost=lambda job: job == "ok"
    )
    assert isinstance(stopped, bench.WorkerDied) and set(results) <= {"ok"}


def test_an_agent_file_for_another_task_and_a_file_as_out_are_refused_before_any_job(
    tmp_path, capsys, monkeypatch
):
    from psl_gym.agents import PSLAgent
    from psl_gym.learners import PSL

    agent = tmp_path / "load.json"
    PSLAgent(PSL(), env_ids=[protocol.LOAD]).save(agent)
    monkeypatch.setattr(bench, "run_job", lambda job: pytest.fail("a job ran"))
    argv = ["benchmark", protocol.LOAD, protocol.UNLOAD, "--agent", str(agent), "--workers", "1"]
    assert main(argv) == 2
    assert f"trained on ['{protocol.LOAD}'], not on {protocol.UNLOAD}" in capsys.readouterr().err
    taken = tmp_path / "taken"
    taken.write_text("")
    argv = ["benchmark", protocol.LOAD, "--agent", "teacher", "--out", str(taken)]
    assert main(argv) == 2 and "not a folder" in capsys.readouterr().err
