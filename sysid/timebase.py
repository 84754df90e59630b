"""
The one time base of sysid and the nodes: nanoseconds, seconds, samples.

ROS stamps and bag log times are integer nanoseconds; everything computed is float seconds.
The conversions are written here once:

- ``ns -> s``: ``ns / 1e9`` by Python's true division of an int (correctly rounded).
- ``s -> ns``: ``round(s * 1e9)`` to the nearest nanosecond.
- ``(sec, nanosec)`` of ``builtin_interfaces/Time`` <-> ns: ``divmod`` by 10^9.

Turning a duration into samples follows one rule, :func:`split_samples`: a duration is
``d`` whole sample periods plus a fraction, where a duration within 1e-9 sample period of
a whole number counts as whole (round-off such as 3.0000000000000004 / 0.1). Callers that
need a whole number of samples use :func:`whole_samples`, which refuses a fraction.
"""
from __future__ import annotations

from datetime import datetime, timezone
import math
import struct
from typing import Sequence

from sysid.errors import ConfigError

__all__ = ['MAX_TIME_S', 'NS_PER_S', 'SAMPLE_TOLERANCE', 'clock_for_replay', 'from_stamp',
           'header_stamp_ns', 'in_time_range', 'iso_utc', 'sample_index', 'sample_stamp_ns',
           'split_samples', 'to_ns', 'to_seconds', 'to_stamp', 'whole_samples']

NS_PER_S = 1_000_000_000
#: Largest time [s], absolute (since the epoch) or relative, that sysid holds: what int64
#: nanoseconds represent (bag log times, numpy's datetime64[ns]), 1677-09-21 to 2262-04-11.
MAX_TIME_S = (2**63 - 1) / NS_PER_S
_MAX_TIME_NS = 2**63 - 1
#: Fraction of a sample period below which a duration counts as a whole number of samples.
SAMPLE_TOLERANCE = 1e-9


def to_seconds(ns: int) -> float:
    """Convert integer nanoseconds to float seconds (correctly rounded)."""
    return ns / NS_PER_S


def to_ns(seconds: float) -> int:
    """Convert float seconds to integer nanoseconds, rounded to the nearest one."""
    return int(round(seconds * NS_PER_S))


def in_time_range(ns: int) -> bool:
    """Tell whether a time [ns] fits the time base (int64 nanoseconds, :data:`MAX_TIME_S`)."""
    return -_MAX_TIME_NS <= ns <= _MAX_TIME_NS


def to_stamp(ns: int) -> tuple[int, int]:
    """Split nanoseconds into the ``(sec, nanosec)`` of a ``builtin_interfaces/Time``."""
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return sec, nanosec


def from_stamp(sec: int, nanosec: int) -> int:
    """Join the ``(sec, nanosec)`` of a ``builtin_interfaces/Time`` into nanoseconds."""
    return int(sec) * NS_PER_S + int(nanosec)


def sample_stamp_ns(index: int, dt: float) -> int:
    """Return the stamp [ns] of sample ``index`` at ``index * dt`` seconds from zero."""
    return to_ns(index * dt)


def sample_index(stamp_ns: int, dt: float) -> int:
    """Return the index of the sample nearest to a stamp [ns] on the grid k * dt."""
    return int(round(to_seconds(stamp_ns) / dt))


def split_samples(duration: float, dt: float) -> tuple[int, float]:
    """
    Split a duration into whole sample periods and the fraction left over.

    Parameters
    ----------
    duration : float
        Non-negative duration [s], e.g. a delay.
    dt : float
        Sample period [s], > 0.

    Returns
    -------
    d : int
        ``floor(duration / dt)``, counting a duration within 1e-9 sample of a whole number
        as that number.
    fraction : float
        ``duration - d * dt`` [s], set to 0 when below 1e-9 dt.

    """
    ratio = duration / dt
    if not math.isfinite(ratio):
        raise ConfigError(f'a duration of {duration!r} s is not a finite number of samples at '
                          f'dt = {dt!r} s')
    d = int(math.floor(ratio + SAMPLE_TOLERANCE))
    fraction = max(duration - d * dt, 0.0)
    return d, 0.0 if fraction < SAMPLE_TOLERANCE * dt else fraction


def whole_samples(name: str, duration: float, dt: float) -> int:
    """
    Return a duration as a whole number of samples; ConfigError naming ``name`` otherwise.

    Parameters
    ----------
    name : str
        Name of the duration in the message, e.g. 'model.input_delay'.
    duration : float
        Duration [s], >= 0.
    dt : float
        Sample period [s], > 0.

    """
    d, fraction = split_samples(duration, dt) if math.isfinite(duration) else (0, 1.0)
    if fraction or duration < 0:
        raise ConfigError(f'{name} must be a non-negative multiple of Ts = {dt!r} s; '
                          f'got {duration!r}')
    return d


def iso_utc(t: float) -> str:
    """
    Format a time [s since the epoch] as ISO 8601 UTC to the millisecond, e.g. ...Z.

    A time outside the calendar (years 1 to 9999) or not finite is written as
    ``'(not a date: 1e+300 s)'``: a summary line is not the place to fail.

    """
    try:
        # Rounded first, so that it agrees with the same time printed to 3 decimals.
        stamp = datetime.fromtimestamp(round(t, 3), tz=timezone.utc)
    except (OverflowError, OSError, ValueError):
        return f'(not a date: {t:g} s)'
    return stamp.isoformat(timespec='milliseconds').replace('+00:00', 'Z')


def header_stamp_ns(cdr: bytes) -> int:
    """
    Return header.stamp [ns] of a CDR-serialized message whose first field is a Header.

    The stamp (int32 sec, uint32 nanosec) follows the 4-byte encapsulation header, in the
    byte order that header gives (0x00 0x01: little-endian CDR, 0x00 0x00: big-endian).

    """
    if len(cdr) < 12:
        raise ConfigError(f'a serialized message with a header has at least 12 bytes; got '
                          f'{len(cdr)}')
    sec, nanosec = struct.unpack_from('<iI' if cdr[1] & 1 else '>iI', cdr, 4)
    return int(sec) * NS_PER_S + int(nanosec)


def clock_for_replay(stamps_ns: Sequence[int | None], log_times_ns: Sequence[int]) -> list[int]:
    """
    Return the /clock to publish before each replayed message, consistent with the stamps.

    The clock is the latest header stamp played so far (it never goes back); a message
    without a header keeps the clock where it is; before the first stamped message it is
    that message's stamp. A bag without any stamped message gets its log times.

    Parameters
    ----------
    stamps_ns : sequence of int or None
        Header stamp of each message [ns], None for messages without a header.
    log_times_ns : sequence of int
        Log (receive) time of each message [ns].

    """
    known = [s for s in stamps_ns if s is not None]
    if not known:
        return [int(t) for t in log_times_ns]
    clock = known[0]
    out = []
    for stamp in stamps_ns:
        if stamp is not None:
            clock = max(clock, stamp)
        out.append(clock)
    return out
