"""The fused data update of a filter step equals the step written out."""
from __future__ import annotations

import numpy as np
import pytest

from sysid.estimators.update import DataUpdate
from sysid.models.statespace import LinearModel


@pytest.mark.parametrize('n, m, p', [(1, 1, 1), (2, 1, 1), (3, 2, 2), (31, 1, 1), (4, 0, 2)])
def test_the_update_equals_correct_then_predict(n: int, m: int, p: int) -> None:
    rng = np.random.default_rng(n * 100 + m * 10 + p)
    A, B = 0.3 * rng.standard_normal((n, n)), rng.standard_normal((n, m))
    C, D = rng.standard_normal((p, n)), rng.standard_normal((p, m))
    model = LinearModel.from_matrices(A, B, C, D, dt=0.1)
    update = DataUpdate(model)
    for _ in range(5):
        M = rng.standard_normal((n, p))
        x, u, y = rng.standard_normal(n), rng.standard_normal(m), rng.standard_normal(p)
        e, x_post, x_pred = update(M, x, u, y)
        e_ref = y - C @ x - D @ u
        post_ref = x + M @ e_ref
        np.testing.assert_allclose(e, e_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(x_post, post_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(x_pred, A @ post_ref + B @ u, rtol=1e-12, atol=1e-12)


def test_a_new_gain_array_rebuilds_the_update() -> None:
    model = LinearModel.from_matrices([[0.9]], [[1.0]], [[1.0]], dt=0.1)
    update = DataUpdate(model)
    x, u, y = np.array([1.0]), np.array([0.0]), np.array([2.0])
    _, first, _ = update(np.array([[0.5]]), x, u, y)
    _, second, _ = update(np.array([[0.25]]), x, u, y)
    assert first[0] == pytest.approx(1.5) and second[0] == pytest.approx(1.25)
