"""The Khepera II "SerCom" ASCII protocol: encoding requests, parsing replies.

Formats and their sources: ``docs/serial-protocol.md``.

Both ends live here so that the driver and the virtual robot cannot disagree on a format: the
driver encodes requests and parses replies, the virtual robot parses requests and formats
replies. No serial port and no gymnasium here, only bytes.

A request is an upper-case letter, comma-separated decimal arguments and a line ending; the
reply starts with the same letter in lower case and ends with ``\\r\\n``:

>>> encode_request("D", (10, -10))
b'D,10,-10\\r'
>>> parse_reply("N", b"n,12,5,0,1023,44,60,7,9\\r\\n")
(12, 5, 0, 1023, 44, 60, 7, 9)
>>> parse_reply("H", b"h,-120,340\\r\\n")
PositionCounters(left=-120, right=340)
>>> parse_request(b"L,1,2\\r")
('L', (1, 2))
>>> format_reply("E", (3, -4))
b'e,3,-4\\r\\n'
"""

from __future__ import annotations

from dataclasses import dataclass
from numbers import Integral
from typing import NamedTuple

from psl_gym.envs.khepera import NATIVE_SPEED_LIMIT, NUM_IR_SENSORS

REPLY_END = b"\r\n"
LINE_ENDINGS = ("\r", "\n", "\r\n")  # the firmware accepts CR or LF after a request
DEFAULT_LINE_ENDING = "\r"
UNKNOWN_COMMAND_REPLY = b"Command not found\r\n"  # seen in K-Team's kMatlab docs
PROTOCOL_ERROR_REPLY = b"z,Protocol error\r\n"  # malformed arguments (KiKS; likely firmware)
COUNTER_LIMIT = 2**31 - 1  # position counters are 32-bit signed pulse counts (they wrap)
MAX_NUMBER_DIGITS = 10  # the longest number a reply carries: a 32-bit counter, 2147483648
MAX_VERSION_DIGITS = 5  # a version's part ("5", "02"): longer is garbage, not a version
# The longest reply the firmware sends: N's "n," and 8 readings of 4 digits, commas, CR LF
LONGEST_REPLY_BYTES = 2 + 8 * 4 + 7 + 2
BITS_PER_BYTE = 11  # on the line (8N2): start bit, 8 data bits, 2 stop bits
TARGET_LIMIT = 2**23 - 2  # the farthest C target in pulses (RoadNarrows KheCmdBase: +-670 m)
LED_ACTIONS = {0: "off", 1: "on", 2: "toggle"}
NUM_LEDS = 2
NUM_ANALOG_INPUTS = 6  # A/D channels 0-2 serve the base, 3-5 the user (RoadNarrows KheCmdBase)
ANALOG_MAX = 1023  # 10-bit A/D readings
PWM_LIMIT = 255  # P's duty cycle, -255..255 (K-Team's kMatlab kSetPWM)
PID_GAIN_LIMIT = 2**15 - 1  # ASSUMPTION: A's and F's gains as 16-bit non-negative integers
PROFILE_ACCELERATION_LIMIT = 255  # ASSUMPTION: J's acceleration fits a byte (default 64)
# K's mode field. Sources disagree: KiKS sets 1 on C and 0 on D, Player's driver reads 1 as
# position mode; K-Team's kMatlab kStatus labels 1 "SPEED", but its own sample session shows
# that 1 right after a C. We follow the robot's values as reported: 1 after C, 0 after D.
SPEED_MODE = 0
POSITION_MODE = 1


class KheperaError(Exception):
    """Base class of every failure talking to the robot."""


class RobotTimeout(KheperaError):
    """No (complete) reply arrived within the timeout, after the retries."""


class RobotDisconnected(KheperaError):
    """The port could not be opened, or it went away (cable pulled, robot off, pty closed)."""


class ProtocolError(KheperaError):
    """A reply that is not what the firmware sends for the request; ``received`` holds its bytes."""

    def __init__(self, message: str, received: bytes = b"") -> None:
        super().__init__(f"{message}: received {received!r}")
        self.received = received


class UnsupportedFirmware(ProtocolError):
    """The robot answered ``B`` with versions this driver was not written for."""


class Versions(NamedTuple):
    """The reply to ``B``: BIOS and protocol versions, as the firmware prints them."""

    bios: str
    protocol: str


class WheelSpeeds(NamedTuple):
    """The reply to ``E``, in native speed units (1 unit = 8 mm/s)."""

    left: int
    right: int


class PositionCounters(NamedTuple):
    """The reply to ``H``, in encoder pulses (0.08 mm each)."""

    left: int
    right: int


