"""Tests of sysid.simulate: noise draw order, reproducibility, equality of step and batch runs."""
from __future__ import annotations

import numpy as np
import pytest

from sysid.errors import ConfigError, DimensionError
from sysid.models.statespace import LinearModel
from sysid.sim.plant import PlantSimulator, psd_sqrt, simulate


@pytest.fixture
def tank() -> LinearModel:
    return LinearModel.from_matrices([[0.0, -10.0], [0.0, 0.0]], [[0.02], [0.0]],
                                     [[1.0, 0.0]]).discretize(0.1)


Q = np.diag([1e-4, 1e-5])
R = np.array([[1e-3]])


def test_step_follows_documented_draw_order(tank: LinearModel) -> None:
    sim = PlantSimulator(tank, Q, R, x0=[0.5, 0.01], seed=7)
    rng = np.random.default_rng(7)
    x = np.array([0.5, 0.01])
    for k in range(20):
        u = np.array([np.sin(k)])
        v = np.sqrt(R) @ rng.standard_normal(1)       # first v (p draws) ...
        w = np.sqrt(Q) @ rng.standard_normal(2)       # ... then w (g draws)
        x_k, y_k = sim.step(u)
        np.testing.assert_allclose(x_k, x, rtol=0, atol=1e-15)
        np.testing.assert_allclose(y_k, tank.C @ x + v, rtol=0, atol=1e-15)
        x = tank.A @ x + tank.B @ u + w
    assert sim.k == 20
    np.testing.assert_allclose(sim.state, x, rtol=0, atol=1e-15)


def test_zero_noise_still_draws_so_runs_stay_aligned(tank: LinearModel) -> None:
    u = np.ones((50, 1))
    quiet = simulate(tank, u, Q, np.zeros((1, 1)), seed=3)
    noisy = simulate(tank, u, Q, R, seed=3)
    # Same w sequence whatever R is: the states agree exactly, only y differs.
    np.testing.assert_array_equal(quiet.x, noisy.x)
    np.testing.assert_array_equal(quiet.y[:, 0], quiet.x[:, 0])
    assert np.max(np.abs(noisy.y - quiet.y)) > 1e-3


def test_simulate_equals_stepping_and_is_reproducible(tank: LinearModel) -> None:
    u = np.random.default_rng(0).standard_normal((100, 1))
    run = simulate(tank, u, Q, R, x0=[1.0, 0.0], seed=11)
    sim = PlantSimulator(tank, Q, R, x0=[1.0, 0.0], seed=11)
    by_hand = [sim.step(u_k) for u_k in u]
    np.testing.assert_array_equal(run.x, np.array([s[0] for s in by_hand]))
    np.testing.assert_array_equal(run.y, np.array([s[1] for s in by_hand]))
    np.testing.assert_array_equal(run.y, simulate(tank, u, Q, R, x0=[1.0, 0.0], seed=11).y)
    assert not np.array_equal(run.y, simulate(tank, u, Q, R, x0=[1.0, 0.0], seed=12).y)
    assert run.x.shape == (100, 2) and run.y.shape == (100, 1)


def test_set_noise_takes_effect_on_the_next_step(tank: LinearModel) -> None:
    sim = PlantSimulator(tank, Q, R, seed=0)
    sim.step([0.0])
    sim.set_noise(np.zeros((2, 2)), np.zeros((1, 1)))
    x1 = sim.state
    x_k, y_k = sim.step([1.0])
    np.testing.assert_array_equal(x_k, x1)
    np.testing.assert_array_equal(y_k, tank.C @ x1)
    np.testing.assert_array_equal(sim.state, tank.A @ x1 + tank.B @ [1.0])


def test_psd_sqrt_handles_singular_matrices() -> None:
    mat = np.array([[4.0, 2.0], [2.0, 1.0]])  # rank 1: Cholesky would fail
    root = psd_sqrt(mat)
    np.testing.assert_allclose(root @ root, mat, atol=1e-12)
    np.testing.assert_allclose(root, root.T, atol=0)


def test_validation(tank: LinearModel) -> None:
    continuous = LinearModel.from_matrices([[0.0]], [[1.0]], [[1.0]])
    with pytest.raises(ConfigError, match='discrete'):
        PlantSimulator(continuous, [[1.0]], [[1.0]])
    with pytest.raises(DimensionError, match=r'noise\.Q must have shape \(2, 2\)'):
        PlantSimulator(tank, [[1.0]], R)
    with pytest.raises(ConfigError, match=r'noise\.Q must be positive semi-definite'):
        PlantSimulator(tank, np.diag([1.0, -1.0]), R)
    with pytest.raises(ConfigError, match=r'noise\.R must be symmetric'):
        PlantSimulator(LinearModel.from_matrices(np.eye(2), np.eye(2), np.eye(2), dt=1.0),
                       np.eye(2), [[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(DimensionError, match='x0 must have 2 entries'):
        PlantSimulator(tank, Q, R, x0=[1.0])
    with pytest.raises(DimensionError, match=r'u must have shape \(N, 1\)'):
        simulate(tank, np.ones((5, 2)), Q, R)
