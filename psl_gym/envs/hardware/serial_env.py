"""``KheperaSerial-v0``: the real Khepera II on a serial port, behind the simulated envs' spaces."""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
import weakref
from collections.abc import Callable, Iterator

import gymnasium as gym
import numpy as np

from psl_gym.envs.hardware.driver import (
    DEFAULT_BAUDRATE,
    DEFAULT_RETRIES,
    DEFAULT_TIMEOUT_S,
    KheperaDriver,
)
from psl_gym.envs.hardware.protocol import DEFAULT_LINE_ENDING
from psl_gym.envs.khepera import (
    DEFAULT_MAX_SPEED,
    IR_MAX_READING,
    STAGE_DURATION_S,
    check_max_speed,
    native_speeds,
)
from psl_gym.envs.spaces import action_space, observation_space
from psl_gym.envs.world.robot import MM_PER_PULSE, WHEEL_SPACING_MM
from psl_gym.errors import TERMINATING_SIGNALS, interrupt_for

UNKNOWN = "unknown"  # the task's phase and the teacher's hands: the robot cannot know them
STOP = (0, 0)  # the default action: motors stopped, native units
LATENCY_SMOOTHING = 0.3  # weight of the newest measurement in the latency estimates
MAX_AGENT_SHARE = 0.5  # the most of a stage one sample of the agent's time counts for
MAX_STAGE_DURATION_S = 10.0  # longer, each action drives the robot blind; inf overflows sleep

TaskPredicate = Callable[[np.ndarray, dict], bool]