class MotionStatus(NamedTuple):
    """The reply to ``K``, per wheel: target reached (1/0), mode (:data:`POSITION_MODE` or
    :data:`SPEED_MODE`) and the controller's error (pulses, or speed units in speed mode)."""

    left_on_target: int
    left_mode: int
    left_error: int
    right_on_target: int
    right_mode: int
    right_error: int


@dataclass(frozen=True)
class CommandSpec:
    """One SerCom command: its request arguments' valid ranges and its reply's shape."""

    letter: str
    meaning: str
    arg_ranges: tuple[tuple[int, int], ...]  # inclusive (low, high) per request argument
    reply_values: int  # number of comma-separated values after the reply letter
    reply_range: tuple[int, int] | None = None  # inclusive range of every reply value, if known


_SPEED = (-NATIVE_SPEED_LIMIT, NATIVE_SPEED_LIMIT)
_COUNTER = (-COUNTER_LIMIT - 1, COUNTER_LIMIT)
_TARGET = (-TARGET_LIMIT, TARGET_LIMIT)
_GAIN = (0, PID_GAIN_LIMIT)
_PWM = (-PWM_LIMIT, PWM_LIMIT)
_PROFILE = ((0, NATIVE_SPEED_LIMIT), (0, PROFILE_ACCELERATION_LIMIT))  # max speed, acceleration
_READING = (0, ANALOG_MAX)  # the 10-bit A/D behind the IR sensors (N, O) and the inputs (I)
# The formats of the Khepera II manual's Appendix A as public clients use them (K-Team's
# kMatlab, RoadNarrows' KheCmd, KiKS, Player's khepera driver).
COMMANDS: dict[str, CommandSpec] = {
    spec.letter: spec
    for spec in (
        CommandSpec("A", "configure the speed PID (Kp, Ki, Kd)", (_GAIN,) * 3, 0),
        CommandSpec("B", "read BIOS and protocol versions", (), 2),
        CommandSpec("C", "move to absolute position counters (pulses)", (_TARGET, _TARGET), 0),
        CommandSpec("D", "set wheel speeds (native units)", (_SPEED, _SPEED), 0),
        CommandSpec("E", "read wheel speeds (native units)", (), 2, _SPEED),
        CommandSpec("F", "configure the position PID (Kp, Ki, Kd)", (_GAIN,) * 3, 0),
        CommandSpec("G", "set position counters (pulses)", (_COUNTER, _COUNTER), 0),
        CommandSpec("H", "read position counters (pulses)", (), 2, _COUNTER),
        CommandSpec("I", "read A/D input n (10 bits)", ((0, NUM_ANALOG_INPUTS - 1),), 1, _READING),
        CommandSpec("J", "position mode's speed profile, per wheel", _PROFILE * 2, 0),
        CommandSpec("K", "read the motion controller's status", (), 6),
        CommandSpec("N", "read the 8 proximity sensors", (), NUM_IR_SENSORS, _READING),
        CommandSpec("O", "read the 8 ambient-light sensors", (), NUM_IR_SENSORS, _READING),
        CommandSpec("L", "LED n off (0) / on (1) / toggle (2)", ((0, NUM_LEDS - 1), (0, 2)), 0),
        CommandSpec("P", "motor PWM, open loop (-255..255)", (_PWM, _PWM), 0),
    )
}


def _spec(letter: str) -> CommandSpec:
    try:
        return COMMANDS[letter]
    except KeyError:
        raise ValueError(f"unknown SerCom command {letter!r}; known: {sorted(COMMANDS)}") from None


def _checked_args(spec: CommandSpec, args: tuple) -> tuple[int, ...]:
    """``args`` as plain ints (numpy integers welcome); ValueError names the first bad one."""
    if len(args) != len(spec.arg_ranges):
        raise ValueError(f"{spec.letter} takes {len(spec.arg_ranges)} arguments, got {args!r}")
    for value, (low, high) in zip(args, spec.arg_ranges, strict=True):
        if isinstance(value, bool) or not isinstance(value, Integral) or not low <= value <= high:
            raise ValueError(
                f"{spec.letter} argument {value!r} must be an integer from {low} to {high}"
            )
    return tuple(int(value) for value in args)


def encode_request(
    letter: str, args: tuple[int, ...] = (), line_ending: str = DEFAULT_LINE_ENDING
) -> bytes:
    """The bytes of one request; arguments are checked against the firmware's ranges."""
    if line_ending not in LINE_ENDINGS:
        raise ValueError(f"line_ending must be one of {LINE_ENDINGS!r}, got {line_ending!r}")
    args = _checked_args(_spec(letter), tuple(args))
    return ",".join([letter, *map(str, args)]).encode("ascii") + line_ending.encode("ascii")


Reply = Versions | WheelSpeeds | PositionCounters | MotionStatus | tuple[int, ...] | None


