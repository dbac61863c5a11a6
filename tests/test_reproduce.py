"""psl-gym reproduce: a quick run writes the report, its figures and tables, inside --out only."""

import csv
import json
import os

import pytest

from psl_gym.cli import main
from psl_gym.experiments.protocol import QUICK_SCALE, TASKS, task_stem


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "results"
    before = os.environ.get("MINARI_DATASETS_PATH")
    status = main(["reproduce", "--quick", "--out", str(out), "--no-progress", "--no-bc"])
    assert os.environ.get("MINARI_DATASETS_PATH") == before  # restored
    return status, out


def test_a_quick_run_writes_the_report_figures_and_tables(quick_run):
    status, out = quick_run
    assert status == 0
    for name in (
        "report.md",
        "comparison.csv",
        "table1.csv",
        "comparison.png",
        "demonstrations.png",
        "benchmark.png",
        "benchmark.json",
        "coaching.png",
        "coaching.json",
    ):
        assert (out / name).stat().st_size > 0, name
    for stem in ("load", "corridor", "unload", "delivery"):
        assert (out / f"trajectory-{stem}.png").stat().st_size > 0
        assert (out / f"{stem}.agent.json.gz").is_file()
    datasets = out / "datasets" / "psl-gym" / "reproduce"
    assert sorted(p.name for p in datasets.iterdir() if p.is_dir()) == [
        "corridor-v0",
        "delivery-v0",
        "load-v0",
        "unload-v0",
    ]


def test_an_interrupted_run_replaces_the_old_report_with_a_note(tmp_path, monkeypatch):
    from psl_gym.experiments import reproduce

    out = tmp_path / "results"
    out.mkdir()
    (out / "report.md").write_text("# the report of an earlier run\n")

    def interrupted(run, progress):
        raise KeyboardInterrupt

    monkeypatch.setattr(reproduce, "record_demonstrations", interrupted)
    with pytest.raises(KeyboardInterrupt):
        reproduce.reproduce(out, scale=QUICK_SCALE, progress=False)
    assert (out / "report.md").read_text().startswith("# psl-gym reproduce: unfinished")


def test_table1_has_a_row_per_task_beside_the_paper(quick_run):
    _, out = quick_run
    with (out / "table1.csv").open() as stream:
        rows = list(csv.DictReader(stream))
    assert [row["env_id"] for row in rows] == list(TASKS)
    assert [row["paper_library_size"] for row in rows] == ["4049", "30517", "8797", "38029"]
    for row in rows:
        assert int(row["training_events"]) > 0 and int(row["library_size"]) > 0
        assert row["rollouts"] == str(QUICK_SCALE.rollouts)
        assert 0.0 <= float(row["clean_success_rate"]) <= float(row["success_rate"]) <= 1.0
    # Task 4 learns from every task's demonstrations, so from more events than any one task
    assert int(rows[3]["training_events"]) > max(int(row["training_events"]) for row in rows[:3])
    report = (out / "report.md").read_text()
    headings = ("## Table 1", "## Fig. 3", "## Success against demonstrations", "## Timings")
    for heading in (
        *headings,
        "## The benchmark: every agent, every set",
        "## Coaching against demonstrations",
    ):
        assert heading in report
    for task in ("| Task 1 |", "| Task 2 |", "| Task 3 |", "| Task 4 |"):
        assert task in report
    assert "](comparison.png)" in report and "](trajectory-delivery.png)" in report
    assert "](trajectory-delivery-contexts.png)" in report
    assert (out / "trajectory-delivery-contexts.png").stat().st_size > 0


def test_the_recognition_section_scores_the_two_layer_agent_of_set_0(quick_run):
    from psl_gym.agents.contexts import ContextAgent

    _, out = quick_run
    agent = ContextAgent.load(out / "delivery-contexts.agent.json.gz")
    assert len(agent.contexts) == 3 and agent.upper is not None
    section = (out / "report.md").read_text().split("## Recognition")[1].split("\n## ")[0]
    assert "| Task 4 (2) | all |" in section
    assert "| Recognized as it: online | offline |" in section  # and with hindsight
    for task in ("Task 1 (2, after 2 s)", "Task 2 (2, after 2 s)", "Task 3 (2, after 2 s)"):
        assert f"| {task} |" in section


def test_table1_is_the_benchmarks_set_0_and_the_saved_agent_is_its_agent(quick_run):
    from psl_gym.agents import PSLAgent

    _, out = quick_run
    with (out / "table1.csv").open() as stream:
        rows = {row["env_id"]: row for row in csv.DictReader(stream)}
    for env_id, row in rows.items():
        agent = PSLAgent.load(out / f"{task_stem(env_id)}.agent.json.gz")
        assert agent.statistics()["library_size"] == int(row["library_size"])


def test_every_agent_and_task_is_pooled_over_the_sets_on_test_layouts(quick_run):
    _, out = quick_run
    summary = json.loads((out / "benchmark.json").read_text())
    assert summary["protocol"]["layouts"] == "test"
    agents = {(row["env_id"], row["agent"]) for row in summary["results"]}
    two_layer = {(TASKS[3], "psl-contexts"), (TASKS[3], "psl-contexts-repeat")}
    paper = {(t, a) for t in TASKS for a in ("psl", "psl-repeat", "psl-stop", "teacher")}
    assert agents == paper | two_layer
    for row in summary["results"]:
        assert row["sets"] == QUICK_SCALE.demonstration_sets
        assert row["rollouts"] == QUICK_SCALE.demonstration_sets * QUICK_SCALE.rollouts


def test_the_agents_learn_with_the_runs_encoder(quick_run):
    from psl_gym.agents import PSLAgent
    from psl_gym.experiments.reproduce_sections import TrainingOptions

    _, out = quick_run
    agent = PSLAgent.load(out / "load.agent.json.gz")
    assert agent.encoder == TrainingOptions().encoder() and agent.encoder.hysteresis == 0.1
    assert "IR encoder hysteresis 0.1." in (out / "report.md").read_text()


def test_the_fig3_csv_holds_the_three_cases(quick_run):
    _, out = quick_run
    with (out / "comparison.csv").open() as stream:
        cases = {row["case"] for row in csv.DictReader(stream)}
    assert cases == {"Case 1 (Task 1 demos)", "Case 2 (Task 4 demo)", "Case 3 (sine)"}


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--rollouts", "0"], "--rollouts must be from 1 to 1000"),
        (["--rollouts", "1001"], "--rollouts must be from 1 to 1000"),
        (["--target-accuracy", "1.5"], "--target-accuracy must be in (0, 1]"),
        (["--max-passes", "0"], "--max-passes must be at least 1"),
        (["--hysteresis", "1.5"], "--hysteresis: hysteresis must be in [0, 1)"),
        (["--hysteresis", "0.5"], "keep the medium band below the close band"),
        (["--seed", "-1"], "--seed must be from 0"),
        (["--workers", "0"], "--workers must be at least 1"),
    ],
)
def test_bad_options_are_clear_errors(tmp_path, capsys, argv, message):
    assert main(["reproduce", "--quick", "--out", str(tmp_path), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # refused before the first step
