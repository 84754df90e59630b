"""
The rls node's runtime parameters through its real parameter services: a forgetting change
applies from the next sample and keeps the estimate (the node equals the offline estimator
with the same change, to 1e-9), a bad value is refused with the reason, and an order
change restarts the identification with the new parameter names.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from estimation_nodes.rls import parameter_names, parameter_values
from sysid.io.config import load_params
from sysid.io.nonlinear import rls_from_params
from test_estimator_inputs import Feed

from node_support import config_file


@pytest.mark.ros
def test_forgetting_and_order_change_at_run_time(ros_domain: int, tmp_path: Path) -> None:
    rls_yaml = config_file('rls.yaml')
    feed = Feed(ros_domain, 'rls', 'rls/parameters', tmp_path / 'rls.log',
                '--params-file', str(rls_yaml))
    try:
        rng = np.random.default_rng(4)
        u = rng.normal(size=300)
        y = np.zeros(300)
        for k in range(4, 300):
            y[k] = 0.9 * y[k - 1] + 0.2 * u[k - 4] + 0.01 * rng.normal()
        for k in range(150):
            feed.publish(k, [u[k]], [y[k]], ('u',), ('y',))
        feed.wait_estimates(150)
        assert all(r.successful for r in feed.set(forgetting=0.9))
        refused = feed.set(forgetting=1.5)[0]
        assert not refused.successful and 'forgetting must be in (0, 1]' in refused.reason
        for k in range(150, 300):
            feed.publish(k, [u[k]], [y[k]], ('u',), ('y',))
        feed.wait_estimates(300)
        offline = rls_from_params(load_params(rls_yaml, 'rls'))
        rows = []
        for k in range(300):
            if k == 150:
                offline.set_forgetting(0.9)
            rows.append(parameter_values(offline, offline.step(u[k], y[k])))
        expected = np.array(rows)
        live = feed.estimates.values()
        same = np.isfinite(expected)
        assert np.array_equal(same, np.isfinite(live))
        assert np.max(np.abs(live[same] - expected[same])) <= 1e-9
        assert feed.estimates.names == tuple(parameter_names(offline))
        assert all(r.successful for r in feed.set(order__na=2))
        feed.publish(300, [0.0], [0.0], ('u',), ('y',))
        feed.wait_estimates(301)
        assert feed.estimates.names[:6] == ('a1', 'a1_std', 'a2', 'a2_std', 'b1', 'b1_std')
    finally:
        log = feed.close()
    assert 'forgetting changed; in effect from the next sample' in log
