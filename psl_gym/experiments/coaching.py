"""Interactive correction: the agent drives, asks for help where its predictions fail, a teacher
takes over, and PSL learns the teacher's stages on line.

Each stage the PSL agent acts (:meth:`PSLAgent.act`); when it asks for help (its familiarity
below ``help_threshold``, or no action predicted for a while: ``EnvMemory.needs_help``), or when
the teacher steps in by itself, the teacher drives from that stage on. While it drives, the
agent follows along (:meth:`PSLAgent.observe`) and its familiarity with what it sees goes on;
the teacher hands back once the agent is familiar again (``hand_back_above``, after at least
``MIN_TAKEOVER_S``) or after ``max_takeover_s``. A keyboard teacher instead drives as long as it
holds the takeover key. At the hand-back the library learns the teacher's stages
(:meth:`PSLAgent.learn_stages`) in the context of the history before the takeover: one
``learn`` per takeover, never a retraining.

The teachers:

- :class:`ScriptedCoach`: the scripted teacher of the task
  (:func:`psl_gym.agents.teachers.make_teacher`), which watches the robot from above every
  stage and follows its plan as the robot goes (``Teacher.watch``), so a takeover continues
  from what it saw (the hands' work and the unloads so far), never afresh; it steps in by
  itself when it sees the robot against a wall for ``OFF_COURSE_S`` or standing still for
  ``TEACHER_STUCK_S``. With ``foresight_s`` it also steps in before a crash: where the robot,
  on its present key, would come within ``WALL_MARGIN_MM`` of a wall that soon (off by
  default: 0.5 s of foresight gave no gain on development layouts, ``docs/experiments.md``).
- :class:`KeyboardCoach`: a person at the keyboard (a pygame window). Holding ``TAKEOVER_KEY``
  (tab) takes over, the command keys of :mod:`psl_gym.envs.commands` drive, releasing tab hands
  back; escape ends the session. The caption shows who drives and the agent's familiarity.
  Nothing in it needs the simulator (``KheperaSerial-v0`` works).

Every coaching episode is recorded like any other (a Minari dataset via ``DatasetWriter``):
``infos["driver"][k + 1]`` says who drove step ``k`` ("agent" or "teacher"; ``[0]`` is
"agent", who starts; read back from the dataset as bytes, ``b"agent"``, as h5py gives every
string), so the teacher's stages can be replayed and learned again.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from psl_gym.agents.encoding import Event, action_event
from psl_gym.agents.loading import (
    SIMULATED_ENV_IDS,
    load_agent,
    make_env_and_policy,
)
from psl_gym.agents.psl_agent import EnvMemory, PSLAgent
from psl_gym.data.datasets import DatasetWriter, check_dataset_id
from psl_gym.data.episodes import BeforeEpisode, DeferredInterrupts, EpisodeRecorder
from psl_gym.envs.khepera import STAGE_DURATION_S, native_speeds, normalized_action
from psl_gym.errors import FileFormatError, InputError
from psl_gym.experiments import protocol
from psl_gym.experiments.evaluation import StuckDetector
from psl_gym.fileio import check_writable
from psl_gym.learners.evidence import OUTCOMES

DEFAULT_HELP_THRESHOLD = 0.2  # familiarity (0..1) below which the agent asks (Task 1 dev runs)
HAND_BACK_MARGIN = 0.3  # the teacher hands back once the familiarity is this far above it
MIN_TAKEOVER_S = 1.0  # a takeover lasts at least this long (no handing back and forth)
DEFAULT_MAX_TAKEOVER_S = 10.0  # then the teacher hands back whatever the familiarity
OFF_COURSE_S = 0.5  # the scripted teacher steps in when the robot scrapes a wall this long ...
TEACHER_STUCK_S = 5.0  # ... or stands still this long (the tasks' waits are shorter)
WALL_MARGIN_MM = 5.0  # with foresight: it steps in where the robot would come this near a wall
TAKEOVER_KEY = "tab"
AGENT, TEACHER = "agent", "teacher"


def _stages(seconds: float) -> int:
    return max(1, round(seconds / STAGE_DURATION_S))


class ScriptedCoach:
    """The task's scripted teacher as a coach: it takes over mid-episode and steps in itself."""

    name = "teacher"

    def __init__(
        self,
        env: Any,
        *,
        deterministic: bool = False,
        foresight_s: float = 0.0,
        steps_in: bool = True,
    ) -> None:
        from psl_gym.agents.teachers import make_teacher

        try:
            self.teacher = make_teacher(env)
        except ValueError as exc:  # not one of the simulated Khepera tasks
            raise InputError(str(exc)) from None
        self.deterministic = deterministic
        if not 0.0 <= foresight_s < float("inf"):  # also refuses NaN
            raise ValueError(f"foresight_s must be finite and >= 0, got {foresight_s!r}")
        self.foresight_s = float(foresight_s)  # 0: it steps in only once the robot scrapes
        # False: it comes only when the agent asks (robot-gated), watching nothing till then; its
        # plan still follows the robot (:meth:`watch`), as a person called sees where it is
        self.steps_in = steps_in
        self.quit = False
        self.begin_episode()

    def begin_episode(self) -> None:
        self.teacher.reset()
        self._watch()

    def _watch(self) -> None:
        self.stuck = StuckDetector(TEACHER_STUCK_S)
        self.scraping = 0

    def wants_control(self, info: dict) -> bool:
        """Whether, watching the agent drive, it steps in (the robot against a wall or stuck)."""
        if "pose" not in info or not self.steps_in:
            return False
        self.scraping = self.scraping + 1 if info.get("collision") else 0
        if self.foresight_s and self.teacher.heading_for_wall(self.foresight_s, WALL_MARGIN_MM):
            return True
        return self.scraping >= _stages(OFF_COURSE_S) or self.stuck.update(info)

    def take_over(self) -> None:
        """Nothing to begin: it has followed the robot all along (:meth:`watch`)."""

    def act(self, observation: Any) -> np.ndarray:
        action, _ = self.teacher.predict(observation, deterministic=self.deterministic)
        return np.asarray(action, dtype=np.float32)

    def watch(self, observation: Any, action: np.ndarray) -> None:
        """A stage the agent drove (``action``): the teacher sees it and keeps its plan going."""
        self.teacher.watch(observation, action)

    def holds(self) -> bool | None:
        """None: it hands back by the agent's familiarity (a keyboard teacher: its key)."""
        return None

    def hand_back(self) -> None:
        self._watch()

    def show(self, driver: str, familiarity: float) -> None:
        """Nothing to show: the scripted teacher has no window."""

    def wait(self) -> None:
        """Between episodes: nothing to keep answering."""


