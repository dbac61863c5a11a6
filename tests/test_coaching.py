"""Coaching: the agent asks for help, a teacher takes over and hands back, PSL learns on line."""

import json
import os
import signal

import gymnasium as gym
import numpy as np
import pytest
from helpers import FAKE_ID
from hypothesis import given, settings
from hypothesis import strategies as st

from psl_gym.agents.encoding import EPISODE_START
from psl_gym.agents.familiarity import decayed, forward_score
from psl_gym.agents.psl_agent import STOP, EnvMemory, PSLAgent
from psl_gym.agents.teachers import make_teacher
from psl_gym.cli import main
from psl_gym.data.datasets import load_dataset
from psl_gym.data.episodes import DeferredInterrupts, run_episode
from psl_gym.envs.commands import COMMANDS
from psl_gym.envs.registration import make_env
from psl_gym.errors import FileFormatError, InputError
from psl_gym.experiments import coaching
from psl_gym.experiments.coaching import KeyboardCoach, ScriptedCoach, coach_agent, coach_episode
from psl_gym.experiments.evaluation import evaluate_policy_on_env
from psl_gym.learners import PSL

LOAD = "KheperaLoad-v0"
FAR, NEAR = (0,) * 8, (1,) * 8


def tiny_agent(**options):
    agent = PSLAgent(**options)
    agent.fit([[FAR, (5, 5), FAR, (5, 5), NEAR, (0, 0), NEAR]])
    return agent


@pytest.fixture(scope="module")
def load_agent_file(tmp_path_factory):
    """A Task 1 PSL agent trained on one teacher demonstration."""
    env = make_env(LOAD)
    recorder = run_episode(env, make_teacher(env), seed=0)
    agent = PSLAgent(
        max_speed=env.unwrapped.max_speed,
        env_ids=[LOAD],
        observation_space=env.observation_space,
        action_space=env.action_space,
    )
    agent.fit(
        [
            agent.encoder.episode_events(
                np.stack(recorder.observations), np.stack(recorder.actions), agent.max_speed
            )
        ]
    )
    env.close()
    path = tmp_path_factory.mktemp("agents") / "load.agent.json.gz"
    agent.save(path)
    return path


def test_familiarity_is_the_decaying_forward_score():
    psl = PSL()
    psl.learn([FAR, (5, 5), NEAR])
    assert forward_score(psl, [FAR, (5, 5)], NEAR) == 1.0
    assert forward_score(psl, [FAR, (5, 5)], FAR) == 0.0
    assert decayed(1.0, 0.0, 4.0) == 0.75


def test_agent_asks_for_help_and_stops_where_the_observations_are_unfamiliar():
    agent = tiny_agent(help_threshold=0.5, help_tau=2.0)
    memory = EnvMemory()
    strange = np.full(8, 1000.0)  # every sensor close: never seen after (5, 5)
    action, memory = agent.act(memory, np.zeros(8))
    assert action == (5, 5) and memory.familiarity == 1.0 and not memory.needs_help
    action, memory = agent.act(memory, strange)
    assert memory.familiarity == 0.5 and not memory.needs_help  # one miss: 1 - 1/2
    action, memory = agent.act(memory, strange)
    assert memory.needs_help and action == STOP and agent.help_requests == 1
    agent.act(memory, strange)
    assert agent.help_requests == 1  # asking on: one request


def test_without_a_threshold_the_agent_never_asks():
    agent = tiny_agent()
    memory = EnvMemory()
    for _ in range(10):
        _, memory = agent.act(memory, np.full(8, 1000.0))
    assert not memory.needs_help and agent.help_requests == 0 and memory.familiarity < 0.5


def test_help_settings_survive_a_file_and_bad_ones_are_refused(tmp_path):
    path = tmp_path / "a.json"
    tiny_agent(help_threshold=0.3, help_tau=5.0).save(path)
    loaded = PSLAgent.load(path)
    assert (loaded.help_threshold, loaded.help_tau) == (0.3, 5.0)
    document = json.loads(path.read_text())
    document["help"]["threshold"] = "high"
    path.write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match="help threshold"):
        PSLAgent.load(path)
    with pytest.raises(ValueError, match="help_threshold"):
        PSLAgent(help_threshold=1.5)


