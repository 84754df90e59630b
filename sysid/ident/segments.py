"""
Restarted recordings: find the segments of a signal whose stamps start again, pick one.

A recorder that kept running while the plant restarted holds two or more runs whose
stamps start again (at 0 for a simulated plant). Sorting such a record interleaves the
runs and gives a meaningless fit, so the runs are split instead. Rule: a stamp more than
1.5 median steps earlier than the one before it starts a new segment (jitter and a single
message delivered out of order do not).
"""
from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from sysid.errors import ConfigError, IdentificationError

__all__ = ['RESTART_FACTOR', 'restart_points', 'select_segment']

Array = NDArray[np.float64]
SignalT = TypeVar('SignalT')

#: A step back by more than this many median steps starts a new segment.
RESTART_FACTOR = 1.5


def restart_points(t: Array) -> list[int]:
    """
    Return where new segments start (a stamp back by more than 1.5 median steps).

    Parameters
    ----------
    t : (N,) ndarray
        Sample times [s] in recorded order.

    Returns
    -------
    list of int
        First index of each segment after the first; empty for one run.

    """
    steps = np.diff(np.asarray(t, dtype=float))
    forward = steps[steps > 0]
    if forward.size == 0:
        return []
    step = float(np.median(forward))
    return (np.flatnonzero(steps < -RESTART_FACTOR * step) + 1).tolist()


def _split(signal: Any) -> list[Any]:
    edges = [0, *restart_points(signal.t), int(np.asarray(signal.t).size)]
    return [dataclasses.replace(signal, t=signal.t[a:b], values=signal.values[a:b])
            for a, b in zip(edges[:-1], edges[1:])]


def select_segment(u: SignalT, y: SignalT,
                   segment: int | None = None) -> tuple[SignalT, SignalT, tuple[str, ...]]:
    """
    Return the input and output of one segment of a restarted recording, with a note.

    Parameters
    ----------
    u, y : sysid.bag.datatypes.Signal
        Input and output signals (frozen dataclasses with ``t`` and ``values``).
    segment : int, optional
        Which segment, counting from 1; default the one with the most output samples.

    Returns
    -------
    u, y : Signal
        The chosen segment (the signals themselves for a recording of one run).
    notes : tuple of str
        What was found and chosen (empty for one run).

    Raises
    ------
    IdentificationError
        Input and output have different numbers of segments.
    ConfigError
        ``segment`` is not one of them.

    """
    us, ys = _split(u), _split(y)
    if len(ys) == 1 and len(us) == 1:
        if segment not in (None, 1):
            raise ConfigError(f'segment must be 1: the recording holds one run; got {segment}')
        return u, y, ()
    if len(us) != len(ys):
        raise IdentificationError(
            f'the recording restarted: the input has {len(us)} segments and the output '
            f'{len(ys)} (stamps that start again); record one run per bag')
    sizes = [int(np.asarray(part.t).size) for part in ys]
    if segment is None:
        chosen = int(np.argmax(sizes)) + 1
        how = 'the longest; choose another with --segment N'
    elif 1 <= segment <= len(ys):
        chosen, how = segment, 'as asked'
    else:
        raise ConfigError(f'segment must be between 1 and {len(ys)}; got {segment}')
    starts = ', '.join(f'{i + 1}: {n} samples from t = {float(part.t[0]):.6g} s'
                       for i, (n, part) in enumerate(zip(sizes, ys)))
    note = (f'the recording restarted {len(ys) - 1} time(s) (stamps start again): '
            f'{len(ys)} segments ({starts}); fitted segment {chosen} ({how})')
    return us[chosen - 1], ys[chosen - 1], (note,)
