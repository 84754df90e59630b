"""
Nonlinear discrete models x[k+1] = f(x[k], u[k]) + G w[k], y[k] = h(x[k], u[k]) + v[k].

A model is either discrete (``f`` is the map to the next state) or continuous (``f`` is
dx/dt, integrated over each sample period Ts by a FIXED-STEP classical Runge-Kutta
scheme (RK4) with ``substeps`` steps per period, the input held). Fixed-step RK4 is used
rather than ``scipy.integrate.solve_ivp`` because the estimators need the Jacobian of
exactly the map they propagate, and because an adaptive step would make the plant node's
numbers depend on tolerances; RK4's Jacobian is propagated stage by stage (chain rule),
so it is exact for the discrete map. States may have bounds (a tank level in [0, height]):
they are clipped after every RK4 substep, which models overflow as lost water.

Jacobians: analytic where the model gives them (``f_jacobian``, ``h_jacobian``), else
central finite differences with a step scaled to each state.

The built-in tank families and users' entry-point models are in :mod:`sysid.models.tanks`.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_matrix, as_vector
from sysid.errors import ConfigError
from sysid.models.statespace import LinearModel

__all__ = ['ModelFactory', 'NonlinearModel', 'linear_as_nonlinear', 'linearize',
           'with_noise_matrix']

Array = NDArray[np.float64]
Function = Callable[[Array, Array], Array]
ModelFactory = Callable[[Mapping[str, float]], 'NonlinearModel']


@dataclass(frozen=True)
class NonlinearModel:
    """
    Nonlinear model with named signals, discrete at ``dt`` (or integrated over it).

    Attributes
    ----------
    f : callable (x (n,), u (m,)) -> (n,)
        Next state (discrete) or dx/dt (continuous).
    h : callable (x (n,), u (m,)) -> (p,)
        Output without noise.
    n, m, p : int
        Numbers of states, inputs and outputs.
    dt : float
        Sample period [s].
    continuous : bool
        True: f is dx/dt, integrated by RK4 with ``substeps`` steps per dt.
    f_jacobian, h_jacobian : callable (x, u) -> (n, n) / (p, n), optional
        Analytic Jacobians df/dx (of dx/dt for a continuous model) and dh/dx.
    lower, upper : (n,) ndarray, optional
        State bounds (clipped after every substep); -inf/inf where unbounded.
    G : (n, g) ndarray
        Process-noise input matrix, default identity.
    parameters : mapping
        The physical parameters the model was built from (for reports and params files).

    """

    f: Function
    h: Function
    n: int
    m: int
    p: int
    dt: float
    continuous: bool = True
    f_jacobian: Function | None = None
    h_jacobian: Function | None = None
    lower: Array | None = None
    upper: Array | None = None
    substeps: int = 10
    G: Array = field(default_factory=lambda: np.zeros((0, 0)))
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    parameters: Mapping[str, float] = field(default_factory=dict)
    family: str = 'nonlinear'

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ConfigError(f'Ts must be a positive number of seconds; got {self.dt!r}')
        if self.substeps < 1:
            raise ConfigError(f'substeps must be >= 1; got {self.substeps!r}')
        if self.G.size == 0:
            object.__setattr__(self, 'G', np.eye(self.n))
        for attr, prefix, count in (('state_names', 'x', self.n), ('input_names', 'u', self.m),
                                    ('output_names', 'y', self.p)):
            names = tuple(getattr(self, attr))
            if not names:
                names = (prefix,) if count == 1 else tuple(f'{prefix}{i}' for i in range(count))
            if len(names) != count:
                raise ConfigError(f'model.{attr} must list {count} names; got {list(names)!r}')
            object.__setattr__(self, attr, names)

    # The attributes the nodes and runners read from a LinearModel as well.
    @property
    def plant_order(self) -> int:
        """Number of states (a nonlinear model has no input-delay states)."""
        return self.n

    @property
    def delay_states(self) -> int:
        """Always 0: input delays are not modelled by shift states here."""
        return 0

    @property
    def is_discrete(self) -> bool:
        """Always True: the model is sampled (or integrated) at dt."""
        return True

    def require_discrete(self, what: str) -> float:
        """
        Return the sample period dt [s] (a nonlinear model always has one).

        Parameters
        ----------
        what : str
            What needs it (kept for the LinearModel signature).

        """
        return self.dt

    def clip(self, x: Array) -> Array:
        """Return x clipped to the state bounds (unchanged when there are none)."""
        if self.lower is None and self.upper is None:
            return x
        return np.clip(x, self.lower if self.lower is not None else -np.inf,
                       self.upper if self.upper is not None else np.inf)

    def _clip_mask(self, x: Array) -> Array:
        """1 where the state is strictly inside its bounds, 0 where clipping holds it."""
        inside = np.ones(self.n)
        if self.lower is not None:
            inside[x <= self.lower] = 0.0
        if self.upper is not None:
            inside[x >= self.upper] = 0.0
        return inside

    def step(self, x: Array, u: Array) -> Array:
        """
        Return x[k+1] = f_d(x[k], u[k]) without noise.

        Parameters
        ----------
        x : (n,) ndarray
            State x_k.
        u : (m,) ndarray
            Input held over the sample.

        """
        return self.step_with_jacobian(x, u, jacobian=False)[0]

    def output(self, x: Array, u: Array) -> Array:
        """Return y = h(x, u) without noise, (p,)."""
        x = np.asarray(x, dtype=float).reshape(self.n)
        u = np.asarray(u, dtype=float).reshape(self.m)
        return np.asarray(self.h(x, u), dtype=float).reshape(self.p)

    def state_jacobian(self, x: Array, u: Array) -> Array:
        """Jacobian d f_d / dx of the discrete map at (x, u), (n, n)."""
        jac = self.step_with_jacobian(x, u, jacobian=True)[1]
        assert jac is not None
        return jac

    def output_jacobian(self, x: Array, u: Array) -> Array:
        """Jacobian dh/dx at (x, u), (p, n): analytic if given, else central differences."""
        x = np.asarray(x, dtype=float).reshape(self.n)
        u = np.asarray(u, dtype=float).reshape(self.m)
        if self.h_jacobian is not None:
            return np.asarray(self.h_jacobian(x, u), dtype=float).reshape(self.p, self.n)
        return _central_differences(lambda z: self.output(z, u), x, self.p)

    def step_with_jacobian(self, x: Array, u: Array,
                           jacobian: bool = True) -> tuple[Array, Array | None]:
        """
        Next state and (if asked) the Jacobian of the discrete map.

        For a continuous model each RK4 substep of length s = dt/substeps is
        k1 = f(x), k2 = f(x + s/2 k1), k3 = f(x + s/2 k2), k4 = f(x + s k3),
        x+ = clip(x + s/6 (k1 + 2 k2 + 2 k3 + k4)); the Jacobian follows the same stages by
        the chain rule, with zero rows where clipping holds a state at its bound.

        """
        x = np.asarray(x, dtype=float).reshape(self.n)
        u = np.asarray(u, dtype=float).reshape(self.m)
        if not self.continuous:
            nxt = self.clip(np.asarray(self.f(x, u), dtype=float).reshape(self.n))
            if not jacobian:
                return nxt, None
            if self.f_jacobian is not None:
                jac = np.asarray(self.f_jacobian(x, u), dtype=float).reshape(self.n, self.n)
            else:
                jac = _central_differences(lambda z: np.asarray(self.f(z, u), dtype=float),
                                           x, self.n)
            return nxt, self._clip_mask(nxt)[:, None] * jac
        if not jacobian:
            return self._rk4(x, u), None
        if self.f_jacobian is None:
            return self._rk4(x, u), _central_differences(lambda z: self._rk4(z, u), x, self.n)
        return self._rk4_with_jacobian(x, u)

    def _f(self, x: Array, u: Array) -> Array:
        return np.asarray(self.f(x, u), dtype=float).reshape(self.n)

    def _rk4(self, x: Array, u: Array) -> Array:
        s = self.dt / self.substeps
        for _ in range(self.substeps):
            k1 = self._f(x, u)
            k2 = self._f(x + 0.5 * s * k1, u)
            k3 = self._f(x + 0.5 * s * k2, u)
            k4 = self._f(x + s * k3, u)
            x = self.clip(x + s / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
        return x

    def _rk4_with_jacobian(self, x: Array, u: Array) -> tuple[Array, Array]:
        assert self.f_jacobian is not None
        s = self.dt / self.substeps
        eye = np.eye(self.n)
        jac = eye.copy()

        def fj(z: Array) -> tuple[Array, Array]:
            assert self.f_jacobian is not None
            return self._f(z, u), np.asarray(self.f_jacobian(z, u), dtype=float)

        for _ in range(self.substeps):
            k1, j1 = fj(x)
            d1 = j1
            k2, j2 = fj(x + 0.5 * s * k1)
            d2 = j2 @ (eye + 0.5 * s * d1)
            k3, j3 = fj(x + 0.5 * s * k2)
            d3 = j3 @ (eye + 0.5 * s * d2)
            k4, j4 = fj(x + s * k3)
            d4 = j4 @ (eye + s * d3)
            x = self.clip(x + s / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
            step_jac = eye + s / 6.0 * (d1 + 2.0 * d2 + 2.0 * d3 + d4)
            jac = (self._clip_mask(x)[:, None] * step_jac) @ jac
        return x, jac


def _central_differences(fun: Callable[[Array], Array], x: Array, rows: int) -> Array:
    """D fun / dx by central differences, step sqrt-cube-root of eps scaled to |x_j|."""
    jac = np.empty((rows, x.size))
    for j in range(x.size):
        step = 6e-6 * max(1.0, abs(float(x[j])))
        hi, lo = x.copy(), x.copy()
        hi[j] += step
        lo[j] -= step
        jac[:, j] = (np.asarray(fun(hi), dtype=float) - np.asarray(fun(lo), dtype=float)) \
            / (2.0 * step)
    return jac


def linear_as_nonlinear(model: LinearModel) -> NonlinearModel:
    """
    Wrap a discrete linear model as a NonlinearModel (f = A x + B u, h = C x + D u).

    The Jacobians are A and C exactly, so an EKF on it does the linear Kalman filter's
    arithmetic.

    """
    if model.dt is None:
        raise ConfigError('the model must be discrete (set Ts) to run a nonlinear estimator '
                          'on it')
    A, B, C, D = model.A, model.B, model.C, model.D
    return NonlinearModel(
        f=lambda x, u: A @ x + B @ u, h=lambda x, u: C @ x + D @ u, n=model.n, m=model.m,
        p=model.p, dt=model.dt, continuous=False, f_jacobian=lambda x, u: A,
        h_jacobian=lambda x, u: C, G=np.array(model.G), state_names=model.state_names,
        input_names=model.input_names, output_names=model.output_names, family='linear')


def linearize(model: NonlinearModel, x_op: Any, u_op: Any) -> LinearModel:
    """
    Discrete linearization about an operating point, in deviations from it.

    dx[k+1] = A dx[k] + B du[k], dy = C dx + D du with dx = x - x_op, du = u - u_op and
    dy = y - h(x_op, u_op); A = df_d/dx (as the EKF computes it), B = df_d/du, C = dh/dx and
    D = dh/du (input derivatives by central differences). At an equilibrium
    (f_d(x_op, u_op) = x_op) this is the linear model a linear Kalman filter would run.

    Parameters
    ----------
    model : NonlinearModel
        The model.
    x_op : (n,) array_like
        Operating state.
    u_op : (m,) array_like
        Operating input.

    Returns
    -------
    LinearModel
        Discrete at model.dt, with the model's signal names and G.

    """
    x = as_vector('x_op', x_op, model.n)
    u = as_vector('u_op', u_op, model.m)
    A = model.state_jacobian(x, u)
    B = _central_differences(lambda v: model.step(x, v), u, model.n)
    C = model.output_jacobian(x, u)
    D = _central_differences(lambda v: model.output(x, v), u, model.p)
    return LinearModel.from_matrices(A, B, C, D, model.G, dt=model.dt,
                                     state_names=model.state_names,
                                     input_names=model.input_names,
                                     output_names=model.output_names)


def with_noise_matrix(model: NonlinearModel, G: Any) -> NonlinearModel:
    """Return the model with process-noise input matrix G (n, g)."""
    return replace(model, G=as_matrix('model.G', G, rows=model.n))
