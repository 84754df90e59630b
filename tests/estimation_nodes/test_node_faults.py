"""
Faults through real kalman and observer processes: nothing the data does ends the node.

Issue 8's figures, fixed: a measurement 1000 sigma off (y = 101 at sample 40, tank level 1)
is gated instead of moving the level to 14.6; +-1.7e308 is rejected like NaN and the node
keeps running; extreme start values, huge delays and extreme matrices are refused at start
with one line (exit 2); observable models the old rank test refused start.
"""
from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import time

import numpy as np
import pytest

from sysid.estimators.session import run_stamped
from sysid.io.config import (
    continuous_model_from_params,
    guard_settings_from_params,
    kalman_from_params,
    load_params,
    model_from_params,
    timing_from_params,
)
from sysid.timebase import sample_stamp_ns
from test_estimator_inputs import DT, Feed

from node_support import config_file, node_executable, run_node

TANK = ('--params-file', str(config_file('kalman.yaml')), '-p', 'x0:=[1.0, 0.0]')


def _refused(result: subprocess.CompletedProcess[str], node: str, expected: str) -> None:
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert 'Traceback' not in result.stderr, result.stderr
    assert len(lines) == 1 and lines[0].startswith(f'{node}: error:'), lines
    assert expected in lines[0], lines[0]


def test_outliers_and_extreme_values_are_gated_or_rejected_and_counted(
        ros_domain: int, tmp_path: Path) -> None:
    feed = Feed(ros_domain, 'kalman', 'kalman/estimate', tmp_path / 'kalman.log', *TANK)
    try:
        ys: list[float | None] = [1.0] * 80
        ys[40] = 101.0            # 1000 sigma (sqrt(R) = 0.1)
        ys[50], ys[51] = 1.7e308, -1.7e308   # finite but beyond any estimate
        for k, y in enumerate(ys):
            assert y is not None
            feed.publish(k, [0.0], [y], ('pump',), ('level',))
            feed.collector.spin_until(lambda: False, 0.005)
        # One estimate per measurement used: the two rejected ones give none (sample 52 is
        # predicted over the real interval from 49, as the offline run on the same events).
        feed.wait_estimates(78)
        assert feed.proc.poll() is None, 'the kalman process ended'
        params = load_params(config_file('kalman.yaml'), 'kalman')
        params['x0'] = [1.0, 0.0]
        model = model_from_params(params)
        used = [k for k in range(80) if k not in (50, 51)]
        offline = run_stamped(
            lambda: kalman_from_params(params), timing_from_params(params, model),
            continuous_model_from_params(params), [sample_stamp_ns(k, DT) for k in range(80)],
            np.zeros((80, 1)), [sample_stamp_ns(k, DT) for k in used],
            np.array([[ys[k]] for k in used]), guard_settings_from_params(params))
        got = feed.estimates.values()
        np.testing.assert_allclose(got, offline.fields['x_post'], rtol=0, atol=1e-9)
        assert abs(got[40, 0] - 1.0) < 0.01  # 14.62 without the gate
        assert np.all(np.isfinite(got))
        assert feed.collector.spin_until(lambda: feed.diagnostic('samples')() == '78', 5.0)
        assert feed.diagnostic('gated')() == '1'
        assert feed.diagnostic('rejected_measurement')() == '2'
        assert feed.diagnostic('rejected_magnitude')() == '2'
        assert feed.diagnostic('numerical_failures')() == '0'
        assert feed.diagnostic('gate_nis')() == '23.93'
        levels = [s.level for a in feed.diagnostics for s in a.status]
        assert levels[-1] == b'\x01'  # WARN
    finally:
        log = feed.close()
    assert 'measurement gated: NIS' in log
    assert 'measurement magnitude 1.7e+308 beyond 1e+100' in log
    assert 'Traceback' not in log


@pytest.mark.parametrize(('params', 'overrides', 'expected'), [
    ('kalman.yaml', ('x0:=[1.0e300, 0.0]',), 'x0 has an entry of magnitude 1e+300'),
    ('kalman.yaml', ('P0:=[1.0e300, 0.0, 0.0, 1.0]',), 'P0 has a standard deviation of 1e+150'),
    ('kalman.yaml', ('model.A:=[0.0, -1.0e300, 0.0, 0.0]',), 'model.A has an entry of magnitude'),
    ('kalman_fopdt.yaml', ('model.tau:=1.0e9',), 'gives 10000000001 states'),
    ('kalman.yaml', ('model.input_delay:=1.0e6',), 'gives 10000002 states'),
    ('kalman_fopdt.yaml', ('model.tau:=100.0',), 'needs about 6.02e+09 floating-point'),
    ('kalman.yaml', ('gating.false_alarm:=1.5',), 'gating.false_alarm out of range'),
    ('kalman.yaml', ('gating.reinit_after:=0',), 'gating.reinit_after out of range'),
])
def test_unusable_start_values_are_refused_in_one_line(ros_domain: int, params: str,
                                                      overrides: tuple[str, ...],
                                                      expected: str) -> None:
    args = [a for o in overrides for a in ('-p', o)]
    _refused(run_node('kalman', '--params-file', str(config_file(params)), *args), 'kalman',
             expected)


def _starts(node: str, *ros_args: str) -> str:
    """Start a node, wait for its start-up line, stop it with SIGINT; return its output."""
    proc = subprocess.Popen([str(node_executable(node)), '--ros-args', *ros_args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ))
    assert proc.stdout is not None
    lines = []
    deadline = time.monotonic() + 60.0
    for line in proc.stdout:
        lines.append(line)
        if ' on ' in line and 'states' in line or time.monotonic() > deadline:
            break
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=20)
    text = ''.join(lines) + out
    assert proc.returncode == 0, text
    return text


def test_observable_models_start(ros_domain: int, tmp_path: Path) -> None:
    """Issue 8: tau = 3.001 at Ts = 0.1 was refused as not observable."""
    text = _starts('kalman', '--params-file', str(config_file('kalman_fopdt.yaml')),
                   '-p', 'model.tau:=3.001')
    assert 'on 32 states' in text
    text = _starts('observer', '--params-file', str(config_file('observer_fopdt.yaml')),
                   '-p', 'model.tau:=3.001')
    assert 'Traceback' not in text
