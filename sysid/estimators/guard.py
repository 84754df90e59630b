"""
The numerical guard every estimator of the contract runs behind in the nodes.

It keeps a running estimator alive whatever the data: values it cannot estimate with are
refused before they reach the estimator, a step that fails numerically is undone, and a
measurement far outside what the filter expects is gated. Everything refused is counted
and comes with a one-line reason, so nothing is lost or wrong without a word.

Rules, in the order they apply:

- **Magnitude.** An input or measurement whose magnitude exceeds :func:`value_limit`
  (1e100 divided by the model's scale, the largest |entry| of A, B, C, D, at least 1) is
  rejected like NaN. Below that bound every product a linear estimator forms (A x, e e^T,
  e^T S^-1 e) stays below the float limit of 1.8e308, so the step cannot overflow.
- **At start** (:func:`check_start`): an estimate x0 beyond the same bound, a covariance
  whose standard deviations exceed it, model entries above 1e100, and a model whose
  step costs more than :data:`FLOP_BUDGET` floating-point operations per second of Ts are
  refused with the numbers.
- **Numerical failure.** A step that raises (``LinAlgError``, overflow, invalid
  operations) or returns non-finite values or an estimate beyond the bound is undone
  (the estimator's state before the step is restored) and the sample is predicted
  through without its measurement; if that fails too, the estimator is re-initialized.
  Counted as ``numerical_failures``.
- **Innovation gating** (estimators that report a NIS, e.g. the Kalman filter): a
  measurement whose NIS e^T S^-1 e exceeds the chi-square quantile of probability
  ``1 - gate_false_alarm`` with p degrees of freedom is not used: the step is undone and
  the sample predicted through. The default false-alarm rate 1e-6 puts the gate at
  NIS 23.9 for p = 1 (4.9 sigma); a consistent filter gates one sample in a million,
  while a measurement 1000 sigma off (NIS near 10^6) is refused. ``gate_false_alarm`` 0
  turns gating off.
- **A filter that gates everything** has lost track (a real jump of the plant, a wrong
  model): after ``reinit_after`` consecutive gated samples the estimator is
  re-initialized from its initial state and gating is suspended until ``reinit_after``
  consecutive samples fall inside the gate again. Gating starts suspended in the same
  way: from its initial state a filter may be far off (a steady-state filter's S knows
  nothing of P0), and gating that transient would refuse the very data it needs.

- **Steps begun before their input** (:meth:`GuardedEstimator.begin`, a model without
  feedthrough): everything above is decided when the measurement comes; when the
  prediction with the input then fails, the begin is undone (the estimator's state and
  the guard's counters and gating state) and the sample is predicted through, which is
  what one whole step with both decides.

The snapshot of a step is what the estimator's ``snapshot()`` returns, handed back to its
``restore(object)`` to undo the step (the Kalman filter and the observer keep the few
attributes a step rebinds, at a fraction of the cost of copying them all). Without those
methods it is the estimator's attribute dictionary, copied shallowly: enough for an
estimator that rebinds its state arrays each step instead of writing into them.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

from sysid.checks import all_finite, as_count, as_nonnegative, within
from sysid.errors import ConfigError
from sysid.estimators.base import Estimator
from sysid.estimators.chisquare import chi2_isf
from sysid.models.statespace import MAX_ENTRY

__all__ = ['DEFAULT_GATE_FALSE_ALARM', 'DEFAULT_REINIT_AFTER', 'FLOP_BUDGET',
           'GuardSettings', 'GuardedEstimator', 'GuardedStep', 'MAX_MODEL_ENTRY',
           'VALUE_BOUND', 'check_start', 'gate_threshold', 'step_flops', 'value_limit']

Array = NDArray[np.float64]
EstimatorT = TypeVar('EstimatorT', bound=Estimator[Any])

#: Bound on the magnitude of any value an estimator works with, before the model's scale.
VALUE_BOUND = 1e100
#: Largest |entry| accepted in the model matrices (checked by LinearModel.from_matrices).
MAX_MODEL_ENTRY = MAX_ENTRY
#: Floating-point operations per second of sample time an estimator step may need. One
#: core of the 2-core test machine does about 4e9 flop/s in numpy's small matrix products;
#: a quarter of that leaves room for messages, the other nodes and the Python overhead.
FLOP_BUDGET = 1e9
DEFAULT_GATE_FALSE_ALARM = 1e-6
DEFAULT_REINIT_AFTER = 10

_NUMERICAL_ERRORS = (np.linalg.LinAlgError, FloatingPointError, OverflowError,
                     ZeroDivisionError, ValueError)


# errstate as a decorator, made once: half the cost of a ``with np.errstate(...)`` per step.
@np.errstate(over='raise', invalid='raise', divide='raise')
def _step_raising(estimator: Any, u: Array | None, y: Array | None) -> Any:
    """Step ``estimator``; floating-point overflow, invalid and divide errors raise."""
    return estimator.step(u, y)


def _describe(err: Exception) -> str:
    """One line naming a numerical error: its type and its message on one line."""
    return f'{type(err).__name__}: {" ".join(str(err).split())}'


def _matrices(model: Any, names: str) -> list[tuple[str, Array]]:
    """Return the model's matrices of those names that it has (a nonlinear model has none)."""
    found = [(name, getattr(model, name, None)) for name in names]
    return [(name, np.asarray(m, dtype=float)) for name, m in found
            if isinstance(m, np.ndarray) and m.size]


