"""
The estimator contract: what every estimator offers to the nodes, the runners and the tests.

An estimator holds a discrete model and its state between samples. Each sample k it is
given the input u_k and the measurement y_k of that sample (None when the measurement is
missing) and returns a step result with at least x(k|k), x(k+1|k) and the innovation e_k.
The Kalman filter and the Luenberger observer implement it, and so will every estimator to
come; :func:`run_estimator` is the one offline runner for all of them.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_time_series
from sysid.errors import DimensionError
from sysid.models.statespace import LinearModel

__all__ = ['Estimator', 'StepResult', 'hold_missing_inputs', 'run_estimator']

Array = NDArray[np.float64]
RunT = TypeVar('RunT')


class StepResult(Protocol):
    """What one estimator step returns, at the least."""

    @property
    def x_post(self) -> Array:
        """Corrected estimate x(k|k), (n,)."""

    @property
    def x_pred(self) -> Array:
        """Prediction x(k+1|k), (n,)."""

    @property
    def innovation(self) -> Array:
        """e_k = y_k - C x(k|k-1) - D u_k, (p,); NaN when y_k is missing."""


StepT_co = TypeVar('StepT_co', bound=StepResult, covariant=True)


class Estimator(Protocol[StepT_co]):
    """A state estimator stepped once per sample: correct with y_k, predict with u_k."""

    @property
    def model(self) -> LinearModel:
        """The discrete model the estimator runs on."""

    def step(self, u: Any, y: Any) -> StepT_co:
        """
        Process sample k.

        Parameters
        ----------
        u : (m,) array_like
            Input u_k of the same sample as y_k.
        y : (p,) array_like or None
            Measurement y_k; None when it is missing (the estimator predicts through).

        """


def hold_missing_inputs(u: Array) -> Array:
    """
    Replace rows of NaN (inputs that never arrived) by the previous input; zeros at first.

    Parameters
    ----------
    u : (N, m) ndarray
        Inputs, time-major.

    """
    held = np.array(u, dtype=float)
    missing = np.isnan(held).all(axis=1)
    if not missing.any():
        return held
    # Vectorized forward fill: each row takes the last present row at or before it (index
    # -1, a row of zeros, before the first one).
    source = np.where(missing, -1, np.arange(len(held)))
    np.maximum.accumulate(source, out=source)
    return np.asarray(np.vstack([np.zeros((1, held.shape[1])), held])[source + 1],
                      dtype=float)


def run_estimator(estimator: Estimator[Any], u: Any, y: Any, run_type: type[RunT], *,
                  fast: bool = True) -> RunT:
    """
    Step an estimator over recorded arrays, exactly as a node steps it sample by sample.

    Parameters
    ----------
    estimator : Estimator
        A freshly built estimator (its state is advanced).
    u : (N, m) array_like
        Inputs; (N,) accepted for one input. A row of NaN is a missing input: the previous
        one is held (:func:`hold_missing_inputs`), as the nodes do.
    y : (N, p) array_like
        Measurements; (N,) accepted for one output. A row of NaN is a missing
        measurement (predicted through, as the nodes do).
    run_type : dataclass type
        The result type; each of its fields is the step results' field of the same name,
        stacked time-major (N first).
    fast : bool
        Let an estimator that has one run its vectorized offline pass,
        ``estimator.run_record(u, y, run_type)`` (inputs already held; it returns None
        when it does not apply). Such a pass gives the numbers of the steps to 1e-9
        relative; ``fast=False`` always steps (the reference the tests compare with).

    Returns
    -------
    run_type
        The stacked results.

    """
    model = estimator.model
    us = hold_missing_inputs(as_time_series('u', u, model.m, missing_rows=True))
    ys = as_time_series('y', y, model.p, missing_rows=True)
    if len(us) != len(ys):
        raise DimensionError(f'u and y must have the same number of samples; got {len(us)} '
                             f'and {len(ys)}')
    run_record = getattr(estimator, 'run_record', None) if fast else None
    if run_record is not None:
        run = run_record(us, ys, run_type)
        if run is not None:
            return run  # type: ignore[no-any-return]
    steps = [estimator.step(u_k, None if np.isnan(y_k).all() else y_k)
             for u_k, y_k in zip(us, ys)]
    shapes = {'x': (model.n,), 'P': (model.n, model.n), 'innovation': (model.p,), 'nis': ()}
    stacked = {}
    for field in dataclasses.fields(run_type):  # type: ignore[arg-type]
        shape = shapes[field.name.split('_')[0]]
        stacked[field.name] = np.array([getattr(s, field.name) for s in steps],
                                       dtype=float).reshape(len(steps), *shape)
    return run_type(**stacked)
