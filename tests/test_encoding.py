"""The event encoder: IR thresholds, action events and the episode -> event stream mapping."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from psl_gym.agents.encoding import (
    CLOSE,
    DEFAULT_CLOSE_THRESHOLD,
    DEFAULT_MEDIUM_THRESHOLD,
    FAR,
    MEDIUM,
    EventEncoder,
    action_event,
    is_action_event,
)
from psl_gym.envs.spaces import native_speeds

readings = st.lists(st.floats(0, 1023, allow_nan=False), min_size=8, max_size=8)


def test_levels_switch_exactly_at_the_thresholds():
    encoder = EventEncoder(medium_threshold=100, close_threshold=400)
    event = encoder.observation_event([0, 99.9, 100, 399.9, 400, 1023, 50, 250])
    assert event == (FAR, FAR, MEDIUM, MEDIUM, CLOSE, CLOSE, FAR, MEDIUM)


def test_default_thresholds_follow_the_ir_response_curve():
    # DESIGN.md §4: 190 at 40 mm (far), 275 at 30 mm (medium), 450 at 20 mm, 1000 at 10 mm.
    encoder = EventEncoder()
    assert encoder.observation_event([150, 190, 275, 450, 1000, 20, 20, 20])[:5] == (
        FAR,
        FAR,
        MEDIUM,
        MEDIUM,
        CLOSE,
    )
    defaults = (DEFAULT_MEDIUM_THRESHOLD, DEFAULT_CLOSE_THRESHOLD)
    assert (encoder.medium_threshold, encoder.close_threshold) == defaults


@pytest.mark.parametrize("medium, close", [(0, 100), (300, 300), (500, 200), (100, 2000)])
def test_bad_thresholds_are_refused(medium, close):
    with pytest.raises(ValueError, match="thresholds"):
        EventEncoder(medium, close)


@pytest.mark.parametrize("bad", [[0] * 7, [[0] * 8] * 2, [0] * 7 + [float("nan")]])
def test_bad_observations_are_refused(bad):
    with pytest.raises(ValueError):
        EventEncoder().observation_event(bad)


@given(readings)
def test_observation_events_are_eight_levels_monotone_in_the_reading(values):
    encoder = EventEncoder()
    event = encoder.observation_event(values)
    assert len(event) == 8 and set(event) <= {FAR, MEDIUM, CLOSE}
    assert not is_action_event(event)
    closer = encoder.observation_event(np.minimum(np.asarray(values) + 100, 1023))
    assert all(c >= e for c, e in zip(closer, event, strict=True))


@given(st.integers(-127, 127), st.integers(-127, 127))
def test_action_events_are_int_pairs(left, right):
    event = action_event((np.int64(left), right))
    assert event == (left, right) and type(event[0]) is int and is_action_event(event)


def test_an_episode_becomes_the_alternating_stage_stream():
    observations = np.array([[0] * 8, [300] * 8, [700] * 8], dtype=np.float32)
    actions = np.array([[1.0, 1.0], [0.26, -0.5]], dtype=np.float32)
    events = EventEncoder().episode_events(observations, actions, max_speed=20)
    assert events == [
        (FAR,) * 8,
        (20, 20),
        (MEDIUM,) * 8,
        native_speeds(actions[1], 20),
        (CLOSE,) * 8,
    ]
    assert native_speeds(actions[1], 20) == (5, -10)


def test_an_episode_needs_one_more_observation_than_actions():
    with pytest.raises(ValueError, match="one more observation"):
        EventEncoder().episode_events(np.zeros((3, 8)), np.zeros((3, 2)), max_speed=20)


def test_the_encoder_round_trips_through_a_dict():
    encoder = EventEncoder(123.5, 456.0)
    assert EventEncoder.from_dict(encoder.to_dict()) == encoder
