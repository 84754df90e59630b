"""
The prediction and correction of each fusion mode, over real intervals and sensor sets.

:class:`sysid.estimators.fusion.FusionSession` keeps the history, the ordering and the
counters; the numbers of one mode come from one object here:

- :class:`LinearKalman` (``time_varying``, ``steady_state``): x = A x + B u over the interval,
  P = A P A^T + (interval / Ts) G Q G^T; the Kalman update of the stacked rows of C;
- :class:`ExtendedKalman` (``ekf``): the same steps with the Jacobians of the transition map
  and of h, as :class:`sysid.estimators.ekf.ExtendedKalmanFilter`;
- :class:`UnscentedKalman` (``ukf``): sigma points through the transition map and h, as
  :class:`sysid.estimators.ukf.UnscentedKalmanFilter`;
- :class:`LuenbergerFusion` (``observer``): x(t|t) = x(t|t-) + M_S e with a gain per sensor
  set S, placed once by :class:`sysid.estimators.luenberger.LuenbergerObserver`'s design.

The transition over an interval: a linear model with a continuous one beside it, the exact
ZOH at the interval (:class:`IntervalZoh`); a continuous :class:`NonlinearModel`, its RK4
over exactly the interval, with as many substeps as keep each no longer than Ts / substeps;
a discrete model, whole Ts steps (the session rejects off-grid stamps). Process noise over
an interval of a continuous model is (interval / Ts) G Q G^T, as the linear path does; the
EKF and UKF step equations are written here again (not called from the one-topic filters)
because those filters fix their interval at Ts and their R at all outputs.
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import replace
import itertools
from typing import Any, Callable, Mapping, Protocol, Sequence

import numpy as np
from numpy.typing import NDArray

from sysid.design.kalman_gains import filter_gain, joseph_update, measurement_gain, solve_small
from sysid.errors import ConfigError
from sysid.estimators.stamped import IntervalModels
from sysid.models.nonlinear import linear_as_nonlinear, NonlinearModel
from sysid.models.statespace import LinearModel
from sysid.timebase import to_seconds

__all__ = ['ExtendedKalman', 'FUSION_MODES', 'FusionMath', 'IntervalZoh', 'LinearKalman',
           'LinearTransition', 'LuenbergerFusion', 'MAX_OBSERVER_SENSORS',
           'NonlinearTransition', 'Stack', 'Transition', 'UnscentedKalman', 'fusion_math',
           'sensor_sets']

#: The modes of a fusion session.
FUSION_MODES = ('time_varying', 'steady_state', 'ekf', 'ukf', 'observer')

Array = NDArray[np.float64]
#: The rows, C, D and R of a set of sensors stacked (C and D None for a nonlinear model).
Stack = tuple[list[int], 'Array | None', 'Array | None', Array]
#: A step of the transition map: (x, u, with the Jacobian?) -> (next x, df/dx or None).
StepMap = Callable[[Array, Array, bool], tuple[Array, 'Array | None']]
#: Most sensors the observer takes: it places a gain for each of their 2^k - 1 sets.
MAX_OBSERVER_SENSORS = 8


class IntervalZoh:
    """
    Exact ZOH (A, B) of a continuous model at any interval [ns], composed from cached pieces.

    Sensors' stamps jitter, so nearly every interval is new: discretizing each (an expm)
    cost 60 % of an update. The interval is split into base-256 digits of nanoseconds and
    the ZOH of each digit's piece (cached, at most 256 per digit) is composed:
    A(t1 + t2) = A(t2) A(t1), B(t1 + t2) = A(t2) B(t1) + B(t2), exact for a held input,
    equal to the direct expm to round-off.

    """

    DIGITS = 5  # 256**5 ns = 1100 s; longer intervals are discretized directly

    def __init__(self, continuous: LinearModel) -> None:
        self.models = IntervalModels(continuous, size=16)
        self._pieces: dict[int, tuple[Array, Array]] = {}

    def _piece(self, interval_ns: int) -> tuple[Array, Array]:
        piece = self._pieces.get(interval_ns)
        if piece is None:
            model = self.models.continuous.discretize(to_seconds(interval_ns))
            piece = self._pieces[interval_ns] = (model.A, model.B)
        return piece

    def at(self, interval_ns: int) -> tuple[Array, Array]:
        """Return (A, B) of the ZOH over ``interval_ns``."""
        if interval_ns >= 256 ** self.DIGITS:
            model = self.models.at(interval_ns)
            return model.A, model.B
        A: Array | None = None
        B: Array | None = None
        scale = 1
        while interval_ns:
            interval_ns, digit = divmod(interval_ns, 256)
            if digit:
                A_piece, B_piece = self._piece(digit * scale)
                if A is None or B is None:
                    A, B = A_piece, B_piece
                else:  # the earlier part first: x -> A_piece (A x + B u) + B_piece u
                    A, B = A_piece @ A, A_piece @ B + B_piece
            scale *= 256
        if A is None or B is None:
            n = self.models.continuous.n
            return np.eye(n), np.zeros((n, self.models.continuous.m))
        return A, B


def _dt_ns(dt: float | None) -> int:
    return int(round(float(dt or 0.0) * 1e9))


class Transition(Protocol):
    """The state transition over an interval, as repeats of one map and their noise."""

    def over(self, interval_ns: int) -> tuple[int, StepMap, Array]:
        """Return (repeats, map, G Q G^T added after each repeat) for ``interval_ns``."""


class LinearTransition:
    """
    x -> A x + B u over an interval: the exact ZOH of ``continuous``, else whole Ts steps.

    Parameters
    ----------
    model : LinearModel
        Discrete model (Ts is that of Q).
    Q : (g, g) ndarray
        Process-noise covariance per Ts.
    continuous : LinearModel or None
        Continuous model for real intervals; None: whole Ts steps.

    """

    CACHE = 4096  # intervals whose matrices are kept (sensors' periods recur, jitter aside)

    def __init__(self, model: LinearModel, Q: Array, continuous: LinearModel | None) -> None:
        self.model = model
        self.noise = model.G @ Q @ model.G.T
        self._dt_ns = _dt_ns(model.dt)
        self._zoh = None if continuous is None else IntervalZoh(continuous)
        self._matrices: dict[int, tuple[int, Array, Array, Array]] = {}

    def matrices(self, interval_ns: int) -> tuple[int, Array, Array, Array]:
        """Return (repeats, A, B, noise per repeat) over ``interval_ns`` (cached by it)."""
        cached = self._matrices.get(interval_ns)
        if cached is not None:
            return cached
        if self._zoh is None:
            cached = (int(round(interval_ns / self._dt_ns)), self.model.A, self.model.B,
                      self.noise)
        else:
            A, B = self._zoh.at(interval_ns)
            cached = (1, A, B, (interval_ns / self._dt_ns) * self.noise)
        if len(self._matrices) >= self.CACHE:  # jittered stamps: start afresh, stay bounded
            self._matrices.clear()
        self._matrices[interval_ns] = cached
        return cached

    def over(self, interval_ns: int) -> tuple[int, StepMap, Array]:
        """Return (repeats, map, noise per repeat) over ``interval_ns``."""
        repeats, A, B, noise = self.matrices(interval_ns)
        return repeats, lambda x, u, jacobian: (A @ x + B @ u, A), noise


class NonlinearTransition:
    """
    The nonlinear model's map over an interval: RK4 over exactly it, or whole Ts steps.

    A continuous model integrates an interval of t seconds with ceil(t / (Ts / substeps))
    RK4 substeps of equal length (the model's own RK4 and its chain-rule Jacobian, on a copy
    of the model at dt = t); at t = Ts it is the model's own map. A discrete model takes
    round(t / Ts) steps.

    Parameters
    ----------
    model : NonlinearModel
        The model.
    Q : (g, g) ndarray
        Process-noise covariance per Ts.

    """

    CACHE = 64  # models of the latest intervals kept

    def __init__(self, model: NonlinearModel, Q: Array) -> None:
        self.model = model
        self.noise = model.G @ Q @ model.G.T
        self._dt_ns = _dt_ns(model.dt)
        self._models: OrderedDict[int, NonlinearModel] = OrderedDict()

    def _model_over(self, interval_ns: int) -> NonlinearModel:
        if interval_ns == self._dt_ns:
            return self.model
        model = self._models.get(interval_ns)
        if model is None:
            substeps = -(-interval_ns * self.model.substeps // self._dt_ns)  # ceil, in ints
            model = replace(self.model, dt=to_seconds(interval_ns), substeps=max(1, substeps))
            self._models[interval_ns] = model
            if len(self._models) > self.CACHE:
                self._models.popitem(last=False)
        else:
            self._models.move_to_end(interval_ns)
        return model

    def over(self, interval_ns: int) -> tuple[int, StepMap, Array]:
        """Return (repeats, map, noise per repeat) over ``interval_ns``."""
        if not self.model.continuous:
            return int(round(interval_ns / self._dt_ns)), self.model.step_with_jacobian, \
                self.noise
        model = self._model_over(interval_ns)
        return 1, model.step_with_jacobian, (interval_ns / self._dt_ns) * self.noise


class FusionMath(Protocol):
    """What a fusion session asks of its mode's numbers."""

    covariance: bool  # False: no P (the observer); P is a (0, 0) array then

    def predict(self, x: Array, P: Array, u: Array, interval_ns: int) -> tuple[Array, Array]:
        """Predict (x, P) over ``interval_ns`` with u held."""

    def predicted(self, x: Array, P: Array, u: Array, stack: Stack,
                  R: Array) -> tuple[Array, Array]:
        """Return the predicted output of the stack's rows and its covariance S."""

    def correct(self, x: Array, P: Array, u: Array, used: tuple[str, ...], stack: Stack,
                y: Array, R: Array,
                prior: tuple[Array, Array] | None = None) -> tuple[Array, Array, Array, Array]:
        """
        Return x(t|t), P(t|t), the innovation and S after the update with y.

        ``prior``: :meth:`predicted` of this stack at x, P and R if the caller has it (a
        mode may use it instead of computing it again).

        """


