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
from psl_gym.envs.khepera import native_speeds, normalized_action

readings = st.lists(st.floats(0, 1023, allow_nan=False), min_size=8, max_size=8)


def test_levels_switch_exactly_at_the_thresholds():
    encoder = EventEncoder(medium_threshold=100, close_threshold=400)
    event = encoder.observation_event([0, 99.9, 100, 399.9, 400, 1023, 50, 250])
    assert event == (FAR, FAR, MEDIUM, MEDIUM, CLOSE, CLOSE, FAR, MEDIUM)


def test_default_thresholds_follow_the_ir_response_curve():
    # docs/robot.md: 190 at 40 mm (far), 275 at 30 mm (medium), 450 at 20 mm, 1000 at 10 mm.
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


def test_hysteresis_holds_a_level_until_the_reading_crosses_the_margin():
    encoder = EventEncoder(200, 500, hysteresis=0.1)  # medium: up at 220, down below 180
    assert encoder.observation_event([210] * 8) == (MEDIUM,) * 8  # no previous: plain thresholds
    assert encoder.observation_event([190] * 8, previous=(MEDIUM,) * 8) == (MEDIUM,) * 8
    assert encoder.observation_event([210] * 8, previous=(FAR,) * 8) == (FAR,) * 8
    assert encoder.observation_event([179] * 8, previous=(MEDIUM,) * 8) == (FAR,) * 8
    assert encoder.observation_event([225] * 8, previous=(FAR,) * 8) == (MEDIUM,) * 8
    assert encoder.observation_event([460] * 8, previous=(CLOSE,) * 8) == (CLOSE,) * 8
    assert encoder.observation_event([540] * 8, previous=(MEDIUM,) * 8) == (MEDIUM,) * 8
    assert encoder.observation_event([550] * 8, previous=(FAR,) * 8) == (CLOSE,) * 8
    assert encoder.observation_event([100] * 8, previous=(CLOSE,) * 8) == (FAR,) * 8


def test_a_noisy_reading_near_a_threshold_keeps_one_level_with_hysteresis():
    flicker = np.array([[190.0] * 8, [212] * 8, [185] * 8, [215] * 8, [240] * 8, [195] * 8])
    plain = EventEncoder(hysteresis=0).sequence_levels(flicker)[:, 0].tolist()
    schmitt = EventEncoder(hysteresis=0.1).sequence_levels(flicker)[:, 0].tolist()
    assert plain == [FAR, MEDIUM, FAR, MEDIUM, MEDIUM, FAR]
    assert schmitt == [FAR, FAR, FAR, FAR, MEDIUM, MEDIUM]


@given(st.lists(readings, min_size=1, max_size=6), st.sampled_from([0.0, 0.05, 0.15]))
def test_an_episode_is_encoded_in_order_as_the_agent_encodes_stage_by_stage(rows, margin):
    encoder = EventEncoder(hysteresis=margin)
    previous, stepwise = None, []
    for row in rows:
        previous = encoder.observation_event(row, previous)
        stepwise.append(previous)
    assert [tuple(row) for row in encoder.sequence_levels(rows).tolist()] == stepwise
    events = encoder.episode_events(rows, np.zeros((len(rows) - 1, 2)), max_speed=20)
    assert events[0::2] == stepwise


@given(
    readings,
    st.lists(st.sampled_from([FAR, MEDIUM, CLOSE]), min_size=8, max_size=8),
    st.sampled_from([0.0, 0.05, 0.1, 0.15]),
)
def test_one_observation_is_encoded_as_the_vectorised_levels(values, before, margin):
    # observation_event is plain Python for speed; observation_levels is the numpy rule
    encoder = EventEncoder(hysteresis=margin)
    for previous in (None, tuple(before), np.array(before)):
        event = encoder.observation_event(values, previous)
        assert event == tuple(encoder.observation_levels(values, previous).tolist())
        assert all(type(level) is int for level in event)


def test_previous_levels_of_the_wrong_length_are_refused():
    with pytest.raises(ValueError, match="previous levels"):
        EventEncoder(hysteresis=0.1).observation_event([0] * 8, previous=(FAR,) * 7)


@pytest.mark.parametrize("max_speed", [1, 7, 12, 20, 127])
def test_normalized_actions_are_the_float32_quotients_and_map_back(max_speed):
    for left in range(-2 * max_speed, 2 * max_speed + 1):
        for right in (-max_speed, -1, 0, 3, max_speed):
            action = normalized_action((left, right), max_speed)
            exact = np.clip(np.asarray((left, right), dtype=np.float32) / max_speed, -1.0, 1.0)
            assert action.dtype == np.float32 and action.tolist() == exact.tolist()
            if abs(left) <= max_speed and abs(right) <= max_speed:
                assert native_speeds(action, max_speed) == (left, right)


@pytest.mark.parametrize("margin", [-0.1, 1.0, 0.5, float("nan")])
def test_bad_hysteresis_is_refused(margin):
    with pytest.raises(ValueError, match="hysteresis"):
        EventEncoder(200, 500, hysteresis=margin)


def test_hysteresis_round_trips_and_old_files_have_none():
    encoder = EventEncoder(180.0, 520.0, 0.12)
    assert EventEncoder.from_dict(encoder.to_dict()) == encoder
    assert EventEncoder.from_dict({"medium_threshold": 200, "close_threshold": 500}).hysteresis == 0
