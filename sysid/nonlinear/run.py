"""Offline runner for the nonlinear estimators: the same loop as :func:`sysid.kalman.run_kalman`."""
from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from sysid.errors import ConfigError
from sysid.kalman import KalmanRun, KalmanStep
from sysid.nonlinear.models import NonlinearModel
from sysid.pairing import hold_missing_inputs
from sysid.simulate import input_array

__all__ = ['run_nonlinear']


class _Stepper(Protocol):
    model: NonlinearModel

    def step(self, u: Any, y: Any) -> KalmanStep:
        ...


def run_nonlinear(estimator: _Stepper, u: Any, y: Any) -> KalmanRun:
    """
    Step an EKF or UKF over recorded arrays, as the kalman node does.

    Parameters
    ----------
    estimator : ExtendedKalmanFilter or UnscentedKalmanFilter
        A freshly built estimator (it is advanced in place).
    u : (N, m) array_like
        Inputs; a NaN row is a missing input and the previous one is held.
    y : (N, p) array_like
        Measurements; a NaN row is a missing measurement (predicted through).

    Returns
    -------
    KalmanRun
        Stacked estimates, covariances, innovations and NIS.

    """
    model = estimator.model
    us = hold_missing_inputs(input_array(u, model.m, 'u', missing_rows=True))
    ys = input_array(y, model.p, 'y', missing_rows=True)
    if len(us) != len(ys):
        raise ConfigError(f'u and y must have the same number of samples; got {len(us)} '
                          f'and {len(ys)}')
    steps = [estimator.step(u_k, None if np.isnan(y_k).all() else y_k)
             for u_k, y_k in zip(us, ys)]
    n, p = model.n, model.p
    return KalmanRun(
        x_post=np.array([s.x_post for s in steps]).reshape(-1, n),
        P_post=np.array([s.P_post for s in steps]).reshape(-1, n, n),
        x_pred=np.array([s.x_pred for s in steps]).reshape(-1, n),
        innovation=np.array([s.innovation for s in steps]).reshape(-1, p),
        nis=np.array([s.nis for s in steps], dtype=float),
        P_pred=np.array([s.P_pred for s in steps]).reshape(-1, n, n))
