"""
Stamps and arrival order that go wrong, on arrays: stray and duplicate stamps, restarts
that need evidence, overload (one topic far ahead of the other), a dead input topic.

Each case feeds :class:`sysid.StampPairer` the events a node would see, with arrival times
on a monotonic clock, and checks what it releases against what a correct pairing gives:
every measurement either used once or counted, stamps of one run strictly increasing,
inputs applied as their stamps say.
"""
from __future__ import annotations

from typing import Sequence

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from sysid import StampPairer, Timing
from sysid.errors import ConfigError
from sysid.estimators.pairing import StampedSample
from sysid.timebase import to_ns as s_to_ns

TS = 0.1
TS_NS = s_to_ns(TS)
START = 1_765_432_100_000_000_000  # a ROS time [ns]
MS = 1_000_000


def _stamp(k: float) -> int:
    return START + s_to_ns(k * TS)


def _feed(pairer: StampPairer,
          events: Sequence[tuple[str, int, float, int]]) -> list[StampedSample]:
    """Feed ('u' | 'y', stamp, value, arrival) events in order; return what was released."""
    out: list[StampedSample] = []
    for part, stamp, value, arrival in events:
        add = pairer.add_input if part == 'u' else pairer.add_measurement
        out += add(stamp, np.array([value]), arrival)
    return out


def _regular(n: int, arrival_step: int = MS) -> list[tuple[str, int, float, int]]:
    """The plant's order: u(k) then y(k), one pair per arrival step; u(k) = k, y(k) = -k."""
    return [(part, _stamp(k), sign * k, 2 * k * arrival_step + i)
            for k in range(n) for i, (part, sign) in enumerate((('u', 1.0), ('y', -1.0)))]


def _check_one_run(samples: list[StampedSample]) -> None:
    stamps = [s.stamp_ns for s in samples]
    assert all(b > a for a, b in zip(stamps, stamps[1:])), 'a stamp went back or repeated'


@pytest.mark.parametrize('grid', [False, True])
@pytest.mark.parametrize('stray', [0, -5 * 10**9, START + 10**15, START - 11 * TS_NS])
def test_a_single_stray_stamp_is_dropped_counted_and_restarts_nothing(grid: bool,
                                                                      stray: int) -> None:
    events = _regular(100)
    events.insert(101, ('y', stray, 99.0, 101 * MS))  # after the 50th pair
    pairer = StampPairer(Timing(TS, grid=grid), inputs=1)
    samples = _feed(pairer, events)
    assert [s.stamp_ns for s in samples] == [_stamp(k) for k in range(100)]
    assert [s.u[0] for s in samples] == list(range(100))
    assert pairer.stray == 1 and pairer.restarts == 0 and not any(s.restart for s in samples)


def test_stray_stamps_in_a_row_below_the_evidence_are_all_dropped() -> None:
    events = _regular(60)
    strays = [('y', _stamp(-1000 + k), 0.0, 61 * MS + k) for k in range(4)]  # restart_after 5
    pairer = StampPairer(Timing(TS, grid=False), inputs=1)
    samples = _feed(pairer, events[:60] + strays + events[60:])
    assert len(samples) == 60 and pairer.stray == 4 and pairer.restarts == 0
    _check_one_run(samples)


def test_a_duplicate_that_arrives_before_its_pair_is_complete_does_not_replace_the_first() -> None:
    pairer = StampPairer(Timing(TS, grid=False), inputs=1)
    assert pairer.add_measurement(_stamp(0), np.array([1.0]), 0) == []
    assert pairer.add_measurement(_stamp(0), np.array([7.0]), 1) == []
    ready = pairer.add_input(_stamp(0), np.array([3.0]), 2)
    assert len(ready) == 1 and ready[0].y is not None and ready[0].y.tolist() == [1.0]
    assert pairer.duplicates == 1
    assert pairer.add_measurement(_stamp(0), np.array([7.0]), 3) == []  # after it was used
    assert pairer.duplicates == 2 and pairer.late == 0