def _model_scale(model: Any) -> float:
    entries = [float(np.max(np.abs(m))) for _, m in _matrices(model, 'ABCD')]
    return max([1.0, *entries])


#: How far beyond the largest magnitude used so far a value of an estimator without a model
#: may lie (a measurement of 1e60 among values of order 1 put an rls node's a1 at -7e41).
DATA_SCALE_FACTOR = 1e6


def value_limit(model: Any) -> float:
    """
    Largest magnitude of an input, measurement or estimate the guard lets through.

    Parameters
    ----------
    model : LinearModel
        The estimator's model (one without matrices, e.g. a nonlinear model, has scale 1).

    Returns
    -------
    float
        1e100 / max(1, largest |entry| of A, B, C, D).

    """
    return VALUE_BOUND / _model_scale(model)


def gate_threshold(false_alarm: float, outputs: int) -> float:
    """
    NIS threshold of the innovation gate: chi2 quantile of 1 - false_alarm, p dof.

    Parameters
    ----------
    false_alarm : float
        Probability that a consistent filter's measurement is gated, 0 <= f < 1; 0
        returns inf (no gating).
    outputs : int
        Number of outputs p (the NIS's degrees of freedom).

    Returns
    -------
    float
        The threshold; 23.93 for the default 1e-6 and p = 1.

    """
    if false_alarm <= 0.0:
        return math.inf
    return chi2_isf(false_alarm, outputs)


def step_flops(estimator: Any) -> float:
    """
    Floating-point operations of one step, as counted for the start-up cost check.

    A covariance-propagating filter (``mode`` 'time_varying') forms A P A^T and the
    Joseph update: about 6 n^3. A fixed-gain estimator forms A x and M e: about 4 n^2.

    """
    n = int(getattr(getattr(estimator, 'model', None), 'n', 0))
    return 6.0 * n ** 3 if getattr(estimator, 'mode', None) == 'time_varying' else 4.0 * n ** 2


def _none() -> tuple[None, None]:
    return None, None


def check_start(estimator: Any, what: str = 'estimator') -> None:
    """
    Refuse an estimator that cannot run: extreme model, start values or per-step cost.

    Parameters
    ----------
    estimator : Estimator
        A freshly built estimator (``model``; optionally ``x_prior`` and ``P_prior``).
    what : str
        Its name in the messages.

    Raises
    ------
    ConfigError
        One line with the numbers.

    """
    model: Any = getattr(estimator, 'model', None)  # recursive identifiers have none
    for name, matrix in _matrices(model, 'ABCDG'):
        largest = float(np.max(np.abs(matrix)))
        if largest > MAX_MODEL_ENTRY:
            raise ConfigError(f'model.{name} has an entry of magnitude {largest:.3g}, beyond '
                              f'{MAX_MODEL_ENTRY:.0e}; rescale the units of the model')
    limit = value_limit(model)
    x0 = getattr(estimator, 'x_prior', None)
    if isinstance(x0, np.ndarray) and float(np.max(np.abs(x0), initial=0.0)) > limit:
        raise ConfigError(f'x0 has an entry of magnitude {float(np.max(np.abs(x0))):.3g}, '
                          f'beyond {limit:.3g} (1e100 / the model scale); the {what} cannot '
                          'estimate with such values')
    P0 = getattr(estimator, 'P_prior', None)
    if isinstance(P0, np.ndarray) and P0.ndim == 2 and P0.size:
        std = math.sqrt(max(float(np.max(np.diag(P0))), 0.0))
        if std > limit:
            raise ConfigError(f'P0 has a standard deviation of {std:.3g}, beyond {limit:.3g} '
                              f'(1e100 / the model scale); the {what} cannot estimate with '
                              'such values')
    for name, noise in (('noise.Q', getattr(estimator, 'noise_covariances', _none)()[0]),
                        ('noise.R', getattr(estimator, 'noise_covariances', _none)()[1])):
        if isinstance(noise, np.ndarray) and noise.size:
            std = math.sqrt(max(float(np.max(np.abs(np.diag(noise)))), 0.0))
            if std > limit:
                raise ConfigError(f'{name} has a standard deviation of {std:.3g}, beyond '
                                  f'{limit:.3g} (1e100 / the model scale); the {what} cannot '
                                  'estimate with such values')
    dt = getattr(model, 'dt', None)
    flops = step_flops(estimator)
    if dt and flops / dt > FLOP_BUDGET:
        raise ConfigError(
            f'the {what} on {model.n} states needs about {flops:.3g} floating-point '
            f'operations per step, {flops / dt:.3g} per second at Ts = {dt:g} s, beyond the '
            f'budget of {FLOP_BUDGET:.0e}/s; shorten the delay, raise Ts or use fewer states')


