"""The coaching experiment at a tiny scale: its arms, its teacher time, its seeds."""

import json
from dataclasses import replace

import pytest

from psl_gym.envs.khepera import STAGE_DURATION_S
from psl_gym.errors import InputError
from psl_gym.experiments import benchmark, coaching_study, protocol
from psl_gym.experiments.coaching_study import (
    DEMONSTRATIONS,
    ROBOT_GATED,
    TEACHER_GATED,
    StudyJob,
)

LOAD = protocol.LOAD
EPISODES = (1, 2)
SCALE = replace(
    protocol.QUICK_SCALE,
    coaching_runs=1,
    coaching_episodes=EPISODES,
    coaching_rollouts=2,
    coaching_paper_point=True,
)


@pytest.fixture(scope="module")
def traced(tmp_path_factory):
    """A tiny study of Task 1, with the seeds of every coaching episode and the agents' help
    setting at every rollout recorded."""
    seeds, help_at_play, episodes = [], [], []
    coach_episode, play = coaching_study.coach_episode, benchmark.play

    def traced_coach_episode(env, agent, coach, *, seed, **options):
        seeds.append(seed)
        episode = coach_episode(env, agent, coach, seed=seed, **options)
        episodes.append((agent.help_threshold, episode))
        return episode

    def traced_play(env, policy, seed):
        help_at_play.append(policy.help_threshold)
        return play(env, policy, seed)

    out = tmp_path_factory.mktemp("coaching")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(coaching_study, "coach_episode", traced_coach_episode)
        patch.setattr(benchmark, "play", traced_play)
        summary = coaching_study.study(out, env_ids=[LOAD], scale=SCALE, workers=1)
    return summary, seeds, help_at_play, episodes, out


def rows(summary, arm):
    return sorted((r for r in summary["points"] if r["arm"] == arm), key=lambda r: r["index"])


def test_the_study_gives_every_arm_from_the_same_start(traced):
    summary, *_, out = traced
    demos, robot, teacher = (rows(summary, arm) for arm in coaching_study.ARMS)
    assert [r["coaching_episodes"] for r in robot] == [0, *EPISODES]
    assert [r["coaching_episodes"] for r in teacher] == [0, *EPISODES]
    assert len(demos) == len(EPISODES) + 2  # the start, one per point, the paper's minutes
    assert robot[0]["clean_success_rate"] == demos[0]["clean_success_rate"]
    assert all(r["demonstrations"] == 3 for r in robot + teacher)
    assert all(r["rollouts"] == 2 for r in summary["points"])
    assert json.loads((out / "coaching.json").read_text())["layouts"] == "test"
    assert (out / "coaching.png").stat().st_size > 0
    assert "| Task 1 | robot-gated |" in coaching_study.table(summary)
    assert set(summary["targets"][LOAD]) >= {"within_paper_minutes", "equal_time", "attention"}


def test_teacher_seconds_are_the_demonstrations_and_the_takeovers(traced):
    summary, _, _, episodes, _ = traced
    seeds = protocol.demonstration_seeds(LOAD, 0, 3)
    start_s = sum(len(e) for e in benchmark.demonstrations([(LOAD, seeds)]).episodes)
    start_s *= STAGE_DURATION_S
    robot_episodes = [e for threshold, e in episodes if threshold is not None]
    teacher_episodes = [e for threshold, e in episodes if threshold is None]
    for arm, played in ((ROBOT_GATED, robot_episodes), (TEACHER_GATED, teacher_episodes)):
        last = rows(summary, arm)[-1]
        driven = sum(e.teacher_stages for e in played) * STAGE_DURATION_S
        assert last["driven_s"] == pytest.approx(driven)
        assert last["teacher_min"] == pytest.approx((start_s + driven) / 60)
        assert last["takeovers"] == sum(len(e.takeovers) for e in played)
    watched = sum(len(e.recorder) for e in teacher_episodes) * STAGE_DURATION_S
    assert rows(summary, TEACHER_GATED)[-1]["watched_s"] == pytest.approx(watched)
    for demos_point, robot_point in zip(
        rows(summary, DEMONSTRATIONS)[1:], rows(summary, ROBOT_GATED)[1:], strict=False
    ):  # equal teacher time: the fewest demonstrations that take the coaching's
        assert demos_point["teacher_min"] >= robot_point["teacher_min"]


def test_robot_gated_takeovers_are_only_those_asked_for_and_watched_is_what_was_driven(
    traced, monkeypatch
):
    """The robot-gated coach also stepped in at will, so it watched every stage, while the
    study counted only the stages it drove as its attention."""
    summary, _, _, episodes, _ = traced
    robot_episodes = [e for threshold, e in episodes if threshold is not None]
    assert all(t.reason == coaching_study.AGENT for e in robot_episodes for t in e.takeovers)
    last = rows(summary, ROBOT_GATED)[-1]
    assert last["asked"] == last["takeovers"]
    assert last["watched_s"] == pytest.approx(last["driven_s"])
    made = []  # the coach each arm gets: the tiny study above need not have met a wall
    real = coaching_study.ScriptedCoach
    monkeypatch.setattr(
        coaching_study, "ScriptedCoach", lambda env, **kw: made.append(kw) or real(env, **kw)
    )
    job = coaching_study.plan([LOAD], runs=1, episodes=(1,), rollouts=1)[0]
    coaching_study.run_study_job(job)
    assert [kw["steps_in"] for kw in made] == [False, True]  # robot-gated, teacher-gated


def test_a_coach_that_does_not_step_in_leaves_a_robot_against_a_wall_to_ask():
    from psl_gym.envs.registration import make_env
    from psl_gym.experiments.coaching import ScriptedCoach

    env = make_env(LOAD)
    env.reset(seed=0)
    info = {"pose": (0.0, 0.0, 0.0), "collision": True}
    watching, called = ScriptedCoach(env), ScriptedCoach(env, steps_in=False)
    assert any(watching.wants_control(info) for _ in range(20))
    assert not any(called.wants_control(info) for _ in range(20))
    env.close()


def test_teacher_gated_never_asks_and_every_rollout_has_help_off(traced):
    summary, _, help_at_play, episodes, _ = traced
    assert all(r["asked"] == 0 for r in rows(summary, TEACHER_GATED))
    assert help_at_play and all(threshold is None for threshold in help_at_play)
    assert {threshold for threshold, _ in episodes} == {
        None,
        coaching_study.Settings.help_threshold,
    }


def test_coaching_episodes_are_on_unused_demonstration_seeds_only(traced):
    _, seeds, *_ = traced
    demonstration = protocol.demonstration_seeds(LOAD, 0, protocol.MAX_PER_SET)
    assert seeds == 2 * list(demonstration[500 : 500 + EPISODES[-1]])  # each arm, same seeds
    for kind in ("development", "test"):
        layouts = set(protocol.layout_seeds(LOAD, 0, protocol.MAX_PER_SET, kind=kind))
        assert not layouts & set(seeds)


def test_bad_points_are_refused():
    layouts = (1_000_000,)
    for episodes in ((), (2, 1), (0, 1), (600,)):
        with pytest.raises(InputError, match="coaching"):
            coaching_study.check_job(StudyJob(LOAD, 0, episodes, layouts))
    with pytest.raises(InputError, match="runs"):
        coaching_study.plan([LOAD], runs=0, episodes=(1,), rollouts=1)
