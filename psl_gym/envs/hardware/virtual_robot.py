"""Run a virtual Khepera II on a pseudo-terminal, backed by a simulated world (prints its path).

    psl-gym virtual-robot KheperaLoad-v0          # first line: the port, e.g. /dev/pts/3
    psl-gym evaluate KheperaSerial-v0 --agent load.json --episodes 1 --env-kwarg port=/dev/pts/3

The virtual robot answers SerCom on a pty exactly as the firmware formats it
(``docs/serial-protocol.md``), so ``KheperaSerial-v0`` and the driver can be exercised end to end
without the robot. Its world advances in real time, by the wall-clock time between requests;
optionally the line's byte rate at the chosen baud is emulated (8N2 is 11 bits per byte: an N
exchange at 9600 baud takes ~50 ms). Tests inject faults: reply delay, dropped and garbled replies,
a hang-up, a banner.

Besides the speed mode of ``D`` (the world's drive follows the speeds), the robot has the
firmware's position mode: ``C`` sends each wheel to an absolute position count, on the
trapezoidal speed profile set by ``J``; each 10 ms control tick the virtual robot computes
the speed towards the target and sets it on the world's drive. ``K`` reports the controller's
status, ``P`` sets the motors' PWM (open loop), ``A`` and ``F`` store PID gains, ``I`` reads
the A/D inputs (``analog=``). The position counters wrap at 32 bits, as the robot's do.

The world is anything with the :class:`RobotWorld` methods: the simulated world of a task env
(``gym.make(env_id).unwrapped.world``) or ``stub_world.StubWorld``, a bare kinematic robot.
"""

from __future__ import annotations

import math
import os
import select
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from types import TracebackType
from typing import Any, Protocol

import numpy as np

from psl_gym.envs.hardware.protocol import (
    ANALOG_MAX,
    BITS_PER_BYTE,
    NUM_ANALOG_INPUTS,
    NUM_LEDS,
    POSITION_MODE,
    PWM_LIMIT,
    SPEED_MODE,
    MalformedRequest,
    format_reply,
    parse_request,
    wrap_counter,
)
from psl_gym.envs.khepera import NATIVE_SPEED_LIMIT, STAGE_DURATION_S
from psl_gym.envs.registration import make_env
from psl_gym.errors import InputError

VERSIONS = ("5.02", "5.01")  # BIOS, protocol (docs/serial-protocol.md)
# What a Khepera prints at reset, as K-Team's Khepera II FAQ quotes it (for "a Khepera", with
# the 5.01 ROM; a Khepera II's own date and revision may differ, and the line ends are ours).
DEFAULT_BANNER = (
    b"ROM of minirobot KHEPERA, Edoardo Franzi K-Team S.A. October 22, 1998 Rev. 5.01\r\n"
    b"Serial Communication Protocol\r\n"
)
CONTROL_TICK_S = 0.01  # the firmware's motor control period: 1 speed unit = 1 pulse a tick
DEFAULT_SPEED_PID = (3800, 800, 100)  # Kp, Ki, Kd: K-Team kMatlab's defaults for A
DEFAULT_POSITION_PID = (3000, 20, 4000)  # Kp, Ki, Kd: K-Team kMatlab's defaults for F
DEFAULT_SPEED_PROFILE = ((20, 64), (20, 64))  # J's defaults per wheel: max speed, acceleration
ACCELERATION_UNIT = 1 / 256  # J's acceleration unit: 1/256 speed unit per tick, per tick
POLL_INTERVAL_S = 0.02  # how often the serving thread checks for a stop request


class RobotWorld(Protocol):
    """What the virtual robot needs from a world (the simulated world has all of it)."""

    wheel_speeds: tuple[int, int]
    position_counters: tuple[int, int]

    def set_wheel_speeds(self, left: int, right: int) -> None: ...
    def advance(self, dt_s: float) -> None: ...
    def read_proximity(self) -> np.ndarray: ...
    def read_ambient(self) -> np.ndarray: ...
    def set_position_counters(self, left: int, right: int) -> None: ...