class LinearKalman:
    """
    The linear Kalman filter's prediction and update (``time_varying``, ``steady_state``).

    ``steady_state`` uses the steady filter gain and P(t|t) of each sensor set
    (:func:`sysid.design.kalman_gains.filter_gain` of its rows of C and its R), computed at
    construction for every non-empty set (at most :data:`MAX_OBSERVER_SENSORS` sensors), as
    the gate may leave any set; a set without a stabilizing steady gain (not observable
    alone) is refused then, not at its first update. The update of one output is written
    with a scalar S (the arithmetic of :func:`~sysid.design.kalman_gains.joseph_update`
    without a solve and the wrappers), and the products with ``ndarray.dot``, not ``@``:
    for the few-state matrices here matmul's dispatch costs twice the product, and these
    steps run once per message in a node.

    """

    covariance = True

    def __init__(self, model: LinearModel, Q: Array, transition: LinearTransition,
                 steady: bool, sensors: Mapping[str, Sequence[int]] | None = None,
                 noise: Mapping[str, Array] | None = None) -> None:
        self.model, self.Q, self.transition, self.steady = model, Q, transition, steady
        self._eye = np.eye(model.n)
        self._gains: dict[tuple[str, ...], tuple[Array, Array, Array]] = {}
        if steady:
            self._gains = _steady_gains(model, Q, sensors or {}, noise or {})

    def predict(self, x: Array, P: Array, u: Array, interval_ns: int) -> tuple[Array, Array]:
        """Predict (x, P) over ``interval_ns`` with u held."""
        repeats, A, B, noise = self.transition.matrices(interval_ns)
        for _ in range(repeats):
            x = A.dot(x) + B.dot(u)
            P = A.dot(P).dot(A.T) + noise
        return x, 0.5 * (P + P.T)

    def predicted(self, x: Array, P: Array, u: Array, stack: Stack,
                  R: Array) -> tuple[Array, Array]:
        """Return C x + D u of the stack's rows and S = C P C^T + R."""
        _, C, D, _ = stack
        assert C is not None and D is not None
        return C.dot(x) + D.dot(u), C.dot(P).dot(C.T) + R

    def correct(self, x: Array, P: Array, u: Array, used: tuple[str, ...], stack: Stack,
                y: Array, R: Array,
                prior: tuple[Array, Array] | None = None) -> tuple[Array, Array, Array, Array]:
        """
        Return x(t|t), P(t|t) (Joseph form, or the steady one), e and S.

        ``prior``: the (y_hat, S) :meth:`predicted` gave for this stack, x, P and R (the
        gate's), reused instead of computed again.

        """
        rows, C, D, _ = stack
        assert C is not None and D is not None
        y_hat, S = self.predicted(x, P, u, stack, R) if prior is None else prior
        e = y - y_hat
        if self.steady:
            M, _, P_post = self._gains[used]
            return x + M.dot(e), P_post, e, S
        if S.shape == (1, 1):
            M = C.dot(P.T).T / S[0, 0]
            Imc = self._eye - M.dot(C)
            out = Imc.dot(P).dot(Imc.T) + (M * R[0, 0]).dot(M.T)
            return x + M.dot(e), 0.5 * (out + out.T), e, S
        M = solve_small(S, C @ P.T).T
        return x + M @ e, joseph_update(P, M, C, R), e, S


