"""Fuzz the simulated envs with hostile actions, constructor kwargs and reset arguments.

Every case must end in the documented result (a valid step, a made env, a reset) or a named
error (``ValueError``/``InputError``, ``TypeError``, a gymnasium error), never another exception
or a hang; the oracle says which, from the manuals, not from the code.
"""

import math
import time
import warnings
from fractions import Fraction

import gymnasium as gym
import numpy as np
from fuzzing import fuzz_settings, outcome
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import psl_gym  # noqa: F401  (registers the envs)
from psl_gym.envs.registration import ENV_SPECS

SIM_IDS = [env_id for env_id, *_ in ENV_SPECS if env_id != "KheperaSerial-v0"]
NAMED_ERRORS = (ValueError, TypeError, gym.error.Error)  # InputError is a ValueError
CASE_S = 10.0  # far more than any case takes: a case that runs longer hangs


def run_case(suite, call):
    """``call()``'s outcome class: "ok" or the named error's class name (else it raises)."""
    start = time.monotonic()
    try:
        result, kind = call(), "ok"
    except NAMED_ERRORS as exc:
        result, kind = exc, type(exc).__name__
        if type(exc).__module__.startswith("gymnasium"):
            kind = f"gymnasium.{kind}"
    assert time.monotonic() - start < CASE_S
    outcome(suite, kind)
    return kind, result


# --- actions --------------------------------------------------------------------------------

NUMERIC_DTYPES = [np.int8, np.uint8, np.int64, np.uint64, np.float16, np.float32, np.float64]
numpy_scalars = st.sampled_from(NUMERIC_DTYPES).flatmap(
    lambda dtype: hnp.from_dtype(np.dtype(dtype))
)
reals = st.one_of(
    st.floats(-2.0, 2.0),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-3, 3),
    st.integers(-(10**400), 10**400),  # Python ints beyond int64 and float64
    numpy_scalars,
    st.just(np.longdouble("1e4000")),  # finite, beyond float64
    st.fractions(max_denominator=10).map(Fraction),
)
not_reals = st.one_of(
    st.booleans(),
    st.text(max_size=4),
    st.sampled_from(["0.5", "1", "nan", "inf", ""]),
    st.binary(max_size=3),
    st.complex_numbers(),
    st.none(),
    st.builds(object),
    st.lists(st.floats(-1, 1), max_size=3),
    st.dictionaries(st.text(max_size=2), st.floats(-1, 1), max_size=2),
)
elements = st.one_of(reals, reals, not_reals)
hostile_dtypes = st.one_of(
    hnp.integer_dtypes(),
    hnp.unsigned_integer_dtypes(),
    hnp.floating_dtypes(),
    hnp.boolean_dtypes(),
    hnp.complex_number_dtypes(),
    hnp.unicode_string_dtypes(max_len=3),
    hnp.byte_string_dtypes(max_len=3),
    hnp.datetime64_dtypes(),
)


def nested(depth):
    action = [0.5, 0.5]
    for _ in range(depth):
        action = [action]
    return action


actions = st.one_of(
    st.tuples(reals, reals).map(list),  # valid but for NaN and inf
    st.tuples(elements, elements),
    st.lists(elements, max_size=4),
    hnp.arrays(hostile_dtypes, hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=3)),
    hnp.arrays(hostile_dtypes, st.just((2,))),
    hnp.arrays(object, st.just((2,)), elements=elements),
    st.integers(1, 200).map(nested),
    elements,
    st.text(max_size=5),
)


def is_bool(value):
    return isinstance(value, bool | np.bool_)


def is_real(value):
    real = isinstance(value, int | float | Fraction | np.integer | np.floating)
    return real or is_bool(value)


def is_finite(value):
    if isinstance(value, int | Fraction | np.integer) or is_bool(value):
        return True
    return bool(np.isfinite(value))


def expected_command(action, max_speed):
    """The manual's command for ``action``, or None for a ``ValueError``: two real numbers (ints
    or floats; bools are not numbers), finite, in [-1, 1] once float32 rounds them (the action
    space's dtype), times ``max_speed``, rounded half away from zero."""
    if isinstance(action, np.ndarray) and action.dtype != object:
        if action.dtype.kind not in "iuf" or action.shape != (2,):
            return None
        values = list(action)
    elif isinstance(action, list | tuple | np.ndarray):
        values = list(action)
        if len(values) != 2 or not all(is_real(v) for v in values) or any(map(is_bool, values)):
            return None  # a bool is no number, in a list as in an array
    else:
        return None
    if not all(is_finite(v) for v in values):
        return None
    plain = [v.item() if isinstance(v, np.generic) else v for v in values]  # abs(int64 min)
    if not all(abs(v) < 2 and abs(np.float32(float(v))) <= 1 for v in plain):
        return None
    fractions = [float(min(1, max(-1, v))) for v in values]
    return tuple(int(math.copysign(math.floor(abs(f * max_speed) + 0.5), f)) for f in fractions)


@fuzz_settings()
@given(env_id=st.sampled_from(SIM_IDS), max_speed=st.sampled_from([1, 20, 127]), action=actions)
# an int beyond 64 bits makes an object array, whose int64 minimum numpy's abs overflowed on
@example(env_id=SIM_IDS[0], max_speed=1, action=[-(2**63) - 1, np.int64(-(2**63))])
@example(env_id=SIM_IDS[0], max_speed=1, action=(-(2**63) - 1, False))  # was refused, while
@example(env_id=SIM_IDS[0], max_speed=1, action=(0.5, False))  # this one was taken as 0.5, 0
def test_fuzz_hostile_actions_give_the_manuals_step_or_a_value_error(env_id, max_speed, action):
    env = gym.make(env_id, max_speed=max_speed).unwrapped
    env.reset(seed=0)
    expected = expected_command(action, max_speed)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy warning either (overflow, complex cast)
        kind, result = run_case("env-actions", lambda: env.step(action))
    if expected is None:
        assert kind == "ValueError" and "action" in str(result), (kind, result)
        return
    assert kind == "ok", result
    observation, reward, terminated, truncated, info = result
    assert info["command"] == expected
    assert observation in env.observation_space and math.isfinite(reward)
    assert isinstance(terminated, bool) and truncated is False


