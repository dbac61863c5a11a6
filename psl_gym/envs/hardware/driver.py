"""A pyserial connection to a Khepera II speaking SerCom: one method per command.

Serial settings are the robot's: 8 data bits, no parity, 2 stop bits, no flow control, 9600
baud unless the robot's start mode selects another rate. Any pyserial URL works as the port
(``/dev/ttyUSB0``, ``socket://host:port``, ``rfc2217://host:port``), by ``serial.serial_for_url``.

The rules every command follows:

- before a request, stale input (a late reply to an earlier request) is discarded;
- a reply that comes later still is recognised by its letter: a line answering an earlier
  request that is still outstanding (one whose reply never came in its time) is dropped, in
  order, so that one late reply cannot shift every later reply by one request;
- each attempt waits at most ``timeout_s`` for the reply line; a line that has begun by then
  gets the time the longest reply takes on the line (:attr:`KheperaDriver.line_time_s`) to
  end, so that a reply straddling the timeout is read, not taken for garbage. A command returns
  or raises within :attr:`KheperaDriver.command_budget_s`;
- a lost reply (nothing at all arrived) is retried ``retries`` times, re-sending the request;
  every command is idempotent except an LED toggle, which is never re-sent;
- a reply carries its request's letter only: a late reply to an earlier request with the
  same letter is taken for this one's. For a retry (the same request) that is right; for a
  ``D`` after a ``D`` that went unanswered, :meth:`KheperaDriver.stop`'s confirmation may be
  the earlier one's;
- a reply that arrived but is wrong (malformed, longer than any reply, or a value outside the
  firmware's range: a reading outside 0..1023, a speed outside +-127) is not retried: a wrong
  baud rate garbles every reply, and retrying would only hide it. It raises
  :class:`ProtocolError` with the bytes received;
- once a whole command went unanswered the line is taken as dead: later commands get one
  attempt each (no retries) until a reply comes again, so that a dead line does not cost the
  full budget on every step;
- after a failure, :meth:`KheperaDriver.stop` tries ``D,0,0`` once (one timeout), not retried.

At connect the power-up banner is flushed (input discarded, then the last
``MAX_BANNER_LINES`` lines before the reply to ``B`` are kept in :attr:`KheperaDriver.banner`)
and the BIOS version checked. If connecting fails on a line that may be alive (a wrong reply,
another firmware, an interrupt), ``D,0,0`` is tried once before the port is closed: the robot
may be driving from an earlier session.

A driver cannot be copied or pickled: a copy would share the port's file descriptor and close
it under the original.
"""

from __future__ import annotations

import numbers
import time
from types import TracebackType

import serial

from psl_gym.envs.hardware.protocol import (
    BITS_PER_BYTE,
    DEFAULT_LINE_ENDING,
    LONGEST_REPLY_BYTES,
    REPLY_END,
    KheperaError,
    MotionStatus,
    PositionCounters,
    ProtocolError,
    Reply,
    RobotDisconnected,
    RobotTimeout,
    UnsupportedFirmware,
    Versions,
    WheelSpeeds,
    check_reply_range,
    encode_request,
    parse_reply,
    version_tuple,
)

try:  # reset_input_buffer on a vanished tty raises termios.error, which is not an OSError
    from termios import error as _TermiosError
except ImportError:  # Windows
    _TermiosError = OSError
PORT_ERRORS = (serial.SerialException, OSError, _TermiosError)

__all__ = [
    "KheperaDriver",
    "KheperaError",
    "ProtocolError",
    "RobotDisconnected",
    "RobotTimeout",
    "UnsupportedFirmware",
]