def _steady_gains(model: LinearModel, Q: Array, sensors: Mapping[str, Sequence[int]],
                  noise: Mapping[str, Array]) -> dict[tuple[str, ...],
                                                       tuple[Array, Array, Array]]:
    """Return the steady (M, P_prior, P_post) of every non-empty sensor set."""
    if len(sensors) > MAX_OBSERVER_SENSORS:
        raise ConfigError(f'sensors: mode steady_state takes at most {MAX_OBSERVER_SENSORS} '
                          f'sensors (a gain for each of their 2^k - 1 sets); got '
                          f'{len(sensors)}: use mode time_varying for more')
    gains = {}
    for used, rows in sensor_sets(sensors):
        R = _block_diagonal([np.atleast_2d(noise[name]) for name in used])
        try:
            gains[used] = filter_gain(_rows_model(model, rows), Q, R)
        except (ConfigError, np.linalg.LinAlgError, ValueError) as err:
            why = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise ConfigError(
                f'sensors {" + ".join(used)}: mode steady_state has no stabilizing steady '
                f'gain with this set of sensors alone ({why}); use mode time_varying, which '
                f'updates with any set, or give each set that can occur outputs that observe '
                f'every state') from err
    return gains


def _block_diagonal(blocks: Sequence[Array]) -> Array:
    size = sum(block.shape[0] for block in blocks)
    out = np.zeros((size, size))
    at = 0
    for block in blocks:
        q = block.shape[0]
        out[at:at + q, at:at + q] = block
        at += q
    return out


