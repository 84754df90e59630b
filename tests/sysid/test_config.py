"""sysid.config: the nodes' parameter sets read into models, noise and initial states."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sysid.errors import ConfigError, DimensionError
from sysid.io.config import (
    flatten,
    initial_state,
    load_params,
    model_from_params,
    noise_from_params,
)
from sysid.models.fopdt import first_order_plus_dead_time
from sysid.models.statespace import LinearModel

CONFIG = Path(__file__).resolve().parents[2] / 'config'


def test_flatten_gives_ros_dotted_names() -> None:
    assert flatten({'Ts': 0.1, 'model': {'A': [1.0], 'x': {'y': 2}}}) == \
        {'Ts': 0.1, 'model.A': [1.0], 'model.x.y': 2}


def test_tank_config_is_the_zoh_discretized_course_tank() -> None:
    model = model_from_params(load_params(CONFIG / 'plant.yaml', 'plant'))
    expected = LinearModel.from_matrices([[0, -10], [0, 0]], [[0.02], [0]], [[1, 0]])
    expected = expected.discretize(0.1)
    np.testing.assert_allclose(model.A, [[1.0, -1.0], [0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(model.B, expected.B)
    assert model.state_names == ('level', 'disturbance')
    assert model.input_names == ('pump',) and model.output_names == ('level',)


def test_fopdt_preset_has_30_delay_states() -> None:
    params = load_params(CONFIG / 'kalman_fopdt.yaml', 'kalman')
    model = model_from_params(params)
    reference = first_order_plus_dead_time(5.0, 2.0, 3.0, 0.1, 'u', 'y')
    assert model.n == 31 and model.delay_states == 30
    np.testing.assert_array_equal(model.A, reference.A)
    assert model.output_names == ('y',)
    noise = noise_from_params(params, model, require_r_definite=True)
    assert noise.Q.shape == (1, 1) and noise.R.shape == (1, 1)


def test_input_delay_of_a_state_space_model_becomes_delay_states() -> None:
    params = {'Ts': 0.5, 'model.A': [-1.0], 'model.B': [1.0], 'model.C': [1.0],
              'model.input_delay': 1.5}
    assert model_from_params(params).delay_states == 3
    with pytest.raises(ConfigError, match='model.input_delay must be a non-negative multiple'):
        model_from_params({**params, 'model.input_delay': 0.7})


def test_discrete_model_is_taken_as_it_is() -> None:
    params = {'Ts': 0.1, 'model.continuous': False, 'model.A': [0.5], 'model.B': [1.0],
              'model.C': [1.0]}
    model = model_from_params(params)
    assert model.A[0, 0] == 0.5 and model.dt == 0.1


@pytest.mark.parametrize(('params', 'match'), [
    ({'Ts': 0.1}, 'model.A is required'),
    ({'Ts': 0.1, 'model.type': 'fopdt', 'model.T': 5.0, 'model.K': 1.0}, 'model.tau is required'),
    ({'Ts': 0.1, 'model.type': 'fopdt', 'model.T': -5.0, 'model.K': 1.0, 'model.tau': 0.0},
     'model.T must be a positive time constant'),
    ({'Ts': 0.1, 'model.type': 'fopdt', 'model.T': 5.0, 'model.K': 1.0, 'model.tau': 0.0,
      'model.output_names': [True]}, 'quote the names'),
    ({'Ts': 'fast', 'model.A': [1.0]}, 'Ts must be a number'),
])
def test_model_errors_name_the_parameter(params: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        model_from_params(params)


def test_noise_and_initial_state_checks() -> None:
    model = model_from_params(load_params(CONFIG / 'kalman.yaml', 'kalman'))
    with pytest.raises(DimensionError, match=r'noise.R must have shape \(1, 1\)'):
        noise_from_params({'noise.R': [1.0, 2.0]}, model, require_r_definite=True)
    zero_r = noise_from_params({}, model, require_r_definite=False)
    assert not zero_r.R.any()
    with pytest.raises(ConfigError, match='noise.R must be positive definite'):
        noise_from_params({}, model, require_r_definite=True)
    np.testing.assert_array_equal(initial_state({}, model), [0.0, 0.0])
    fopdt = first_order_plus_dead_time(5.0, 2.0, 3.0, 0.1)
    x0 = initial_state({'x0': [2.0]}, fopdt)
    assert x0.shape == (31,) and x0[0] == 2.0 and not x0[1:].any()
    with pytest.raises(ConfigError, match='x0 must have 31 entries'):
        initial_state({'x0': [1.0, 2.0]}, fopdt)


def test_load_params_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match='params file .*none.yaml: no such file'):
        load_params(tmp_path / 'none.yaml', 'kalman')
    (tmp_path / 'other.yaml').write_text('plant:\n  ros__parameters:\n    Ts: 0.1\n')
    with pytest.raises(ConfigError, match='no section "kalman: ros__parameters:"'):
        load_params(tmp_path / 'other.yaml', 'kalman')
