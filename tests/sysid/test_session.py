"""
The estimation session the nodes and run_stamped both drive (issue 22, item 1).

Arrival order and operating point, a change deferred past a begun step, notices, and the
diagnostics as a pure function of the counters.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from sysid.estimators.session import assess, EstimationSession, run_stamped
from sysid.io.config import (
    continuous_model_from_params,
    kalman_from_params,
    load_params,
    model_from_params,
    timing_from_params,
)
from sysid.timebase import to_ns

from support import REPO

START = 1_765_000_000_000_000_000
TS = 0.1


class Kept:
    """A sink that keeps what the session gives."""

    def __init__(self) -> None:
        self.corrections: list[tuple[int, np.ndarray]] = []
        self.predictions: list[tuple[int, int, np.ndarray]] = []
        self.notices: list[tuple[str, str]] = []

    def corrected(self, result: Any, stamp_ns: int, corrected: bool) -> None:
        self.corrections.append((stamp_ns, result.x_post.copy()))

    def predicted(self, result: Any, stamp_ns: int, prediction_ns: int) -> None:
        self.predictions.append((stamp_ns, prediction_ns, result.x_pred.copy()))

    def notice(self, kind: str, text: str) -> None:
        self.notices.append((kind, text))


def _tank() -> dict[str, Any]:
    return load_params(REPO / 'config' / 'kalman.yaml', 'kalman')


def _session(params: dict[str, Any], sink: Kept, u0: Any = None,
             y0: Any = None) -> EstimationSession:
    model = model_from_params(params)
    return EstimationSession(lambda: kalman_from_params(params),
                             timing_from_params(params, model),
                             continuous_model_from_params(params), None, model.m, sink, u0, y0)


def _data(n: int, seed: int) -> tuple[list[int], np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    stamps = [START + to_ns(k * TS) for k in range(n)]
    return stamps, rng.uniform(0.0, 5.0, (n, 1)), 1.0 + rng.normal(0.0, 0.1, (n, 1))


def test_measurements_before_their_inputs_give_the_offline_run_at_the_operating_point() -> None:
    # Each measurement arrives before its input (the early begin: x(k|k) goes out at once);
    # the session runs on u - u0, y - y0; run_stamped gets u0, y0 and the same events.
    params = _tank()
    stamps, u, y = _data(50, 3)
    u0, y0 = np.array([2.0]), np.array([0.7])
    kept = Kept()
    session = _session(params, kept, u0, y0)
    for k, stamp in enumerate(stamps):
        session.add_measurement(stamp, y[k])
        session.add_input(stamp, u[k])
    session.flush()
    offline = run_stamped(lambda: kalman_from_params(params),
                          timing_from_params(params, model_from_params(params)),
                          continuous_model_from_params(params), stamps, u, stamps, y,
                          u0=u0, y0=y0)
    assert session.counts['estimates_before_input'] == 49  # the last waits for the end
    assert [s for s, _ in kept.corrections] == list(offline.stamp_ns)
    np.testing.assert_allclose([x for _, x in kept.corrections], offline.fields['x_post'],
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose([x for _, _, x in kept.predictions], offline.fields['x_pred'],
                               rtol=0, atol=1e-12)
    shifted = run_stamped(lambda: kalman_from_params(params),
                          timing_from_params(params, model_from_params(params)),
                          continuous_model_from_params(params), stamps, u - u0, stamps,
                          y - y0)
    np.testing.assert_allclose(offline.fields['x_post'], shifted.fields['x_post'],
                               rtol=0, atol=1e-12)


def test_a_change_waits_until_the_begun_step_is_finished() -> None:
    kept = Kept()
    session = _session(_tank(), kept)
    stamps, u, y = _data(3, 4)
    session.add_input(stamps[0], u[0])
    session.add_measurement(stamps[0], y[0])
    session.add_measurement(stamps[1], y[1])  # begun: its input is not in yet
    applied: list[str] = []
    assert session.change(lambda: applied.append('now')) is True and applied == []
    session.add_input(stamps[1], u[1])
    assert applied == ['now']
    assert session.change(lambda: applied.append('at once')) is False
    assert applied == ['now', 'at once']


def test_dropped_stamps_and_restarts_are_noticed_and_counted() -> None:
    kept = Kept()
    session = _session(_tank(), kept)
    stamps, u, y = _data(20, 5)
    for k, stamp in enumerate(stamps):
        session.add_input(stamp, u[k])
        session.add_measurement(stamp, y[k])
        if k == 10:
            session.add_measurement(stamp, y[k])  # the same stamp again
    values = session.diagnostics()
    assert values['duplicates'] == 1 and values['measurements'] == 20
    assert [kind for kind, _ in kept.notices] == ['stamps duplicates']
    assert 'duplicates: 1' in kept.notices[0][1]


@pytest.mark.parametrize(('values', 'problems', 'notes'), [
    ({}, [], []),
    ({'rejected_input': 1, 'rejected_measurement': 2, 'late': 3, 'gated': 4},
     ['3 messages rejected', '3 measurements late', '4 measurements gated'], []),
    ({'missing_measurement': 5, 'restarts': 1, 'callback_errors': 2, 'nis_consistent': False},
     ['2 callback errors', 'NIS mean outside its 95 % interval'],
     ['5 measurements missing', '1 restarts on a new time line']),
])
def test_diagnostics_are_a_pure_function_of_the_counters(values: dict[str, Any],
                                                         problems: list[str],
                                                         notes: list[str]) -> None:
    assert assess(values) == (problems, notes)