def parse_reply(letter: str, raw: bytes) -> Reply:
    """The typed result of the reply ``raw`` (one line, with or without ``\\r\\n``) to ``letter``.

    Returns ``None`` for commands whose reply carries no values (A, C, D, F, G, J, L, P), a
    tuple of 8 ints for N and O, of 1 for I. Anything else the firmware would not send raises
    :class:`ProtocolError`.
    """
    spec = _spec(letter)
    text_bytes = raw[:-2] if raw.endswith(REPLY_END) else raw.rstrip(b"\r\n")
    try:
        text = text_bytes.decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError(f"non-ASCII reply to {letter}", raw) from None
    fields = text.split(",")
    if fields[0] != letter.lower():
        raise ProtocolError(f"expected a reply starting with {letter.lower()!r}", raw)
    values = fields[1:]
    if len(values) != spec.reply_values:
        raise ProtocolError(f"expected {spec.reply_values} values in the reply to {letter}", raw)
    if letter == "B":
        if not all(_is_version(v) for v in values):
            raise ProtocolError("malformed version numbers", raw)
        return Versions(*values)
    if spec.reply_values == 0:
        return None
    if not all(_is_int(v) for v in values):
        raise ProtocolError(
            f"non-integer value (or over {MAX_NUMBER_DIGITS} digits) in the reply to {letter}", raw
        )
    numbers = tuple(int(v) for v in values)
    if letter == "E":
        return WheelSpeeds(*numbers)
    if letter == "H":
        return PositionCounters(*numbers)
    if letter == "K":
        return MotionStatus(*numbers)
    return numbers


def check_reply_range(letter: str, reply: Reply, raw: bytes) -> Reply:
    """``reply`` (parsed from ``raw``) if its values are in the firmware's ranges for ``letter``.

    :func:`parse_reply` checks the format only; a well-formed line can still carry values the
    robot cannot send (line noise in the digits, another firmware): readings (N, O, I) outside
    0..1023, speeds (E) outside +-127, counters (H) beyond 32 bits. Those raise
    :class:`ProtocolError` here, rather than pass as an observation outside its space.
    """
    value_range = _spec(letter).reply_range
    if value_range is None or reply is None:
        return reply
    low, high = value_range
    if not all(low <= value <= high for value in reply):
        raise ProtocolError(f"a value outside {low}..{high} in the reply to {letter}", raw)
    return reply


def _is_int(text: str) -> bool:
    digits = text[1:] if text[:1] == "-" else text
    return digits.isascii() and digits.isdigit() and len(digits) <= MAX_NUMBER_DIGITS


def _is_version(text: str) -> bool:
    return all(
        part.isascii() and part.isdigit() and len(part) <= MAX_VERSION_DIGITS
        for part in text.split(".")
    )


def wrap_counter(pulses: int) -> int:
    """``pulses`` as the robot's 32-bit signed position counter holds it: it wraps around.

    >>> wrap_counter(2**31), wrap_counter(-(2**31) - 1)
    (-2147483648, 2147483647)
    """
    return (pulses + COUNTER_LIMIT + 1) % 2**32 - COUNTER_LIMIT - 1


def version_tuple(version: str) -> tuple[int, ...]:
    """``"5.02"`` -> ``(5, 2)``, for comparing firmware versions."""
    return tuple(int(part) for part in version.split("."))


# --- the robot's side, used by the virtual robot --------------------------------------------


class MalformedRequest(Exception):
    """A request the firmware rejects; ``reply`` is what it answers."""

    def __init__(self, reply: bytes) -> None:
        super().__init__(reply.decode("ascii", "replace").strip())
        self.reply = reply


def parse_request(raw: bytes) -> tuple[str, tuple[int, ...]]:
    """The command letter and integer arguments of one request line (terminator optional).

    An unknown letter raises :class:`MalformedRequest` carrying ``Command not found``; bad
    arguments raise it carrying ``z,Protocol error``, the firmware's answers.
    """
    fields = raw.strip(b"\r\n").decode("ascii", "replace").split(",")
    letter = fields[0]
    if letter not in COMMANDS:
        raise MalformedRequest(UNKNOWN_COMMAND_REPLY)
    if not all(_is_int(f) for f in fields[1:]):
        raise MalformedRequest(PROTOCOL_ERROR_REPLY)
    try:
        return letter, _checked_args(COMMANDS[letter], tuple(int(f) for f in fields[1:]))
    except ValueError:
        raise MalformedRequest(PROTOCOL_ERROR_REPLY) from None


def format_reply(letter: str, values: tuple = ()) -> bytes:
    """The firmware's reply line to ``letter`` carrying ``values``."""
    spec = _spec(letter)
    if len(values) != spec.reply_values:
        raise ValueError(f"the reply to {letter} has {spec.reply_values} values, got {values!r}")
    return ",".join([letter.lower(), *map(str, values)]).encode("ascii") + REPLY_END
