"""Compare estimates with the true state: alignment by stamp and RMSE."""
from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from sysid.errors import DataError, DimensionError

__all__ = ['align_by_stamp', 'rmse']

Array = NDArray[np.float64]


def align_by_stamp(reference: Sequence[int], stamps: Sequence[int], values: Array) -> Array:
    """
    Put ``values`` (one row per stamp) on the ``reference`` stamps; NaN rows where missing.

    Stamps are integer nanoseconds, compared exactly (all come from sample index * Ts).

    """
    values = np.asarray(values, dtype=float).reshape(len(stamps), -1)
    out = np.full((len(reference), values.shape[1]), np.nan)
    position = {int(s): i for i, s in enumerate(reference)}
    for row, stamp in zip(values, stamps):
        i = position.get(int(stamp))
        if i is not None:
            out[i] = row
    return out


def rmse(truth: Array, estimate: Array, skip: int = 0) -> Array:
    """
    Root-mean-square error per column over the rows from ``skip`` on, ignoring NaN rows.

    Parameters
    ----------
    truth, estimate : (N, n) array_like
        True and estimated signals on the same samples.
    skip : int
        Samples left out at the start (an estimator's initial transient).

    """
    truth = np.asarray(truth, dtype=float)[skip:]
    estimate = np.asarray(estimate, dtype=float)[skip:]
    if truth.shape != estimate.shape:
        raise DimensionError(f'truth and estimate differ in shape: {truth.shape} vs '
                         f'{estimate.shape}')
    err = estimate - truth
    ok = ~np.isnan(err).any(axis=1)
    if not ok.any():
        raise DataError('no sample has both the truth and the estimate')
    return np.asarray(np.sqrt(np.mean(err[ok] ** 2, axis=0)), dtype=float)
