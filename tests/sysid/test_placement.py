"""
Hand-written pole placement (Ackermann's formula, Butterworth prototype) against the libraries.

sysid.design.placement and sysid.design.poles write these with numpy so that a node's
start-up imports neither python-control nor scipy.signal; here they must give the gains
and poles of ``control.acker``, ``control.place`` and ``scipy.signal.buttap``.
"""
from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.signal

from sysid.design.placement import luenberger_gain
from sysid.design.poles import butterworth_poles, discrete_poles
from sysid.models.fopdt import first_order_plus_dead_time
from sysid.models.statespace import LinearModel, observability_matrix

Array = np.ndarray


def _tank() -> LinearModel:
    return LinearModel.from_matrices([[0.0, -10.0], [0.0, 0.0]], [[0.02], [0.0]],
                                     [[1.0, 0.0]]).discretize(0.1)


def _chain(n: int) -> LinearModel:
    # n first-order lags in series, 1 s each, measured at the end: a badly scaled O.
    a = -np.eye(n) + np.diag(np.ones(n - 1), -1)
    b = np.zeros((n, 1))
    b[0, 0] = 1.0
    c = np.zeros((1, n))
    c[0, -1] = 1.0
    return LinearModel.from_matrices(a, b, c).discretize(0.5)


def _fopdt31() -> LinearModel:
    return first_order_plus_dead_time(5.0, 2.0, 3.0, 0.1)


def _poles(n: int, radius: float) -> Array:
    """n stable discrete poles: Butterworth of order n, mapped and scaled toward the origin."""
    return np.asarray(discrete_poles(butterworth_poles(n, 2.0 * n), 0.1) * radius)


# (system, poles). Ackermann's formula here and control.acker evaluate the same formula in
# a different order (Horner and a solve with O, against a sum of powers of A and a solve
# with O^T), so they agree to about cond(O) * eps; the tolerance is 1e3 cond(O) eps
# relative to |L| (6e-13 for the tank, 2e-10 for the chain with cond(O) 790, 1e-11 for the
# 31-state FOPDT, whose O is a near-permutation with cond 50). Measured: 0 to 2e-14.
CASES = {
    'tank': (_tank(), _poles(2, 1.0)),
    'tank repeated poles': (_tank(), np.array([0.8, 0.8])),
    'chain of 5 lags': (_chain(5), _poles(5, 0.9)),
    'FOPDT 31 states, full model': (_fopdt31(), _poles(31, 0.3)),
    'FOPDT 31 states, deadbeat': (_fopdt31(), np.zeros(31)),
}


@pytest.mark.parametrize('name', list(CASES))
def test_ackermann_equals_control_acker(name: str) -> None:
    model, poles = CASES[name]
    gain = luenberger_gain(model.A, model.C, poles)
    reference = np.asarray(control.acker(model.A.T, model.C.T, poles)).T.reshape(-1, 1)
    cond = np.linalg.cond(observability_matrix(model.A, model.C))
    tol = 1e3 * cond * np.finfo(float).eps
    error = np.linalg.norm(gain - reference) / np.linalg.norm(reference)
    print(f'{name}: |L - acker| / |acker| = {error:.2e}, cond(O) = {cond:.2e}, tol {tol:.2e}')
    assert error <= tol
    # And the poles are where they were asked for, where that is well conditioned (the
    # eigenvalues of a deadbeat or repeated-pole A - L C are defective: eps^(1/n) off).
    if name in ('tank', 'chain of 5 lags'):
        placed = np.sort_complex(np.linalg.eigvals(model.A - gain @ model.C))
        np.testing.assert_allclose(placed, np.sort_complex(poles), atol=1e-9)


def test_two_outputs_equal_control_place() -> None:
    # Two measured tanks of a three-state cascade: the gain of control.place (YT), which
    # luenberger_gain calls through scipy.signal.place_poles directly.
    model = LinearModel.from_matrices(
        [[-0.5, 0.0, 0.0], [0.5, -0.3, 0.0], [0.0, 0.3, -0.2]], [[1.0], [0.0], [0.0]],
        [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]).discretize(0.1)
    poles = np.array([0.5, 0.6 + 0.1j, 0.6 - 0.1j])
    gain = luenberger_gain(model.A, model.C, poles)
    reference = np.asarray(control.place(model.A.T, model.C.T, poles)).T
    np.testing.assert_allclose(gain, reference, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('order', range(1, 13))
def test_butterworth_prototype_equals_scipy_buttap(order: int) -> None:
    _, prototype, _ = scipy.signal.buttap(order)
    # Same expression, same operations: equal to the last bit but for exp's round-off.
    np.testing.assert_allclose(butterworth_poles(order, float(order)), prototype,
                               rtol=1e-15, atol=1e-15)
    middle = butterworth_poles(order, 1.0)[order // 2]
    if order % 2:
        assert middle.imag == 0.0  # the real pole of an odd order is exactly real