@dataclass
class Faults:
    """Faults to inject; counts apply to the next replies, the delay to every reply."""

    reply_delay_s: float = 0.0
    drop_replies: int = 0  # the next n replies are never sent (a lost reply)
    garble_replies: int = 0  # the next n replies are corrupted (line noise, wrong baud)
    hang_up: bool = False  # the next request closes the line instead of being answered


def garble(reply: bytes) -> bytes:
    """Line noise: every byte but the terminator flipped, so no parser can accept it."""
    return bytes(b ^ 0x5A for b in reply[:-2]) + reply[-2:]


class VirtualRobot:
    """A SerCom robot on a pty: :attr:`port` is the path a client opens.

    ``baud`` emulates the line's byte rate (None: instant replies). ``banner`` is printed
    before the first reply, as a robot powered up just as the client connected. ``versions``
    is what ``B`` answers (BIOS, protocol): another firmware for tests.

    For tests, from the same process: :meth:`inject` sets :class:`Faults`; :attr:`requests`
    logs every request line and :attr:`last_speed_command` the last ``D``; :meth:`wait_for`
    waits for a condition on them (the robot answers in its own thread).

    >>> from psl_gym.envs.hardware.stub_world import StubWorld
    >>> with VirtualRobot(StubWorld()) as robot:
    ...     robot.port.startswith("/dev/")
    True
    """

    def __init__(
        self,
        world: RobotWorld,
        baud: int | None = None,
        banner: bytes | None = None,
        versions: tuple[str, str] = VERSIONS,
        analog: tuple[int, ...] = (0,) * NUM_ANALOG_INPUTS,
    ) -> None:
        if baud is not None and (not isinstance(baud, int) or baud <= 0):
            raise ValueError(f"baud must be a positive integer or None, got {baud!r}")
        if len(analog) != NUM_ANALOG_INPUTS or not all(0 <= a <= ANALOG_MAX for a in analog):
            raise ValueError(f"analog needs {NUM_ANALOG_INPUTS} readings 0..{ANALOG_MAX}")
        self.world = world
        self.versions = versions
        self.analog = tuple(int(a) for a in analog)  # what I,n reads on channel n
        self.speed_pid = DEFAULT_SPEED_PID  # A's gains; stored, the world's drive has its own
        self.position_pid = DEFAULT_POSITION_PID  # F's gains; stored likewise
        self.speed_profile = DEFAULT_SPEED_PROFILE  # J's (max speed, acceleration) per wheel
        self.position_target: tuple[int, int] | None = None  # C's target; None: speed mode
        self.pwm: tuple[int, int] | None = None  # the last P's duty cycles
        self._speed_target = (0, 0)  # what the speed controller aims at (D, or P's speeds)
        self._profile_speeds = [0.0, 0.0]  # position mode's speed per wheel, native units
        self.byte_time_s = BITS_PER_BYTE / baud if baud else 0.0
        self.faults = Faults()
        self.requests: list[bytes] = []  # every request line received, oldest first
        self.last_speed_command: tuple[int, int] | None = None  # the last valid D's speeds
        self.leds = [0] * NUM_LEDS
        self._pending_banner = banner
        self._changed = threading.Condition()  # guards the world, the faults and the logs
        self._stopping = threading.Event()
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing: a raw serial line
        os.set_blocking(self._master, False)  # never block on a client that stopped reading
        self.port = os.ttyname(self._slave)
        self.connected = True
        self._thread = threading.Thread(target=self._serve, name="virtual-khepera", daemon=True)
        self._last_advance_s = time.monotonic()

    # --- control from tests ------------------------------------------------------------------

    def inject(self, **changes: float | int | bool) -> None:
        """Change :class:`Faults` fields, e.g. ``inject(drop_replies=2)``."""
        known = {f.name for f in fields(Faults)}
        unknown = set(changes) - known
        if unknown:
            raise ValueError(f"unknown faults {sorted(unknown)}; known: {sorted(known)}")
        with self._changed:
            for name, value in changes.items():
                setattr(self.faults, name, value)

    def wait_for(self, predicate: Callable[[VirtualRobot], bool], timeout_s: float) -> bool:
        """Wait until ``predicate(self)`` holds (checked after each request); its last value."""
        with self._changed:
            return self._changed.wait_for(lambda: predicate(self), timeout=timeout_s)

    # --- lifetime ----------------------------------------------------------------------------

    def start(self) -> VirtualRobot:
        self._last_advance_s = time.monotonic()
        self._thread.start()
        return self

    def serve_forever(self) -> None:
        """Answer requests in this thread until :meth:`close` (or Ctrl-C)."""
        self._last_advance_s = time.monotonic()
        self._serve()

    def close(self) -> None:
        self._stopping.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self._hang_up()

    def __enter__(self) -> VirtualRobot:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    # --- serving -----------------------------------------------------------------------------

    def _serve(self) -> None:
        buffer = bytearray()
        while self.connected and not self._stopping.is_set():
            readable, _, _ = select.select([self._master], [], [], POLL_INTERVAL_S)
            if not readable:
                continue
            try:
                buffer += os.read(self._master, 1024)
            except BlockingIOError:
                continue
            except OSError:
                break
            while self.connected and (end := _line_end(buffer)) >= 0:
                line, buffer = bytes(buffer[:end]), buffer[end + 1 :]
                if line:  # an empty line is the LF of a CR LF ending
                    self._handle(line)

    def _handle(self, line: bytes) -> None:
        self._sleep(self.byte_time_s * (len(line) + 1))  # the request's time on the line
        with self._changed:
            self.requests.append(line)
            faults = replace(self.faults)  # this request's faults; counts are used up
            self.faults.drop_replies = max(0, faults.drop_replies - 1)
            self.faults.garble_replies = max(0, faults.garble_replies - 1)
            self.faults.hang_up = False
            if not faults.hang_up:
                self._advance_world()
                reply = self._reply_to(line)
            self._changed.notify_all()
        if faults.hang_up:
            self._hang_up()
            return
        banner, self._pending_banner = self._pending_banner, None
        self._sleep(faults.reply_delay_s)
        if faults.drop_replies:
            return
        if faults.garble_replies:
            reply = garble(reply)
        self._send((banner or b"") + reply)

    def _advance_world(self) -> None:
        """Bring the world to now, in steps no longer than a control stage; in position mode
        in whole control ticks, steering each one (the rest of a tick waits for the next)."""
        now = time.monotonic()
        if self.position_target is not None:
            ticks = int((now - self._last_advance_s) / CONTROL_TICK_S)
            for _ in range(ticks):
                self._steer_to_target(self.position_target)
                self.world.advance(CONTROL_TICK_S)
            self._last_advance_s += ticks * CONTROL_TICK_S
            return
        elapsed_s, self._last_advance_s = now - self._last_advance_s, now
        while elapsed_s > 1e-9:
            dt_s = min(elapsed_s, STAGE_DURATION_S)
            self.world.advance(dt_s)
            elapsed_s -= dt_s

    def _steer_to_target(self, target: tuple[int, int]) -> None:
        """One control tick of position mode: each wheel's speed on its J profile (speed up by
        the acceleration to the max speed, hold it, brake to stop on the target)."""
        speeds = []
        for wheel, (goal, counter) in enumerate(zip(target, self._counters(), strict=True)):
            max_speed, acceleration = self.speed_profile[wheel]
            change = acceleration * ACCELERATION_UNIT  # speed units per tick
            remaining = goal - counter  # pulses
            # The fastest speed v from which braking at `change` a tick still stops on the
            # target: the ticks of braking cover v + (v - change) + ... = v^2 / 2c + v / 2.
            stoppable = math.sqrt(change**2 / 4 + 2 * change * abs(remaining)) - change / 2
            wanted = math.copysign(min(max_speed, stoppable), remaining)
            speed = self._profile_speeds[wheel]
            speed = min(max(wanted, speed - change), speed + change)
            self._profile_speeds[wheel] = speed
            command = round(speed)
            if command == 0 and speed * remaining > 0:  # the least drive: a pulse a tick
                command = 1 if remaining > 0 else -1
            # A tick at speed s moves s pulses: never past the target.
            speeds.append(max(-abs(remaining), min(abs(remaining), command)))
        self.world.set_wheel_speeds(*speeds)

    def _counters(self) -> tuple[int, int]:
        """The position counters as the robot's 32-bit registers hold them."""
        left, right = self.world.position_counters
        return wrap_counter(int(left)), wrap_counter(int(right))

    def _motion_status(self) -> tuple[int, ...]:
        """K's values per wheel: on target (1/0), mode, error (pulses, or speed units)."""
        speeds, counters = self.world.wheel_speeds, self._counters()
        status: list[int] = []
        for wheel in (0, 1):
            if self.position_target is None:
                error = self._speed_target[wheel] - speeds[wheel]
                status += [int(error == 0), SPEED_MODE, error]
            else:
                error = self.position_target[wheel] - counters[wheel]
                status += [int(error == 0 and speeds[wheel] == 0), POSITION_MODE, error]
        return tuple(status)

    def _drive_at(self, speeds: tuple[int, int]) -> None:
        """Speed mode: the world's drive follows ``speeds`` (native units)."""
        self.position_target = None
        self._speed_target = speeds
        self.world.set_wheel_speeds(*speeds)

    def _reply_to(self, line: bytes) -> bytes:
        try:
            letter, args = parse_request(line)
        except MalformedRequest as exc:
            return exc.reply
        world = self.world
        if letter == "B":
            return format_reply("B", self.versions)
        if letter == "D":
            self._drive_at(args)
            self.last_speed_command = args
        elif letter == "P":  # ASSUMPTION: open loop, full duty cycle is full speed
            self.pwm = args
            self._drive_at(tuple(round(d * NATIVE_SPEED_LIMIT / PWM_LIMIT) for d in args))
        elif letter == "C":
            if self.position_target is None:  # the profile starts from the current speeds
                self._profile_speeds = [float(s) for s in world.wheel_speeds]
            self.position_target = args
        elif letter == "G":
            world.set_position_counters(*args)
        elif letter == "A":
            self.speed_pid = args
        elif letter == "F":
            self.position_pid = args
        elif letter == "J":
            self.speed_profile = (args[:2], args[2:])
        elif letter == "L":
            led, action = args
            self.leds[led] = 1 - self.leds[led] if action == 2 else action
        elif letter in "EHIKNO":
            values = {
                "E": lambda: world.wheel_speeds,
                "H": self._counters,
                "I": lambda: (self.analog[args[0]],),
                "K": self._motion_status,
                "N": world.read_proximity,
                "O": world.read_ambient,
            }[letter]()
            return format_reply(letter, tuple(int(v) for v in values))
        return format_reply(letter)

    def _send(self, data: bytes) -> None:
        self._sleep(self.byte_time_s * len(data))
        try:
            os.write(self._master, data)
        except BlockingIOError:
            pass  # the client is not reading: the bytes are lost, as on a real line
        except OSError:
            self._hang_up()

    def _sleep(self, duration_s: float) -> None:
        if duration_s > 0:
            self._stopping.wait(duration_s)

    def _hang_up(self) -> None:
        """Close both ends of the pty: the client's next read or write fails."""
        if self.connected:
            self.connected = False
            os.close(self._master)
            os.close(self._slave)


def _line_end(buffer: bytearray) -> int:
    """Index of the first CR or LF in ``buffer``, or -1."""
    ends = [i for i in (buffer.find(b"\r"), buffer.find(b"\n")) if i >= 0]
    return min(ends) if ends else -1


def make_world(env_id: str, seed: int) -> tuple[Any, Any]:
    """The world of the simulated env ``env_id`` after ``reset(seed=seed)``, and the env."""
    env = make_env(env_id)
    env.reset(seed=seed)
    world = getattr(env.unwrapped, "world", None)
    if world is None:
        env.close()
        raise InputError(f"{env_id!r} has no simulated world to back a virtual robot")
    return world, env
