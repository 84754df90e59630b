"""
Fuzz of the fusion session (issue 23): any arrival order, delays, duplicates, hostile values
and stamps. Within history_length the final estimates equal in-order arrival (1e-9); the
counters add up; nothing raises.
"""
from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np

from fusion_reference import A_C, B_C, C_ALL, MS, P0, Q, SENSORS, simulate, TS, X0
from sysid.estimators.fusion import FusedSteps, FusionSession, run_fused
from sysid.models.statespace import LinearModel

from support import FUZZ_EXAMPLES

CONTINUOUS = LinearModel.from_matrices(A_C, B_C, C_ALL, np.zeros((3, 1)), np.eye(2))
DISCRETE = CONTINUOUS.discretize(TS)
NAMES = ('ultrasonic', 'pressure', 'flow')
EVENTS, INPUTS = simulate(2.0, NAMES, seed=4)


def session(sink: FusedSteps, history: float) -> FusionSession:
    return FusionSession(DISCRETE, Q, SENSORS, sink, continuous=CONTINUOUS,
                         history_length=history, x0=X0, P0=P0)


def in_order(history: float):
    streams: dict[str, tuple[list[int], list[np.ndarray]]] = {}
    for stamp, name, y in EVENTS:
        streams.setdefault(name, ([], []))
        streams[name][0].append(stamp)
        streams[name][1].append(y)
    return run_fused(DISCRETE, Q, SENSORS, streams,
                     ([s for s, _ in INPUTS], [[u] for _, u in INPUTS]),
                     continuous=CONTINUOUS, history_length=history, x0=X0, P0=P0)


IN_ORDER = in_order(1.0)


@settings(max_examples=FUZZ_EXAMPLES, deadline=None)
@given(delays=st.lists(st.integers(0, 900), min_size=len(EVENTS), max_size=len(EVENTS)),
       duplicates=st.lists(st.integers(0, len(EVENTS) - 1), max_size=5))
def test_any_arrival_within_the_history_equals_in_order(delays, duplicates):
    sink = FusedSteps()
    fused = session(sink, 1.0)
    timeline = [(stamp + delays[i] * MS, 1, i) for i, (stamp, _, _) in enumerate(EVENTS)]
    timeline += [(stamp + 950 * MS, 1, i) for i in duplicates
                 for stamp in [EVENTS[i][0]]]  # sent again later, still within the history
    timeline += [(stamp, 0, i) for i, (stamp, _) in enumerate(INPUTS)]
    for _, kind, i in sorted(timeline):
        if kind == 0:
            fused.add_input(INPUTS[i][0], [INPUTS[i][1]])
        else:
            stamp, name, y = EVENTS[i]
            fused.add_measurement(name, stamp, y)
    got = sink.run(fused.diagnostics())
    np.testing.assert_array_equal(got.stamp_ns, IN_ORDER.stamp_ns)
    np.testing.assert_allclose(got.x_post, IN_ORDER.x_post, rtol=0, atol=1e-9)
    values = fused.diagnostics()
    assert sum(values[n]['duplicates'] for n in NAMES) == len(duplicates)
    assert sum(values[n]['samples'] for n in NAMES) == len(EVENTS)


VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.lists(st.floats(), max_size=3))


@settings(max_examples=FUZZ_EXAMPLES, deadline=None)
@given(steps=st.lists(st.tuples(st.sampled_from(('u',) + NAMES),
                                st.integers(-2**62, 2**62), VALUES,
                                st.one_of(st.none(), VALUES)), max_size=40),
       history=st.floats(0.0, 10.0))
def test_hostile_events_never_raise_and_are_counted(steps, history):
    sink = FusedSteps()
    fused = session(sink, history)
    for kind, stamp, value, noise in steps:
        if kind == 'u':
            fused.add_input(stamp, value)
        else:
            fused.add_measurement(kind, stamp, value, R=noise)
    values = fused.diagnostics()
    taken = sum(values[n]['samples'] + values[n]['rejected'] + values[n]['late'] +
                values[n]['duplicates'] for n in NAMES)
    assert taken == sum(kind != 'u' for kind, *_ in steps)
    for step in sink.published:
        assert np.all(np.isfinite(step.x_post)) or not np.all(np.isfinite(step.innovation))
    fused.predict_to(2**62)