@pytest.mark.parametrize('grid', [False, True])
def test_a_restarted_source_restarts_the_estimator_after_restart_after_samples(
        grid: bool) -> None:
    """A bag played twice: 50 samples, then the same 50 stamps again."""
    first, again = _regular(50), _regular(50)
    again = [(part, stamp, value, arrival + 200 * MS) for part, stamp, value, arrival in again]
    pairer = StampPairer(Timing(TS, grid=grid, restart_after=5), inputs=1)
    samples = _feed(pairer, first + again)
    assert len(samples) == 100 and pairer.restarts == 1 and pairer.stray == 0
    assert [k for k, s in enumerate(samples) if s.restart] == [50]
    assert [s.u[0] for s in samples] == list(range(50)) * 2  # the new run's own inputs
    _check_one_run(samples[:50])
    _check_one_run(samples[50:])


def test_a_pause_longer_than_max_gap_restarts_with_the_held_input() -> None:
    pairer = StampPairer(Timing(TS, grid=True, input_mode='on_change'), inputs=1)
    samples = _feed(pairer, [('u', _stamp(0), 4.0, 0)] +
                    [('y', _stamp(k), 1.0, k + 1) for k in range(10)] +
                    [('y', _stamp(500 + k), 1.0, 100 + k) for k in range(6)])
    samples += pairer.flush()
    assert pairer.restarts == 1 and len(samples) == 16  # nothing predicted over the pause
    assert samples[10].restart and samples[10].stamp_ns == _stamp(500)
    assert all(s.u[0] == 4.0 for s in samples)


def test_overload_measurements_far_ahead_of_their_inputs_wait_and_get_their_own_inputs() -> None:
    """All 4000 measurements arrive before the first input (within input_wait)."""
    n = 4000
    events = [('y', _stamp(k), -k, k * 1000) for k in range(n)] + \
        [('u', _stamp(k), k, (n + k) * 1000) for k in range(n)]
    pairer = StampPairer(Timing(TS, grid=True), inputs=1)
    samples = _feed(pairer, events)
    assert len(samples) == n
    assert [s.u[0] for s in samples] == list(range(n)) and not any(s.u_held for s in samples)
    assert (pairer.restarts, pairer.late_input, pairer.input_timeouts) == (0, 0, 0)