class KeyboardCoach:
    """A person at the keyboard: hold tab to take over, steer with the command keys, release
    tab to hand back; escape ends the session (:attr:`quit`). The window shows the arena where
    the env renders one, and its caption the driver and the agent's familiarity."""

    name = "keyboard"

    def __init__(self, env: Any) -> None:
        import pygame

        pygame.display.init()
        self.pygame = pygame
        self.env = env
        self.window: Any = None
        self.quit = False
        self.held = False  # the takeover key is down
        self.command = "stop"
        self.caption = ""

    def begin_episode(self) -> None:
        self.command = "stop"

    def _pump(self) -> None:
        from psl_gym.envs.commands import KEY_COMMANDS, QUIT_KEY

        pygame = self.pygame
        latched = False  # a command key in this stage's events, before or after tab
        for event in pygame.event.get():
            if event.type == pygame.QUIT:
                self.quit = True
            elif event.type in (pygame.KEYDOWN, pygame.KEYUP):
                name = pygame.key.name(event.key)
                down = event.type == pygame.KEYDOWN
                if name == TAKEOVER_KEY:
                    self.held = down
                    if down and not latched:  # a takeover starts stopped, unless keyed with it
                        self.command = "stop"
                elif down and name in KEY_COMMANDS:
                    self.command, latched = KEY_COMMANDS[name], True
                elif down and name == QUIT_KEY:
                    self.quit = True

    def wait(self) -> None:
        """Between episodes (the terminal's placement prompt): keep the window answering, and
        read its keys, so that escape there ends the session without an Enter."""
        self._pump()
        if self.window is not None:
            self.pygame.display.set_caption(
                "psl-gym coach: place the robot, then Enter at the terminal | escape quit"
            )

    def wants_control(self, info: dict) -> bool:
        self._pump()
        return self.held

    def take_over(self) -> None:
        if not self.held:  # the agent asked: nothing latched until the person presses a key
            self.command = "stop"

    def act(self, observation: Any) -> np.ndarray:
        from psl_gym.envs.commands import COMMANDS

        return np.asarray(COMMANDS[self.command], dtype=np.float32)

    def watch(self, observation: Any, action: np.ndarray) -> None:
        """A person sees the robot for themselves: nothing to keep."""

    def holds(self) -> bool | None:
        self._pump()
        return self.held

    def hand_back(self) -> None:
        pass

    def show(self, driver: str, familiarity: float) -> None:
        pygame = self.pygame
        self.caption = (
            f"psl-gym coach: {driver} drives ({self.command if driver == TEACHER else 'agent'})"
            f" | familiarity {familiarity:.2f} | hold {TAKEOVER_KEY} to take over, escape quit"
        )
        frame = self.env.render() if getattr(self.env, "render_mode", None) == "rgb_array" else None
        if frame is not None:
            surface = pygame.surfarray.make_surface(np.swapaxes(np.asarray(frame), 0, 1))
            if self.window is None:
                self.window = pygame.display.set_mode(surface.get_size())
            self.window.blit(surface, (0, 0))
        elif self.window is None:
            self.window = pygame.display.set_mode((320, 40))
        pygame.display.set_caption(self.caption)
        pygame.display.flip()


