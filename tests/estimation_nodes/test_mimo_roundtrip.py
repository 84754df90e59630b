"""
A two-input, two-output model from ``sysid fit --model ss`` runs in a real kalman node.

``sysid fit BAG --model ss --input plant/input:u1,u2 --output plant/measurement:y1,y2
--order 2 --nk 1 --normalize --out m.yaml``, then ``kalman --params-file m.yaml`` over a
replay of the same bag: its estimates equal the offline Kalman filter on the bag's samples
minus the operating point, to 1e-9, and its output prediction tracks both outputs.

Plant: x[k+1] = A x + B (u - u0) + K e, y = y0 + C x + e, A = [[0.9, 0.2], [-0.1, 0.7]],
B = [[1, 0], [0.5, 1]], C = [[1, 0], [0, 10]], K = [[0.3, 0], [0, 0.03]], e std (0.05, 0.5)
(seed 0), u0 = (5, -2), y0 = (3, 40), +/-1 random binary inputs (bits of 0.2 s, seed 1),
Ts = 0.1 s, 800 samples.
"""
from __future__ import annotations

import os
from pathlib import Path
import subprocess

import numpy as np

from estimation_nodes.pipeline import executable, NodeSpec, run_pipeline
from sysid.bag.writing import write_joint_state_bag
from sysid.sim.excitation import make_excitation

from node_support import kalman_node_equals_offline

SAMPLES, DT = 800, 0.1
A = np.array([[0.9, 0.2], [-0.1, 0.7]])
B = np.array([[1.0, 0.0], [0.5, 1.0]])
C = np.array([[1.0, 0.0], [0.0, 10.0]])
K = np.array([[0.3, 0.0], [0.0, 0.03]])
U0, Y0 = np.array([5.0, -2.0]), np.array([3.0, 40.0])


def _bag(path: Path) -> tuple[Path, np.ndarray, np.ndarray]:
    u = make_excitation('rbs', dt=DT, period=0.2, seed=1, inputs=2).signal(SAMPLES) + U0
    e = np.random.default_rng(0).standard_normal((SAMPLES, 2)) * [0.05, 0.5]
    x = np.zeros(2)
    y = np.empty((SAMPLES, 2))
    for k in range(SAMPLES):
        y[k] = Y0 + C @ x + e[k]
        x = A @ x + B @ (u[k] - U0) + K @ e[k]
    t = np.arange(SAMPLES) * DT
    write_joint_state_bag(path, {'plant/input': (t, ['u1', 'u2'], u),
                                 'plant/measurement': (t, ['y1', 'y2'], y)})
    return path, u, y


def test_kalman_node_runs_a_two_by_two_identified_model(ros_domain: int,
                                                        tmp_path: Path) -> None:
    bag, u, y = _bag(tmp_path / 'bag')
    params = tmp_path / 'm.yaml'
    fit = subprocess.run([str(executable('sysid')), 'fit', str(bag), '--model', 'ss',
                          '--input', 'plant/input:u1,u2', '--output',
                          'plant/measurement:y1,y2', '--order', '2', '--nk', '1',
                          '--normalize', '--out', str(params)], capture_output=True,
                         text=True, timeout=120, env=dict(os.environ))
    assert fit.returncode == 0, fit.stderr
    kalman = NodeSpec('kalman', [params], outputs=['kalman/estimate'])
    replay = NodeSpec('replay', params={'bag': str(bag), 'rate': '20.0',
                                        'topics': '[/plant/input, /plant/measurement]'})
    series = run_pipeline(ros_domain, replay, [kalman], SAMPLES, tmp_path / 'run',
                          source_topics=('plant/input', 'plant/measurement'))
    m, x_post, u0, y0 = kalman_node_equals_offline(series, params, u, y)
    assert (m.m, m.p, m.n) == (2, 2, 2)
    # The filtered output tracks both measurements to about their noise (std 0.05, 0.5).
    y_hat = x_post @ m.C.T + (u - u0) @ m.D.T + y0
    rms = np.sqrt(np.mean((y_hat - y)[50:] ** 2, axis=0))
    assert rms[0] < 0.1 and rms[1] < 1.0, rms