# --- constructor kwargs ---------------------------------------------------------------------

hostile_values = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**30), 10**30),
    st.integers(-2, 130),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-0.5, 1.5),
    numpy_scalars,
    st.text(max_size=6),
    st.sampled_from(
        ["human", "rgb_array", "rgb_array_list", "ansi", "HUMAN", "rgb_array_list_list"]
    ),
    st.lists(st.integers(), max_size=2),
    st.builds(object),
    st.complex_numbers(),
)
KWARGS = ("render_mode", "max_speed", "vary_layout", "ir_noise", "wheel_noise")
valid_kwargs = st.fixed_dictionaries(
    {},
    optional={
        "render_mode": st.sampled_from([None, "rgb_array", "rgb_array_list"]),
        "max_speed": st.integers(1, 127) | st.integers(1, 127).map(np.int16),
        "vary_layout": st.booleans(),
        "ir_noise": st.floats(0, 1, exclude_max=True) | st.just(np.float32(0.5)),
        "wheel_noise": st.floats(0, 0.99) | st.just(0),
    },
)
env_kwargs = st.one_of(
    valid_kwargs,
    st.dictionaries(st.sampled_from(KWARGS), hostile_values, max_size=3),
    st.dictionaries(st.one_of(st.sampled_from(KWARGS), st.text(max_size=8)), hostile_values),
)


def kwargs_are_valid(kwargs):
    """The manuals' Arguments: which constructor kwargs make an env."""
    rules = {
        "render_mode": lambda v: v in (None, "rgb_array", "rgb_array_list"),  # no "human" here
        "max_speed": lambda v: isinstance(v, int | np.integer) and not is_bool(v) and 1 <= v <= 127,
        "vary_layout": is_bool,
        "ir_noise": lambda v: is_real(v) and not is_bool(v) and 0 <= v < 1,
        "wheel_noise": lambda v: is_real(v) and not is_bool(v) and 0 <= v < 1,
    }
    return all(key in rules and rules[key](value) for key, value in kwargs.items())


@fuzz_settings()
@given(env_id=st.sampled_from(SIM_IDS), kwargs=env_kwargs)
def test_fuzz_env_kwargs_make_the_env_or_a_named_error(env_id, kwargs):
    if kwargs.get("render_mode") == "human":
        kwargs["render_mode"] = "HUMAN"  # no windows (and 10 fps waits) in the fuzz run
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # gym.make's for an unknown render_mode
        kind, env = run_case("env-kwargs", lambda: gym.make(env_id, **kwargs))
    if not kwargs_are_valid(kwargs):
        assert kind in ("ValueError", "TypeError"), (kind, env)
        return
    assert kind == "ok", env
    observation, info = env.reset(seed=0)
    observation, *_ = env.step(np.array([0.5, 0.5], dtype=np.float32))
    assert observation in env.observation_space
    if "max_speed" in kwargs:
        assert info["command"] == (0, 0) and env.unwrapped.max_speed == kwargs["max_speed"]
    if kwargs.get("render_mode"):
        frames = env.render()
        frame = frames[-1] if isinstance(frames, list) else frames
        assert frame.shape == (*env.unwrapped.render_size_px[::-1], 3)
    env.close()


# --- reset seeds and options ----------------------------------------------------------------

seeds = st.one_of(
    st.none(),
    st.integers(0, 2**32),
    st.integers(-5, 2**70),
    st.booleans(),
    st.floats(allow_nan=True),
    numpy_scalars,
    st.text(max_size=3),
    st.lists(st.integers(0, 5), max_size=2),
)
options = st.one_of(
    st.none(),
    st.just({}),
    st.none(),
    st.dictionaries(st.text(max_size=4), st.integers(), min_size=1, max_size=2),
    st.dictionaries(st.integers(), st.none(), min_size=1, max_size=2),
    st.text(max_size=4),
    st.lists(st.text(max_size=2), max_size=2),
    st.integers(),
    st.builds(object),
)


def reset_is_valid(seed, options):
    """Gymnasium's seeds (None or a Python int >= 0) and this env's options (None or {})."""
    seed_ok = seed is None or (isinstance(seed, int) and seed >= 0)
    return seed_ok and (options is None or options == {})


@fuzz_settings()
@given(env_id=st.sampled_from(SIM_IDS), seed=seeds, options=options)
def test_fuzz_reset_arguments_reset_or_give_a_named_error_and_change_nothing(env_id, seed, options):
    env = gym.make(env_id)
    env.reset(seed=1)
    before = env.unwrapped.world.robot_pose
    kind, result = run_case("env-reset", lambda: env.reset(seed=seed, options=options))
    if not reset_is_valid(seed, options):
        assert kind in ("ValueError", "TypeError", "gymnasium.Error"), (kind, result)
        assert env.unwrapped.world.robot_pose == before  # the episode goes on
        env.step(np.zeros(2, dtype=np.float32))
        return
    assert kind == "ok", result
    observation, info = result
    assert observation in env.observation_space and info["phase"] == env.unwrapped.PHASES[0]
    if seed is not None:
        again, _ = gym.make(env_id).reset(seed=seed)
        np.testing.assert_array_equal(observation, again)
