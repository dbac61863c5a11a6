"""A two-layer PSL agent: one library per demonstrated behaviour (context), an upper PSL that
knows which behaviour follows which, and recognition of the present behaviour.

Lower layer. Each context is a :class:`PSLAgent` trained on one behaviour's demonstrations
(in psl-gym, one task's dataset). Its library is both an inverse model (the action after an
observation: it drives while its context is active) and a forward model (the observation
after an action). Per stage each context scores how well it predicted the observation the
robot saw after the action it took (``evidence="events"``: that action too): a right
prediction from a body of d events scores ``min(d, depth_cap) / depth_cap``, relative to the
best context of the stage. Driving straight down a corridor is predicted from an event or two
by every library; only the one that has seen the behaviour predicts it from a long stretch of
it, so 0/1 scores cannot tell the contexts apart where depth can. Its *familiarity* is a
decaying average of the scores (time constant ``tau`` stages); its *lead* the largest sum of
its scores minus the active context's over any recent stretch (a CUSUM).

Upper layer. A PSL over the segments of composite demonstrations (Task 4): the forward models
split each composite demonstration into contexts, unlabelled (:meth:`ContextAgent.segment`,
a Viterbi segmentation: least score lost plus ``switch_cost`` per switch; a demonstration's
actions are the teacher's, so they are scored as evidence too; no segment drives farther than
``SEGMENT_TRAVEL_MARGIN`` times its context's longest demonstration, since a behaviour done
within a task takes about as long as done alone, while libraries that all drive corridors
would otherwise let one of them take the next one's corridors too), and the upper
stream of each is ``(start, context, length bin, context, length bin, ...)``: the start marker
lets a context that comes first and again later have a length for each. A segment's length
is how far its commands drove the robot (:func:`travel`: turning on the spot and waiting count
nothing, so it does not depend on how long the teacher's hands took), in bins 2 % apart;
with ``lengths="total"``, how far they drove from the episode's start to the segment's end, so
that a handover that came early or late does not shift where the next one ends.
From it the upper PSL predicts, for the active context and what came before it, how far it
goes and which context comes next: the dependencies over the whole task (has the robot been
round the turn yet?) that the lower libraries, which see only their last few dozen events,
cannot carry.

Switching (:meth:`ContextAgent.step`, the same rule for acting and for recognition). Where the
upper layer predicts a next context, that one takes over when its lead passes ``threshold``,
when the active context has gone ``fraction`` of its predicted length, or when the robot has
made no way (stood still or spun on the spot) 1.5 times longer than the active context's
demonstrations ever did (it has run past what it was shown, as a Task 1 library does once its
load is on). Any other context takes
over when its lead passes ``surprise`` times ``threshold`` (the upper layer was wrong: a
demonstration of one sub-task alone). Without an upper layer, any context more familiar than
the active one by ``margin`` takes over. While the agent drives, the active context predicts
its own actions, so in a rollout switching is mostly by observations and the upper layer's
lengths; in recorded demonstrations the teacher's actions and what the robot saw let the
forward models recognize the behaviour.

With a single context the agent is that context's :class:`PSLAgent`, stage for stage.

>>> import numpy as np
>>> agent = ContextAgent.fit({"a": [[(0,) * 8, (5, 5), (1,) * 8, (5, 5), (0,) * 8]],
...                           "b": [[(0,) * 8, (0, 0), (0,) * 8, (0, 0), (0,) * 8]]})
>>> action, state = agent.predict(np.zeros(8), episode_start=np.array([True]))
>>> agent.contexts, state[0].active, len(state[0].familiarity)
(['a', 'b'], 0, 2)
"""

from __future__ import annotations

import math
import os
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from gymnasium import spaces

from psl_gym.agents.agent_json import (
    encoder_from_json,
    env_ids_from_json,
    space_from_json,
    space_to_json,
)
from psl_gym.agents.encoding import ActionEvent, Event, EventEncoder, is_action_event
from psl_gym.agents.familiarity import EVIDENCE, decayed, forward_score
from psl_gym.agents.psl_agent import (
    DEFAULT_FALLBACK,
    EnvMemory,
    PSLAgent,
    agent_from_json,
    agent_to_json,
    batched_predict,
)
from psl_gym.agents.segmentation import bounded_least_loss_labels, least_loss_labels
from psl_gym.envs.khepera import DEFAULT_MAX_SPEED, check_max_speed
from psl_gym.errors import FileFormatError
from psl_gym.fileio import read_json, short_repr, write_json_atomic
from psl_gym.learners import PSL
from psl_gym.learners.psl import MAX_PASSES, TARGET_ACCURACY

