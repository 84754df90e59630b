"""
Free runs of the built-in tank families, compiled: the inner loop of the grey-box fit.

A :class:`~sysid.models.nonlinear.NonlinearModel` steps through numpy on arrays of one or
two entries: 0.7 s for 1024 samples of ``tanks2`` at 10 RK4 substeps, so a fit that needs
thousands of runs took minutes. Here the same scheme (fixed-step RK4, the input held,
both levels clipped to [0, height] after every substep, the output read before the
step) runs on plain floats with the very rate functions of :mod:`sysid.models.tanks`,
compiled by numba (about 0.3 ms a run; the first call compiles, about 1 s). Without numba
the same functions run as plain Python (about 40 ms a run). Written by hand because no
library integrates a clipped ODE over a batch of parameter sets this way; the test
``tests/sysid/test_tank_runs.py`` holds it equal to the model's own steps to 1e-12.
"""
from __future__ import annotations

import math
import types
from typing import Any, Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from sysid.models import tanks

__all__ = ['compiled_free_run', 'tank_free_run', 'tanks2_free_run']

Array = NDArray[np.float64]


def _plain(func: Callable[..., Any]) -> Callable[..., Any]:
    """Without numba: the plain function."""
    return func


try:
    import numba
    _jit: Callable[[Callable[..., Any]], Callable[..., Any]] = numba.njit(cache=True)
except ImportError:  # pragma: no cover - numba is a pinned dependency
    _jit = _plain


def _compiled(func: Callable[..., Any], **calls: Callable[..., Any]) -> Callable[..., Any]:
    """
    Compile ``func`` with the functions it calls by name replaced by compiled ones.

    numba resolves a called global at compile time and cannot call a plain Python
    function, so the copy gets globals of its own; the source stays the one definition
    in :mod:`sysid.models.tanks`.

    """
    namespace = dict(func.__globals__, **calls)
    copy = types.FunctionType(func.__code__, namespace, func.__name__, func.__defaults__)
    return _jit(copy)


_smooth_sqrt = _compiled(tanks.smooth_sqrt)
_tanks2_rates = _compiled(tanks.tanks2_rates, smooth_sqrt=_smooth_sqrt)
_tank_rate = _compiled(tanks.tank_rate, smooth_sqrt=_smooth_sqrt)


def _tanks2_run(u: Array, upper: float, lower: float, dt: float, area1: float,
                    area2: float, k_pump: float, k_valve1: float, k_valve2: float,
                    height: float, offset: float, gain: float, overflow: float,
                    substeps: int) -> Array:
    """Return the outputs gain h2_k + offset from (upper, lower) under inputs u (N,)."""
    out = np.empty(u.size)
    s = dt / substeps
    for k in range(u.size):
        out[k] = gain * lower + offset
        uk = u[k]
        for _ in range(substeps):
            a1, a2 = _tanks2_rates(upper, lower, uk, area1, area2, k_pump, k_valve1,
                                   k_valve2, height, overflow)
            b1, b2 = _tanks2_rates(upper + 0.5 * s * a1, lower + 0.5 * s * a2, uk, area1,
                                   area2, k_pump, k_valve1, k_valve2, height, overflow)
            c1, c2 = _tanks2_rates(upper + 0.5 * s * b1, lower + 0.5 * s * b2, uk, area1,
                                   area2, k_pump, k_valve1, k_valve2, height, overflow)
            d1, d2 = _tanks2_rates(upper + s * c1, lower + s * c2, uk, area1, area2, k_pump,
                                   k_valve1, k_valve2, height, overflow)
            upper = min(max(upper + s / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + d1), 0.0), height)
            lower = min(max(lower + s / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + d2), 0.0), height)
    return out


def _tank_run(u: Array, level: float, dt: float, area: float, k_pump: float,
                  k_valve: float, height: float, offset: float, substeps: int) -> Array:
    """Return the outputs h_k + offset of one tank from ``level`` under inputs u (N,)."""
    out = np.empty(u.size)
    s = dt / substeps
    for k in range(u.size):
        out[k] = level + offset
        uk = u[k]
        for _ in range(substeps):
            a = _tank_rate(level, uk, area, k_pump, k_valve)
            b = _tank_rate(level + 0.5 * s * a, uk, area, k_pump, k_valve)
            c = _tank_rate(level + 0.5 * s * b, uk, area, k_pump, k_valve)
            d = _tank_rate(level + s * c, uk, area, k_pump, k_valve)
            level = min(max(level + s / 6.0 * (a + 2.0 * b + 2.0 * c + d), 0.0), height)
    return out


#: The compiled free runs (arguments as the plain functions above).
tanks2_free_run = _jit(_tanks2_run)
tank_free_run = _jit(_tank_run)


def compiled_free_run(family: str, params: Mapping[str, float], u: Array,
                      x0: Array) -> Array | None:
    """
    Free-run outputs (N,) of a built-in family with ``params`` (as its factory takes them).

    Returns None for a family this module does not compile (a user's entry point): the
    caller then steps the model itself.

    """
    u1 = np.ascontiguousarray(u, dtype=float).reshape(-1)
    height = float(params.get('height', math.inf))
    substeps = int(params.get('substeps', 10))
    if family == 'tanks2':
        return np.asarray(tanks2_free_run(
            u1, float(x0[0]), float(x0[1]), float(params['dt']),
            float(params.get('area1', 1.0)), float(params.get('area2', 1.0)),
            float(params['k_pump']), float(params['k_valve1']), float(params['k_valve2']),
            height, float(params.get('offset', 0.0)), float(params.get('gain', 1.0)),
            float(params.get('overflow', 0.0)), substeps))
    if family == 'tank':
        return np.asarray(tank_free_run(
            u1, float(x0[0]), float(params['dt']), float(params.get('area', 1.0)),
            float(params['k_pump']), float(params['k_valve']), height,
            float(params.get('offset', 0.0)), substeps))
    return None
