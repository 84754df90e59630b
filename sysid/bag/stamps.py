"""
Duplicate stamps: two samples of one topic with the same time are one sample sent twice.

A retransmission or a topic published twice gives two messages with one header stamp and,
possibly, different values. The nodes' pairer keeps the first; so does every reader of
recorded data (:func:`sysid.bag.signals.read_signal`, :func:`sysid.ident.data.align_io`),
within each run of a restarted recording.
numpy only, so that the identification code can use it without the bag readers.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sysid.ident.segments import restart_points

__all__ = ['duplicate_stamps_problem', 'first_of_each_stamp']


def first_of_each_stamp(t: NDArray[np.float64]) -> NDArray[np.bool_]:
    """
    Return the mask of the samples whose time no earlier sample of their run had.

    Runs are the segments of a restarted recording (:func:`sysid.ident.segments.restart_points`):
    a second run that starts again at 0 repeats the first run's stamps and is not a duplicate.
    """
    keep = np.zeros(t.size, dtype=bool)
    edges = [0, *restart_points(t), t.size]
    for start, stop in zip(edges[:-1], edges[1:]):
        keep[start + np.unique(t[start:stop], return_index=True)[1]] = True
    return keep


def duplicate_stamps_problem(topic: str, count: int) -> str:
    """Say that ``count`` duplicate stamps of ``topic`` were dropped."""
    return f'{topic}: {count} duplicate stamps dropped (the first of each kept)'