def test_learn_stages_learns_in_context_at_the_cost_of_learn():
    agent = tiny_agent()
    context = [FAR, (5, 5)] * 50 + [FAR]
    taught = [(2, 2), NEAR, (0, 0), NEAR]
    assert agent.library.predict([FAR, (2, 2)]) != NEAR
    trace = agent.learn_stages(context, taught)
    assert trace.events <= agent._history_cap + len(taught) + 2  # not the whole context
    assert agent.library.predict([FAR, (2, 2)]) == NEAR
    assert NEAR in agent.observations_after[(2, 2)]
    assert agent.training["online_events"] == 4


def test_a_takeover_with_an_unhashable_event_changes_nothing():
    agent = tiny_agent()
    size, after = len(agent.library), {k: set(v) for k, v in agent.observations_after.items()}
    with pytest.raises(TypeError, match="not hashable"):
        agent.learn_stages([FAR], [(7, 7), [0] * 8])
    assert len(agent.library) == size and agent.observations_after == after


def test_scripted_coaching_takes_over_hands_back_and_learns(load_agent_file, datasets_path):
    agent = PSLAgent.load(load_agent_file)
    size = len(agent.library)
    agent.set_help(0.2)
    env = make_env(LOAD)
    episode = coach_episode(env, agent, ScriptedCoach(env), seed=500_001, hand_back_above=0.5)
    env.close()
    assert episode.takeovers and episode.teacher_stages > 0 and episode.agent_stages > 0
    drivers = episode.recorder.infos
    assert {info["driver"] for info in drivers} == {"agent", "teacher"}
    assert sum(info["driver"] == "teacher" for info in drivers[1:]) == episode.teacher_stages
    assert len(agent.library) > size
    assert sum(t.learned_events for t in episode.takeovers) == 2 * episode.teacher_stages


class AlwaysTeacher:
    """A coach that takes over at once and never hands back."""

    name, quit = "always", False

    def __init__(self, env, interrupt_at=None, interrupts=None):
        self.teacher = ScriptedCoach(env)
        self.interrupt_at, self.interrupts, self.stages = interrupt_at, interrupts, 0

    def begin_episode(self):
        pass

    def wants_control(self, info):
        return True

    def take_over(self):
        self.teacher.take_over()

    def watch(self, observation, action):
        self.teacher.watch(observation, action)

    def act(self, observation):
        self.stages += 1
        if self.stages == self.interrupt_at:
            self.interrupts.interrupted = True
        return self.teacher.act(observation)

    def holds(self):
        return True

    def hand_back(self):
        pass

    def show(self, driver, familiarity):
        pass

    def wait(self):
        pass


def test_a_teacher_that_never_hands_back_is_ended_by_the_time_limit_and_kept(load_agent_file):
    agent = PSLAgent.load(load_agent_file)
    size = len(agent.library)
    env = make_env(LOAD, max_episode_steps=120)
    episode = coach_episode(env, agent, AlwaysTeacher(env), seed=500_002, hand_back_above=0.5)
    env.close()
    assert [t.stage for t in episode.takeovers] == [0]  # from the first stage
    assert episode.teacher_stages == len(episode.recorder) and episode.agent_stages == 0
    assert episode.takeovers[0].learned_events == 2 * episode.teacher_stages
    assert len(agent.library) > size


def test_an_interrupt_ends_the_episode_without_learning_the_running_takeover(load_agent_file):
    agent = PSLAgent.load(load_agent_file)
    size = len(agent.library)
    env = make_env(LOAD)
    interrupts = DeferredInterrupts()
    coach = AlwaysTeacher(env, interrupt_at=30, interrupts=interrupts)
    episode = coach_episode(
        env, agent, coach, seed=500_003, hand_back_above=0.5, interrupts=interrupts
    )
    env.close()
    assert episode.interrupted and len(episode.recorder) == 30
    assert episode.recorder.truncations[-1] and len(agent.library) == size