CONTEXT_FILE_FORMAT = "psl-contexts-agent"
CONTEXT_FILE_VERSION = 2  # 2: episode-start events in the libraries (version 1: none)
# Chosen on development data (scripts/contexts_dev.py): held-out Task 4 demonstrations, and
# Tasks 1-3's for ``surprise``.
DEFAULT_TAU = 40.0  # stages: the time constant of the familiarity average
DEFAULT_MARGIN = 0.3  # without an upper layer: familiarity above the active one to take over
DEFAULT_EVIDENCE = "observations"
DEFAULT_FRACTION = 1.5  # share of its predicted length after which a context hands over
MAX_FRACTION = 4.0
DEFAULT_THRESHOLD = 10.0  # lead in summed scores the expected next context needs to take over
DEFAULT_SURPRISE = 2.0  # times the threshold: the lead any other context needs
# The score a switch costs in segmenting a demonstration (events): 15 labels held-out
# demonstrations with hindsight better than 10 did and leaves the upper layer's segments as they
# were (development, docs/experiments.md 2026-12-25 15:45). Agent files that do not record
# theirs were segmented at 10, the default until then.
DEFAULT_SWITCH_COST = 15.0
UNRECORDED_SWITCH_COST = 10.0
MAX_SWITCH_COST = 1e6  # far above any demonstration's loss; past it the sums lose the bounds
SEGMENT_EVIDENCE = "events"  # a demonstration's actions are the teacher's: evidence too
DEFAULT_DEPTH_CAP = 8.0  # events: a right prediction from a body this long or longer scores 1
# The upper layer's lengths: each segment's own travel, or the travel from the episode's start
# to the segment's end (a handover that comes early or late then does not shift the next one's).
LENGTHS = ("segment", "total")
DEFAULT_LENGTHS = "segment"
STAND_MARGIN = 1.5  # times a context's longest stand in its demonstrations: it has run out
# Times a context's longest demonstration (its travel): the most one of its segments may drive
# in a composite demonstration. A behaviour done as part of a task takes about as long as it did
# alone; without the bound a library that drives corridors as the next one does takes both.
SEGMENT_TRAVEL_MARGIN = 1.25
BINS_PER_OCTAVE = 16  # length bins: sixteenths of an octave (2 % apart)
# The largest length bin an upper layer may hold: 2**1000 travel, far beyond any episode's, and
# a float still (``bin_stages`` overflows past 1024 octaves); bins are never negative.
MAX_DURATION_BIN = 1000 * BINS_PER_OCTAVE
# The upper layer's first event of every stream: without it the first segment has no history,
# and a context that also comes later in the task could not tell its first length from its last.
UPPER_START = "<start>"


def travel(action: Event) -> float:
    """How far an action drives the robot in one stage (native speed units; turning on the spot
    and standing still: 0): the agent's own measure of a segment's length, from its commands."""
    return abs(action[0] + action[1]) / 2 if is_action_event(action) else 0.0


def stands(action: Event) -> bool:
    """Whether an action makes no way: it holds the robot still or turns it on the spot (a
    library that spins on and on has run past its demonstrations as one that stands does)."""
    return is_action_event(action) and travel(action) == 0


def sequence_travel(sequence: Sequence[Event]) -> float:
    """How far a demonstration's actions drove the robot (:func:`travel`, summed)."""
    return sum(travel(action) for action in sequence[1::2])


def longest_stand(sequence: Sequence[Event]) -> int:
    """The most stages in a row a demonstration made no way (:func:`stands`)."""
    longest = run = 0
    for action in sequence[1::2]:
        run = run + 1 if stands(action) else 0
        longest = max(longest, run)
    return longest


def duration_bin(length: float) -> int:
    """The upper layer's event for a segment of ``length`` (travel; 2 % bins)."""
    return round(BINS_PER_OCTAVE * math.log2(max(length, 1.0)))


def bin_stages(duration: int) -> float:
    """The travel a duration bin stands for."""
    return 2.0 ** (duration / BINS_PER_OCTAVE)


