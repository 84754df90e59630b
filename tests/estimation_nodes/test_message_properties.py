"""
Property-based test (hypothesis, derandomized) of the nodes' message handling: random
JointState names, shapes, magnitudes and NaN through the conversion and the guard, as
EstimatorNode._take does. No DDS: the message objects are built in this process.
"""
from __future__ import annotations

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
from sensor_msgs.msg import JointState

from estimation_nodes.conversions import RejectedMessage, vector_from_joint_state
from sysid.estimators.guard import GuardedEstimator
from sysid.io.config import guard_settings_from_params, kalman_from_params, load_params

from node_support import config_file

FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([1.7e308, -1.7e308, 1e101, 1.0, 101.0]))
NAMES = st.lists(st.sampled_from(['level', 'pump', 'x', '', 'level ']), max_size=3)


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(messages=st.lists(st.tuples(NAMES, st.lists(FLOATS, max_size=3)), min_size=1,
                         max_size=20))
def test_random_measurement_messages_are_used_or_rejected_with_a_reason(
        messages: list[tuple[list[str], list[float]]]) -> None:
    params = load_params(config_file('kalman.yaml'), 'kalman')
    guarded = GuardedEstimator(kalman_from_params(params), lambda: kalman_from_params(params),
                               guard_settings_from_params(params))
    shadow = kalman_from_params(params)
    for names, values in messages:
        msg = JointState(name=names, position=values)
        try:
            y = vector_from_joint_state(msg, ('level',))
            problem = guarded.check_value('y', y)
            if problem:
                raise RejectedMessage(problem)
        except RejectedMessage as err:
            assert str(err) and '\n' not in str(err)
            y = None
        else:
            assert y.shape == (1,) and np.all(np.isfinite(y)) and abs(y[0]) <= 1e100
        step = guarded.step(np.zeros(1), y)
        if step.event == 'reinitialized':
            shadow = kalman_from_params(params)
        expected = shadow.step(np.zeros(1), y if step.corrected else None)
        np.testing.assert_allclose(step.result.x_post, expected.x_post, rtol=1e-12, atol=0)
        assert np.all(np.isfinite(step.result.x_post))
