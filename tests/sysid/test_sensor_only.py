"""A model without inputs pairs nothing (issue 23 item 1): no input timeouts, nothing held."""
from __future__ import annotations

import numpy as np

from sysid.estimators.pairing import StampPairer, Timing

DT_NS = 100_000_000


def test_a_model_without_inputs_counts_no_input_timeouts_nor_missing_inputs():
    pairer = StampPairer(Timing(dt=0.1, grid=False), inputs=0)
    steps = []
    for k in range(20):
        steps += pairer.add_measurement(k * DT_NS, np.array([0.1 * k]), now_ns=k * DT_NS)
        steps += pairer.expire(k * DT_NS + 10**9)
    steps += pairer.flush()
    assert len(steps) == 20
    assert pairer.input_timeouts == 0
    assert not any(step.u_held for step in steps)
    assert all(step.u.shape == (0,) for step in steps)


def test_grid_mode_without_inputs_steps_each_measurement_as_it_comes():
    pairer = StampPairer(Timing(dt=0.1, grid=True), inputs=0)
    released = [len(pairer.add_measurement(k * DT_NS, np.array([1.0]), now_ns=k * DT_NS))
                for k in range(10)]
    assert released == [1] * 10 and pairer.input_timeouts == 0
