"""Tests of sysid.lsq: the course's least-squares examples and the Euler FOPDT fit."""
from __future__ import annotations

import numpy as np
import pytest

from sysid.errors import IdentificationError
from sysid.ident.fopdt.euler import euler_fopdt_ls
from sysid.ident.lsq import least_squares


def test_course_line_fit() -> None:
    # y = a u + b through (1, 0.8), (2, 3.0), (3, 4.0): a = 1.6, b = -0.6.
    phi = np.array([[1.0, 1.0], [2.0, 1.0], [3.0, 1.0]])
    res = least_squares(phi, [0.8, 3.0, 4.0])
    np.testing.assert_allclose(res.theta, [1.6, -0.6], rtol=1e-12)
    np.testing.assert_allclose(res.residuals, [-0.2, 0.4, -0.2], atol=1e-12)
    assert res.sigma2 == pytest.approx(0.24 / 1, rel=1e-12)     # |r|^2 / (N - q), N - q = 1
    np.testing.assert_allclose(res.covariance, 0.24 * np.linalg.inv(phi.T @ phi), rtol=1e-12)
    assert res.rank == 2


def test_several_right_hand_sides() -> None:
    rng = np.random.default_rng(0)
    phi = rng.standard_normal((50, 3))
    theta = np.array([[1.0, -2.0], [0.5, 0.0], [3.0, 1.0]])
    Y = phi @ theta + 0.01 * rng.standard_normal((50, 2))
    res = least_squares(phi, Y)
    assert res.theta.shape == (3, 2) and res.covariance.shape == (2, 3, 3)
    # 50 rows, noise 0.01: the estimate is within a few standard errors (< 0.01) of theta.
    np.testing.assert_allclose(res.theta, theta, atol=0.01)
    for col in range(2):
        single = least_squares(phi, Y[:, col])
        np.testing.assert_allclose(single.theta, res.theta[:, col], rtol=1e-12)
        np.testing.assert_allclose(single.covariance, res.covariance[col], rtol=1e-12)


def _course_delay_table() -> tuple[np.ndarray, np.ndarray]:
    """Seven rows t = 0..6 s: unit step at t = 0 through the Euler model T = 3, K = 10/3."""
    T, K, d = 3.0, 10.0 / 3.0, 3
    u, y = np.ones(7), np.zeros(7)
    for k in range(6):
        y[k + 1] = (1.0 - 1.0 / T) * y[k] + K * 1.0 * (u[k - d] if k >= d else 0.0)
    return u, y


def test_course_delayed_euler_example() -> None:
    """
    The course's delayed example: T = 3 s, K = 10/3 with tau = 3 s, Ts = 1 s from 7 rows.

    The course's own table is not available, so the 7 rows are regenerated from the stated
    model (unit step at t = 0, Euler model y[k+1] = (1 - Ts/T) y[k] + K Ts u[k - 3]).
    """
    u, y = _course_delay_table()
    np.testing.assert_allclose(y[:5], [0.0, 0.0, 0.0, 0.0, 10.0 / 3.0], rtol=1e-12)
    fit = euler_fopdt_ls(u, y, 1.0, 3.0)
    assert f'{fit.T:.4g}' == '3' and f'{fit.K:.4g}' == '3.333'   # 4 significant digits
    np.testing.assert_allclose([fit.T, fit.K], [3.0, 10.0 / 3.0], rtol=1e-10)
    assert fit.result.theta.shape == (2,) and fit.result.residuals.shape == (3,)


def test_euler_fit_with_noise_is_close() -> None:
    rng = np.random.default_rng(1)
    dt, T, K, d = 0.1, 2.0, 1.5, 5
    u = np.repeat(rng.choice([-1.0, 1.0], 200), 10)
    y = np.zeros(u.size)
    for k in range(u.size - 1):
        y[k + 1] = (1 - dt / T) * y[k] + K * dt * (u[k - d] if k >= d else 0.0)
    y_noisy = y + 1e-3 * rng.standard_normal(y.size)
    fit = euler_fopdt_ls(u, y_noisy, dt, d * dt)
    # Output noise makes LS slightly biased (errors in the regressor y[k]); at this signal to
    # noise ratio the bias and spread stay well below 2 %.
    assert fit.T == pytest.approx(T, rel=0.02) and fit.K == pytest.approx(K, rel=0.02)


def test_errors() -> None:
    with pytest.raises(IdentificationError, match='2 rows for 3 parameters'):
        least_squares(np.ones((2, 3)), np.ones(2))
    with pytest.raises(IdentificationError, match=r'rank deficient \(rank 1 < 2'):
        least_squares(np.column_stack([np.ones(5), 2 * np.ones(5)]), np.arange(5.0))
    u, y = _course_delay_table()
    with pytest.raises(IdentificationError, match='not a whole number of samples'):
        euler_fopdt_ls(u, y, 1.0, 2.5)
    with pytest.raises(IdentificationError, match='at least 2 rows after the 5-sample delay'):
        euler_fopdt_ls(u, y, 1.0, 5.0)
    with pytest.raises(IdentificationError, match='tau must be a non-negative'):
        euler_fopdt_ls(u, y, 1.0, -1.0)
    with pytest.raises(IdentificationError, match='same length'):
        euler_fopdt_ls(u[:5], y, 1.0, 1.0)
    grow = 1.1 ** np.arange(20)
    with pytest.raises(IdentificationError, match='no positive time constant'):
        euler_fopdt_ls(np.r_[1.0, np.zeros(19)] + 0.01 * np.sin(np.arange(20)), grow, 1.0, 0.0)
