"""The live view's channels, decoding and bag player (sysid.view), without ROS or Foxglove."""
from __future__ import annotations

import numpy as np
import pytest

from sysid.bag.cdr import JointStateEncoder
from sysid.bag.datatypes import RawMessage
from sysid.view.channels import (
    DiagnosticStatusValues,
    EstimatorTopics,
    LiveView,
    PlantTopics,
)
from sysid.view.decoding import decode, DecodedJointState, DIAGNOSTIC_ARRAY, JOINT_STATE
from sysid.view.player import RatedPlayer


def _view() -> LiveView:
    return LiveView(PlantTopics(), [EstimatorTopics.under('/kalman'),
                                    EstimatorTopics.under('/observer')])


def test_values_are_served_by_name_with_legend_labels() -> None:
    view = _view()
    [(spec, message)] = view.joint_state('/plant/state', 5, ('level', 'flow'),
                                         np.array([1.5, -0.25]))
    assert spec.topic == '/plant/state'
    assert set(spec.schema['properties']['values']['properties']) == {'level', 'flow'}
    assert message['values'] == {'level': 1.5, 'flow': -0.25}
    assert [s['label'] for s in message['series']] == ['true level', 'true flow']
    [(_, innovation)] = view.joint_state('/kalman/innovation', 5, ('level',), np.array([0.1]))
    assert innovation['series'][0]['label'] == 'kalman e level'
    assert view.joint_state('/elsewhere', 5, ('a',), np.array([1.0])) == []


def test_band_is_estimate_plus_minus_two_sigma_of_the_covariance_with_its_stamp() -> None:
    view = _view()
    view.joint_state('/kalman/estimate', 7, ('a', 'b'), np.array([1.0, 2.0]))
    old = view.joint_state('/kalman/covariance', 6, ('P[a,a]', 'P[a,b]', 'P[b,a]', 'P[b,b]'),
                           np.array([4.0, 0.0, 0.0, 9.0]))
    assert [spec.topic for spec, _ in old] == ['/kalman/covariance']  # another stamp: no band
    pairs = view.joint_state('/kalman/covariance', 7, ('P[a,a]', 'P[a,b]', 'P[b,a]', 'P[b,b]'),
                             np.array([4.0, 0.0, 0.0, 9.0]))
    band = dict((spec.topic, msg) for spec, msg in pairs)['/kalman/estimate_band']['values']
    assert band == {'a': 1.0, 'a_minus_2sigma': -3.0, 'a_plus_2sigma': 5.0,
                    'b': 2.0, 'b_minus_2sigma': -4.0, 'b_plus_2sigma': 8.0}


def test_non_finite_values_are_null_not_invalid_json() -> None:
    [(_, message)] = _view().joint_state('/plant/state', 1, ('x',), np.array([np.nan]))
    assert message['values'] == {'x': None}


def test_diagnostics_table_and_nis_with_its_gate() -> None:
    status = DiagnosticStatusValues('/kalman', 1, 'running', {
        'nis_last': '0.8', 'nis_mean': '1.1', 'gate_nis': '25', 'nis_mean_95_interval':
        '[0.7, 1.4]', 'samples': '10'})
    pairs = dict((spec.topic, msg) for spec, msg in _view().diagnostics(9, [status]))
    assert pairs['/diagnostics']['status'][0]['level'] == 'WARN'
    assert pairs['/kalman/nis']['values'] == {'nis_last': 0.8, 'nis_mean': 1.1,
                                              'gate_nis': 25.0, 'nis_mean_95_low': 0.7,
                                              'nis_mean_95_high': 1.4}
    none = DiagnosticStatusValues('/kalman', 0, '', {'nis_last': 'none'})
    assert [s.topic for s, _ in _view().diagnostics(9, [none])] == ['/diagnostics']


def test_decode_joint_state_and_refuse_garbage() -> None:
    data = JointStateEncoder(['a', 'b'], 2).encode(np.array([1.0, 2.0]), 1_500_000_000)
    decoded = decode(JOINT_STATE, data)
    assert isinstance(decoded, DecodedJointState)
    assert decoded.stamp_ns == 1_500_000_000 and decoded.values.tolist() == [1.0, 2.0]
    for garbage in (b'', b'\x00\x01\x00\x00' + b'\xff' * 7, bytes(range(256))):
        assert decode(JOINT_STATE, garbage) is None
        assert decode(DIAGNOSTIC_ARRAY, garbage) is None
    assert decode('std_msgs/msg/String', data) is None


def _messages(times_s: list[float]) -> list[RawMessage]:
    return [RawMessage('/t', JOINT_STATE, int(t * 1e9), b'') for t in times_s]


def test_player_plays_at_its_rate_pauses_and_seeks() -> None:
    player = RatedPlayer(_messages([0.0, 1.0, 2.0, 3.0, 4.0]), rate=2.0, now=100.0)
    assert len(player.due(100.0)) == 1
    assert len(player.due(100.6)) == 1  # 1.2 s of log time at rate 2
    state = player.control(100.6, playing=False)
    assert not state.playing and state.current_ns == 1_200_000_000
    assert player.due(200.0) == []
    player.control(200.0, playing=True, rate=1.0)
    assert len(player.due(200.85)) == 1  # from 1.2 s on at rate 1: 2.0 at 200.8
    player.control(201.0, playing=True, seek_ns=0)
    assert len(player.due(201.0)) == 1
    assert len(player.due(205.0)) == 4
    assert player.state(205.0).ended
    with pytest.raises(ValueError):
        RatedPlayer([], rate=1.0)
