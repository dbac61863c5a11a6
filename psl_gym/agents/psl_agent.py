"""The PSL agent: learns a hypothesis library from demonstrations and drives by predicting.

At each stage the agent appends the observation event to its history and asks PSL for the next
event; that is the action it sends (paper Sect. 4). The chosen action is appended too, so the
history is the stage sequence ``(y_0, u_1, y_1, ...)`` of :mod:`psl_gym.agents.encoding`,
after ``EPISODE_START``: every sequence learned and every episode's history begin with it, so
PSL can learn an episode's first action apart from what its first view means later on (without
it, a wrong first prediction could never grow a longer hypothesis: nothing comes before it).

Fallback: when PSL predicts nothing (no hypothesis matches: an observation never seen in the
demonstrations, the paper's "situations where it had no training data") or predicts a
non-action event, the agent counts a *no-match* and, by ``fallback``:

- ``"repeat"``: repeats its last action (stop, ``(0, 0)``, at an episode's first
  stage). This keeps the robot moving into known situations, where stopping would freeze it in
  front of the unknown observation for good.
- ``"stop"``: sends ``(0, 0)``, waiting for help as the paper's robot sometimes needed.
- ``"nearest"``: puts the known observation nearest to the unseen one (fewest level steps over
  the 8 sensors; ties: the smallest event) in its place in the history and predicts again,
  repeating the last action only if that fails too. This is a design bias beyond the paper's,
  and the default: ``repeat`` and ``stop`` leave the robot stuck where ``nearest`` goes on
  (``psl-gym reproduce``'s fallback table).

With ``"nearest"`` the agent also treats an observation it never saw *after the action it just
took* in the demonstrations, but one level step (one sensor, one level) from one it did, as that
one (counted as a no-match too). Such an observation usually differs by the sensor noise or a
slightly different pose; PSL, finding no hypothesis that reaches back past it, would otherwise
predict from the observation alone, i.e. from whichever task phase it was first seen in (a robot
waiting in the unload corner would spin round as after unloading when one sensor changed level).
Only one level step: a stand-in at any distance made Tasks 1 and 2 fail far more often.
The measurements behind both: ``docs/experiments.md``.

Asking for help. With ``help_threshold`` set, the agent also watches its *familiarity*
(:mod:`psl_gym.agents.familiarity`: a decaying average, ``help_tau`` stages, of whether its
library predicted the observation that followed each of its actions). Where it drops below the
threshold, or no action was predicted for ``HELP_AFTER_UNMATCHED`` stages in a row, the agent
stops and ``EnvMemory.needs_help`` says so, until the familiarity recovers; ``help_requests``
counts how often it asked. Without a threshold (the default) it never asks.

It follows Stable-Baselines3's ``predict`` so ``evaluate_policy`` works unchanged: batched
observations ``(n, 8)`` carry one :class:`EnvMemory` per env in ``state``; ``episode_start``
clears it. The history is capped at the longest hypothesis body, so a step costs the same at
the end of a long episode as at its start.

>>> agent = PSLAgent()
>>> agent.fit([[(0,) * 8, (5, 5), (1,) * 8, (0, 0), (0,) * 8]])[-1].accuracy
1.0
>>> agent.predict(np.zeros(8), episode_start=np.array([True]))[0]
array([0.25, 0.25], dtype=float32)
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

import numpy as np
from gymnasium import spaces

from psl_gym.agents.agent_json import (
    check_agent_events,
    check_speeds,
    demonstrations_from_json,
    demonstrations_to_json,
    encoder_from_json,
    env_ids_from_json,
    library_from_json,
    observations_after_from_json,
    require_object,
    require_string,
    space_from_json,
    space_to_json,
)
from psl_gym.agents.encoding import (
    EPISODE_START,
    ActionEvent,
    Event,
    EventEncoder,
    ObservationEvent,
    is_action_event,
    started,
)
from psl_gym.agents.familiarity import decayed, forward_score
from psl_gym.envs.khepera import (
    DEFAULT_MAX_SPEED,
    check_max_speed,
    normalized_action,
)
from psl_gym.errors import FileFormatError
from psl_gym.fileio import read_json, short_repr, write_json_atomic
from psl_gym.learners import PSL, PassResult
from psl_gym.learners.evidence import OUTCOMES, Occurrences, new_hypotheses, weigh
from psl_gym.learners.psl import MAX_PASSES, TARGET_ACCURACY
from psl_gym.learners.trace import LearnTrace

AGENT_FILE_FORMAT = "psl-agent"
# 2: the observations seen after each action (version 1 files lack them); 3: EPISODE_START
# events in the library (older libraries have none and act as they did); 4: the demonstrations
# (older agents learn takeovers untested)
AGENT_FILE_VERSION = 4
STOP: ActionEvent = (0, 0)
CRITERIA = ("events", "actions")  # what the training criterion counts
FALLBACKS = ("repeat", "stop", "nearest")  # what the agent does where PSL has no action
DEFAULT_FALLBACK = "nearest"
# The earliest version 1 files have no "fallback": they were saved before it existed, when the
# agent always repeated its last action.
V1_FALLBACK = "repeat"
DEFAULT_HELP_TAU = 10.0  # stages (1 s): the time constant of the familiarity behind help
HELP_AFTER_UNMATCHED = 5  # stages in a row with no action predicted (0.5 s): it asks
# training figures the agents compute with after loading (whole numbers; True: may be null)
TRAINING_COUNTS = {"online_events": False, "longest_stand": True}


@dataclass(frozen=True)
class EnvMemory:
    """One env's recent stage history, last action and no-match count (SB3's ``state``).

    ``levels``: the last observation as encoded, before any fallback put a known one in its
    place in the history (the encoder's hysteresis continues from it). ``familiarity``: how
    well the library predicted the recent observations after the actions (1.0 at the start);
    ``unmatched``: stages in a row with no action predicted; ``needs_help``: the agent asks.
    """

    history: tuple[Event, ...] = ()
    last_action: ActionEvent = STOP
    no_match: int = 0
    levels: ObservationEvent | None = None
    familiarity: float = 1.0
    unmatched: int = 0
    needs_help: bool = False


class PSLAgent:
    """A PSL library, the encoder it was trained with, and the robot it was trained for."""

    def __init__(
        self,
        library: PSL | None = None,
        *,
        encoder: EventEncoder | None = None,
        max_speed: int = DEFAULT_MAX_SPEED,
        env_ids: Sequence[str] = (),
        observation_space: spaces.Space | None = None,
        action_space: spaces.Space | None = None,
        training: dict[str, Any] | None = None,
        fallback: str = DEFAULT_FALLBACK,
        help_threshold: float | None = None,
        help_tau: float = DEFAULT_HELP_TAU,
    ) -> None:
        if fallback not in FALLBACKS:
            raise ValueError(f"fallback must be one of {FALLBACKS}, got {fallback!r}")
        self.fallback = fallback
        self.set_help(help_threshold, help_tau)
        self.help_requests = 0  # times the agent asked for help since it was made or loaded
        self.library = library if library is not None else PSL()
        self.encoder = encoder or EventEncoder()
        self.max_speed = check_max_speed(max_speed)
        self.env_ids = list(env_ids)  # the envs the demonstrations were recorded on
        self.observation_space = observation_space
        self.action_space = action_space
        self.training = dict(training or {})  # Table 1 figures of the last fit
        self.no_match_count = 0  # total fallbacks since the agent was made or loaded
        # action event -> the observation events that followed it in the demonstrations
        self.observations_after: dict[ActionEvent, set[ObservationEvent]] = {}
        # the sequences fit learned, from EPISODE_START: takeovers are tested against them
        self.demonstrations: list[list[Event]] = []
        self._occurrences: Occurrences | None = None  # built at the first takeover
        self._refresh_history_cap()

    # ----------------------------------------------------------------- learning

    def fit(
        self,
        sequences: Iterable[Sequence[Event]],
        *,
        target_accuracy: float = TARGET_ACCURACY,
        max_passes: int = MAX_PASSES,
        criterion: str = "events",
    ) -> list[PassResult]:
        """Pass over the sequences until a pass predicts ``target_accuracy`` of them (or
        ``max_passes`` ran out); returns one ``PassResult`` per pass.

        ``criterion="events"`` counts every event (the paper: "about 98% of the demonstrated
        data"); ``"actions"`` only the action events, since noisy observations can stay
        unpredictable however long PSL trains.
        """
        if criterion not in CRITERIA:
            raise ValueError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
        if max_passes < 1:
            raise ValueError(f"max_passes must be at least 1, got {max_passes!r}")
        sequences = [started(sequence) for sequence in sequences]
        self.demonstrations += sequences
        self._occurrences = None  # the library changes: its table is made again when needed
        for sequence in sequences:
            for before, after in pairwise(sequence):
                if is_action_event(before) and not is_action_event(after):
                    self.observations_after.setdefault(before, set()).add(after)
        passes: list[PassResult] = []
        for pass_index in range(max_passes):
            traces = [self.library.learn(sequence) for sequence in sequences]
            passes.append(
                PassResult(
                    pass_index=pass_index,
                    events=sum(trace.events for trace in traces),
                    predictions=sum(trace.predictions for trace in traces),
                    errors=sum(trace.errors for trace in traces),
                    size=len(self.library),
                )
            )
            action_accuracy = _action_accuracy(sequences, traces)
            accuracy = passes[-1].accuracy if criterion == "events" else action_accuracy
            if accuracy >= target_accuracy:
                break
        self.training.update(
            training_events=sum(len(sequence) - 1 for sequence in sequences),
            passes=len(passes),
            final_accuracy=passes[-1].accuracy,
            final_action_accuracy=action_accuracy,
            target_accuracy=target_accuracy,
            criterion=criterion,
        )
        self._refresh_history_cap()
        return passes

    def set_help(self, threshold: float | None, tau: float = DEFAULT_HELP_TAU) -> None:
        """Ask for help below ``threshold`` familiarity (0..1; None: never ask)."""
        if threshold is not None and not 0.0 <= threshold <= 1.0:  # also refuses NaN
            raise ValueError(f"help_threshold must be in [0, 1] or None, got {threshold!r}")
        if not 1.0 <= tau < float("inf"):
            raise ValueError(f"help_tau must be at least 1 stage, got {tau!r}")
        self.help_threshold = None if threshold is None else float(threshold)
        self.help_tau = float(tau)

    def learn_stages(self, context: Sequence[Event], events: Sequence[Event]) -> LearnTrace:
        """Learn demonstrated ``events`` on line, in the context of the history before them.

        One ``library.learn`` over the last ``context`` events the library can use (its longest
        body, and one more: a new hypothesis is one event longer than the longest match) and
        ``events``: learning a stretch of ``n`` events costs what learning ``n`` plus that many
        events costs, however large the library or long the episode. A wrong
        prediction grows a hypothesis longer than the one that was wrong (``specific``), so a
        correction holds where its history recurs and does not override, elsewhere, what the
        demonstrations taught after the same recent events.

        Each correction is then tested against the demonstrations, so that one seen once does
        not outweigh by depth what they did many times (:mod:`psl_gym.learners.evidence`,
        ``docs/psl.md``); ``training["corrections"]`` tallies the outcomes. Untested: an agent
        without demonstrations (a file before version 4) and a ``"matching"`` library.
        """
        history = started(context)[-(self._history_cap + 1) :]
        sequence = [*history, *events]
        taught = sequence[max(len(history) - 1, 0) :]  # the taught events, and the one before
        # the agent's own stages are history only: they are not learned as if demonstrated
        specific = self.library.confidence_update == "authors"
        start, size = max(len(history), 1), len(self.library)
        trace = self.library.learn(sequence, start=start, specific=specific)  # checks the events
        for before, after in pairwise(taught):
            if is_action_event(before) and not is_action_event(after):
                self.observations_after.setdefault(before, set()).add(after)
                self._after_arrays.pop(before, None)
        if self.tests_corrections:
            self._test_corrections(sequence, start, size, trace.sizes)
        self.training["online_events"] = self.training.get("online_events", 0) + len(events)
        self._history_cap = max(int(self.library.stats()["max_length"]), 1)
        if self._known_observations is not None:  # every event learned from ends a body now
            known = {e for e in taught[:-1] if _is_observation(e)} - self._known_set
            if known:
                self._known_set |= known
                rows = np.array(sorted(known), dtype=np.int64)
                self._known_observations = np.concatenate([self._known_observations, rows])
        return trace

    @property
    def tests_corrections(self) -> bool:
        """Whether :meth:`learn_stages` tests its corrections against the demonstrations."""
        return bool(self.demonstrations) and self.library.confidence_update == "authors"

    def _test_corrections(
        self, sequence: list[Event], start: int, size: int, sizes: Sequence[int]
    ) -> None:
        """Weigh each hypothesis the last ``learn`` made against the demonstrations."""
        table = self._occurrences
        if (
            table is None
            or table.library is not self.library
            or table.size != len(self.demonstrations)
        ):  # made at the first takeover, again if the library or demonstrations were replaced
            table = self._occurrences = Occurrences(self.library, self.demonstrations)
        tally = self.training.setdefault("corrections", dict.fromkeys(OUTCOMES, 0))
        for number, body in list(new_hypotheses(self.library, sequence, start, size, sizes)):
            outcome = weigh(self.library, number, body, table.counts(body))
            tally[outcome] = tally.get(outcome, 0) + 1

    def familiarity_after(self, memory: EnvMemory, levels: ObservationEvent) -> float:
        """``memory``'s familiarity once ``levels`` followed its last action."""
        if not memory.history or not is_action_event(memory.history[-1]):
            return memory.familiarity
        score = forward_score(self.library, memory.history, levels)
        return float(decayed(memory.familiarity, score, self.help_tau))

    def observe(self, memory: EnvMemory, observation: Any, action: ActionEvent) -> EnvMemory:
        """The memory after a stage someone else drove (a teacher took over): ``observation``
        seen, then ``action`` (native speeds) sent; the familiarity follows as when driving."""
        levels = self.encoder.observation_event(observation, memory.levels)
        familiarity = self.familiarity_after(memory, levels)
        seen = (*(memory.history or (EPISODE_START,)), levels)
        unmatched = 0 if is_action_event(self.library.predict(seen)) else 1
        history = (*seen, action)[-self._history_cap :]
        return EnvMemory(history, action, memory.no_match, levels, familiarity, unmatched, False)

    def statistics(self) -> dict[str, Any]:
        """The paper's Table 1 figures: training events, library size, mean hypothesis length."""
        stats = self.library.stats()
        return {
            "training_events": self.training.get("training_events", 0),
            "library_size": stats["size"],
            "mean_length": stats["mean_length"],
            "max_length": stats["max_length"],
            "passes": self.training.get("passes", 0),
            "final_accuracy": self.training.get("final_accuracy"),
            "final_action_accuracy": self.training.get("final_action_accuracy"),
        }

    def _refresh_history_cap(self) -> None:
        # PSL only reads the last (longest body) events of a history.
        self._history_cap = max(int(self.library.stats()["max_length"]), 1)
        self._known_observations: np.ndarray | None = None  # for "nearest", built when needed
        self._known_set: set[Event] = set()
        self._after_arrays: dict[ActionEvent, np.ndarray] = {}  # observations_after, as arrays

    def _nearest_known_observation(self, event: Event) -> Event | None:
        """The observation event ending some hypothesis body that is nearest to ``event``."""
        if self._known_observations is None:
            known = {h.body[-1] for h in self.library.hypotheses() if _is_observation(h.body[-1])}
            self._known_observations = np.array(sorted(known), dtype=np.int64).reshape(
                -1, len(event)
            )
            self._known_set = known
        if event in self._known_set or not len(self._known_observations):
            return None
        distances = np.abs(self._known_observations - np.asarray(event)).sum(axis=1)
        return tuple(int(v) for v in self._known_observations[int(np.argmin(distances))])

    def _stand_in_after(self, action: Event, event: ObservationEvent) -> ObservationEvent | None:
        """An observation seen after ``action`` one level step from ``event``, where ``event``
        itself never followed it (module docstring); None otherwise. Ties: the smallest."""
        seen = self.observations_after.get(action)  # type: ignore[arg-type]
        if not seen or event in seen:
            return None
        if action not in self._after_arrays:
            self._after_arrays[action] = np.array(sorted(seen), dtype=np.int64)
        known = self._after_arrays[action]
        steps = np.abs(known - np.asarray(event)).sum(axis=1)
        nearest = int(np.argmin(steps))
        return tuple(int(v) for v in known[nearest]) if steps[nearest] == 1 else None

    # ------------------------------------------------------------------ acting

    def act(
        self, memory: EnvMemory, observation: Any, levels: ObservationEvent | None = None
    ) -> tuple[ActionEvent, EnvMemory]:
        """One stage for one env: the native speeds to send and the updated memory.

        ``levels``: the observation as this agent's encoder encodes it after ``memory``, where
        the caller has it already (a two-layer agent encodes once for all its contexts).
        """
        if levels is None:
            levels = self.encoder.observation_event(observation, memory.levels)
        familiarity = self.familiarity_after(memory, levels)
        no_match = memory.no_match
        history = (*(memory.history or (EPISODE_START,)), levels)[-self._history_cap :]
        predicted = None
        if self.fallback == "nearest" and memory.history:
            stand_in = self._stand_in_after(memory.history[-1], levels)
            if stand_in is not None:
                with_stand_in = (*history[:-1], stand_in)
                predicted = self.library.predict(with_stand_in)
                if is_action_event(predicted):
                    history = with_stand_in
                    no_match += 1
                    self.no_match_count += 1
                else:
                    predicted = None
        if predicted is None:
            predicted = self.library.predict(history)
        if not is_action_event(predicted):
            no_match += 1
            self.no_match_count += 1
            nearest = None
            if self.fallback == "nearest":
                nearest = self._nearest_known_observation(history[-1])
            if nearest is not None:
                history = (*history[:-1], nearest)
                predicted = self.library.predict(history)
        unmatched = 0 if is_action_event(predicted) else memory.unmatched + 1
        if is_action_event(predicted):
            action = (int(predicted[0]), int(predicted[1]))
        else:
            action = STOP if self.fallback == "stop" else memory.last_action
        needs_help = self.help_threshold is not None and (
            familiarity < self.help_threshold or unmatched >= HELP_AFTER_UNMATCHED
        )
        if needs_help:
            action = STOP  # it stops and waits for help
            self.help_requests += not memory.needs_help
        history = (*history, action)[-self._history_cap :]
        memory = EnvMemory(history, action, no_match, levels, familiarity, unmatched, needs_help)
        return action, memory

    def predict(
        self,
        observation: Any,
        state: tuple[EnvMemory, ...] | None = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[EnvMemory, ...]]:
        """SB3's ``predict``: ``(action, state)``; batched when ``observation`` is ``(n, 8)``.

        PSL is deterministic, so ``deterministic`` changes nothing.
        """
        return batched_predict(
            self.act, EnvMemory, self.max_speed, observation, state, episode_start
        )

    # ------------------------------------------------------------------- files

    def save(self, path: str | os.PathLike) -> None:
        """Write the agent as a versioned JSON file (gzip when the name ends in ``.gz``).

        ``ValueError``, and nothing written, for an event :meth:`load` would refuse (fit and
        learn_stages take any events): the file written is one that loads.
        """
        entry = agent_to_json(self)
        demonstrations = demonstrations_to_json(self.demonstrations)
        check_agent_events(demonstrations["events"], "demonstration")
        check_speeds(demonstrations["events"], self.max_speed)
        write_json_atomic(
            path,
            {
                **entry,
                "encoder": self.encoder.to_dict(),
                "max_speed": self.max_speed,
                "observation_space": space_to_json(self.observation_space),
                "action_space": space_to_json(self.action_space),
                "help": {"threshold": self.help_threshold, "tau": self.help_tau},
                "demonstrations": demonstrations,
            },
            file_format=AGENT_FILE_FORMAT,
            version=AGENT_FILE_VERSION,
        )

    @classmethod
    def load(cls, path: str | os.PathLike, document: Any = None) -> PSLAgent:
        """Read a file written by :meth:`save`; raises ``FileFormatError`` naming the problem.

        ``document``: the file's JSON value where the caller has read it already.
        """
        document = read_json(
            path,
            file_format=AGENT_FILE_FORMAT,
            versions={1, 2, 3, AGENT_FILE_VERSION},
            document=document,
        )
        if document["version"] == 1:
            document = {"fallback": V1_FALLBACK, **document}
        try:
            agent = agent_from_json(
                document,
                encoder=encoder_from_json(document["encoder"]),
                max_speed=document["max_speed"],
                observation_space=space_from_json(document["observation_space"]),
                action_space=space_from_json(document["action_space"]),
            )
            help_setting = require_object(document.get("help", {}), "help")
            threshold = help_setting.get("threshold")
            if threshold is not None and type(threshold) not in (int, float):
                raise ValueError(f"help threshold must be a number, got {short_repr(threshold)}")
            tau = help_setting.get("tau", DEFAULT_HELP_TAU)
            if type(tau) not in (int, float):
                raise ValueError(f"help tau must be a number, got {short_repr(tau)}")
            agent.set_help(threshold, tau)
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            problem = f"damaged PSL agent ({type(exc).__name__}: {exc})"
            raise FileFormatError(path, problem) from None
        return agent


def agent_to_json(agent: PSLAgent) -> dict[str, Any]:
    """What :func:`agent_from_json` reads: the agent's library, env ids, training, fallback and
    ``observations_after`` (a two-layer file holds one such entry per context). Their events
    pass the loader's checks (``ValueError`` otherwise), so a file of them loads; that costs a
    look at each distinct event and ``observations_after`` entry, not at each hypothesis."""
    entry = {
        "library": library_from_json(agent.library.to_dict()),
        "env_ids": agent.env_ids,
        "training": agent.training,
        "fallback": agent.fallback,
        "observations_after": [
            [list(action), sorted(list(event) for event in events)]
            for action, events in sorted(agent.observations_after.items())
        ],
    }
    observations_after_from_json(entry["observations_after"])
    check_speeds(entry["library"]["events"], agent.max_speed)
    check_speeds(agent.observations_after, agent.max_speed)
    return entry


def agent_from_json(entry: dict[str, Any], **settings: Any) -> PSLAgent:
    """The agent of a file's entry (its library, env ids, training, fallback and
    ``observations_after``, each checked), with ``settings`` (encoder, max_speed, spaces) given
    by the file around it; ``ValueError``/``KeyError``/``TypeError`` naming what is wrong."""
    training = entry["training"]
    if not isinstance(training, dict):
        raise ValueError(f"'training' must be an object, got {short_repr(training)}")
    for key, nullable in TRAINING_COUNTS.items():  # the figures the agent goes on counting with
        count = training.get(key, 0)
        if not ((count is None and nullable) or (type(count) is int and count >= 0)):
            raise ValueError(f"training '{key}' must be a whole number, got {short_repr(count)}")
    longest = training.get("longest_travel")  # a two-layer context's bound on its segments
    if not (longest is None or (type(longest) in (int, float) and 0 <= longest < math.inf)):
        raise ValueError(
            f"training 'longest_travel' must be a finite number >= 0, got {short_repr(longest)}"
        )
    tally = training.get("corrections", {})
    if not (
        isinstance(tally, dict)
        and set(tally) <= set(OUTCOMES)
        and all(type(count) is int and count >= 0 for count in tally.values())
    ):
        raise ValueError(
            f"'corrections' must count {', '.join(OUTCOMES)} in whole numbers: {short_repr(tally)}"
        )
    agent = PSLAgent(
        PSL.from_dict(library_from_json(entry["library"])),
        env_ids=env_ids_from_json(entry["env_ids"]),
        training=training,
        fallback=require_string(entry["fallback"], "fallback"),
        **settings,
    )
    agent.observations_after = observations_after_from_json(entry.get("observations_after", []))
    agent.demonstrations = demonstrations_from_json(entry.get("demonstrations"))
    check_speeds(entry["library"]["events"], agent.max_speed)
    check_speeds(agent.observations_after, agent.max_speed)
    check_speeds((e for sequence in agent.demonstrations for e in sequence), agent.max_speed)
    return agent


def _is_observation(event: Event) -> bool:
    return not is_action_event(event) and event != EPISODE_START


def demonstration_events(demos: Any, encoder: EventEncoder | None = None) -> list[list[Event]]:
    """The event sequence of every episode of ``demos`` (``recording.load_demonstrations``)."""
    encoder = encoder or EventEncoder()
    return [
        encoder.episode_events(episode.observations, episode.actions, speed)
        for episode, speed in zip(demos.episodes, demos.max_speeds, strict=True)
    ]


def _action_accuracy(sequences: list[list[Event]], traces: list[Any]) -> float:
    """Fraction of the action events a pass predicted (``trace.correct[k]`` is event k + 1's)."""
    hits = total = 0
    for sequence, trace in zip(sequences, traces, strict=True):
        for event, correct in zip(sequence[1:], trace.correct, strict=True):
            if is_action_event(event):
                total += 1
                hits += bool(correct)
    return hits / total if total else 1.0


def batched_predict(
    act: Any,
    new_memory: Any,
    max_speed: int,
    observation: Any,
    state: Sequence[Any] | None,
    episode_start: Any,
) -> tuple[np.ndarray, tuple[Any, ...]]:
    """SB3's ``predict`` over ``act(memory, observation) -> (speeds, memory)``: one memory per
    env in ``state`` (``new_memory()`` at an episode's start), batched when ``observation`` is
    ``(n, 8)``; the actions are the speeds as fractions of ``max_speed``."""
    observations = np.asarray(observation, dtype=np.float64)
    batched = observations.ndim == 2
    observations = observations.reshape(-1, observations.shape[-1])
    count = len(observations)
    memories = list(state) if state is not None else [new_memory()] * count
    if len(memories) != count:
        raise ValueError(f"state holds {len(memories)} envs, observation has {count}")
    if episode_start is not None:
        starts = np.asarray(episode_start, dtype=bool).reshape(-1)
        if len(starts) != count:
            starts = np.broadcast_to(starts, (count,))
        memories = [
            new_memory() if start else m for m, start in zip(memories, starts.tolist(), strict=True)
        ]
    actions = np.empty((count, 2), dtype=np.float32)
    for index in range(count):
        speeds, memories[index] = act(memories[index], observations[index])
        actions[index] = normalized_action(speeds, max_speed)
    return (actions if batched else actions[0]), tuple(memories)
