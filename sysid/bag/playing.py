"""
What of a bag a replay plays: damaged bags and messages logged far from the rest.

A replay that plays part of a damaged bag and exits 0 hides the damage, and one message
logged years away from the others makes a replay wait years. So :func:`playable` refuses
both with one line unless the user allows it (``allow_damaged``); then the damage is said
and the far messages are skipped and counted. Far: the messages are split at gaps between
log times longer than :data:`FAR_GAP_S` and than :data:`FAR_FACTOR` times the rest of the
bag's span, and the part holding the most messages is played.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from sysid.bag.datatypes import BagInfo, RawMessage
from sysid.errors import BagError
from sysid.timebase import iso_utc, to_seconds

__all__ = ['FAR_FACTOR', 'FAR_GAP_S', 'playable']

#: A gap between two log times is far when it is longer than this [s] and than
#: FAR_FACTOR times the span of all the other gaps (a recording idle for a while is
#: played as it was; one message logged years away is not).
FAR_GAP_S = 3600.0
FAR_FACTOR = 10.0


def playable(messages: Sequence[RawMessage], info: BagInfo, rate: float,
             allow_damaged: bool) -> tuple[list[RawMessage], list[str]]:
    """
    Return the messages to play (log-time order) and the warnings to log.

    Parameters
    ----------
    messages : sequence of RawMessage
        The bag's messages in log-time order (:func:`sysid.bag.reading.read_raw_messages`).
    info : BagInfo
        The bag's summary, with what is damaged.
    rate : float
        Playing rate (> 0): the pauses are log-time gaps divided by it.
    allow_damaged : bool
        Play what can be read of a damaged bag and skip the far messages, with warnings.

    Raises
    ------
    BagError
        The bag is damaged or holds far messages, and allow_damaged is False.

    """
    notes: list[str] = []
    if damage := _damage(info):
        if not allow_damaged:
            raise BagError(f'bag {info.path} is damaged: {damage}; set allow_damaged:=true to '
                           f'play the {len(messages)} messages that can be read')
        notes.append(f'bag {info.path} is damaged: {damage}; playing the {len(messages)} '
                     'messages that can be read')
    keep = _main_part(np.array([m.log_time_ns for m in messages], dtype=np.int64))
    if keep.all():
        return list(messages), notes
    far = [m for m, k in zip(messages, keep.tolist()) if not k]
    kept = [m for m, k in zip(messages, keep.tolist()) if k]
    text = _far_text(info, far, kept, rate)
    if not allow_damaged:
        raise BagError(f'{text}; fix their log times, or set allow_damaged:=true to skip them')
    notes.append(f'{text}; skipped them (allow_damaged)')
    return kept, notes


def _damage(info: BagInfo) -> str:
    """Say what is damaged in a bag ('' for an intact, cleanly closed one)."""
    if info.damaged:
        return '; '.join(info.damaged)
    if not info.complete:
        return next((p for p in info.problems if 'not closed cleanly' in p),
                    'it was not closed cleanly')
    return ''


def _main_part(log_ns: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Mask of the messages of the part with the most messages, split at far gaps."""
    if log_ns.size < 2:
        return np.ones(log_ns.size, dtype=bool)
    gaps = np.diff(log_ns).astype(float) / 1e9
    rest = float(gaps.sum())
    far = np.zeros(gaps.size, dtype=bool)
    for i in np.argsort(gaps)[::-1]:  # the longest first: each is judged against the rest
        rest -= gaps[i]
        if gaps[i] <= max(FAR_GAP_S, FAR_FACTOR * rest):
            break
        far[i] = True
    part = np.r_[0, np.cumsum(far)]
    main: NDArray[np.bool_] = part == np.argmax(np.bincount(part))
    return main


def _far_text(info: BagInfo, far: list[RawMessage], kept: list[RawMessage], rate: float) -> str:
    """Name the far messages (the first one), the span of the others and the pause."""
    first = far[0]
    start, end = to_seconds(kept[0].log_time_ns), to_seconds(kept[-1].log_time_ns)
    pause = max(abs(to_seconds(m.log_time_ns) - (end if m.log_time_ns > kept[-1].log_time_ns
                                                 else start)) for m in far) / rate
    return (f'bag {info.path}: {len(far)} message(s) are logged far from the others (first: '
            f'{first.topic} at {iso_utc(to_seconds(first.log_time_ns))}); the other '
            f'{len(kept)} span {iso_utc(start)} .. {iso_utc(end)} ({end - start:.3g} s), and '
            f'playing them at rate {rate:g} would pause {_duration(pause)}')


def _duration(seconds: float) -> str:
    """Format a pause in the largest fitting unit."""
    for unit, size in (('years', 365.25 * 86400), ('days', 86400.0), ('hours', 3600.0)):
        if seconds >= size:
            return f'{seconds / size:.3g} {unit}'
    return f'{seconds:.3g} s'