@dataclass(frozen=True)
class GuardSettings:
    """
    Settings of :class:`GuardedEstimator`.

    Attributes
    ----------
    gate_false_alarm : float
        Probability that a consistent filter's measurement is gated (0: no gating).
    reinit_after : int
        Consecutive gated samples after which the estimator is re-initialized (>= 1).

    """

    gate_false_alarm: float = DEFAULT_GATE_FALSE_ALARM
    reinit_after: int = DEFAULT_REINIT_AFTER

    def __post_init__(self) -> None:
        false_alarm = as_nonnegative('gating.false_alarm', self.gate_false_alarm)
        if false_alarm >= 1.0:
            raise ConfigError(f'gating.false_alarm must be a probability in [0, 1); got '
                              f'{self.gate_false_alarm!r}')
        as_count('gating.reinit_after', self.reinit_after, low=1)


@dataclass(frozen=True)
class GuardedStep:
    """
    What one guarded step did.

    Attributes
    ----------
    result : StepResult or None
        The step result published for the sample (the prediction through it when the
        measurement was not used); None when not even the re-initialized estimator could
        step (nothing to publish).
    corrected : bool
        Whether the measurement was used.
    event : str or None
        None, 'gated', 'numerical_failure' or 'reinitialized'.
    message : str or None
        One line saying what happened, for a warning.

    """

    result: Any
    corrected: bool
    event: str | None = None
    message: str | None = None