class ExtendedKalman:
    """
    The EKF's prediction and update on any sensor set.

    Update: H = dh/dx of the set's rows at x(t|t-), S = H P H^T + R, M = P H^T S^-1,
    Joseph form; prediction: x = f(x, u) over each repeat, P = F P F^T + noise, F the
    Jacobian of that map (:class:`sysid.estimators.ekf.ExtendedKalmanFilter`'s steps).

    """

    covariance = True

    def __init__(self, model: NonlinearModel, transition: Transition) -> None:
        self.model, self.transition = model, transition

    def predict(self, x: Array, P: Array, u: Array, interval_ns: int) -> tuple[Array, Array]:
        """Predict (x, P) over ``interval_ns`` with u held."""
        repeats, step, noise = self.transition.over(interval_ns)
        for _ in range(repeats):
            x, F = step(x, u, True)
            assert F is not None
            P = F @ P @ F.T + noise
            P = 0.5 * (P + P.T)
        return x, P

    def predicted(self, x: Array, P: Array, u: Array, stack: Stack,
                  R: Array) -> tuple[Array, Array]:
        """Return h(x, u) of the stack's rows and S = H P H^T + R."""
        rows = stack[0]
        H = self.model.output_jacobian(x, u)[rows]
        S = H @ P @ H.T + R
        return self.model.output(x, u)[rows], 0.5 * (S + S.T)

    def correct(self, x: Array, P: Array, u: Array, used: tuple[str, ...], stack: Stack,
                y: Array, R: Array,
                prior: tuple[Array, Array] | None = None) -> tuple[Array, Array, Array, Array]:
        """Return x(t|t), P(t|t) (Joseph form), e and S."""
        rows = stack[0]
        H = self.model.output_jacobian(x, u)[rows]
        S = H @ P @ H.T + R
        e = y - self.model.output(x, u)[rows]
        M = measurement_gain(P, H, R)
        return x + M @ e, joseph_update(P, M, H, R), e, 0.5 * (S + S.T)