@dataclass
class Takeover:
    """One stretch the teacher drove: from ``stage`` (0-based) for ``stages`` stages."""

    stage: int
    phase: str
    reason: str  # "agent" (it asked) or "teacher" (it stepped in)
    stages: int = 0
    learned_events: int = 0


@dataclass
class CoachedEpisode:
    """One coaching episode: its data, its takeovers and who drove how long."""

    seed: int | None
    recorder: EpisodeRecorder
    takeovers: list[Takeover] = field(default_factory=list)
    teacher_stages: int = 0
    agent_stages: int = 0
    success: bool = False
    interrupted: bool = False


def coach_episode(
    env: Any,
    agent: PSLAgent,
    coach: Any,
    *,
    seed: int | None,
    hand_back_above: float,
    max_takeover_s: float = DEFAULT_MAX_TAKEOVER_S,
    interrupts: DeferredInterrupts | None = None,
) -> CoachedEpisode:
    """Play one episode, the agent driving and ``coach`` taking over; the agent learns each
    takeover as it ends (and one still running when the episode ends).

    An interrupt (``interrupts.check``) ends the episode after the step, with
    ``interrupted`` set and the takeover that was running not learned. The keyboard coach's
    escape (``coach.quit``) ends it there too, as a normal end: what the person drove is learned.
    """
    max_speed = agent.max_speed
    recorder = EpisodeRecorder(seed=seed)
    observation, info = env.reset(seed=seed)
    coach.begin_episode()
    recorder.start(observation, {**info, "driver": AGENT})
    episode = CoachedEpisode(seed, recorder)
    memory = EnvMemory()
    events: list[Event] = []
    takeover: Takeover | None = None
    start = 0  # events[start] is the observation where the running takeover began
    min_stages, max_stages = _stages(MIN_TAKEOVER_S), _stages(max_takeover_s)

    def learn_takeover() -> None:
        learned = events[start + 1 :]
        if takeover is not None and learned:
            agent.learn_stages(events[: start + 1], learned)
            takeover.learned_events = len(learned)

    stage, done = 0, False
    while not done:
        before = memory
        speeds, memory = agent.act(before, observation)
        if takeover is not None:  # the teacher drives: does it hand back now?
            held = coach.holds()
            familiar = memory.familiarity >= hand_back_above and not memory.needs_help
            if held is False or (
                held is None
                and (takeover.stages >= max_stages or (takeover.stages >= min_stages and familiar))
            ):
                events.append(memory.levels)
                learn_takeover()
                takeover = None
                coach.hand_back()
                events.pop()
        if takeover is None and stage_needs_teacher(memory, coach, info):
            reason = AGENT if memory.needs_help else TEACHER
            takeover = Takeover(stage, str(info.get("phase")), reason)
            episode.takeovers.append(takeover)
            start = len(events)
            coach.take_over()
        if takeover is not None:
            action = coach.act(observation)
            speeds = action_event(native_speeds(action, max_speed))
            memory = agent.observe(before, observation, speeds)
            takeover.stages += 1
            episode.teacher_stages += 1
        else:
            action = normalized_action(speeds, max_speed)
            coach.watch(observation, action)
            episode.agent_stages += 1
        events += [memory.levels, speeds]
        driver = AGENT if takeover is None else TEACHER
        coach.show(driver, memory.familiarity)
        observation, reward, terminated, truncated, info = env.step(action)
        recorder.add_step(
            action, observation, reward, terminated, truncated, {**info, "driver": driver}
        )
        episode.success = episode.success or bool(info.get("is_success", False))
        stage += 1
        done = terminated or truncated
        if interrupts is not None and interrupts.interrupted:
            episode.interrupted = True
            break
        if coach.quit:  # the person ended the session (escape): a normal end
            break
    if takeover is not None and not episode.interrupted:  # the episode ended it: keep it
        events.append(agent.encoder.observation_event(observation, memory.levels))
        learn_takeover()
    if not done:  # cut short: by an interrupt or the person's escape
        recorder.truncations[-1] = True
    return episode