def test_a_dead_input_topic_delays_each_measurement_by_input_wait_and_counts_it() -> None:
    wait = 0.2
    pairer = StampPairer(Timing(TS, grid=False, input_wait=wait), inputs=1)
    assert _feed(pairer, [('u', _stamp(0), 2.0, 0), ('y', _stamp(0), 1.0, 1)])
    released: list[tuple[int, StampedSample]] = []
    for k in range(1, 21):  # the input topic died; measurements keep coming at 10 Hz
        now = k * TS_NS
        released += [(now, s) for s in pairer.add_measurement(_stamp(k), np.array([1.0]), now)]
        released += [(now + TS_NS // 2, s) for s in pairer.expire(now + TS_NS // 2)]
    delays = [now - (k + 1) * TS_NS for k, (now, _) in enumerate(released)]
    assert len(released) == 18  # the last two still wait (0.2 s not over)
    assert all(s_to_ns(wait) <= d <= s_to_ns(wait) + TS_NS for d in delays)
    assert all(s.input_timeout and s.u_held and s.u[0] == 2.0 for _, s in released)
    assert pairer.input_timeouts == 18
    # It comes back late: counted, restarts nothing, applies to what still waits.
    late = pairer.add_input(_stamp(17), np.array([9.0]), 30 * TS_NS)
    assert pairer.late_input == 1 and pairer.restarts == 0
    assert [(s.stamp_ns, s.u[0]) for s in late] == [(_stamp(19), 9.0), (_stamp(20), 9.0)]


def test_on_change_input_releases_on_the_next_measurement_and_input_wait_zero_at_once() -> None:
    pairer = StampPairer(Timing(TS, grid=False, input_mode='on_change'), inputs=1)
    samples = _feed(pairer, [('u', _stamp(0), 1.0, 0)] +
                    [('y', _stamp(k), 0.0, k + 1) for k in range(5)])
    assert len(samples) == 4 and pairer.input_timeouts == 0
    pairer = StampPairer(Timing(TS, grid=False, input_mode='on_change', input_wait=0.0),
                         inputs=1)
    samples = _feed(pairer, [('u', _stamp(0), 1.0, 0)] +
                    [('y', _stamp(k), 0.0, k + 1) for k in range(5)])
    assert len(samples) == 5 and pairer.input_timeouts == 0


@pytest.mark.parametrize('field, value, message', [
    ('input_wait', -1.0, 'input_wait must be in'),
    ('input_wait', float('nan'), 'input_wait must be in'),
    ('input_mode', 'sometimes', 'input_mode must be one of periodic, on_change'),
    ('restart_after', 0, 'restart_after must be a whole number >= 1'),
    ('max_gap', 2.5, 'max_gap must be a whole number'),
])
def test_bad_timing_is_refused_in_one_line(field: str, value: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        Timing(TS, grid=False, **{field: value})  # type: ignore[arg-type]


EVENT = st.tuples(st.sampled_from(['u', 'y']),
                  st.one_of(st.integers(-20, 400),  # samples around the run
                            st.sampled_from([-10**9, 0, 10**9, 10**12])),
                  st.integers(0, 3))  # arrival step


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(events=st.lists(EVENT, max_size=120), grid=st.booleans(),
       mode=st.sampled_from(['periodic', 'on_change']), restart_after=st.integers(1, 4))
def test_random_event_streams_use_each_measurement_once_or_count_it(
        events: list[tuple[str, int, int]], grid: bool, mode: str, restart_after: int) -> None:
    timing = Timing(TS, grid=grid, input_mode=mode, restart_after=restart_after,
                    input_wait=0.05)
    pairer = StampPairer(timing, inputs=1)
    samples: list[StampedSample] = []
    now = 0
    measurements = 0
    for part, k, step in events:
        now += step * 10 * MS
        stamp = START + k * TS_NS if abs(k) <= 400 else k
        if part == 'y':
            measurements += 1
            samples += pairer.add_measurement(stamp, np.array([float(k)]), now)
        else:
            samples += pairer.add_input(stamp, np.array([float(k)]), now)
    samples += pairer.flush()
    used = sum(s.y is not None for s in samples)
    counted = pairer.late + pairer.duplicates + pairer.off_grid + pairer.stray
    # What flush leaves waiting is evidence of a new time line not yet complete.
    assert used + counted + pairer.waiting == measurements
    runs: list[list[int]] = [[]]
    for s in samples:
        if s.restart:
            runs.append([])
        runs[-1].append(s.stamp_ns)
    for run in runs:
        assert all(b > a for a, b in zip(run, run[1:])), run


@pytest.mark.parametrize('grid', [False, True])
def test_missing_measurements_are_counted_and_jitter_is_not_a_gap(grid: bool) -> None:
    rng = np.random.default_rng(31)
    ks = [k for k in range(60) if not 20 <= k < 23]  # 3 missing
    stamps = [_stamp(k + rng.uniform(-0.25, 0.25)) for k in ks]
    pairer = StampPairer(Timing(TS, grid=grid), inputs=1)
    samples = _feed(pairer, [(part, t, 0.0, i) for i, t in enumerate(stamps)
                             for part in ('u', 'y')])
    assert pairer.missing == 3 and len([s for s in samples if s.y is not None]) == 57


@pytest.mark.parametrize('grid', [False, True])
def test_the_samples_of_a_gap_that_became_a_new_time_line_are_counted_missing(
        grid: bool) -> None:
    # Issue 25, item 8: an overloaded reader loses more than max_gap (100) samples in a row;
    # the pairer restarts on the new time line and used to count none of them.
    pairer = StampPairer(Timing(dt=TS, grid=grid), 1)
    kept = [k for k in range(400) if not 150 <= k < 300]
    events = [event for event in _regular(400) if round((event[1] - START) / TS_NS) in kept]
    samples = [s for s in _feed(pairer, events) if s.y is not None]
    assert pairer.restarts == 1 and pairer.stray == 0
    assert len(samples) == 250 and pairer.missing == 150  # every stamp used or counted
