"""
Simulation of a nonlinear plant with the same noise as :class:`sysid.sim.plant.PlantSimulator`.

Each step draws first v = R^(1/2) z (p values), then w = Q^(1/2) z' (g values) from one
``numpy.random.default_rng(seed)``, exactly as the linear simulator does, so a seed gives
the same noise sequence whichever model runs. The state is clipped to the model's bounds
after the process noise is added (a level never leaves [0, height]).
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_matrix, as_time_series, as_vector, check_psd, initial_state
from sysid.errors import ConfigError
from sysid.models.nonlinear import NonlinearModel
from sysid.sim.plant import psd_sqrt, run_simulator, SimulationResult

__all__ = ['NonlinearPlantSimulator', 'nonlinear_noise', 'simulate_nonlinear']

Array = NDArray[np.float64]


def nonlinear_noise(model: NonlinearModel, Q: Any, R: Any, *,
                    r_definite: bool) -> tuple[Array, Array]:
    """Check Q (g, g) PSD and R (p, p) PSD (or positive definite) for a nonlinear model."""
    g = model.G.shape[1]
    q = check_psd('noise.Q', as_matrix('noise.Q', Q, rows=g, cols=g))
    r = check_psd('noise.R', as_matrix('noise.R', R, rows=model.p, cols=model.p))
    if r_definite and np.linalg.eigvalsh(r).min() <= 0:
        raise ConfigError('noise.R must be positive definite for an estimator; got '
                          f'{r.tolist()!r}')
    return q, r


class NonlinearPlantSimulator:
    """
    Step-by-step simulation of x[k+1] = clip(f_d(x, u) + G w), y = h(x, u) + v.

    Parameters
    ----------
    model : NonlinearModel
        The plant.
    Q : (g, g) array_like
        Process-noise covariance, PSD.
    R : (p, p) array_like
        Measurement-noise covariance, PSD (zero: noise-free outputs).
    x0 : (n,) array_like, optional
        Initial state, default zeros.
    seed : int or None
        Seed of the random generator.

    """

    def __init__(self, model: NonlinearModel, Q: Any, R: Any, x0: Any = None,
                 seed: int | None = 0) -> None:
        self._model = model
        self._rng = np.random.default_rng(seed)
        self._x = initial_state(x0, model.n)
        self._k = 0
        self.set_noise(Q, R)

    @property
    def model(self) -> NonlinearModel:
        """The simulated model."""
        return self._model

    @property
    def state(self) -> Array:
        """Copy of the next state x_k, (n,)."""
        return self._x.copy()

    def set_model(self, model: NonlinearModel) -> None:
        """Simulate with another model of the same size from the next step (state kept)."""
        if (model.n, model.m, model.p) != (self._model.n, self._model.m, self._model.p):
            raise ConfigError('a new plant model must keep the numbers of states, inputs and '
                              'outputs')
        self._model = model

    def set_noise(self, Q: Any, R: Any) -> None:
        """Replace the noise covariances from the next step."""
        q, r = nonlinear_noise(self._model, Q, R, r_definite=False)
        self._q_sqrt, self._r_sqrt = psd_sqrt(q), psd_sqrt(r)

    def step(self, u: Any) -> tuple[Array, Array]:
        """
        Produce sample k (true state and measurement) and advance to k+1.

        Parameters
        ----------
        u : (m,) array_like
            Input held over the sample.

        Returns
        -------
        x : (n,) ndarray
            True state x_k.
        y : (p,) ndarray
            Measurement h(x_k, u_k) + v_k.

        """
        mdl = self._model
        u_k = as_vector('u', u, mdl.m)
        v = self._r_sqrt @ self._rng.standard_normal(mdl.p)
        w = self._q_sqrt @ self._rng.standard_normal(mdl.G.shape[1])
        x_k = self._x
        y_k = mdl.output(x_k, u_k) + v
        self._x = mdl.clip(mdl.step(x_k, u_k) + mdl.G @ w)
        self._k += 1
        return x_k.copy(), y_k


def simulate_nonlinear(model: NonlinearModel, u: Any, Q: Any, R: Any, x0: Any = None,
                       seed: int | None = 0) -> SimulationResult:
    """
    Simulate N samples with :class:`NonlinearPlantSimulator` (the plant node's numbers).

    Parameters
    ----------
    model : NonlinearModel
        The plant.
    u : (N, m) array_like
        Inputs; (N,) for one input.
    Q, R : array_like
        Noise covariances, as for the simulator.
    x0 : (n,) array_like, optional
        Initial state.
    seed : int or None
        Random seed.

    Returns
    -------
    SimulationResult
        States (N, n) and measurements (N, p).

    """
    inputs = as_time_series('u', u, model.m)
    return run_simulator(NonlinearPlantSimulator(model, Q, R, x0=x0, seed=seed), inputs,
                         model.n, model.p)