def stage_needs_teacher(memory: EnvMemory, coach: Any, info: dict) -> bool:
    """Whether the teacher takes over at this stage: the agent asks, or the teacher steps in."""
    steps_in = coach.wants_control(info)  # the coach watches every stage the agent drives
    return memory.needs_help or steps_in


class _SessionEnded(Exception):
    """Escape in the keyboard coach's window while ``before_episode`` waited: a normal end."""


def _waiting(coach: Any, interrupts: Any) -> None:
    """``before_episode``'s check: an interrupt raised, the coach's window kept answering."""
    interrupts.check()
    coach.wait()
    if coach.quit:
        raise _SessionEnded


def coach_agent(
    env_id: str,
    agent_path: str | os.PathLike,
    out: str | os.PathLike,
    *,
    episodes: int = 1,
    teacher: str = "teacher",
    seed: int | None = None,
    dataset_id: str | None = None,
    help_threshold: float | None = None,
    max_takeover_s: float = DEFAULT_MAX_TAKEOVER_S,
    env_kwargs: dict[str, Any] | None = None,
    overwrite: bool = False,
    seeds: Sequence[int] | None = None,
    any_env: bool = False,
    before_episode: BeforeEpisode | None = None,
) -> dict[str, Any]:
    """Coach the agent of ``agent_path`` for ``episodes`` episodes (seeds ``seed``, ...; by
    default the protocol's coaching seeds of set 0, which ``evaluate`` never plays) and save
    what it learned to ``out`` after every episode; record them to ``dataset_id`` if given.

    Ctrl-C, SIGTERM or SIGHUP takes effect after the current step: the agent file keeps every
    takeover completed before it, the dataset every episode (the interrupted one truncated
    there), and the interrupt is raised again. The keyboard coach's escape ends the session
    there as a normal end: the dataset keeps that episode, truncated, and an overwrite is
    committed. ``out`` is written with the agent as loaded once the coach and the dataset are
    ready, so a path that cannot be written fails before any coaching, and a run refused before
    then leaves ``out`` as it was. ``any_env``: coach the agent on an env it was not trained on.
    ``before_episode(env, index, check)`` runs before each episode's reset (the real robot: a
    person places it); its ``check`` also keeps the keyboard coach's window answering, and
    escape there ends the session before that episode.
    """
    if episodes < 1:
        raise InputError(f"--episodes must be at least 1, got {episodes}")
    if teacher not in ("teacher", "keyboard"):
        raise InputError(f"--teacher must be 'teacher' or 'keyboard', got {teacher!r}")
    if not 0 < max_takeover_s < math.inf:
        raise InputError(f"the longest takeover must be a positive number, got {max_takeover_s}")
    if help_threshold is not None and not 0 <= help_threshold <= 1:  # NaN fails too
        raise InputError(f"--help-threshold must be from 0 to 1, got {help_threshold}")
    if dataset_id is not None:
        check_dataset_id(dataset_id)
    try:
        agent = load_agent(agent_path)
    except FileFormatError as exc:
        raise InputError(f"cannot load agent: {exc}") from None
    if not isinstance(agent, PSLAgent):
        raise InputError(f"{agent_path} is no PSL agent: only a PSL agent learns on line")
    threshold = help_threshold if help_threshold is not None else agent.help_threshold
    try:
        agent.set_help(DEFAULT_HELP_THRESHOLD if threshold is None else threshold, agent.help_tau)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    hand_back_above = min(1.0, (agent.help_threshold or 0.0) + HAND_BACK_MARGIN)
    tally_before = dict(agent.training.get("corrections", {}))
    kwargs = dict(env_kwargs or {})
    if teacher == "keyboard" and env_id in SIMULATED_ENV_IDS:
        kwargs.setdefault("render_mode", "rgb_array")  # the window shows the arena
    if seeds is None:
        if seed is not None:
            seeds = range(seed, seed + episodes)
        elif env_id in protocol.TASKS:  # the protocol's coaching seeds: no layout evaluate plays
            seeds = protocol.coaching_seeds(env_id, 0, episodes)
        else:
            seeds = range(episodes)
    seeds = list(seeds)
    played: list[CoachedEpisode] = []
    with DeferredInterrupts() as interrupts:
        # the agent's envs, max_speed and spaces checked as for any policy
        env, agent = make_env_and_policy(env_id, agent, kwargs, any_env=any_env)
        writer, saved = None, False
        try:
            check_writable(out)  # a folder or fifo there: refused before any dataset is made
            coach = ScriptedCoach(env) if teacher == "teacher" else KeyboardCoach(env)
            if dataset_id is not None:  # refused (it exists, it is busy) before out is touched
                writer = DatasetWriter(
                    dataset_id,
                    env,
                    overwrite=overwrite,
                    algorithm_name=f"coaching:{coach.name}",
                    description=f"coaching episodes of a PSL agent on {env_id}",
                )
            agent.save(out)  # a path that cannot be written fails now, before any coaching
            saved = True
            for index, episode_seed in enumerate(seeds):
                if before_episode is not None:
                    try:
                        before_episode(env, index, lambda: _waiting(coach, interrupts))
                    except _SessionEnded:
                        break
                episode = coach_episode(
                    env,
                    agent,
                    coach,
                    seed=episode_seed,
                    hand_back_above=hand_back_above,
                    max_takeover_s=max_takeover_s,
                    interrupts=interrupts,
                )
                played.append(episode)
                if writer is not None and len(episode.recorder):
                    writer.add(episode.recorder)
                agent.save(out)
                if episode.interrupted or coach.quit:
                    break
            if writer is not None:
                # an interrupted overwrite leaves the old dataset as it was (as recording does)
                interrupted = bool(played) and played[-1].interrupted
                writer.close(commit=not (interrupted and writer.replacing))
        except BaseException:
            try:
                if saved:  # what the takeovers so far taught is kept; else out is left alone
                    agent.save(out)
            finally:
                if writer is not None:  # even where the save fails too
                    writer.close(commit=False)
            raise
        finally:
            env.close()
    return coaching_report(env_id, coach.name, played, agent, tally_before)