class UnscentedKalman:
    """
    The UKF's prediction and update on any sensor set (scaled sigma points, additive noise).

    The update takes the sigma points of x(t|t-), P(t|t-) through the set's rows of h; the
    prediction those of the estimate through the map of each repeat
    (:class:`sysid.estimators.ukf.UnscentedKalmanFilter`'s steps).

    """

    covariance = True

    def __init__(self, model: NonlinearModel, transition: Transition,
                 scaling: tuple[float, float, float]) -> None:
        from sysid.estimators.ukf import merwe_weights
        self.model, self.transition = model, transition
        self._wm, self._wc, self._lam = merwe_weights(model.n, *scaling)

    def predict(self, x: Array, P: Array, u: Array, interval_ns: int) -> tuple[Array, Array]:
        """Predict (x, P) over ``interval_ns`` with u held."""
        from sysid.estimators.ukf import sigma_points
        wm, wc = self._wm, self._wc
        repeats, step, noise = self.transition.over(interval_ns)
        for _ in range(repeats):
            X = np.array([step(point, u, False)[0] for point in sigma_points(x, P, self._lam)])
            x = wm @ X
            dx = X - x
            P = (wc[:, None] * dx).T @ dx + noise
            P = 0.5 * (P + P.T)
        return x, P

    def _outputs(self, x: Array, P: Array, u: Array,
                 rows: list[int]) -> tuple[Array, Array, Array]:
        from sysid.estimators.ukf import sigma_points
        X = sigma_points(x, P, self._lam)
        Y = np.array([self.model.output(point, u)[rows] for point in X])
        return X, Y, self._wm @ Y

    def predicted(self, x: Array, P: Array, u: Array, stack: Stack,
                  R: Array) -> tuple[Array, Array]:
        """Return the sigma points' mean output of the stack's rows and its S."""
        _, Y, y_mean = self._outputs(x, P, u, stack[0])
        dy = Y - y_mean
        S = (self._wc[:, None] * dy).T @ dy + R
        return y_mean, 0.5 * (S + S.T)

    def correct(self, x: Array, P: Array, u: Array, used: tuple[str, ...], stack: Stack,
                y: Array, R: Array,
                prior: tuple[Array, Array] | None = None) -> tuple[Array, Array, Array, Array]:
        """Return x(t|t), P(t|t) = P - K S K^T, e and S."""
        wc = self._wc
        X, Y, y_mean = self._outputs(x, P, u, stack[0])
        dy = Y - y_mean
        S = (wc[:, None] * dy).T @ dy + R
        S = 0.5 * (S + S.T)
        e = y - y_mean
        Pxy = (wc[:, None] * (X - x)).T @ dy
        import scipy.linalg  # here: a linear filter's start-up does without scipy.linalg
        gain = scipy.linalg.solve(S, Pxy.T, assume_a='pos').T
        P_post = P - gain @ S @ gain.T
        return x + gain @ e, 0.5 * (P_post + P_post.T), e, S


class LuenbergerFusion:
    """
    The Luenberger observer on sensor sets: a current-form gain per set, placed once.

    For every non-empty set S of the sensors (at most :data:`MAX_OBSERVER_SENSORS`
    sensors, 2^k - 1 sets), M_S is the gain :class:`sysid.estimators.luenberger.LuenbergerObserver`
    places for the model with the set's rows of C and D (the same poles, Butterworth or
    given; Ackermann for one output, place_poles for more): the prior error of a step of Ts
    with that set obeys e(k+1) = (A - A M_S C_S) e(k). A set the poles cannot be placed for
    (not observable) is refused at construction. Prediction x = A x + B u over the real
    interval (as :class:`LinearKalman`); there is no covariance (P is a (0, 0) array).

    """

    covariance = False

    def __init__(self, model: LinearModel, transition: LinearTransition, poles: Any,
                 sensors: Mapping[str, Sequence[int]]) -> None:
        self.transition = transition
        self._gains = {used: _observer_gain(model, poles, used, rows)
                       for used, rows in sensor_sets(sensors)}

    def predict(self, x: Array, P: Array, u: Array, interval_ns: int) -> tuple[Array, Array]:
        """Predict x over ``interval_ns`` with u held (P stays empty)."""
        repeats, A, B, _ = self.transition.matrices(interval_ns)
        for _ in range(repeats):
            x = A @ x + B @ u
        return x, P

    def predicted(self, x: Array, P: Array, u: Array, stack: Stack,
                  R: Array) -> tuple[Array, Array]:
        """Return C x + D u of the stack's rows (S: an empty array, there is none)."""
        _, C, D, _ = stack
        assert C is not None and D is not None
        return C @ x + D @ u, np.zeros((0, 0))

    def correct(self, x: Array, P: Array, u: Array, used: tuple[str, ...], stack: Stack,
                y: Array, R: Array,
                prior: tuple[Array, Array] | None = None) -> tuple[Array, Array, Array, Array]:
        """Return x(t|t) = x + M_S e, P unchanged (empty), e and an empty S."""
        _, C, D, _ = stack
        assert C is not None and D is not None
        e = y - C @ x - D @ u
        return x + self._gains[used] @ e, P, e, np.zeros((0, 0))


