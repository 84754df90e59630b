"""The compiled free runs of the tank families equal the models' own steps (to 1e-12)."""
from __future__ import annotations

import numpy as np
import pytest

from sysid.ident.greybox import free_run
from sysid.models.tank_runs import compiled_free_run
from sysid.models.tanks import cascaded_tanks_model, smooth_sqrt, smooth_sqrt_slope, tank_model

TANKS2 = {'dt': 4.0, 'k_pump': 0.05, 'k_valve1': 0.04, 'k_valve2': 0.05, 'height': 3.0,
          'offset': 0.2, 'gain': 1.3, 'overflow': 0.4, 'substeps': 6}
TANK = {'dt': 4.0, 'k_pump': 0.05, 'k_valve': 0.04, 'height': 3.0, 'offset': 0.2}


@pytest.mark.parametrize(('family', 'params', 'model', 'x0'), [
    ('tanks2', TANKS2, cascaded_tanks_model, [1.0, 0.0005]),   # overflow, a nearly empty tank
    ('tanks2', dict(TANKS2, overflow=0.0, gain=1.0), cascaded_tanks_model, [3.0, 3.0]),
    ('tank', TANK, tank_model, [0.0]),
])
def test_compiled_run_equals_the_models_steps(family: str, params: dict[str, float], model,
                                              x0: list[float]) -> None:
    u = np.random.default_rng(0).uniform(0.0, 8.0, (1024, 1))
    expected = free_run(model(params), u, np.array(x0))[:, 0]
    got = compiled_free_run(family, params, u, np.array(x0))
    assert got is not None
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    assert expected.max() == pytest.approx(params['height'] * params.get('gain', 1.0)
                                           + params['offset'])  # the runs reach the top


def test_a_users_family_is_not_compiled() -> None:
    assert compiled_free_run('entry:plant.py:f', TANK, np.zeros(3), np.zeros(1)) is None


def test_the_smoothed_square_root_is_exact_above_eps_and_c1_everywhere() -> None:
    assert smooth_sqrt(0.81) == 0.9 and smooth_sqrt(0.0) == 0.0 and smooth_sqrt(-1.0) == 0.0
    for level in (1e-4, 5e-4, 1e-3, 2e-3):
        step = 1e-9
        numeric = (smooth_sqrt(level + step) - smooth_sqrt(level - step)) / (2 * step)
        assert smooth_sqrt_slope(level) == pytest.approx(numeric, rel=1e-5)
    assert np.isfinite(smooth_sqrt_slope(0.0))
