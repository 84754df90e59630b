"""
Over Fast DDS on loopback: the estimates the nodes publish equal the offline sysid
estimators run on the (u, y) the plant published, to 1e-9 (they run the same code on the
same float64 numbers, so any difference is a pairing or ordering bug, not round-off); and
the plant's signals equal sysid.simulate with the same seed, exactly.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from estimation_nodes.executor import EXECUTOR_ENV
from estimation_nodes.pipeline import NodeSpec, params_file_for, run_pipeline, Series
from sysid.io.config import (
    excitation_from_params,
    initial_state,
    kalman_from_params,
    load_params,
    model_from_params,
    noise_from_params,
    observer_from_params,
)
from sysid.sim.plant import simulate
from sysid.timebase import sample_stamp_ns

from node_support import config_file

SAMPLES = 2000
FAST = {'real_time_factor': '100.0'}


def _kalman(name: str, params_file: Path) -> NodeSpec:
    topics = ('estimate', 'prediction', 'covariance', 'innovation')
    remaps = {} if name == 'kalman' else {'__node': name}  # outputs are ~/...: renamed too
    return NodeSpec('kalman', [params_file], remaps=remaps,
                    outputs=[f'{name}/{t}' for t in topics])


def _observer(params_file: Path) -> NodeSpec:
    return NodeSpec('observer', [params_file], outputs=[f'observer/{t}' for t in
                                                         ('estimate', 'prediction',
                                                          'innovation')])


def _offline(estimator: object, series: dict[str, Series]) -> list[object]:
    u = series['plant/input'].values()
    y = series['plant/measurement'].values()
    return [estimator.step(u[k], y[k]) for k in range(len(u))]  # type: ignore[attr-defined]


def _check_same_stamps(series: dict[str, Series], topics: list[str]) -> None:
    reference = series['plant/input'].stamps
    assert series['plant/measurement'].stamps == reference
    for topic in topics:
        assert series[topic].stamps == reference, topic


def _assert_close(live: np.ndarray, offline: np.ndarray, what: str) -> None:
    assert live.shape == offline.shape, what
    err = np.max(np.abs(live - offline))
    assert err <= 1e-9, f'{what}: max |live - offline| = {err:.3g}'


def _assert_kalman_matches(series: dict[str, Series], name: str, params_file: Path) -> None:
    steps = _offline(kalman_from_params(load_params(params_file, name)), series)
    for field, topic in (('x_post', 'estimate'), ('x_pred', 'prediction'),
                         ('innovation', 'innovation')):
        _assert_close(series[f'{name}/{topic}'].values(),
                      np.array([getattr(s, field) for s in steps]), f'{name}/{topic}')
    _assert_close(series[f'{name}/covariance'].values(),
                  np.array([s.P_post.reshape(-1) for s in steps]), f'{name}/covariance')


def _assert_observer_matches(series: dict[str, Series], params_file: Path) -> None:
    steps = _offline(observer_from_params(load_params(params_file, 'observer')), series)
    for field, topic in (('x_post', 'estimate'), ('x_pred', 'prediction'),
                         ('innovation', 'innovation')):
        _assert_close(series[f'observer/{topic}'].values(),
                      np.array([getattr(s, field) for s in steps]), f'observer/{topic}')


def _assert_plant_matches(series: dict[str, Series], params_file: Path) -> None:
    """The plant published the excitation and exactly sysid.simulate's state and output."""
    params = load_params(params_file, 'plant')
    model = model_from_params(params)
    noise = noise_from_params(params, model, require_r_definite=False)
    u = series['plant/input'].values()
    np.testing.assert_array_equal(
        u, excitation_from_params(params, model.dt, model.m).signal(len(u)))
    offline = simulate(model, u, noise.Q, noise.R, x0=initial_state(params, model),
                       seed=params['seed'])
    np.testing.assert_array_equal(series['plant/state'].values(), offline.x)
    np.testing.assert_array_equal(series['plant/measurement'].values(), offline.y)
    # ROS time: the start time plus k * Ts.
    start = series['plant/state'].stamps[0]
    assert start > 1_500_000_000 * 10**9
    assert series['plant/state'].stamps == [start + sample_stamp_ns(k, model.dt)
                                            for k in range(len(u))]


@pytest.mark.parametrize('executor', ['cached', 'stock'])
def test_tank_kalman_both_modes_and_observer_equal_offline(ros_domain: int, tmp_path: Path,
                                                           executor: str,
                                                           monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    # One shared params file (/** + node sections) for plant, kalman and observer; a second
    # kalman renamed by -r __node:=kalman_ss publishes its own stream beside the first. Every
    # node spins the package's executor, then rclpy's own (ESTIMATION_NODES_EXECUTOR=stock).
    monkeypatch.setenv(EXECUTOR_ENV, executor)
    tank = config_file('tank.yaml')
    steady_yaml = params_file_for(tmp_path, tank, 'kalman', 'kalman_ss', mode='steady_state')
    series = run_pipeline(ros_domain, NodeSpec('plant', [tank], FAST),
                          [_kalman('kalman', tank), _kalman('kalman_ss', steady_yaml),
                           _observer(tank)], SAMPLES, tmp_path)
    assert len(series['plant/input'].stamps) == SAMPLES
    _check_same_stamps(series, ['kalman/estimate', 'kalman_ss/estimate', 'observer/estimate'])
    _assert_plant_matches(series, tank)
    _assert_kalman_matches(series, 'kalman', tank)
    _assert_kalman_matches(series, 'kalman_ss', steady_yaml)
    _assert_observer_matches(series, tank)
    assert np.max(np.abs(series['kalman/covariance'].values()[:50] -
                         series['kalman_ss/covariance'].values()[:50])) > 1e-3  # two filters
    assert series['kalman/estimate'].names == ('level', 'disturbance')


def test_fopdt_preset_with_30_delay_states_equals_offline(ros_domain: int,
                                                          tmp_path: Path) -> None:
    kalman_yaml = config_file('kalman_fopdt.yaml')
    series = run_pipeline(ros_domain,
                          NodeSpec('plant', [config_file('plant_fopdt.yaml')], FAST),
                          [_kalman('kalman', kalman_yaml),
                           _observer(config_file('observer_fopdt.yaml'))],
                          SAMPLES, tmp_path)
    _check_same_stamps(series, ['kalman/estimate', 'observer/estimate'])
    _assert_plant_matches(series, config_file('plant_fopdt.yaml'))
    estimate = series['kalman/estimate']
    assert len(estimate.names) == 31 and estimate.names[-1] == 'u_delay_30'
    _assert_kalman_matches(series, 'kalman', kalman_yaml)
    _assert_observer_matches(series, config_file('observer_fopdt.yaml'))