class GuardedEstimator(Generic[EstimatorT]):
    """
    Run an estimator behind the guard described in the module docstring.

    Parameters
    ----------
    estimator : Estimator
        The estimator to run (checked with :func:`check_start` first).
    rebuild : callable
        Returns a fresh estimator in its initial state (for re-initialization).
    settings : GuardSettings
        Gate and re-initialization settings.

    """

    def __init__(self, estimator: EstimatorT, rebuild: Callable[[], EstimatorT],
                 settings: GuardSettings | None = None) -> None:
        self.estimator = estimator
        self._rebuild = rebuild
        self.settings = settings or GuardSettings()
        self.limit = value_limit(getattr(estimator, 'model', None))
        # An estimator without a model (the recursive identifiers) has no scale of its own:
        # its data bound them, DATA_SCALE_FACTOR times the largest magnitude used so far.
        self._data_scale = None if getattr(estimator, 'model', None) is not None else \
            {'u': 1.0, 'y': 1.0}
        outputs = int(getattr(getattr(estimator, 'model', None), 'p', 1))
        self.threshold = gate_threshold(self.settings.gate_false_alarm, outputs)
        self.counts = {'numerical_failures': 0, 'gated': 0, 'reinitializations': 0,
                       'rejected_magnitude': 0}
        self._consecutive_gated = 0
        # > 0: gating suspended until this many samples in a row pass the gate. It starts
        # suspended: from its initial state a filter may be far off (a steady-state gain's S
        # knows nothing of P0), and gating that transient would refuse the data it needs.
        self._suspended = self.settings.reinit_after
        # A step begun without its input: the estimator, its state and the guard's before
        # it (a begin may gate and re-initialize), and what it gave.
        self._begun: tuple[EstimatorT, Any, tuple[dict[str, int], int, int], GuardedStep] | \
            None = None

    @property
    def can_begin(self) -> bool:
        """Whether the estimator can correct before the input is known (:meth:`begin`)."""
        return bool(getattr(self.estimator, 'defers_input', False))

    @property
    def begun(self) -> bool:
        """Whether a step begun by :meth:`begin` waits for its input."""
        return self._begun is not None

    def check_value(self, part: str, values: Array) -> str | None:
        """
        Return why an input ('u') or measurement ('y') cannot be used, or None.

        Counts the rejection as ``rejected_magnitude``.

        """
        if self._data_scale is not None:
            return self._check_data_scale(part, values)
        if within(values, self.limit):
            return None
        largest = float(np.abs(values).max())
        self.counts['rejected_magnitude'] += 1
        what = 'input' if part == 'u' else 'measurement'
        return (f'{what} magnitude {largest:.3g} beyond {self.limit:.3g} (1e100 / the model '
                'scale): cannot be estimated with')

    def _check_data_scale(self, part: str, values: Array) -> str | None:
        """Check a value of an estimator without a model against the data's own scale."""
        assert self._data_scale is not None
        scale = self._data_scale[part]
        largest = float(np.abs(values).max()) if values.size else 0.0
        if not math.isfinite(largest) or largest > DATA_SCALE_FACTOR * scale:
            self.counts['rejected_magnitude'] += 1
            what = 'input' if part == 'u' else 'measurement'
            return (f'{what} magnitude {largest:.3g} beyond {DATA_SCALE_FACTOR:.0e} times the '
                    f'largest so far ({scale:.3g}, at least 1): cannot be estimated with')
        self._data_scale[part] = max(scale, largest)
        return None

    def reset(self) -> None:
        """Re-initialize the estimator to its initial state; gating restarts."""
        self._begun = None
        self.estimator = self._rebuild()
        self._consecutive_gated = 0
        self._suspended = self.settings.reinit_after

    def step(self, u: Array | None, y: Array | None) -> GuardedStep:
        """
        Step the estimator on sample (u, y) under the guard.

        Parameters
        ----------
        u : (m,) ndarray or None
            Input of the sample (finite, within the limit); None: see :meth:`begin`.
        y : (p,) ndarray or None
            Measurement, None when missing.

        Returns
        -------
        GuardedStep
            Never raises for numerical reasons.

        """
        before = self._snapshot()
        result, problem = self._try(u, y)
        if problem is not None:
            self.counts['numerical_failures'] += 1
            self._restore(before)
            return self._predict_through(u, 'numerical_failure',
                                         f'numerical failure ({problem}); the sample was '
                                         'predicted through without its measurement')
        if y is None:
            return GuardedStep(result, corrected=False)
        nis = float(getattr(result, 'nis', math.nan))
        if not math.isfinite(nis):
            return GuardedStep(result, corrected=True)
        inside = nis <= self.threshold
        if self._suspended:
            self._suspended = self._suspended - 1 if inside else self.settings.reinit_after
            return GuardedStep(result, corrected=True)
        if inside:
            self._consecutive_gated = 0
            return GuardedStep(result, corrected=True)
        self._restore(before)
        self._consecutive_gated += 1
        if self._consecutive_gated >= self.settings.reinit_after:
            return self._reinitialize_and_step(u, y, nis)
        self.counts['gated'] += 1
        return self._predict_through(u, 'gated',
                                     f'measurement gated: NIS {nis:.4g} > {self.threshold:.4g} '
                                     f'(false-alarm rate {self.settings.gate_false_alarm:g})')

    def begin(self, y: Array | None) -> GuardedStep:
        """
        Correct with ``y`` before the input is known (:attr:`can_begin`); see :meth:`finish`.

        Everything :meth:`step` decides (gating, numerical failures, re-initialization)
        is decided here, for x(k|k); the result's ``x_pred`` is None.

        """
        estimator, before = self.estimator, self._snapshot()
        decided = (dict(self.counts), self._consecutive_gated, self._suspended)
        guarded = self.step(None, y)
        self._begun = (estimator, before, decided, guarded)
        return guarded

    def finish(self, u: Array) -> GuardedStep:
        """
        Predict the step :meth:`begin` began, with its input ``u``.

        Returns
        -------
        GuardedStep
            The begun step's result with ``x_pred``; its ``message`` is only about the
            prediction (what the begin decided was said with it). When predicting fails
            numerically, the whole step is undone and predicted through without its
            measurement, as :meth:`step` does.

        """
        assert self._begun is not None, 'finish without begin'
        begun = self._begun[3]
        if begun.result is None:
            self._begun = None
            return begun
        # A x(k|k) + B u within the limits cannot overflow (the magnitude rule), so no
        # errstate here: what is not finite or beyond the limit is caught after.
        try:
            x_pred = getattr(self.estimator, 'finish')(u)  # can_begin: it has one
            problem = self._unusable('x_pred', x_pred)
        except _NUMERICAL_ERRORS as err:
            problem = _describe(err)
        if problem is None:
            self._begun = None
            return GuardedStep(begun.result.with_prediction(x_pred), begun.corrected,
                               begun.event)
        self.abandon()
        self.counts['numerical_failures'] += 1
        return self._predict_through(u, 'numerical_failure',
                                     f'numerical failure ({problem}); the sample was '
                                     'predicted through without its measurement')

    def abandon(self) -> None:
        """Undo a step :meth:`begin` began: the estimator's state and the guard's come back."""
        if self._begun is not None:
            self.estimator, before, decided, _ = self._begun
            self._restore(before)
            counts, self._consecutive_gated, self._suspended = decided
            self.counts.update(counts)
            self._begun = None

    # -- internals --------------------------------------------------------------------
    def _try(self, u: Array | None, y: Array | None) -> tuple[Any, str | None]:
        try:
            result = _step_raising(self.estimator, u, y)
        except _NUMERICAL_ERRORS as err:
            return None, _describe(err)
        for name in ('x_post', 'x_pred'):
            value = getattr(result, name, None)
            if value is None:
                continue
            if type(value) is not np.ndarray or value.dtype != np.float64:
                value = np.asarray(value, dtype=float)
            problem = self._unusable(name, value)
            if problem is not None:
                return None, problem
        covariance = getattr(result, 'P_post', None)
        if isinstance(covariance, np.ndarray) and not all_finite(covariance):
            return None, 'P_post not finite'
        return result, None

    def _unusable(self, name: str, value: Array) -> str | None:
        """Why the estimate ``value`` cannot be kept (not finite, beyond the limit), or None."""
        if within(value, self.limit):
            return None
        return f'{name} not finite' if not np.isfinite(value).all() else \
            f'{name} beyond {self.limit:.3g}'

    def _predict_through(self, u: Array | None, event: str, message: str) -> GuardedStep:
        before = self._snapshot()
        result, failure = self._try(u, None)
        if failure is None:
            return GuardedStep(result, corrected=False, event=event, message=message)
        self._restore(before)
        self.counts['numerical_failures'] += 1
        self.counts['reinitializations'] += 1
        self.reset()
        result, problem = self._try(u, None)
        if problem is not None:  # not even the initial state can be predicted with this u
            self.reset()
            return GuardedStep(None, corrected=False, event='reinitialized',
                               message=f'{message}; predicting failed too ({failure}), and '
                                       f'from the initial state ({problem}): the estimator '
                                       'was re-initialized and nothing is published for the '
                                       'sample')
        return GuardedStep(result, corrected=False, event='reinitialized',
                           message=f'{message}; predicting failed too ({failure}): the '
                                   'estimator was re-initialized from its initial state')

    def _reinitialize_and_step(self, u: Array | None, y: Array, nis: float) -> GuardedStep:
        count = self._consecutive_gated - 1  # this sample is used after the re-initialization
        self.counts['reinitializations'] += 1
        self.reset()
        before = self._snapshot()
        result, problem = self._try(u, y)
        message = (f'{count} consecutive measurements gated (last NIS {nis:.4g} > '
                   f'{self.threshold:.4g}): the estimator was re-initialized from its initial '
                   f'state; gating resumes after {self.settings.reinit_after} samples inside '
                   'the gate')
        if problem is not None:
            self.counts['numerical_failures'] += 1
            self._restore(before)
            return self._predict_through(u, 'reinitialized', message)
        return GuardedStep(result, corrected=True, event='reinitialized', message=message)

    def _snapshot(self) -> Any:
        snapshot = getattr(self.estimator, 'snapshot', None)
        return snapshot() if callable(snapshot) else dict(vars(self.estimator))

    def _restore(self, state: Any) -> None:
        restore = getattr(self.estimator, 'restore', None)
        if callable(restore):
            restore(state)
        else:
            vars(self.estimator).clear()
            vars(self.estimator).update(state)
