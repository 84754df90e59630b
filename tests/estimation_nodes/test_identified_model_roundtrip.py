"""
The identified-model round trip through real nodes: ``sysid fit --model ss|arx|armax --out
m.yaml`` on a bag, then a ``kalman`` node with ``--params-file m.yaml`` over a replay of the
same bag. Its estimates equal the offline run (sysid.run_stamped, the same session) on the
bag's samples minus the model's operating point, to 1e-9: the params file carries
model.u0/model.y0 and the node applies them.

Plant: y = 3 + (q^-1 + 0.5 q^-2) / (1 - 1.5 q^-1 + 0.7 q^-2) (u - 5) + 0.02 e (seed 0),
u = 5 +/- 1 random binary (bits of 0.2 s), Ts = 0.1 s, 600 samples.
"""
from __future__ import annotations

import os
from pathlib import Path
import subprocess

import numpy as np
import pytest
from scipy import signal as sps

from estimation_nodes.pipeline import executable, NodeSpec, run_pipeline
from sysid.bag.writing import write_joint_state_bag
from sysid.sim.excitation import make_excitation

from node_support import kalman_node_equals_offline

SAMPLES, DT = 600, 0.1
ESTIMATE = ['kalman/estimate']


def _bag(path: Path) -> tuple[Path, np.ndarray, np.ndarray]:
    u = make_excitation('rbs', dt=DT, level=5.0, amplitude=1.0, period=0.2,
                        seed=2).signal(SAMPLES)
    y = 3.0 + sps.lfilter([0.0, 1.0, 0.5], [1.0, -1.5, 0.7], u[:, 0] - 5.0) + \
        0.02 * np.random.default_rng(0).standard_normal(SAMPLES)
    t = np.arange(SAMPLES) * DT
    write_joint_state_bag(path, {'plant/input': (t, ['u'], u),
                                 'plant/measurement': (t, ['y'], y[:, None])})
    return path, u, y[:, None]


@pytest.mark.ros
@pytest.mark.parametrize('model, orders', [('ss', ['--order', '2']),
                                           ('arx', ['--na', '2', '--nb', '2']),
                                           ('armax', ['--na', '2', '--nb', '2', '--nc', '1'])])
def test_kalman_node_runs_the_identified_model(ros_domain: int, tmp_path: Path, model: str,
                                               orders: list[str]) -> None:
    bag, u, y = _bag(tmp_path / 'bag')
    params = tmp_path / 'm.yaml'
    fit = subprocess.run([str(executable('sysid')), 'fit', str(bag), '--model', model,
                          *orders, '--out', str(params)], capture_output=True, text=True,
                         timeout=120, env=dict(os.environ))
    assert fit.returncode == 0, fit.stderr
    kalman = NodeSpec('kalman', [params], outputs=ESTIMATE)
    replay = NodeSpec('replay', params={'bag': str(bag), 'rate': '20.0',
                                        'topics': '[/plant/input, /plant/measurement]'})
    series = run_pipeline(ros_domain, replay, [kalman], SAMPLES, tmp_path / 'run',
                          source_topics=('plant/input', 'plant/measurement'))
    m, x_post, u0, y0 = kalman_node_equals_offline(series, params, u, y)
    assert u0[0] == pytest.approx(5.0, abs=0.1) and y0[0] == pytest.approx(3.0, abs=0.5)
    # The filter tracks the output: its prediction error is near the noise level 0.02.
    y_hat = x_post @ m.C.T + (u - u0) @ m.D.T + y0
    assert float(np.sqrt(np.mean((y_hat - y)[50:] ** 2))) < 0.05
