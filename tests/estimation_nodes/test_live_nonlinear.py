"""
Over Fast DDS on loopback: the kalman node in modes ekf and ukf on the one-tank and the
cascaded-tank plants publishes exactly what sysid's EKF and UKF compute offline on the
(u, y) the plant published (1e-9: the same code on the same float64 numbers), and the
plant's signals equal sysid.sim.nonlinear_nonlinear with the same seed, exactly.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from estimation_nodes.pipeline import NodeSpec, params_file_for, run_pipeline, Series
from sysid.io.config import excitation_from_params, initial_state, load_params, noise_from_params
from sysid.io.nonlinear import estimator_from_params, nonlinear_model_from_params
from sysid.sim.nonlinear import simulate_nonlinear

from node_support import config_file

SAMPLES = 1500
FAST = {'real_time_factor': '1000.0'}      # Ts = 1 s: 1000 samples per second
TOPICS = ('estimate', 'prediction', 'covariance', 'innovation')


def _kalman(name: str, params_file: Path) -> NodeSpec:
    remaps = {'__node': name, **{f'kalman/{t}': f'{name}/{t}' for t in TOPICS}}
    return NodeSpec('kalman', [params_file], remaps=remaps,
                    outputs=[f'{name}/{t}' for t in TOPICS])


def _assert_close(live: np.ndarray, offline: np.ndarray, what: str) -> None:
    assert live.shape == offline.shape, what
    err = np.max(np.abs(live - offline))
    assert err <= 1e-9, f'{what}: max |live - offline| = {err:.3g}'


def _assert_matches(series: dict[str, Series], name: str, params_file: Path) -> None:
    estimator = estimator_from_params(load_params(params_file, name))
    u = series['plant/input'].values()
    y = series['plant/measurement'].values()
    steps = [estimator.step(u[k], y[k]) for k in range(len(u))]
    assert series[f'{name}/estimate'].stamps == series['plant/input'].stamps
    for field, topic in (('x_post', 'estimate'), ('x_pred', 'prediction'),
                         ('innovation', 'innovation')):
        _assert_close(series[f'{name}/{topic}'].values(),
                      np.array([getattr(s, field) for s in steps]), f'{name}/{topic}')
    _assert_close(series[f'{name}/covariance'].values(),
                  np.array([s.P_post.reshape(-1) for s in steps]), f'{name}/covariance')


@pytest.mark.ros
@pytest.mark.parametrize('family', ['tank', 'tanks2'])
def test_ekf_and_ukf_nodes_equal_offline(family: str, ros_domain: int, tmp_path: Path) -> None:
    plant_yaml = config_file(f'plant_{family}.yaml')
    ekf_yaml = params_file_for(tmp_path, config_file(f'kalman_{family}.yaml'), 'kalman', 'ekf')
    ukf_yaml = params_file_for(tmp_path, config_file(f'kalman_{family}.yaml'), 'kalman', 'ukf',
                               mode='ukf')
    series = run_pipeline(ros_domain, NodeSpec('plant', [plant_yaml], FAST),
                          [_kalman('ekf', ekf_yaml), _kalman('ukf', ukf_yaml)], SAMPLES,
                          tmp_path)
    params = load_params(plant_yaml, 'plant')
    model = nonlinear_model_from_params(params)
    noise = noise_from_params(params, model, require_r_definite=False)  # type: ignore[arg-type]
    u = series['plant/input'].values()
    np.testing.assert_array_equal(
        u, excitation_from_params(params, model.dt, model.m).signal(len(u)))
    offline = simulate_nonlinear(model, u, noise.Q, noise.R,
                                 x0=initial_state(params, model),  # type: ignore[arg-type]
                                 seed=params['seed'])
    np.testing.assert_array_equal(series['plant/state'].values(), offline.x)
    np.testing.assert_array_equal(series['plant/measurement'].values(), offline.y)
    assert offline.x[:, -1].max() > 0.85           # the run covers the large level change
    _assert_matches(series, 'ekf', ekf_yaml)
    _assert_matches(series, 'ukf', ukf_yaml)
    assert series['ekf/estimate'].names == model.state_names
