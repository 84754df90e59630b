"""
A LabVIEW LVM file converted by `sysid convert` feeds a real kalman node through replay over
Fast DDS on loopback: every sample arrives with the file's absolute stamp, and the
estimates equal the offline sysid Kalman filter run on the file's own channels, to 1e-9
(the same code on the same float64 numbers; a difference would be a pairing bug).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from estimation_nodes.pipeline import NodeSpec, run_pipeline
from sysid.cli import main
from sysid.datafiles import read_file
from sysid.io.config import kalman_from_params, load_params

from node_support import config_file
from support import SHARED

# short.lvm: 10 samples of 2 channels every Delta_X = 3.90625e-5 s; the tank's kalman is
# run at that sample period so that its pairing (stamp / Ts) sees one sample per row.
TS = 3.90625e-5
SOURCE = ('plant/input', 'plant/measurement')


def _lvm() -> Path:
    for shared in (SHARED, SHARED.parent.parent / 'shared'):
        if (shared / 'labview-samples' / 'short.lvm').exists():
            return shared / 'labview-samples' / 'short.lvm'
    pytest.skip('../shared/labview-samples/short.lvm is not there')


@pytest.mark.ros
def test_replayed_lvm_bag_feeds_kalman(ros_domain: int, tmp_path: Path) -> None:
    lvm = _lvm()
    bag = tmp_path / 'lvm_bag'
    assert main(['convert', str(lvm), '--out', str(bag),
                 '--topic', 'plant/input:pump=Excitation (Trigger)',
                 '--topic', 'plant/measurement:level=Response (Trigger)']) == 0
    data = read_file(lvm)
    pump, level = data.channels
    kalman = NodeSpec('kalman', [config_file('kalman.yaml')], params={'Ts': repr(TS)},
                      outputs=['kalman/estimate'])
    replay = NodeSpec('replay', params={'bag': str(bag), 'rate': '1.0',
                                        'topics': '[/plant/input, /plant/measurement]'})
    series = run_pipeline(ros_domain, replay, [kalman], pump.t.size, tmp_path / 'logs',
                          source_topics=SOURCE)
    stamps = [data.start_ns + round(t * 1e9) for t in pump.t.tolist()]  # type: ignore[operator]
    assert series['plant/input'].stamps == stamps
    assert series['kalman/estimate'].stamps == stamps
    assert np.array_equal(series['plant/input'].values()[:, 0], pump.values)
    assert np.array_equal(series['plant/measurement'].values()[:, 0], level.values)

    params = load_params(config_file('kalman.yaml'), 'kalman')
    params['Ts'] = TS
    offline = kalman_from_params(params)
    expected = np.array([offline.step(np.array([u]), np.array([y])).x_post
                         for u, y in zip(pump.values.tolist(), level.values.tolist())])
    err = np.max(np.abs(series['kalman/estimate'].values() - expected))
    assert err <= 1e-9, f'max |node - offline| = {err:.3g}'