@dataclass(frozen=True)
class ContextMemory:
    """One env's state (SB3's ``state``): the active context, every context's familiarity,
    the recent events as seen, the active context's own memory and the upper layer's history.

    ``next_context``/``expected``: what the upper layer predicted when the active context began
    (the context after it, -1 for none; its duration in stages, 0 for none).
    """

    active: int = 0
    familiarity: tuple[float, ...] = ()
    events: tuple[Event, ...] = ()
    inner: EnvMemory = EnvMemory()
    upper: tuple = ()
    since: float = 0.0  # how far the robot drove in the active context (``travel``)
    travelled: float = 0.0  # how far it drove since the episode began
    lead: tuple[float, ...] = ()  # each context's best recent lead over the active one (CUSUM)
    standing: int = 0  # stages in a row the robot made no way (stood still or spun on the spot)
    next_context: int = -1
    expected: float = 0.0
    started: bool = False


def _with(memory: ContextMemory, **changes: Any) -> ContextMemory:
    """``dataclasses.replace(memory, **changes)`` at about half its cost (twice a stage)."""
    return ContextMemory(**{**memory.__dict__, **changes})


class ContextAgent:
    """Contexts (a :class:`PSLAgent` each), an optional upper PSL, and the switching rule."""

    def __init__(
        self,
        contexts: Mapping[str, PSLAgent],
        upper: PSL | None = None,
        *,
        start: int = 0,
        encoder: EventEncoder | None = None,
        max_speed: int = DEFAULT_MAX_SPEED,
        env_ids: Sequence[str] = (),
        observation_space: spaces.Space | None = None,
        action_space: spaces.Space | None = None,
        tau: float = DEFAULT_TAU,
        margin: float = DEFAULT_MARGIN,
        evidence: str = DEFAULT_EVIDENCE,
        fraction: float = DEFAULT_FRACTION,
        depth_cap: float | None = DEFAULT_DEPTH_CAP,
        threshold: float = DEFAULT_THRESHOLD,
        surprise: float = DEFAULT_SURPRISE,
        lengths: str = DEFAULT_LENGTHS,
        training: dict[str, Any] | None = None,
    ) -> None:
        if not contexts:
            raise ValueError("a context agent needs at least one context")
        if UPPER_START in contexts:
            raise ValueError(f"{UPPER_START!r} cannot name a context (the upper layer's start)")
        if evidence not in EVIDENCE:
            raise ValueError(f"evidence must be one of {EVIDENCE}, got {evidence!r}")
        if not tau >= 1 or not 0 <= margin <= 1 or not 0 < fraction <= MAX_FRACTION:
            raise ValueError(
                f"need tau >= 1, 0 <= margin <= 1, 0 < fraction <= {MAX_FRACTION:g}; got {tau}, "
                f"{margin}, {fraction}"
            )
        if lengths not in LENGTHS:
            raise ValueError(f"lengths must be one of {LENGTHS}, got {lengths!r}")
        recorded = dict(training or {}).get("switch_cost", UNRECORDED_SWITCH_COST)
        check_switch_cost(recorded, "training 'switch_cost'")
        if depth_cap is not None and not 1 <= depth_cap <= 1000:
            raise ValueError(f"depth_cap must be from 1 to 1000 events or None, got {depth_cap}")
        if not 0 < threshold < math.inf or not 1 <= surprise < math.inf:
            raise ValueError(
                f"need 0 < threshold, 1 <= surprise, both finite; got {threshold}, {surprise}"
            )
        self.contexts = list(contexts)
        self.agents = list(contexts.values())
        if type(start) is not int or not 0 <= start < len(self.agents):  # an index, not 0.0
            raise ValueError(f"start context {start} is not one of 0..{len(self.agents) - 1}")
        self.upper = upper
        self.start = start
        self.encoder = encoder or self.agents[0].encoder
        if any(agent.encoder != self.encoder for agent in self.agents):
            raise ValueError("every context must encode events as the agent does (one encoder)")
        self.max_speed = check_max_speed(max_speed)
        self.env_ids = list(env_ids)
        self.observation_space = observation_space
        self.action_space = action_space
        self.tau, self.margin, self.evidence, self.fraction = tau, margin, evidence, fraction
        self.depth_cap = depth_cap
        self.threshold, self.surprise = threshold, surprise
        self.lengths = lengths
        # what a switch costs in segmenting (the upper layer's and hindsight's); an agent made
        # here records the default, one read from a file what the file says
        self.training = {"switch_cost": DEFAULT_SWITCH_COST} if training is None else dict(training)
        self._cap = max(agent._history_cap for agent in self.agents) + 1
        self._upper_names = {name: index for index, name in enumerate(self.contexts)}
        # stages each context stood still at most in its demonstrations (None: not known), and
        # how far its longest one drove
        self._stands = [agent.training.get("longest_stand") for agent in self.agents]
        self._travels = [agent.training.get("longest_travel") for agent in self.agents]

    @property
    def switch_cost(self) -> float:
        """What a switch costs in segmenting a demonstration: the cost the upper layer's were
        segmented with (files from before it was recorded: ``UNRECORDED_SWITCH_COST``)."""
        return float(self.training.get("switch_cost", UNRECORDED_SWITCH_COST))

    @property
    def no_match_count(self) -> int:
        """The contexts' fallback stages since they were made or loaded (as ``PSLAgent``)."""
        return sum(agent.no_match_count for agent in self.agents)

    # ----------------------------------------------------------------- learning

    @classmethod
    def fit(
        cls,
        contexts: Mapping[str, Sequence[Sequence[Event]]],
        composites: Sequence[Sequence[Event]] = (),
        *,
        target_accuracy: float = TARGET_ACCURACY,
        max_passes: int = MAX_PASSES,
        criterion: str = "events",
        max_length: int | None = None,
        fallback: str = DEFAULT_FALLBACK,
        switch_cost: float = DEFAULT_SWITCH_COST,
        **options: Any,
    ) -> ContextAgent:
        """Train one library per context on its event sequences (to the criterion of
        :meth:`PSLAgent.fit`, bodies of at most ``max_length`` events), then the upper layer on
        the composite sequences as the forward models segment them (no labels)."""
        agents = {}
        for name, sequences in contexts.items():
            agent = PSLAgent(
                PSL(max_length=max_length), fallback=fallback, encoder=options.get("encoder")
            )
            agent.fit(
                sequences,
                target_accuracy=target_accuracy,
                max_passes=max_passes,
                criterion=criterion,
            )
            agent.training["episodes"] = len(sequences)
            agent.training["longest_stand"] = max(map(longest_stand, sequences), default=0)
            agent.training["longest_travel"] = max(map(sequence_travel, sequences), default=0.0)
            agent.demonstrations = []  # a context is not coached, and its file keeps none
            agents[name] = agent
        check_switch_cost(switch_cost)
        made = cls(agents, **options)
        made.training["switch_cost"] = float(switch_cost)
        if composites:
            made.fit_upper(composites, switch_cost=switch_cost)
        return made

    def fit_upper(
        self, composites: Sequence[Sequence[Event]], *, switch_cost: float = DEFAULT_SWITCH_COST
    ) -> list[list]:
        """Learn the upper layer from composite sequences; returns their upper streams."""
        check_switch_cost(switch_cost)
        switch_cost = float(switch_cost)
        streams = []
        for sequence in composites:
            labels = self.segment(sequence, switch_cost=switch_cost)
            stream: list = [UPPER_START]
            for index, label in enumerate(labels):
                if index == 0 or label != labels[index - 1]:
                    stream += [self.contexts[label], 0.0]
                if index >= 1:  # stage index's action is event 2 * index - 1
                    stream[-1] += travel(sequence[2 * index - 1])
            if self.lengths == "total":  # each segment's end: the travel from the start
                total = 0.0
                for index in range(2, len(stream), 2):
                    total = stream[index] = total + stream[index]
            streams.append(
                [item if isinstance(item, str) else duration_bin(item) for item in stream]
            )
        upper = PSL()
        upper.train_until(streams, target_accuracy=1.0)
        firsts = [self._upper_names[stream[1]] for stream in streams if len(stream) > 1]
        self.upper = upper
        self.start = max(set(firsts), key=firsts.count) if firsts else self.start
        self.training["switch_cost"] = switch_cost
        self.training["upper"] = {
            "composites": len(composites),
            "segments": [stream[1::2] for stream in streams],
            "size": len(upper),
        }
        return streams

    def stage_scores(self, sequence: Sequence[Event], evidence: str | None = None) -> np.ndarray:
        """Per stage k >= 1 and context: how well its forward model explained stage k's events,
        relative to the stage's best context with ``depth_cap``
        (the observation after the action; with ``evidence="events"``, that action too;
        default: the agent's ``evidence``)."""
        events = list(sequence)
        stages = (len(events) - 1) // 2
        scores = np.zeros((stages, len(self.agents)))
        for k in range(1, stages + 1):
            end = 2 * k  # events[:end] ends with the action u_k
            history = events[max(0, end - self._cap) : end]
            scores[k - 1] = self._scores(history, events[end], evidence)
        return scores

    def segment(
        self,
        sequence: Sequence[Event],
        *,
        switch_cost: float | None = None,
        evidence: str | None = None,
    ) -> list[int]:
        """The context of every stage of a demonstration (its first stage included), with the
        least score lost plus ``switch_cost`` per switch (Viterbi, offline), each segment within
        its context's bound (``SEGMENT_TRAVEL_MARGIN``; none for contexts from older files).

        ``switch_cost``: by default the agent's (:attr:`switch_cost`: the one its upper layer's
        demonstrations were segmented with), so that hindsight recognition segments an episode
        as training segmented the composite ones.
        """
        if switch_cost is None:
            switch_cost = self.switch_cost
        scores = self.stage_scores(sequence, evidence or SEGMENT_EVIDENCE)
        if not len(scores):
            return [self.start] * ((len(sequence) + 1) // 2)
        bounds = [
            None if longest is None or longest <= 0 else SEGMENT_TRAVEL_MARGIN * longest
            for longest in self._travels
        ]
        # nothing bounded (contexts from older files) or nothing to switch to: the plain search,
        # whose labels those files were trained with, ties included
        if len(self.agents) == 1 or all(bound is None for bound in bounds):
            labels = least_loss_labels(1.0 - scores, switch_cost)
        else:
            moved = [travel(action) for action in sequence[1 : 2 * len(scores) : 2]]
            labels = bounded_least_loss_labels(1.0 - scores, switch_cost, moved, bounds)
        return [labels[0], *labels]  # stage 0 (the reset observation) as stage 1

    # --------------------------------------------------------------- recognition

    def _scores(
        self, history: Sequence[Event], observation: Event, evidence: str | None = None
    ) -> list[float]:
        """Each context's score for the observation after ``history`` (which ends with the
        action taken) and, for ``"events"``, for that action after the history before it."""
        evidence = evidence or self.evidence
        scores = [
            forward_score(a.library, history, observation, evidence, self.depth_cap)
            for a in self.agents
        ]
        best = max(scores)
        if self.depth_cap is not None and best > 0:
            return [score / best for score in scores]
        return scores

    def _begin(self, memory: ContextMemory, active: int, finished: int) -> ContextMemory:
        """``memory`` with ``active`` begun: the upper layer's history and predictions."""
        upper: tuple = memory.upper if memory.started else (UPPER_START,)
        if memory.started and self.upper is not None:
            upper = (*upper, duration_bin(finished))
        upper = (*upper, self.contexts[active])
        next_context, expected = -1, 0.0
        if self.upper is not None:
            duration = self.upper.predict(upper)
            if isinstance(duration, int) and not isinstance(duration, bool):
                expected = bin_stages(duration)
                following = self.upper.predict((*upper, duration))
                next_context = self._upper_names.get(following, -1)  # type: ignore[arg-type]
        return replace(
            memory,
            active=active,
            upper=upper[-64:],
            since=0.0,
            standing=0,
            lead=(0.0,) * len(self.agents),
            next_context=next_context,
            expected=expected,
            started=True,
        )

    def step(self, memory: ContextMemory, observation: Event) -> ContextMemory:
        """Recognition for one stage: the familiarities after ``observation`` (an event: the
        levels seen after the last action of ``memory.events``) and the context now active."""
        if not memory.started:
            familiarity = (0.5,) * len(self.agents)
            memory = self._begin(
                ContextMemory(familiarity=familiarity, events=memory.events), self.start, 0
            )
            return memory
        if len(self.agents) == 1:
            return memory
        # Plain lists, not numpy: a handful of contexts, and this runs at every stage.
        familiarity, lead, active = list(memory.familiarity), list(memory.lead), memory.active
        if memory.events and is_action_event(memory.events[-1]):
            scores = self._scores(memory.events, observation)
            familiarity = [
                decayed(f, score, self.tau) for f, score in zip(familiarity, scores, strict=True)
            ]
            lead = [max(0.0, v + s - scores[active]) for v, s in zip(lead, scores, strict=True)]
        moved = travel(memory.events[-1]) if memory.events else 0.0
        since, travelled = memory.since + moved, memory.travelled + moved
        gone = travelled if self.lengths == "total" else since
        standing = memory.standing + 1 if memory.events and stands(memory.events[-1]) else 0
        stand = self._stands[active]
        if self.upper is None:  # any context may take over
            best = max(range(len(self.agents)), key=familiarity.__getitem__)
            switch = familiarity[best] > familiarity[active] + self.margin
        elif memory.next_context >= 0:  # only the one the upper layer expects next
            best = memory.next_context
            switch = (
                lead[best] > self.threshold
                or (bool(memory.expected) and gone >= self.fraction * memory.expected)
                or (stand is not None and standing > STAND_MARGIN * stand)  # past its demos
            )
        else:  # past what the composite demonstrations showed: the active context stays
            best, switch = active, False
        if self.upper is not None and not switch:  # the upper layer is wrong here: surprise
            other = max(range(len(lead)), key=lead.__getitem__)
            best, switch = other, lead[other] > self.surprise * self.threshold
        updated = _with(
            memory,
            familiarity=tuple(familiarity),
            since=since,
            travelled=travelled,
            lead=tuple(lead),
            standing=standing,
        )
        if not switch:
            return updated
        # The stage whose events switched it belongs to the new context, its action included, as
        # in fit_upper's segments: the old one's length ends before it.
        switched = self._begin(updated, best, gone - moved)
        # the new context acts from the events as seen
        inner = replace(memory.inner, history=memory.events[-self.agents[best]._history_cap :])
        return replace(switched, inner=inner, since=moved)

    def recognize(self, sequence: Sequence[Event]) -> list[int]:
        """The context recognized at every stage of an event sequence ``(y0, u1, y1, ...)`` as
        :meth:`act` would (online, each stage from the events before it and its observation)."""
        memory = ContextMemory()
        labels = []
        events = list(sequence)
        for k in range(0, (len(events) + 1) // 2):
            memory = self.step(memory, events[2 * k])
            labels.append(memory.active)
            seen = (*memory.events, events[2 * k])
            if 2 * k + 1 < len(events):
                seen = (*seen, events[2 * k + 1])
            memory = replace(memory, events=seen[-self._cap :])
        return labels

    # ------------------------------------------------------------------ acting

    def act(self, memory: ContextMemory, observation: Any) -> tuple[ActionEvent, ContextMemory]:
        """One stage for one env: recognize the context, let its library choose the action."""
        levels = None
        if len(self.agents) > 1:
            levels = self.encoder.observation_event(observation, memory.inner.levels)
            memory = self.step(memory, levels)
        elif not memory.started:
            memory = self.step(memory, ())
        agent = self.agents[memory.active]
        action, inner = agent.act(memory.inner, observation, levels)
        events = memory.events
        if len(self.agents) > 1:
            events = (*events, inner.levels, action)[-self._cap :]
        return action, _with(memory, events=events, inner=inner)

    def predict(
        self,
        observation: Any,
        state: tuple[ContextMemory, ...] | None = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[ContextMemory, ...]]:
        """SB3's ``predict``: ``(action, state)``; batched when ``observation`` is ``(n, 8)``.
        ``state[i].active`` (``contexts[...]``) and ``state[i].familiarity`` show env i's
        recognition. Deterministic whatever ``deterministic`` says."""
        return batched_predict(
            self.act, ContextMemory, self.max_speed, observation, state, episode_start
        )

    def statistics(self) -> dict[str, Any]:
        """Per context the Table 1 figures; the upper layer's size and segments."""
        return {
            "contexts": {
                name: agent.statistics()
                for name, agent in zip(self.contexts, self.agents, strict=True)
            },
            "upper_size": 0 if self.upper is None else len(self.upper),
            "upper": self.training.get("upper"),
        }

    # ------------------------------------------------------------------- files

    def save(self, path: str | os.PathLike) -> None:
        """Write the agent as a versioned JSON file (gzip when the name ends in ``.gz``);
        ``ValueError``, and nothing written, for an event :meth:`load` would refuse."""
        upper = None if self.upper is None else self.upper.to_dict()
        if upper is not None:
            _check_upper_events(upper["events"], self.contexts)
        write_json_atomic(
            path,
            {
                "contexts": [
                    {"name": name, **agent_to_json(agent)}
                    for name, agent in zip(self.contexts, self.agents, strict=True)
                ],
                "upper": upper,
                "start": self.start,
                "encoder": self.encoder.to_dict(),
                "max_speed": self.max_speed,
                "env_ids": self.env_ids,
                "observation_space": space_to_json(self.observation_space),
                "action_space": space_to_json(self.action_space),
                "switching": {
                    "tau": self.tau,
                    "margin": self.margin,
                    "evidence": self.evidence,
                    "fraction": self.fraction,
                    "depth_cap": self.depth_cap,
                    "threshold": self.threshold,
                    "surprise": self.surprise,
                    "lengths": self.lengths,
                },
                "training": self.training,
            },
            file_format=CONTEXT_FILE_FORMAT,
            version=CONTEXT_FILE_VERSION,
        )

    @classmethod
    def load(cls, path: str | os.PathLike, document: Any = None) -> ContextAgent:
        """Read a file written by :meth:`save`; ``FileFormatError`` naming the problem.

        ``document``: the file's JSON value where the caller has read it already.
        """
        document = read_json(
            path,
            file_format=CONTEXT_FILE_FORMAT,
            versions={1, CONTEXT_FILE_VERSION},
            document=document,
        )
        try:
            encoder = encoder_from_json(document["encoder"])
            max_speed = document["max_speed"]
            agents: dict[str, PSLAgent] = {}
            for entry in document["contexts"]:
                name = entry["name"]
                if not isinstance(name, str) or name in agents:
                    raise ValueError(f"context names must be distinct strings, got {name!r}")
                agents[name] = agent_from_json(entry, encoder=encoder, max_speed=max_speed)
            upper = document["upper"]
            if upper is not None:
                if not isinstance(upper, dict):
                    raise ValueError(f"'upper' must be an object or null, got {short_repr(upper)}")
                if isinstance(upper.get("events"), list):  # else PSL.from_dict names the problem
                    _check_upper_events(upper["events"], agents)
                upper = PSL.from_dict(upper)
            switching = document["switching"]
            return cls(
                agents,
                upper,
                start=document["start"],
                encoder=encoder,
                max_speed=max_speed,
                env_ids=env_ids_from_json(document["env_ids"]),
                observation_space=space_from_json(document["observation_space"]),
                action_space=space_from_json(document["action_space"]),
                tau=float(switching["tau"]),
                margin=float(switching["margin"]),
                evidence=switching["evidence"],
                fraction=float(switching["fraction"]),
                depth_cap=_optional_float(switching.get("depth_cap")),
                threshold=float(switching.get("threshold", DEFAULT_THRESHOLD)),
                surprise=float(switching.get("surprise", DEFAULT_SURPRISE)),
                lengths=switching.get("lengths", "segment"),
                training=document["training"],
            )
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            problem = f"damaged context agent ({type(exc).__name__}: {exc})"
            raise FileFormatError(path, problem) from None


def check_switch_cost(value: Any, name: str = "switch_cost") -> None:
    """``ValueError`` unless ``value`` is a number from 0 to ``MAX_SWITCH_COST`` (no bool)."""
    if not (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and 0 <= value <= MAX_SWITCH_COST
    ):
        raise ValueError(
            f"{name} must be a number from 0 to {MAX_SWITCH_COST:g}, got {short_repr(value)}"
        )


def _check_upper_events(events: list[Any], names: Collection[str]) -> None:
    """``ValueError`` for an upper-layer event that is no context's name, the start marker or
    a length bin 0..MAX_DURATION_BIN: the upper layer predicts from them and ``bin_stages``
    turns a bin into a float (10**18 overflows at the first stage)."""
    for event in events:
        if not (
            (isinstance(event, str) and (event in names or event == UPPER_START))
            or (type(event) is int and 0 <= event <= MAX_DURATION_BIN)
        ):
            raise ValueError(
                f"upper event {short_repr(event)} is no context, {UPPER_START!r} or length bin "
                f"0..{MAX_DURATION_BIN}"
            )


def _optional_float(value: Any) -> float | None:
    """A file's number or None (files written before ``depth_cap`` existed scored 0/1)."""
    return None if value is None else float(value)


__all__ = ["CONTEXT_FILE_FORMAT", "ContextAgent", "ContextMemory"]
