"""
Simulation of a discrete linear plant with Gaussian process and measurement noise.

The same :class:`PlantSimulator` drives the ``plant`` node (one :meth:`~PlantSimulator.step`
per timer tick) and the offline :func:`simulate`, so both give identical numbers for the
same model, input, noise and seed.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_time_series, as_vector, initial_state
from sysid.errors import ConfigError
from sysid.models.statespace import LinearModel, noise_covariances

__all__ = ['PlantSimulator', 'SimulationResult', 'Stepper', 'psd_sqrt', 'run_simulator',
           'simulate']

Array = NDArray[np.float64]


def psd_sqrt(mat: Array) -> Array:
    """
    Return the symmetric square root S of a PSD matrix (S @ S = mat) via ``numpy.linalg.eigh``.

    Eigenvalues that round-off made slightly negative are clipped to zero, which is why
    eigh is used instead of a Cholesky factor (that fails on singular matrices such as a
    zero R for a noise-free run).

    Parameters
    ----------
    mat : (k, k) ndarray
        Symmetric positive semi-definite matrix.

    Returns
    -------
    (k, k) ndarray
        Symmetric square root.

    """
    if mat.size == 0:
        return mat.copy()
    vals, vecs = np.linalg.eigh(mat)
    return np.asarray((vecs * np.sqrt(np.clip(vals, 0.0, None))) @ vecs.T, dtype=float)


class PlantSimulator:
    """
    Step-by-step simulation of x[k+1] = A x + B u + G w, y = C x + D u + v.

    w ~ N(0, Q) and v ~ N(0, R) come from one ``numpy.random.default_rng(seed)``. Each step
    draws first v = R^(1/2) z with z of size p, then w = Q^(1/2) z' with z' of size g, both
    even when the covariance is zero, so a run is reproducible whatever the noise levels.

    Parameters
    ----------
    model : LinearModel
        Discrete model (dt set).
    Q : (g, g) array_like
        Process-noise covariance, positive semi-definite (g = model.G.shape[1]).
    R : (p, p) array_like
        Measurement-noise covariance, positive semi-definite; zero gives noise-free outputs.
    x0 : (n,) array_like, optional
        Initial state, default zeros.
    seed : int or None
        Seed of the random generator; None draws fresh entropy (not reproducible).

    """

    def __init__(self, model: LinearModel, Q: Any, R: Any, x0: Any = None,
                 seed: int | None = 0) -> None:
        model.require_discrete('the plant simulator')
        self._model = model
        self._rng = np.random.default_rng(seed)
        self._x = initial_state(x0, model.n)
        self._k = 0
        self.set_noise(Q, R)

    @property
    def model(self) -> LinearModel:
        """The simulated model."""
        return self._model

    @property
    def state(self) -> Array:
        """Copy of the state x_k of the next sample to be produced, (n,)."""
        return self._x.copy()

    @property
    def k(self) -> int:
        """Index of the next sample that :meth:`step` returns (0 at the start)."""
        return self._k

    def set_model(self, model: LinearModel) -> None:
        """
        Simulate another model of the same size from the next step; state and noise kept.

        Parameters
        ----------
        model : LinearModel
            Discrete model with the same n, m, p and G columns (a plant whose time constant
            changes at run time).

        """
        old = self._model
        if not model.is_discrete or (model.n, model.m, model.p, model.G.shape[1]) != \
                (old.n, old.m, old.p, old.G.shape[1]):
            raise ConfigError('a new plant model must be discrete and keep the numbers of '
                              'states, inputs, outputs and noise inputs')
        self._model = model

    def set_noise(self, Q: Any, R: Any) -> None:
        """
        Replace the noise covariances; takes effect from the next step.

        Parameters
        ----------
        Q : (g, g) array_like
            Process-noise covariance, positive semi-definite.
        R : (p, p) array_like
            Measurement-noise covariance, positive semi-definite.

        """
        q, r = noise_covariances(self._model, Q, R, r_definite=False)
        self._q_sqrt, self._r_sqrt = psd_sqrt(q), psd_sqrt(r)

    def step(self, u: Any) -> tuple[Array, Array]:
        """
        Produce sample k and advance the state to k+1.

        Parameters
        ----------
        u : (m,) array_like
            Input u_k held over the sample period.

        Returns
        -------
        x : (n,) ndarray
            True state x_k.
        y : (p,) ndarray
            Measurement y_k = C x_k + D u_k + v_k.

        """
        mdl = self._model
        u_k = as_vector('u', u, mdl.m)
        v = self._r_sqrt @ self._rng.standard_normal(mdl.p)
        w = self._q_sqrt @ self._rng.standard_normal(mdl.G.shape[1])
        x_k = self._x
        y_k = mdl.C @ x_k + mdl.D @ u_k + v
        self._x = mdl.A @ x_k + mdl.B @ u_k + mdl.G @ w
        self._k += 1
        return x_k.copy(), y_k


@dataclass(frozen=True)
class SimulationResult:
    """
    Time-major result of :func:`simulate`.

    Attributes
    ----------
    x : (N, n) ndarray
        True states x_0 .. x_{N-1}.
    y : (N, p) ndarray
        Noisy measurements y_0 .. y_{N-1}.

    """

    x: Array
    y: Array


def simulate(model: LinearModel, u: Any, Q: Any, R: Any, x0: Any = None,
             seed: int | None = 0) -> SimulationResult:
    """
    Simulate N samples with :class:`PlantSimulator` (identical numbers to a node run).

    Parameters
    ----------
    model : LinearModel
        Discrete model.
    u : (N, m) array_like
        Inputs, time-major; (N,) is accepted for one input.
    Q : (g, g) array_like
        Process-noise covariance, positive semi-definite.
    R : (p, p) array_like
        Measurement-noise covariance, positive semi-definite.
    x0 : (n,) array_like, optional
        Initial state, default zeros.
    seed : int or None
        Random seed.

    Returns
    -------
    SimulationResult
        States (N, n) and measurements (N, p).

    """
    sim = PlantSimulator(model, Q, R, x0=x0, seed=seed)
    return run_simulator(sim, as_time_series('u', u, model.m), model.n, model.p)


class Stepper(Protocol):
    """A simulator stepped once per sample: u_k in, (x_k, y_k) out."""

    def step(self, u: Any) -> tuple[Array, Array]:
        """Produce sample k and advance the state."""


def run_simulator(sim: Stepper, inputs: Array, n: int, p: int) -> SimulationResult:
    """
    Step a simulator through every row of the inputs, as the plant node does.

    Parameters
    ----------
    sim : Stepper
        A fresh simulator of n states and p outputs.
    inputs : (N, m) ndarray
        Checked inputs, time-major (:func:`sysid.checks.as_time_series`).
    n, p : int
        Number of states and outputs.

    """
    x = np.empty((len(inputs), n))
    y = np.empty((len(inputs), p))
    for k, u_k in enumerate(inputs):
        x[k], y[k] = sim.step(u_k)
    return SimulationResult(x=x, y=y)