DEFAULT_BAUDRATE = 9600
DEFAULT_TIMEOUT_S = 0.25  # an N exchange takes ~50 ms at 9600 baud
# The longest wait for a reply: a robot silent for a minute is gone (and an infinite or absurd
# timeout would overflow the operating system's timers at the first read).
MAX_TIMEOUT_S = 60.0
DEFAULT_RETRIES = 1
SUPPORTED_BIOS_MAJOR = 5  # the Khepera II's BIOS 5.x (b,5.02,5.01; docs/serial-protocol.md)
MAX_REPLY_BYTES = 256  # longer than any reply: a line this long is garbage
MAX_BANNER_LINES = 32  # the banner lines kept: a line flooding garbage must not fill memory
MAX_BAUDRATE = 4_000_000  # beyond any UART's rate (the Khepera II's highest is 115200)
LINE_SLACK_S = 0.02  # the operating system's delay in passing on bytes that have arrived
MAX_OUTSTANDING = 16  # requests remembered as awaiting a reply (for dropping late replies)


def _only_echoes(lines: list[bytes], request: bytes) -> bool:
    """Whether ``lines`` are nothing but ``request`` coming back, whatever the line endings."""
    text = b"".join(lines).replace(b"\r", b"").replace(b"\n", b"")
    return bool(text) and text == request * (len(text) // len(request))


class KheperaDriver:
    """An open connection to one robot; use as a context manager or call :meth:`close`.

    >>> from psl_gym.envs.hardware.stub_world import StubWorld
    >>> from psl_gym.envs.hardware.virtual_robot import VirtualRobot
    >>> with VirtualRobot(StubWorld()) as robot, KheperaDriver(robot.port) as khepera:
    ...     khepera.set_speeds(10, -10)
    ...     khepera.read_speeds()
    WheelSpeeds(left=10, right=-10)
    """

    def __init__(
        self,
        port: str,
        baudrate: int = DEFAULT_BAUDRATE,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        retries: int = DEFAULT_RETRIES,
        line_ending: str = DEFAULT_LINE_ENDING,
        check_version: bool = True,
    ) -> None:
        if not (_is_number(timeout_s) and 0 < timeout_s <= MAX_TIMEOUT_S):  # NaN fails too
            raise ValueError(
                f"timeout_s must be positive and at most {MAX_TIMEOUT_S:g} s, got {timeout_s!r}"
            )
        if not _is_count(retries) or retries < 0:
            raise ValueError(f"retries must be a non-negative integer, got {retries!r}")
        if not _is_count(baudrate) or not 0 < baudrate <= MAX_BAUDRATE:  # 0 would hang up
            raise ValueError(
                f"baudrate must be an integer from 1 to {MAX_BAUDRATE}, got {baudrate!r}"
            )
        encode_request("B", line_ending=line_ending)  # validates line_ending early
        self.port = port
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        self.line_ending = line_ending
        # how long the longest reply takes on the line, at the line's byte rate
        self.line_time_s = LONGEST_REPLY_BYTES * BITS_PER_BYTE / int(baudrate) + LINE_SLACK_S
        self.banner: list[bytes] = []
        self._pending = bytearray()  # bytes read past the end of the last line
        self._mid_line = False  # see _discard_input
        # Letters of the requests sent whose replies have not been read, oldest first.
        self._outstanding: list[str] = []
        self._dead = False  # a whole command went unanswered: no retries until a reply comes
        self._failed = False  # the last command raised: stop() tries once
        self._disconnected = False  # the port went away: nothing more can be sent
        try:
            self._serial = serial.serial_for_url(
                port,
                baudrate=baudrate,
                bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE,
                stopbits=serial.STOPBITS_TWO,
                timeout=self.timeout_s,
                write_timeout=self.timeout_s,
            )
        except PORT_ERRORS as exc:  # a bad baud rate or URL scheme stays a ValueError
            raise RobotDisconnected(f"could not open port {port!r}: {exc}") from exc
        try:
            self.versions = self._handshake()
            if check_version:
                self._check_version(self.versions)
        except BaseException:
            self._failed = True
            self.stop()  # once: the robot may be answering, and driving
            self._serial.close()
            raise

    # --- the commands ----------------------------------------------------------------------

    def read_versions(self) -> Versions:
        """``B``: the BIOS and protocol versions."""
        return self.command("B")

    def set_speeds(self, left: int, right: int) -> None:
        """``D``: wheel speeds in native units (8 mm/s each, -127..127)."""
        self.command("D", (left, right))

    def read_speeds(self) -> WheelSpeeds:
        """``E``: the current wheel speeds in native units."""
        return self.command("E")

    def set_position_counters(self, left: int, right: int) -> None:
        """``G``: overwrite the encoder counters (pulses)."""
        self.command("G", (left, right))

    def read_position_counters(self) -> PositionCounters:
        """``H``: the encoder counters (pulses of 0.08 mm)."""
        return self.command("H")

    def read_proximity(self) -> tuple[int, ...]:
        """``N``: the 8 IR proximity readings, 0 (far) to 1023 (touching)."""
        return self.command("N")

    def read_ambient(self) -> tuple[int, ...]:
        """``O``: the 8 ambient-light readings (~500 in the dark)."""
        return self.command("O")

    def set_led(self, led: int, action: int) -> None:
        """``L``: LED ``led`` (0 or 1) off (0), on (1) or toggle (2)."""
        self.command("L", (led, action), retry=action != 2)

    def set_speed_pid(self, kp: int, ki: int, kd: int) -> None:
        """``A``: the speed controller's gains (K-Team's defaults: 3800, 800, 100)."""
        self.command("A", (kp, ki, kd))

    def move_to_position(self, left: int, right: int) -> None:
        """``C``: drive each wheel to an absolute position count (pulses, +-2**23), on the
        :meth:`configure_speed_profile` profile; :meth:`motion_status` tells when it is there.
        Position mode lasts until the next :meth:`set_speeds` (or :meth:`stop`)."""
        self.command("C", (left, right))

    def set_position_pid(self, kp: int, ki: int, kd: int) -> None:
        """``F``: the position controller's gains (K-Team's defaults: 3000, 20, 4000)."""
        self.command("F", (kp, ki, kd))

    def read_analog(self, channel: int) -> int:
        """``I``: the 10-bit A/D reading (0..1023) of input ``channel`` (0..5)."""
        return self.command("I", (channel,))[0]

    def configure_speed_profile(
        self,
        max_speed_left: int,
        acceleration_left: int,
        max_speed_right: int,
        acceleration_right: int,
    ) -> None:
        """``J``: position mode's trapezoid per wheel: max speed (native units, default 20)
        and acceleration (1/256 unit per 10 ms, per 10 ms; default 64, i.e. 25 units/s^2)."""
        self.command("J", (max_speed_left, acceleration_left, max_speed_right, acceleration_right))

    def motion_status(self) -> MotionStatus:
        """``K``: per wheel, target reached, control mode and the controller's error."""
        return self.command("K")

    def set_pwm(self, left: int, right: int) -> None:
        """``P``: the motors' PWM duty cycles (-255..255), open loop: no speed control.
        :meth:`stop` still stops them (``D,0,0``)."""
        self.command("P", (left, right))

    def stop(self) -> bool:
        """Send ``D,0,0`` without raising; True if the robot confirmed it.

        Used on every failure path: the robot must not keep driving after an error. After a
        failed command it is tried once, within one timeout: the line may be dead.
        """
        if self._disconnected or not self._serial.is_open:
            return False
        try:
            self.command("D", (0, 0), retry=not self._failed)
        except (KheperaError, *PORT_ERRORS):
            return False
        return True

    # --- the exchange ------------------------------------------------------------------------

    @property
    def command_budget_s(self) -> float:
        """The longest any command takes before it returns or raises."""
        return (1 + self.retries) * (self.timeout_s + self.line_time_s)

    def command(self, letter: str, args: tuple[int, ...] = (), retry: bool = True) -> Reply:
        """Send one request and return its parsed reply (see :func:`protocol.parse_reply`)."""
        request = encode_request(letter, args, self.line_ending)
        attempts = 1 + (self.retries if retry and not self._dead else 0)
        try:
            reply = self._exchange(letter, request, attempts)
        except RobotDisconnected:
            self._failed = self._disconnected = True
            raise
        except BaseException:
            self._failed = True
            raise
        self._failed = False
        return reply

    def _exchange(self, letter: str, request: bytes, attempts: int) -> Reply:
        for _ in range(attempts):
            self._discard_input()
            self._send_request(letter, request)
            line = self._read_reply(letter)
            if line:
                self._dead = False
                return check_reply_range(letter, parse_reply(letter, line), line)
        self._dead = True
        raise RobotTimeout(
            f"no reply to {request!r} from {self.port!r} within {self.timeout_s} s "
            f"({attempts} attempt{'s' if attempts > 1 else ''})"
        )

    def _handshake(self) -> Versions:
        """Flush the banner and read the versions: any line before ``b,...`` is banner.

        Each attempt has ``timeout_s`` in all, however many banner lines come in it.
        """
        self._discard_input()
        for _ in range(1 + self.retries):
            self._send_request("B", encode_request("B", (), self.line_ending))
            deadline = time.monotonic() + self.timeout_s
            while line := self._read_line(deadline):
                if line.startswith(b"b,") and line.endswith(REPLY_END):
                    self._answered("B")
                    return parse_reply("B", line)
                self.banner = [*self.banner[1 - MAX_BANNER_LINES :], line]
        if self.banner and _only_echoes(self.banner, b"B"):  # a loopback, a cooked tty
            raise ProtocolError(
                f"no reply to B from {self.port!r}, only the requests sent coming back: the "
                "port echoes (a loopback plug, or a terminal not in raw mode?); SerCom does not",
                b"".join(self.banner[-3:]),
            )
        if self.banner:  # something answers, but not SerCom: a wrong baud garbles every line
            raise ProtocolError(
                f"no reply to B from {self.port!r}, only other lines: is the baud right?",
                b"".join(self.banner[-3:]),
            )
        raise RobotTimeout(f"no reply to B from {self.port!r}: is the robot on, at this baud?")

    def _check_version(self, versions: Versions) -> None:
        if version_tuple(versions.bios)[0] != SUPPORTED_BIOS_MAJOR:
            raise UnsupportedFirmware(
                f"BIOS {versions.bios} is not a Khepera II BIOS {SUPPORTED_BIOS_MAJOR}.x "
                "(pass check_version=False to try anyway)",
                ",".join(("b", *versions)).encode("ascii"),
            )

    def _discard_input(self) -> None:
        # A half line thrown away: its tail, still on its way, is no reply (``_read_reply``)
        self._mid_line = bool(self._pending) and not self._pending.endswith(b"\n")
        self._pending = bytearray()
        try:
            self._serial.reset_input_buffer()
        except PORT_ERRORS as exc:
            raise RobotDisconnected(f"port {self.port!r} went away: {exc}") from exc

    def _write(self, data: bytes) -> None:
        try:
            self._serial.write(data)
        except serial.SerialTimeoutException as exc:
            raise RobotTimeout(f"could not send {data!r} within {self.timeout_s} s") from exc
        except PORT_ERRORS as exc:
            raise RobotDisconnected(f"port {self.port!r} went away: {exc}") from exc

    def _send_request(self, letter: str, request: bytes) -> None:
        self._write(request)
        self._outstanding = [*self._outstanding[1 - MAX_OUTSTANDING :], letter]

    def _read_reply(self, letter: str) -> bytes:
        """The reply line to the request ``letter`` within ``timeout_s``; b"" if none came.

        Replies to earlier outstanding requests are dropped on the way, by letter and order (the
        firmware answers in order). Any other line is returned for the parser to refuse; a line
        longer than any reply, or one begun in time that has not ended a line's time later, is
        a ProtocolError.
        """
        deadline = time.monotonic() + self.timeout_s
        while line := self._read_line(deadline):
            if len(line) > MAX_REPLY_BYTES:
                raise ProtocolError(f"a line longer than any reply ({MAX_REPLY_BYTES} bytes)", line)
            if not line.endswith(b"\n"):
                self._pending[:0] = line  # given up: the next command's discard drops it
                waited_s = self.timeout_s + self.line_time_s
                raise ProtocolError(f"incomplete reply within {waited_s:.3g} s", line)
            replied = _reply_letter(line)
            if self._mid_line:  # the first line since a half line was discarded: its tail?
                self._mid_line = False
                if not replied:
                    continue
            if not line.endswith(REPLY_END):
                raise ProtocolError("reply not ended by \\r\\n", line)
            if replied == letter or replied not in self._outstanding[:-1]:
                self._answered(letter)
                return line
            self._answered(replied)  # a late reply to an earlier request: not this one's
        return b""

    def _read_line(self, deadline: float) -> bytes:
        """The next line by ``deadline``; one begun by then may end until ``line_time_s``
        after it (once per deadline, so a command keeps to its budget)."""
        late = time.monotonic() >= deadline  # what is pending now may have begun after it
        line = self._read_raw_line(deadline)
        if line and len(line) <= MAX_REPLY_BYTES and not line.endswith(b"\n"):
            self._pending[:0] = line
            if late:  # not begun in time: no reply in time (the retry's discard drops it)
                return b""
            line = self._read_raw_line(deadline + self.line_time_s)
        return line

    def _answered(self, letter: str) -> None:
        """Forget the oldest outstanding ``letter`` and the requests before it (their replies
        were lost: the firmware answers in order)."""
        if letter in self._outstanding:
            del self._outstanding[: self._outstanding.index(letter) + 1]

    def _read_raw_line(self, deadline: float) -> bytes:
        """Bytes up to and including the next LF, or whatever came by ``deadline`` (monotonic).

        pyserial's ``read_until`` can overrun its timeout by a whole timeout (each byte's read
        gets the full timeout), so the deadline is enforced here. Bytes after the line's end
        stay in ``_pending`` for the next line (the banner arrives as several lines at once).
        """
        try:
            while b"\n" not in self._pending:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or len(self._pending) > MAX_REPLY_BYTES:
                    break
                self._serial.timeout = remaining
                self._pending += self._serial.read(max(1, self._serial.in_waiting))
        except PORT_ERRORS as exc:
            raise RobotDisconnected(f"port {self.port!r} went away: {exc}") from exc
        end = self._pending.find(b"\n") + 1 or len(self._pending)
        end = min(end, MAX_REPLY_BYTES + 1)  # longer is garbage: its callers refuse it
        line, self._pending = bytes(self._pending[:end]), self._pending[end:]
        return line

    # --- lifetime ----------------------------------------------------------------------------

    @property
    def is_open(self) -> bool:
        return self._serial.is_open

    def close(self) -> None:
        """Stop the motors (best effort) and close the port; safe to call twice."""
        if self._serial.is_open:
            try:
                self.stop()
            finally:
                self._serial.close()

    def __reduce_ex__(self, protocol: object) -> tuple:
        raise TypeError(
            f"a {type(self).__name__} cannot be copied or pickled: the copy would share the "
            f"open port {self.port!r} and close it under the original; open another driver"
        )

    def __enter__(self) -> KheperaDriver:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


def _is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _is_count(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _reply_letter(line: bytes) -> str:
    """The request letter a reply line answers (``b"n,1,..."`` -> ``"N"``), or "" if none."""
    head = line.split(b",", 1)[0].rstrip(b"\r\n")
    return head.decode("ascii").upper() if len(head) == 1 and head.islower() else ""