class StageClock:
    """The timing loop of the rtgym split: each action is held for one stage of wall time.

    A stage starts when its ``D`` goes out. The observation is read as late as possible: it
    should finish, and the agent should have decided, by the next stage's start. So the read
    starts early by the measured serial latency of the read plus the measured time the agent
    takes between steps. A stage that starts late (``overrun_s``) keeps the schedule if the
    delay is less than a stage (the next stage is shorter); a longer delay restarts it.

    ``now`` and ``sleep`` are the clock (``time.monotonic`` and ``time.sleep``; tests inject
    a fake one).
    """

    def __init__(
        self,
        stage_s: float,
        now: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.stage_s = stage_s
        self.read_s = 0.0  # estimated duration of the observation's exchange
        self.agent_s = 0.0  # estimated time between a step's return and the next call
        self._now = now
        self._sleep = sleep
        self.restart()

    def restart(self) -> None:
        """A new episode: its first stage starts whenever the first step comes."""
        self._next_start: float | None = None
        self._returned_at: float | None = None

    def begin_stage(self) -> float:
        """Wait for the stage's scheduled start; returns how late it starts (s)."""
        now = self._now()
        if self._next_start is None:
            self._stage_start = now
            return 0.0
        if self._returned_at is not None:
            # One sample counts for at most MAX_AGENT_SHARE of the stage. A longer one is a
            # stage that overran (a GC pause, a slow hand-back), not the agent's pace: it would
            # push the estimate past the stage, and the next reads would start at once, the
            # action held for 0 ms. Capped, the read still starts just before the stage ends,
            # at most that share plus its own time on the line early, and the action is held
            # for the rest of the stage.
            agent_s = min(now - self._returned_at, MAX_AGENT_SHARE * self.stage_s)
            self.agent_s = _smooth(self.agent_s, agent_s)
        if now < self._next_start:
            self._sleep(self._next_start - now)
            now = self._next_start
        overrun_s = now - self._next_start
        self._stage_start = now if overrun_s > self.stage_s else self._next_start
        return overrun_s

    def wait_to_read(self) -> None:
        """Sleep until the observation's read must start."""
        read_at = self._stage_start + self.stage_s - self.read_s - self.agent_s
        delay_s = read_at - self._now()
        if delay_s > 0:
            self._sleep(delay_s)

    def end_stage(self, read_s: float) -> None:
        self.read_s = _smooth(self.read_s, read_s)
        self._next_start = self._stage_start + self.stage_s
        self._returned_at = self._now()


def _smooth(estimate: float, measured: float) -> float:
    return (1 - LATENCY_SMOOTHING) * estimate + LATENCY_SMOOTHING * measured


class _SignalAsInterrupt:
    """A terminating signal raises KeyboardInterrupt while any env is open, so its motors get
    stopped.

    The default action of SIGTERM and SIGHUP ends the process at once, with the wheels turning.
    Installed when the first env opens (main thread only: Python allows no other), the previous
    handler restored when the last one closes, unless someone replaced ours meanwhile. A
    previous Python handler is called first; an ignored signal stays ignored. A previous
    handler that defers the interrupt (``defers_interrupts``, as ``DeferredInterrupts``' does)
    raises it itself after the step, at a safe point, so nothing is raised mid-step: the
    running episode is kept, and the motors are stopped when the program closes the env.
    """

    def __init__(self, signum: int) -> None:
        self.signum = signum
        self._users = 0
        self._previous: signal.Handlers | Callable = signal.SIG_DFL

    def acquire(self) -> bool:
        """Count an open env in; True if it holds the hook (and must :meth:`release` it)."""
        if threading.current_thread() is not threading.main_thread():
            return False
        if self._users == 0:
            previous = signal.getsignal(self.signum)
            if previous in (signal.SIG_IGN, None):  # ignored, or a handler not from Python
                return False
            if previous != self._handle:  # ours may have stayed (see release)
                self._previous = previous
                signal.signal(self.signum, self._handle)
        self._users += 1
        return True

    def release(self) -> None:
        self._users -= 1
        if self._users > 0 or threading.current_thread() is not threading.main_thread():
            return  # a garbage collection in another thread: ours stays till a later release
        if signal.getsignal(self.signum) == self._handle:
            signal.signal(self.signum, self._previous)

    def _handle(self, signum: int, frame: object) -> None:
        if callable(self._previous):
            self._previous(signum, frame)
            if getattr(self._previous, "defers_interrupts", False):
                return
        raise interrupt_for(signum)


_SIGNAL_HOOKS = tuple(_SignalAsInterrupt(signum) for signum in TERMINATING_SIGNALS)


def _hook_signals() -> tuple[_SignalAsInterrupt, ...]:
    """Hook every terminating signal that can be hooked here; the hooks to release."""
    return tuple(hook for hook in _SIGNAL_HOOKS if hook.acquire())


def _release_signals(hooks: tuple[_SignalAsInterrupt, ...]) -> None:
    for hook in hooks:
        hook.release()


def _shut_down(driver: KheperaDriver, hooks: tuple[_SignalAsInterrupt, ...]) -> None:
    """The env's finalizer: stop and close, then let the signals go back to what they were."""
    try:
        driver.close()
    finally:
        _release_signals(hooks)


class KheperaSerialEnv(gym.Env):
    """The real Khepera II on its serial line, behind the simulated tasks' spaces.

    ## Description

    The real Khepera II, driven over its serial line (K-Team SerCom, docs/serial-protocol.md) with
    the observation and action spaces of the simulated ``KheperaLoad-v0`` and siblings, so that an
    agent trained in simulation drives the robot unchanged. Each step sends ``D`` with the action's
    native wheel speeds, holds it for one 10 Hz stage of wall-clock time and reads the proximity
    sensors (``N``) at the end of the stage; the pacing absorbs the serial latency (an N exchange
    takes ~50 ms at 9600 baud) and the agent's thinking time, and reports overruns. The device
    interface (:class:`KheperaDriver`) is kept apart from the timing (:class:`StageClock`), as in
    rtgym.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: left and right wheel speed as a fraction of ``max_speed``,
    rounded to integer native units (8 mm/s each). Values outside [-1, 1], NaN, inf or a wrong
    shape raise ``ValueError`` (and the motors are stopped).

    | index | action            | unit              |
    |-------|-------------------|-------------------|
    | 0     | left wheel speed  | fraction of max   |
    | 1     | right wheel speed | fraction of max   |

    ## Observation Space

    ``Box(0, 1023, (8,), float32)``: the raw IR proximity readings, higher = closer.

    | index | sensor          | index | sensor     |
    |-------|-----------------|-------|------------|
    | 0     | left 90°        | 4     | right 45°  |
    | 1     | left 45°        | 5     | right 90°  |
    | 2     | front-left      | 6     | rear-right |
    | 3     | front-right     | 7     | rear-left  |

    ## Rewards

    0 on every step, unless a ``task`` predicate says the task is completed: then 1.

    ## Starting State

    Wherever the robot stands: ``reset`` stops the motors, zeroes the position counters and
    reads the sensors; it does not move the robot (put it at the start before calling it).

    ## Episode End

    Never terminated, unless ``task(observation, info)`` returns True (success). Registered
    with a generous ``max_episode_steps=3000`` (5 minutes at 10 Hz); pass another to
    ``gym.make``. The env itself never truncates.

    ## Info

    The simulated envs' keys, with what the robot can know: ``is_success`` (from ``task``);
    ``phase`` and ``hands`` (always ``"unknown"``); ``pose``, ``(x_mm, y_mm, heading_rad)`` by
    odometry from the encoder counters since the last reset if ``odometry=True``, else NaNs
    (odometry costs an ``H`` exchange, 10-33 ms of the stage at 9600 baud, more as the counts
    grow); ``carrying`` and ``collision`` (always False: the robot senses neither);
    ``command`` (the native speeds sent); ``reward_terms``. And the timing:
    ``stage_overrun_s`` (how late this stage's ``D`` went out) and ``serial_s`` (time spent on
    the line in this step).

    ## Safety

    ``close()``, any exception inside ``reset`` or ``step`` (a timeout, a protocol error, a
    bad action, Ctrl-C while the env waits) and the interpreter's exit all send ``D,0,0``
    before the port is closed. While an env is open (and while it connects) in the main
    thread, SIGTERM (what ``kill``, ``timeout`` and supervisors send) and SIGHUP (the terminal
    or ssh session gone) are handled as Ctrl-C: they raise ``KeyboardInterrupt``, so the
    motors are stopped before the process ends (a handler the program had installed is called
    first; it is restored when the last env closes). If that
    handler defers the interrupt to a safe point (``DeferredInterrupts``, as recording and
    coaching use), the step goes on and the program stops and closes the env after it. A
    failed connection (a wrong reply, another firmware) also tries ``D,0,0`` once.

    The env cannot be copied or pickled (``TypeError``): a copy would share the serial port and
    close it under the original. Make another env with the same arguments instead.

    ## Arguments

    - ``port`` (required): a device or pyserial URL, e.g. ``/dev/ttyUSB0``, ``socket://host:4000``.
    - ``baudrate=9600``: the robot's start mode selects 9600 to 115200.
    - ``max_speed=20``: native units for an action of 1.0 (the robot's default profile).
    - ``timeout_s=0.25``: per reply, at most 60 s; a command gives up after
      ``(1 + retries) * timeout_s``.
    - ``task=None``: ``task(observation, info) -> bool``, True when the task is completed.
    - ``stage_duration_s=0.1``: the stage, at most 10 s; tests use shorter ones to run quickly.
    - ``odometry=False``, ``retries=1``, ``line_ending="\\r"``.
    - ``check_version=True``: refuse a BIOS other than the Khepera II's 5.x
      (``UnsupportedFirmware``); ``False`` tries it anyway.
    - ``render_mode=None`` or ``"rgb_array"``: the last readings as 8 bars (for teleop's window).

    ## Example

    >>> from psl_gym.envs.hardware.stub_world import StubWorld
    >>> from psl_gym.envs.hardware.virtual_robot import VirtualRobot
    >>> robot = VirtualRobot(StubWorld(proximity=(7,) * 8)).start()
    >>> env = KheperaSerialEnv(port=robot.port, odometry=True)
    >>> observation, info = env.reset(seed=0)
    >>> observation
    array([7., 7., 7., 7., 7., 7., 7., 7.], dtype=float32)
    >>> observation, reward, terminated, truncated, info = env.step(np.array([0.5, 0.5]))
    >>> info["command"], reward, terminated
    ((10, 10), 0.0, False)
    >>> env.close()
    >>> robot.last_speed_command
    (0, 0)
    >>> robot.close()
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": round(1 / STAGE_DURATION_S)}

    def __init__(
        self,
        port: str | None = None,
        baudrate: int = DEFAULT_BAUDRATE,
        max_speed: int = DEFAULT_MAX_SPEED,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        task: TaskPredicate | None = None,
        render_mode: str | None = None,
        stage_duration_s: float = STAGE_DURATION_S,
        odometry: bool = False,
        retries: int = DEFAULT_RETRIES,
        line_ending: str = DEFAULT_LINE_ENDING,
        check_version: bool = True,
    ) -> None:
        if port is None:  # TypeError, as for any missing argument
            raise TypeError(
                "KheperaSerial-v0 needs port=, e.g. gym.make('KheperaSerial-v0', "
                "port='/dev/ttyUSB0') or a pyserial URL such as 'socket://host:4000' "
                "(psl-gym's commands: --env-kwarg port=/dev/ttyUSB0)"
            )
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        if not 0 < stage_duration_s <= MAX_STAGE_DURATION_S:  # NaN and inf fail too
            raise ValueError(
                f"stage_duration_s must be positive and at most {MAX_STAGE_DURATION_S:g} s, "
                f"got {stage_duration_s!r}"
            )
        if task is not None and not callable(task):
            raise ValueError(f"task must be callable(observation, info) -> bool, got {task!r}")
        self.max_speed = check_max_speed(max_speed)
        self.observation_space = observation_space()
        self.action_space = action_space()
        self.render_mode = render_mode
        self.task = task
        self.odometry = odometry
        self.clock = StageClock(stage_duration_s)
        hooks = _hook_signals()  # before connecting: the robot may be driving already
        try:
            self.driver = KheperaDriver(
                port,
                baudrate,
                timeout_s=timeout_s,
                retries=retries,
                line_ending=line_ending,
                check_version=check_version,
            )
        except BaseException:
            _release_signals(hooks)
            raise
        # Stops and closes at close(), garbage collection or the interpreter's exit (any signal).
        self._finalizer = weakref.finalize(self, _shut_down, self.driver, hooks)
        self._pose = (math.nan, math.nan, math.nan)
        self._counters = (0, 0)
        self._observation = np.zeros(self.observation_space.shape, dtype=np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if options:
            raise ValueError(f"KheperaSerial-v0 takes no reset options, got {options!r}")
        with self._stopping_on_error():
            started = time.monotonic()
            self._send_control(STOP)
            if self.odometry:
                self.driver.set_position_counters(0, 0)
                self._counters, self._pose = (0, 0), (0.0, 0.0, 0.0)
            read_started = time.monotonic()
            observation = self._read_observation()
            self.clock.restart()
            self.clock.read_s = time.monotonic() - read_started
            info = self._info(STOP, serial_s=time.monotonic() - started, overrun_s=0.0)
        return observation, info

    def step(self, action: object) -> tuple[np.ndarray, float, bool, bool, dict]:
        with self._stopping_on_error():
            speeds = native_speeds(action, self.max_speed)
            overrun_s = self.clock.begin_stage()
            sent = time.monotonic()
            self._send_control(speeds)
            serial_s = time.monotonic() - sent
            self.clock.wait_to_read()
            read_started = time.monotonic()
            observation = self._read_observation()
            read_s = time.monotonic() - read_started
            self.clock.end_stage(read_s)
            info = self._info(speeds, serial_s=serial_s + read_s, overrun_s=overrun_s)
            success = bool(self.task(observation, info)) if self.task is not None else False
            reward = 1.0 if success else 0.0
            info["is_success"], info["reward_terms"] = success, {"task": reward}
        return observation, reward, success, False, info

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the last IR readings as bars (the robot itself is in the room)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to make")
            return None
        return sensor_bars(self._observation)

    def stop(self) -> bool:
        """Stop the motors (``D,0,0``) between episodes, where no reset has done it; True if the
        robot confirmed it. Never raises."""
        return self.driver.stop()

    def close(self) -> None:
        """Stop the motors and close the port (safe to call twice)."""
        self._finalizer()

    def __reduce_ex__(self, protocol: object) -> tuple:
        raise TypeError(
            "KheperaSerialEnv cannot be copied or pickled: the copy would share the open serial "
            f"port {self.driver.port!r} and close it under the original; make another env"
        )

    # --- device interface (rtgym's split: send control, read observation, default action) -----

    def _send_control(self, speeds: tuple[int, int]) -> None:
        self.driver.set_speeds(*speeds)

    def _read_observation(self) -> np.ndarray:
        observation = np.asarray(self.driver.read_proximity(), dtype=np.float32)
        if self.odometry:
            self._update_odometry(self.driver.read_position_counters())
        self._observation = observation
        return observation

    def _update_odometry(self, counters: tuple[int, int]) -> None:
        """Dead reckoning from the encoder counters (midpoint rule), mm and rad."""
        left_mm = (counters[0] - self._counters[0]) * MM_PER_PULSE
        right_mm = (counters[1] - self._counters[1]) * MM_PER_PULSE
        self._counters = (counters[0], counters[1])
        x_mm, y_mm, heading = self._pose
        turn = (right_mm - left_mm) / WHEEL_SPACING_MM
        forward = (left_mm + right_mm) / 2
        self._pose = (
            x_mm + forward * math.cos(heading + turn / 2),
            y_mm + forward * math.sin(heading + turn / 2),
            heading + turn,
        )

    @contextlib.contextmanager
    def _stopping_on_error(self) -> Iterator[None]:
        """On any exception (Ctrl-C included) send the default action, stop, and re-raise."""
        try:
            yield
        except BaseException:
            self.driver.stop()
            raise

    def _info(self, command: tuple[int, int], serial_s: float, overrun_s: float) -> dict:
        return {
            "is_success": False,
            "phase": UNKNOWN,
            "pose": self._pose,
            "carrying": False,
            "collision": False,
            "command": command,
            "hands": UNKNOWN,
            "reward_terms": {"task": 0.0},
            "stage_overrun_s": overrun_s,
            "serial_s": serial_s,
        }


BAR_IMAGE_SHAPE = (160, 8 * 30, 3)  # height, width (30 px per sensor), RGB


def sensor_bars(observation: np.ndarray) -> np.ndarray:
    """An RGB image of 8 bars, sensor 0 on the left, each as tall as its reading (0-1023)."""
    height, width, _ = BAR_IMAGE_SHAPE
    image = np.full(BAR_IMAGE_SHAPE, 255, dtype=np.uint8)
    bar_width = width // len(observation)
    for sensor, reading in enumerate(np.clip(observation, 0, IR_MAX_READING)):
        top = height - round(height * float(reading) / IR_MAX_READING)
        left = sensor * bar_width
        image[top:, left + 2 : left + bar_width - 2] = (200, 60, 40)
    return image
