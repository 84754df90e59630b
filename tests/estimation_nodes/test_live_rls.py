"""
Over Fast DDS on loopback: the rls node tracks a plant whose time constant is changed at
run time (through the plant's parameter service), publishes exactly what sysid's
RecursiveLeastSquares computes offline on the published (u, y), and, as the adaptive loop,
retunes a running kalman node so that its RMSE after the change stays within 10 % of a
filter given the true model at the change.
"""
from __future__ import annotations

from pathlib import Path
import re
import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from estimation_nodes.pipeline import NodeSpec, params_file_for, run_pipeline, Series
from estimation_nodes.rls import parameter_names, parameter_values
from sysid.estimators.kalman import KalmanFilter
from sysid.io.config import load_params, model_from_params, noise_from_params
from sysid.io.nonlinear import rls_from_params

from node_support import config_file

SAMPLES, CHANGE = 6000, 2000
FAST = {'real_time_factor': '50.0'}        # Ts = 0.1 s: 500 samples per second
T_NEW, K_NEW = 10.0, 1.0


class PlantChanger:
    """Sets the plant's model.T and model.K once the run has passed CHANGE samples."""

    def __init__(self, domain_id: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node('plant_changer', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.client = AsyncParameterClient(self.node, 'plant')
        self.done = False

    def progress(self, count: int, total: int) -> None:
        if self.done or count < CHANGE:
            return
        deadline = time.monotonic() + 10.0
        while not self.client.services_are_ready() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        future = self.client.set_parameters_atomically(
            [Parameter('model.T', value=T_NEW), Parameter('model.K', value=K_NEW)])
        self.executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done() and future.result().result.successful
        self.done = True

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _changed_at(log: Path) -> int:
    match = re.search(r'plant model changed at sample (\d+)', log.read_text())
    assert match, f'no model change in {log}'
    return int(match[1])


def _run(ros_domain: int, tmp_path: Path, nodes: list[NodeSpec]) -> tuple[dict[str, Series],
                                                                          int]:
    changer = PlantChanger(ros_domain)
    try:
        series = run_pipeline(ros_domain, NodeSpec('plant', [config_file('plant_adaptive.yaml')],
                                                   FAST), nodes, SAMPLES, tmp_path,
                              timeout=180.0, progress=changer.progress)
    finally:
        changer.close()
    assert changer.done
    return series, _changed_at(tmp_path / 'plant.log')


def _settling(T_hat: np.ndarray, T_true: float) -> int:
    bad = np.flatnonzero(~(np.abs(T_hat / T_true - 1.0) < 0.05))
    return int(bad[-1] + 1) if bad.size else 0


@pytest.mark.ros
def test_rls_node_tracks_a_run_time_change_of_T_and_equals_offline(
        ros_domain: int, tmp_path: Path, figures: list[str]) -> None:
    rls_yaml = config_file('rls.yaml')
    series, change = _run(ros_domain, tmp_path,
                          [NodeSpec('rls', [rls_yaml], outputs=['rls/parameters'])])
    published = series['rls/parameters']
    estimator = rls_from_params(load_params(rls_yaml, 'rls'))
    assert published.names == tuple(parameter_names(estimator))
    u, y = series['plant/input'].values(), series['plant/measurement'].values()
    offline = np.array([parameter_values(estimator, estimator.step(u[k], y[k]))
                        for k in range(len(u))])
    live = published.values()
    same = np.isfinite(offline)
    assert np.array_equal(same, np.isfinite(live))
    assert np.max(np.abs(live[same] - offline[same])) <= 1e-9
    T_hat = live[:, published.names.index('T')]
    figures.append(f'max |live - offline| {np.max(np.abs(live[same] - offline[same])):.2g}; '
                   f'change at sample {change}; within 5 % of T = 10 s '
                   f'{_settling(T_hat[change:], T_NEW)} samples after it')
    # Forgetting 0.99: T within 5 % of 5 s from sample 1000 to the change, and within 5 %
    # of the new 10 s from 500 samples (50 s) after it to the end (measured 229-353: the
    # change lands at a different point of the PRBS in each run).
    assert _settling(T_hat[1000:change], 5.0) == 0
    assert _settling(T_hat[change:], T_NEW) <= 500
    assert CHANGE <= change < CHANGE + 1000


@pytest.mark.ros
def test_adaptive_loop_keeps_the_filter_within_10_percent_of_the_true_model(
        ros_domain: int, tmp_path: Path, figures: list[str]) -> None:
    kalman_yaml = config_file('kalman_adaptive.yaml')
    rls_yaml = params_file_for(tmp_path, config_file('rls.yaml'), 'rls',
                               **{'adapt.target': 'kalman'})
    series, change = _run(ros_domain, tmp_path, [
        NodeSpec('kalman', [kalman_yaml], outputs=['kalman/estimate']),
        NodeSpec('rls', [rls_yaml], outputs=['rls/parameters'])])
    assert 'sent T = ' in (tmp_path / '1_rls.log').read_text()
    # The reference: the same filter, switched to the true model exactly at the change
    # (keeping its estimate and covariance, as the kalman node does on a model update).
    params = load_params(kalman_yaml, 'kalman')
    before = model_from_params(params)
    after = model_from_params({**params, 'model.T': T_NEW, 'model.K': K_NEW})
    noise = noise_from_params(params, before, require_r_definite=True)
    u, y = series['plant/input'].values(), series['plant/measurement'].values()
    kf = KalmanFilter(before, noise.Q, noise.R)
    reference = []
    for k in range(len(u)):
        if k == change:
            kf = KalmanFilter(after, noise.Q, noise.R, x0=kf.x_prior, P0=kf.P_prior)
        reference.append(kf.step(u[k], y[k]).x_post[0])
    truth = series['plant/state'].values()[:, 0]
    live = series['kalman/estimate'].values()[:, 0]
    # After the change the loop needs the rls to converge (about 250 samples), and then the
    # filter recovers from the state error it built up at the pace of its own gain, which
    # with Q = 1e-5 is slow (errors of 0.1-0.2 for up to about 500 samples in the runs
    # here): judge from 1000 samples after the change to the end (4000 samples).
    window = slice(change + 1000, None)
    rmse_live = float(np.sqrt(np.mean((live[window] - truth[window]) ** 2)))
    rmse_ref = float(np.sqrt(np.mean((np.array(reference)[window] - truth[window]) ** 2)))
    # Without the loop the filter keeps T = 5 s on a 10 s plant: that is far worse.
    kf_stale = KalmanFilter(before, noise.Q, noise.R)
    stale = np.array([kf_stale.step(u[k], y[k]).x_post[0] for k in range(len(u))])
    rmse_stale = float(np.sqrt(np.mean((stale[window] - truth[window]) ** 2)))
    figures.append(f'RMSE after the change: adaptive {rmse_live:.4g}, true model '
                   f'{rmse_ref:.4g} (ratio {rmse_live / rmse_ref:.3f}), no adaptation '
                   f'{rmse_stale:.4g}')
    assert rmse_live <= 1.10 * rmse_ref, (rmse_live, rmse_ref, rmse_stale)
    assert rmse_stale > 1.10 * rmse_ref, (rmse_live, rmse_ref, rmse_stale)