def test_ctrl_c_keeps_the_agent_file_and_the_dataset(
    load_agent_file, datasets_path, tmp_path, monkeypatch
):
    out = tmp_path / "coached.json.gz"
    act = ScriptedCoach.act
    calls = []

    def act_then_interrupt(self, observation):
        calls.append(1)
        if len(calls) == 15:
            os.kill(os.getpid(), signal.SIGINT)
        return act(self, observation)

    monkeypatch.setattr(ScriptedCoach, "act", act_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        coach_agent(LOAD, load_agent_file, out, episodes=20, seed=500_000, dataset_id="coached-v0")
    coached = PSLAgent.load(out)
    assert coached.help_threshold == coaching.DEFAULT_HELP_THRESHOLD
    dataset = load_dataset("coached-v0")
    assert 1 <= dataset.total_episodes < 20
    last = dataset[dataset.total_episodes - 1]
    assert last.truncations[-1]
    assert b"teacher" in list(last.infos["driver"])  # h5py gives the strings as bytes


class QuittingCoach(AlwaysTeacher):
    """The keyboard coach of a person who drives from the first stage and presses escape."""

    name = "keyboard"

    def __init__(self, env, quit_at=30):
        super().__init__(env)
        self.quit_at = quit_at

    def act(self, observation):
        action = super().act(observation)
        self.quit = self.stages == self.quit_at
        return action


def test_escape_ends_a_keyboard_session_normally_and_an_overwrite_is_kept(
    load_agent_file, datasets_path, tmp_path, monkeypatch
):
    out = tmp_path / "coached.json.gz"
    coach_agent(LOAD, load_agent_file, out, episodes=1, seed=500_000, dataset_id="c-v0")
    monkeypatch.setattr(coaching, "KeyboardCoach", QuittingCoach)
    report = coach_agent(
        LOAD, load_agent_file, out, episodes=3, teacher="keyboard", seed=500_001,
        dataset_id="c-v0", overwrite=True,
    )  # fmt: skip
    assert report["episodes"] == 1 and not report["interrupted"]
    dataset = load_dataset("c-v0")  # the session replaced the old dataset
    assert dataset.total_episodes == 1 and dataset.total_steps == 30
    assert dataset[0].truncations[-1]
    # what the person drove up to the escape is learned
    assert PSLAgent.load(out).training["online_events"] == 2 * 30


def test_an_unwritable_out_fails_before_any_coaching(
    load_agent_file, datasets_path, tmp_path, monkeypatch
):
    played = []
    monkeypatch.setattr(coaching, "coach_episode", lambda *a, **k: played.append(1))
    folder = tmp_path / "a-folder"
    folder.mkdir()
    with pytest.raises(OSError, match="folder"):
        coach_agent(LOAD, load_agent_file, folder, dataset_id="c-v0")
    assert not played and not any(datasets_path.rglob("*"))


def test_a_run_refused_for_its_dataset_leaves_out_as_it_was(
    load_agent_file, datasets_path, tmp_path
):
    out = tmp_path / "earlier.json"
    coach_agent(LOAD, load_agent_file, out, episodes=1, seed=500_000, dataset_id="c-v0")
    before = out.read_bytes()
    with pytest.raises(InputError, match="already exists"):  # no --overwrite
        coach_agent(LOAD, load_agent_file, out, episodes=1, seed=500_001, dataset_id="c-v0")
    assert out.read_bytes() == before and load_dataset("c-v0").total_episodes == 1


def test_a_save_that_fails_after_an_episode_still_closes_the_dataset(
    load_agent_file, datasets_path, tmp_path, monkeypatch
):
    out = tmp_path / "x.json"
    coach_agent(LOAD, load_agent_file, out, episodes=1, seed=500_000, dataset_id="c-v0")
    save, saves = PSLAgent.save, []

    def save_once(self, path):
        saves.append(1)
        if len(saves) > 1:
            raise OSError("disk full")
        save(self, path)

    monkeypatch.setattr(PSLAgent, "save", save_once)
    with pytest.raises(OSError, match="disk full"):
        coach_agent(LOAD, load_agent_file, out, episodes=2, dataset_id="c-v0", overwrite=True)
    assert not [p for p in datasets_path.rglob("*") if ".partial" in p.name]
    assert load_dataset("c-v0").total_episodes == 1  # the old dataset, as it was


def test_an_agent_of_another_env_is_refused(load_agent_file, tmp_path):
    with pytest.raises(InputError, match="trained on"):
        coach_agent("KheperaCorridor-v0", load_agent_file, tmp_path / "x.json")
    assert not (tmp_path / "x.json").exists()


def test_the_refusals_advice_any_env_coaches_on_another_env(load_agent_file, tmp_path, capsys):
    argv = ["coach", "KheperaCorridor-v0", "--agent", str(load_agent_file)]
    assert main([*argv, "--out", str(tmp_path / "x.json")]) == 2
    assert "pass --any-env" in capsys.readouterr().err
    out = tmp_path / "y.json"
    assert main([*argv, "--out", str(out), "--any-env", "--max-takeover", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["env_id"] == "KheperaCorridor-v0" and out.exists()


@pytest.mark.parametrize("threshold", ["2", "-0.1", "nan"])
def test_a_help_threshold_outside_0_to_1_is_refused_by_its_flags_name(
    load_agent_file, tmp_path, capsys, threshold
):
    argv = ["coach", LOAD, "--agent", str(load_agent_file), "--out", str(tmp_path / "x.json")]
    assert main([*argv, "--help-threshold", threshold]) == 2
    assert "--help-threshold must be from 0 to 1" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_cli_coach_json_and_evaluate_report_help(load_agent_file, datasets_path, tmp_path, capsys):
    out = tmp_path / "coached.json.gz"
    argv = ["coach", LOAD, "--agent", str(load_agent_file), "--out", str(out), "--json"]
    assert main([*argv, "--episodes", "2", "--seed", "500000", "--dataset", "c-v0"]) == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    for key in ("episodes", "takeovers", "teacher_seconds", "agent_seconds", "successes"):
        assert key in report
    assert report["episodes"] == 2 and load_dataset("c-v0").total_episodes == 2
    assert report["tested"] and "untested" not in captured.err
    corrections = report["corrections"]
    assert sum(corrections.values()) >= report["takeovers"] > 0 and corrections["contradicted"]
    assert PSLAgent.load(out).training["corrections"] == corrections  # the first run's
    evaluation = evaluate_policy_on_env(LOAD, str(load_agent_file), 1, seed=500_010)
    assert evaluation["help_requests"] == 0  # the original agent never asks
    asking = PSLAgent.load(load_agent_file)
    asking.set_help(0.3)
    evaluation = evaluate_policy_on_env(LOAD, asking, 2, seed=500_010)
    assert evaluation["help_requests"] >= 1
    assert sum(evaluation["help_phases"].values()) == evaluation["help_requests"]


def test_cli_coach_defaults_to_the_protocols_coaching_seeds_not_evaluates_layouts(
    load_agent_file, tmp_path, capsys
):
    """Coached by default on the layouts ``evaluate`` then plays, an agent was tested where it
    had been taught."""
    from psl_gym.cli.common import default_seed
    from psl_gym.experiments import protocol

    argv = ["coach", LOAD, "--agent", str(load_agent_file), "--out", str(tmp_path / "o.json")]
    assert main([*argv, "--json"]) == 0
    (episode,) = json.loads(capsys.readouterr().out)["per_episode"]
    seeds = protocol.demonstration_seeds(LOAD, 0, protocol.COACHING_SEEDS_FROM + 1)
    assert episode["seed"] == seeds[protocol.COACHING_SEEDS_FROM] != default_seed(LOAD)
    report = coach_agent(LOAD, load_agent_file, tmp_path / "api.json", episodes=2)
    assert [e["seed"] for e in report["per_episode"]] == list(protocol.coaching_seeds(LOAD, 0, 2))


def test_coaching_an_agent_without_demonstrations_says_its_takeovers_go_untested(
    load_agent_file, tmp_path, capsys
):
    agent = PSLAgent.load(load_agent_file)
    agent.demonstrations = []  # as an agent file written before version 4
    agent.save(tmp_path / "old.json")
    argv = ["coach", LOAD, "--agent", str(tmp_path / "old.json"), "--out", str(tmp_path / "o.json")]
    assert main([*argv, "--seed", "500000", "--json"]) == 0
    captured = capsys.readouterr()
    assert not json.loads(captured.out)["tested"]
    assert "learned untested" in captured.err


pygame = pytest.importorskip("pygame", reason="pygame is not installed")
_POSTED: list = []


def post(kind, *keys):
    for key in keys:
        event = pygame.event.Event(kind, key=key)
        _POSTED.append(event)
        pygame.event.post(event)


def test_keyboard_tab_takes_over_and_releasing_it_hands_back(datasets_path):
    env = gym.make(FAKE_ID, render_mode="rgb_array")
    env.reset(seed=0)
    coach = KeyboardCoach(env)
    pygame.event.clear()
    try:
        assert not coach.wants_control({})
        post(pygame.KEYDOWN, pygame.K_TAB, pygame.K_UP)
        assert coach.wants_control({})
        np.testing.assert_allclose(coach.act(np.zeros(8)), [1.0, 1.0])
        coach.show("teacher", 0.25)
        assert "familiarity 0.25" in coach.caption and "teacher drives" in coach.caption
        assert coach.holds()
        coach.take_over()  # the keys pressed with tab held stay latched
        np.testing.assert_allclose(coach.act(np.zeros(8)), [1.0, 1.0])
        post(pygame.KEYUP, pygame.K_TAB)
        assert coach.holds() is False
        post(pygame.KEYDOWN, pygame.K_LEFT, pygame.K_TAB)  # the key just before tab, one stage
        assert coach.wants_control({})
        coach.take_over()
        np.testing.assert_allclose(coach.act(np.zeros(8)), COMMANDS["turn left"])
        post(pygame.KEYUP, pygame.K_TAB)
        assert coach.holds() is False
        coach.take_over()  # the agent asks with tab up: the robot stops until a key is pressed
        np.testing.assert_allclose(coach.act(np.zeros(8)), [0.0, 0.0])
        post(pygame.KEYDOWN, pygame.K_ESCAPE)
        coach.wants_control({})
        assert coach.quit
    finally:
        pygame.display.quit()


def test_the_keyboard_coachs_window_answers_at_the_placement_prompt_and_escape_ends(
    load_agent_file, tmp_path, monkeypatch
):
    """While the terminal's prompt waited for Enter, the window read no events: the desktop
    took it for hung, and an escape pressed there ended nothing until after Enter."""
    waits = []
    made = []
    monkeypatch.setattr(
        coaching, "KeyboardCoach", lambda env: made.append(KeyboardCoach(env)) or made[-1]
    )

    def person_at_the_prompt(env, index, check):
        for stage in range(100):  # the prompt's polling: check() every quarter second
            check()
            waits.append(stage)
            if stage == 2:
                post(pygame.KEYDOWN, pygame.K_ESCAPE)  # escape in the coach's window
        raise AssertionError("escape in the window did not end the wait")

    pygame.display.init()
    pygame.event.clear()
    out = tmp_path / "coached.json.gz"
    try:
        report = coach_agent(
            LOAD, load_agent_file, out, episodes=2, teacher="keyboard", seed=500_004,
            before_episode=person_at_the_prompt,
        )  # fmt: skip
        assert made[0].quit and not pygame.event.peek(pygame.KEYDOWN)  # the window was read
    finally:
        pygame.display.quit()
    assert waits == [0, 1, 2] and report["episodes"] == 0 and not report["interrupted"]
    assert PSLAgent.load(out).training == PSLAgent.load(load_agent_file).training


def test_keyboard_coaching_episode_records_the_drivers(datasets_path):
    env = gym.make(FAKE_ID, render_mode="rgb_array")
    agent = tiny_agent(max_speed=20)
    coach = KeyboardCoach(env)
    pygame.event.clear()
    post(pygame.KEYDOWN, pygame.K_TAB, pygame.K_UP)  # held from the first stage
    try:
        episode = coach_episode(env, agent, coach, seed=1, hand_back_above=0.5)
    finally:
        pygame.display.quit()
    assert episode.takeovers[0].stage == 0 and episode.teacher_stages == len(episode.recorder)
    assert all(info["driver"] == "teacher" for info in episode.recorder.infos[1:])


def test_keyboard_coaching_drives_the_real_robots_env_through_a_pty(
    load_agent_file, datasets_path, tmp_path
):
    """``coach KheperaSerial-v0 --teacher keyboard``: nothing in it needs the simulator. The
    person holds tab and forward from the first stage; the robot's wheels get the key's speeds,
    the agent learns the stages, the dataset records them, and the robot is left stopped."""
    from psl_gym.envs.hardware.virtual_robot import VirtualRobot, make_world

    world, backing_env = make_world(LOAD, seed=0)
    out = tmp_path / "coached.json.gz"
    pygame.display.init()  # the coach's window: the events below wait in its queue
    pygame.event.clear()
    post(pygame.KEYDOWN, pygame.K_TAB, pygame.K_UP)
    try:
        with VirtualRobot(world) as robot:
            report = coach_agent(
                "KheperaSerial-v0",
                load_agent_file,
                out,
                teacher="keyboard",
                dataset_id="coach/serial-v0",
                env_kwargs={"port": robot.port, "max_episode_steps": 8},
            )
            requests = list(robot.requests)
            # the scripted teacher needs the simulator: refused, and out is left as it was
            with pytest.raises(InputError, match="no scripted teacher for KheperaSerial-v0"):
                kwargs = {"port": robot.port}
                coach_agent("KheperaSerial-v0", load_agent_file, out, env_kwargs=kwargs)
    finally:
        pygame.display.quit()
        backing_env.close()
    assert report["takeovers"] == 1 and report["teacher_seconds"] == pytest.approx(0.8)
    assert b"D,20,20" in requests and requests[-1] == b"D,0,0"  # forward, then stopped
    coached, before = PSLAgent.load(out), PSLAgent.load(load_agent_file)
    assert len(coached.library) > len(before.library)
    assert load_dataset("coach/serial-v0").total_steps == 8


@pytest.mark.parametrize("env_id", ["KheperaUnload-v0", "KheperaDelivery-v0"])
def test_a_takeover_continues_the_teachers_plan_from_what_it_watched(env_id):
    """Taken over during the push, the teacher goes on from there; begun afresh, its Task 4
    plan would look for the cylinder to load and never finish."""
    env = make_env(env_id)
    driver = make_teacher(env)  # drives as the agent would, the coach watching
    coach = ScriptedCoach(env, deterministic=True)
    observation, info = env.reset(seed=500_004)
    coach.begin_episode()
    watched = 0
    while info["phase"] != "push" or watched < 5:
        action, _ = driver.predict(observation, deterministic=True)
        coach.watch(observation, action)
        observation, _, _, _, info = env.step(action)
        watched += info["phase"] == "push"
    coach.take_over()
    stages, terminated = 0, False
    while not terminated and stages < 200:  # the teacher itself needs about 60 stages here
        observation, _, terminated, _, info = env.step(coach.act(observation))
        stages += 1
    env.close()
    assert info["is_success"] and stages < 150


def first_step_in_and_contact(foresight_s: float) -> tuple[int | None, int | None]:
    """Drive Task 2's robot into the right wall on "turn right" (then "forward"), the coach
    watching: the first stage it wants control and the first stage in wall contact."""
    env = make_env("KheperaCorridor-v0")
    coach = ScriptedCoach(env, deterministic=True, foresight_s=foresight_s)
    observation, info = env.reset(seed=500_000)
    coach.begin_episode()
    assert not coach.teacher.heading_for_wall(1.0, 5.0)  # nothing seen yet
    wants = contact = None
    for stage in range(60):
        if wants is None and coach.wants_control(info):
            wants = stage
        action = np.array(COMMANDS["turn right" if stage < 6 else "forward"], np.float32)
        coach.watch(observation, action)
        observation, _, terminated, truncated, info = env.step(action)
        if contact is None and info["collision"]:
            contact = stage
        if wants is not None and contact is not None:
            break
    env.close()
    return wants, contact


def test_with_foresight_the_coach_steps_in_before_the_crash_and_without_it_after():
    wants, contact = first_step_in_and_contact(0.5)
    assert contact is not None and wants is not None and wants <= contact
    late, contact_again = first_step_in_and_contact(0.0)
    assert contact_again == contact and late >= contact + 4  # 0.5 s of scraping


@pytest.mark.parametrize("foresight_s", [-1.0, float("nan"), float("inf")])
def test_a_bad_foresight_is_a_clear_error(foresight_s):
    with pytest.raises(ValueError, match="foresight"):
        ScriptedCoach(make_env("KheperaCorridor-v0"), foresight_s=foresight_s)


OBSERVATION_EVENTS = st.sampled_from([(level,) * 8 for level in range(3)])
ACTION_EVENTS = st.sampled_from([(speed, speed) for speed in range(1, 4)])
STAGES = st.lists(st.tuples(OBSERVATION_EVENTS, ACTION_EVENTS), min_size=2, max_size=6)


@settings(max_examples=300)
@given(demonstrations=st.lists(STAGES, min_size=1, max_size=3), context=STAGES,
       last=OBSERVATION_EVENTS, taught=st.lists(ACTION_EVENTS | OBSERVATION_EVENTS, min_size=1,
                                                max_size=4))  # fmt: skip
def test_learn_stages_learns_what_learning_over_the_whole_context_learns(
    demonstrations, context, last, taught
):
    """learn_stages reads only the context the library can use: its longest body and one
    more event, for the new hypothesis one event longer than the longest match."""
    library = PSL()
    for stages in demonstrations:
        library.learn([EPISODE_START, *(event for stage in stages for event in stage)])
    whole = [EPISODE_START, *(event for stage in context for event in stage), last]
    agent = PSLAgent(PSL.from_dict(library.to_dict()))
    agent.learn_stages(whole[1:], taught)
    library.learn([*whole, *taught], start=len(whole), specific=True)
    assert sorted(map(str, agent.library.hypotheses())) == sorted(map(str, library.hypotheses()))