def sensor_sets(sensors: Mapping[str, Sequence[int]]) -> list[tuple[tuple[str, ...], list[int]]]:
    """Every non-empty set of the sensors (in their order) with its stacked rows."""
    names = list(sensors)
    return [(used, [row for name in used for row in sensors[name]])
            for size in range(1, len(names) + 1)
            for used in itertools.combinations(names, size)]


def _rows_model(model: LinearModel, rows: list[int]) -> LinearModel:
    names = model.output_names
    return replace(model, C=model.C[rows], D=model.D[rows],
                   output_names=tuple(names[r] for r in rows) if names else names)


def _observer_gain(model: LinearModel, poles: Any, used: tuple[str, ...],
                   rows: list[int]) -> Array:
    from sysid.estimators.luenberger import LuenbergerObserver
    try:
        return LuenbergerObserver(_rows_model(model, rows), poles).M
    except ConfigError as err:
        raise ConfigError(
            f'sensors {" + ".join(used)}: the observer cannot place its poles with this set '
            f'of sensors alone ({err}); give the sensors outputs that observe every state in '
            f'each set that can occur, or use the kalman node with these sensors (mode '
            f'time_varying), which handles it') from err


def fusion_math(mode: str, model: LinearModel | NonlinearModel, Q: Array,
                continuous: LinearModel | None, sensors: Mapping[str, Sequence[int]],
                poles: Any = None, ukf: tuple[float, float, float] | None = None,
                noise: Mapping[str, Array] | None = None) -> FusionMath:
    """
    Build the numbers of one fusion mode.

    Parameters
    ----------
    mode : str
        'time_varying', 'steady_state', 'ekf', 'ukf' or 'observer'.
    model : LinearModel or NonlinearModel
        Discrete linear model, or a nonlinear one (ekf and ukf only).
    Q : (g, g) ndarray
        Process-noise covariance per Ts.
    continuous : LinearModel or None
        Continuous linear model for real intervals (linear models only).
    sensors : mapping of sensor name to its rows
        The sensors in their order (the observer places a gain for each set of them).
    poles : (plant_order,) array_like, optional
        Discrete observer poles (observer).
    ukf : (alpha, beta, kappa), optional
        Sigma-point scaling (ukf; default :data:`sysid.estimators.ukf.UKF_DEFAULTS`).
    noise : mapping of sensor name to its R, optional
        The sensors' noise covariances (steady_state: its gain per set is computed here).

    Returns
    -------
    FusionMath
        The mode's prediction and update.

    """
    if mode not in FUSION_MODES:
        raise ConfigError(f'mode must be one of {", ".join(FUSION_MODES)} with sensors; got '
                          f'{mode!r}')
    if isinstance(model, NonlinearModel):
        if mode not in ('ekf', 'ukf'):
            raise ConfigError(f'mode {mode} needs a linear model; use mode ekf or ukf for a '
                              f'nonlinear one')
        transition: Transition = NonlinearTransition(model, Q)
        nonlinear = model
    else:
        linear = LinearTransition(model, Q, continuous)
        if mode in ('time_varying', 'steady_state'):
            return LinearKalman(model, Q, linear, mode == 'steady_state', sensors, noise)
        if mode == 'observer':
            if len(sensors) > MAX_OBSERVER_SENSORS:
                raise ConfigError(f'sensors: the observer takes at most {MAX_OBSERVER_SENSORS} '
                                  f'sensors (a gain for each of their 2^k - 1 sets); got '
                                  f'{len(sensors)}: use the kalman node for more')
            return LuenbergerFusion(model, linear, poles, sensors)
        transition, nonlinear = linear, linear_as_nonlinear(model)
    if mode == 'ekf':
        return ExtendedKalman(nonlinear, transition)
    from sysid.estimators.ukf import UKF_DEFAULTS
    return UnscentedKalman(nonlinear, transition, ukf or UKF_DEFAULTS)
