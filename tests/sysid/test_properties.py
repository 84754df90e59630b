"""
Property-based tests (hypothesis, derandomized so every run draws the same cases) of bad
input: random parameter sets, random samples through the estimator guard, randomly
corrupted bags. The property each time: no uncaught exception (only SysidError, whose
message is one line), and never an estimate from a rejected sample.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from sysid.bag.reading import bag_info
from sysid.bag.signals import read_signal
from sysid.bag.verify import verify_bag
from sysid.bag.writing import write_joint_state_bag
from sysid.errors import SysidError
from sysid.estimators.guard import check_start, GuardedEstimator
from sysid.io.config import (
    guard_settings_from_params,
    kalman_from_params,
    load_params,
    observer_from_params,
)

from support import REPO

SETTINGS = settings(max_examples=150, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])

NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                    st.sampled_from([0.0, 1e-300, 1e300, -1e300, 1e9, 3.001, 0.1]))
VALUES = st.one_of(NUMBERS, st.booleans(), st.text(max_size=5), st.none(),
                   st.lists(NUMBERS, max_size=9), st.lists(st.text(max_size=3), max_size=3))
KEYS = ['Ts', 'model.type', 'model.continuous', 'model.A', 'model.B', 'model.C', 'model.D',
        'model.G', 'model.input_delay', 'model.T', 'model.K', 'model.tau', 'model.state_names',
        'model.input_names', 'model.output_names', 'noise.Q', 'noise.R', 'mode', 'x0', 'P0',
        'gating.false_alarm', 'gating.reinit_after', 'design', 'Tr', 'poles_real',
        'poles_imag']


def _one_line(err: SysidError) -> None:
    text = str(err)
    assert text and '\n' not in text and '\r' not in text, repr(text)


@SETTINGS
@given(base=st.sampled_from(['kalman.yaml', 'kalman_fopdt.yaml', 'observer.yaml']),
       changes=st.dictionaries(st.sampled_from(KEYS), VALUES, max_size=4))
def test_random_parameters_build_or_fail_in_one_line(base: str, changes: dict[str, Any]) -> None:
    node = base.split('_')[0].split('.')[0]
    params = load_params(REPO / 'config' / base, node)
    params.update(changes)
    build = kalman_from_params if node == 'kalman' else observer_from_params
    try:
        estimator = build(params)
        check_start(estimator, node)
        guard_settings_from_params(params)
    except SysidError as err:
        _one_line(err)


def _tank() -> dict[str, Any]:
    params = load_params(REPO / 'config' / 'kalman.yaml', 'kalman')
    params['x0'] = [1.0, 0.0]
    return params


SAMPLE = st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                            st.sampled_from([1.7e308, -1.7e308, 1e150, 1e99, 101.0, 1.0])),
                  min_size=0, max_size=3)


@SETTINGS
@given(samples=st.lists(st.tuples(SAMPLE, SAMPLE), min_size=1, max_size=25))
def test_random_samples_through_the_guard(samples: list[tuple[list[float], list[float]]]) -> None:
    """What the node does per sample: shape/NaN check, magnitude check, guarded step."""
    params = _tank()
    guarded = GuardedEstimator(kalman_from_params(params), lambda: kalman_from_params(params),
                               guard_settings_from_params(params))
    shadow = kalman_from_params(params)  # the same filter, fed only what was used
    for u_list, y_list in samples:
        u, y = np.array(u_list), np.array(y_list)
        if u.size != 1 or not np.all(np.isfinite(u)) or guarded.check_value('u', u):
            continue  # the input message is dropped; the pairer holds the previous one
        y_ok = y.size == 1 and bool(np.all(np.isfinite(y))) and guarded.check_value('y', y) \
            is None
        step = guarded.step(u, y if y_ok else None)
        assert np.all(np.isfinite(step.result.x_post)) and np.all(np.isfinite(step.result.x_pred))
        if step.event == 'reinitialized':
            shadow = kalman_from_params(params)
        expected = shadow.step(u, y if step.corrected else None)
        # never an estimate from a rejected sample: the published x(k|k) is the shadow's,
        # which saw the measurement only when the guard used it
        np.testing.assert_allclose(step.result.x_post, expected.x_post, rtol=1e-12, atol=0)


@pytest.fixture(scope='module')
def clean_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, bytes, set[float]]:
    t = np.arange(200) * 0.1
    y = np.round(np.cos(t), 6)
    path = write_joint_state_bag(tmp_path_factory.mktemp('bags') / 'clean',
                                 {'/plant/measurement': (t, ['y'], y)})
    mcap = next(path.glob('*.mcap'))
    return mcap, mcap.read_bytes(), set(y.tolist())


@SETTINGS
@given(flips=st.lists(st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(1, 255)),
                      min_size=1, max_size=4),
       cut=st.one_of(st.none(), st.floats(0.0, 1.0)))
def test_randomly_corrupted_bags_fail_clearly_or_read_true_values(
        clean_bag: tuple[Path, bytes, set[float]], tmp_path: Path,
        flips: list[tuple[float, int]], cut: float | None) -> None:
    source, original, values = clean_bag
    data = bytearray(original)
    for where, mask in flips:
        data[int(where * len(data))] ^= mask
    if cut is not None:
        data = data[:int(cut * len(data))]
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(bytes(data))
    for read in (bag_info, lambda p: read_signal(p, '/plant/measurement'), verify_bag):
        try:
            result = read(broken)
        except SysidError as err:
            _one_line(err)
            continue
        if hasattr(result, 'values'):
            finite = result.values[np.isfinite(result.values)]
            assert set(finite.tolist()) <= values, 'a value was changed without a word'
