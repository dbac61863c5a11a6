"""A development probe, not the agent's rule: PSL with a dead-reckoned heading as a ninth element
of its observation events, measured as `psl_dev.py` measures (its arguments pass through).

The teacher steers on the heading it sees from above, which the IR does not show while the
robot is centred. The agent knows its own commands, so it can integrate its heading (the wheels'
acceleration ramp modelled) from its start heading, wrapped to the nearest quarter turn (the
corridors are rectilinear), and read it as -1 / 0 / +1 (right of the axis / on it / left of
it) through a Schmitt trigger (``T_ON`` / ``T_OFF`` degrees). The probe patches the encoding of
demonstrations and ``PSLAgent.act``; run it with ``--workers 1`` (the patches live in this
process), and ``BASELINE=1`` for the same run unpatched:

    python3 scripts/heading_cue_dev.py --sets 4 --rollouts 20 --workers 1
    BASELINE=1 python3 scripts/heading_cue_dev.py --sets 4 --rollouts 20 --workers 1
"""

from __future__ import annotations

import math
import os
import runpy
import sys
from pathlib import Path

from psl_gym.agents import encoding, psl_agent
from psl_gym.envs.khepera import STAGE_DURATION_S
from psl_gym.envs.world.robot import DifferentialDrive

T_ON_RAD = math.radians(float(os.environ.get("T_ON", "6")))
T_OFF_RAD = math.radians(float(os.environ.get("T_OFF", "3")))
QUARTER_TURN = math.pi / 2


CUE = os.environ.get("CUE", "heading")  # or "travel"
BIN_MM = float(os.environ.get("BIN_MM", "50"))
MAX_BIN = int(os.environ.get("MAX_BIN", "40"))


class HeadingCue:
    """The heading integrated from the commands sent, and its -1 / 0 / +1 reading; with
    ``CUE=travel`` instead the distance driven since the heading last passed into another
    quarter turn (a corner, a turn on the spot), in bins of ``BIN_MM`` up to ``MAX_BIN``."""

    def __init__(self) -> None:
        self.drive = DifferentialDrive()
        self.heading_rad = 0.0
        self.quarter = 0
        self.travel_mm = 0.0
        self.reading = 0

    def advance(self, speeds: tuple[int, int]) -> int:
        self.drive.set_target(*speeds)
        forward_mm_s, turn_rad_s = self.drive.advance(STAGE_DURATION_S)
        self.heading_rad += turn_rad_s * STAGE_DURATION_S
        if CUE == "travel":
            quarter = round(self.heading_rad / QUARTER_TURN)
            if quarter != self.quarter:
                self.quarter, self.travel_mm = quarter, 0.0
            self.travel_mm += abs(forward_mm_s) * STAGE_DURATION_S
            self.reading = min(int(self.travel_mm // BIN_MM), MAX_BIN)
            return self.reading
        off_axis = (self.heading_rad + QUARTER_TURN / 2) % QUARTER_TURN - QUARTER_TURN / 2
        if self.reading == 0 or self.reading * off_axis < T_OFF_RAD:
            self.reading = (off_axis > T_ON_RAD) - (off_axis < -T_ON_RAD)
        return self.reading


ONLY_BLIND = bool(os.environ.get("ONLY_BLIND"))  # the cue only where every sensor reads far


def with_cue(levels: tuple[int, ...], reading: int) -> tuple[int, ...]:
    """The observation event with the cue's reading (-1 for "not read" with ``ONLY_BLIND``)."""
    return (*levels, reading if not ONLY_BLIND or not any(levels) else -1)


plain_episode_events = encoding.EventEncoder.episode_events
plain_act = psl_agent.PSLAgent.act
cue = HeadingCue()  # one env at a time in this process


def episode_events(self, observations, actions, max_speed):  # noqa: ANN001, ANN201
    events = plain_episode_events(self, observations, actions, max_speed)
    episode_cue = HeadingCue()
    cued = [with_cue(events[0], 0)]
    for k in range(1, len(events), 2):
        cued += [events[k], with_cue(events[k + 1], episode_cue.advance(events[k]))]
    return cued


def act(self, memory, observation, levels=None):  # noqa: ANN001, ANN201
    global cue
    if not memory.history:
        cue = HeadingCue()
    previous = None if memory.levels is None else memory.levels[:-1]
    levels = with_cue(self.encoder.observation_event(observation, previous), cue.reading)
    action, memory = plain_act(self, memory, observation, levels)
    cue.advance(action)
    return action, memory


if __name__ == "__main__":
    if not os.environ.get("BASELINE"):
        encoding.EventEncoder.episode_events = episode_events
        psl_agent.PSLAgent.act = act
    sys.argv = ["psl_dev.py", *sys.argv[1:]]
    runpy.run_path(str(Path(__file__).with_name("psl_dev.py")), run_name="__main__")