def coaching_report(
    env_id: str,
    teacher: str,
    played: Sequence[CoachedEpisode],
    agent: PSLAgent,
    tally_before: dict[str, int] | None = None,
) -> dict[str, Any]:
    """The figures of a coaching run (``psl-gym coach --json``); ``tally_before``: the agent's
    ``training["corrections"]`` before the run."""
    tally, tally_before = agent.training.get("corrections", {}), tally_before or {}
    takeovers = [t for episode in played for t in episode.takeovers]
    phases: dict[str, int] = {}
    for takeover in takeovers:
        phases[takeover.phase] = phases.get(takeover.phase, 0) + 1
    return {
        "env_id": env_id,
        "teacher": teacher,
        "episodes": len(played),
        "takeovers": len(takeovers),
        "asked": sum(t.reason == AGENT for t in takeovers),
        "stepped_in": sum(t.reason == TEACHER for t in takeovers),
        "takeover_phases": phases,
        "teacher_seconds": sum(e.teacher_stages for e in played) * STAGE_DURATION_S,
        "agent_seconds": sum(e.agent_stages for e in played) * STAGE_DURATION_S,
        "successes": sum(e.success for e in played),
        "learned_events": sum(t.learned_events for t in takeovers),
        "library_size": len(agent.library),
        # this run's corrections by what the demonstrations said of them (learn_stages)
        "corrections": {
            outcome: tally.get(outcome, 0) - tally_before.get(outcome, 0) for outcome in OUTCOMES
        },
        "tested": agent.tests_corrections,
        "interrupted": any(e.interrupted for e in played),
        "per_episode": [
            {
                "seed": e.seed,
                "success": e.success,
                "steps": len(e.recorder),
                "teacher_stages": e.teacher_stages,
                "takeovers": [vars(t) for t in e.takeovers],
            }
            for e in played
        ],
    }


__all__ = [
    "CoachedEpisode",
    "KeyboardCoach",
    "ScriptedCoach",
    "Takeover",
    "coach_agent",
    "coach_episode",
    "coaching_report",
]
