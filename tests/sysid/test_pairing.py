"""The input-hold rule of the offline runners (sysid.estimators.base.hold_missing_inputs)."""
from __future__ import annotations

import numpy as np

from sysid.estimators.base import hold_missing_inputs
from sysid.estimators.kalman import run_kalman
from sysid.models.statespace import LinearModel

DT = 0.1


def test_offline_runs_hold_missing_inputs() -> None:
    u = np.array([[np.nan], [2.0], [np.nan], [np.nan], [5.0]])
    np.testing.assert_array_equal(hold_missing_inputs(u)[:, 0], [0.0, 2.0, 2.0, 2.0, 5.0])
    model = LinearModel.from_matrices([[0.9]], [[1.0]], [[1.0]], dt=DT)
    y = np.ones((5, 1))
    held = run_kalman(model, [[0.1]], [[0.1]], u, y)
    filled = run_kalman(model, [[0.1]], [[0.1]], hold_missing_inputs(u), y)
    np.testing.assert_array_equal(held.x_post, filled.x_post)
