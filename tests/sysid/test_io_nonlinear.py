"""
Tests of sysid.io.nonlinear (params -> nonlinear models, estimators, rls) and of the
adaptive loop's gate (sysid.estimators.rls.AdaptationGate).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from sysid.errors import ConfigError
from sysid.estimators.ekf import ExtendedKalmanFilter
from sysid.estimators.kalman import KalmanFilter
from sysid.estimators.rls import AdaptationGate, FirstOrder, KalmanParameterTracker
from sysid.estimators.ukf import UnscentedKalmanFilter
from sysid.io.config import load_params
from sysid.io.nonlinear import estimator_from_params, plant_model_from_params, rls_from_params
from sysid.models.nonlinear import NonlinearModel

from support import REPO

TANK = {'Ts': 1.0, 'model.type': 'tank',
        'model.parameter_names': ['k_pump', 'k_valve', 'height'],
        'model.parameter_values': [0.01, 0.02, 1.0], 'noise.Q': [1e-7], 'noise.R': [1e-5]}


def test_shipped_tank_configs_build_models_and_filters() -> None:
    for family in ('tank', 'tanks2'):
        plant = plant_model_from_params(load_params(REPO / f'config/plant_{family}.yaml',
                                                    'plant'))
        assert isinstance(plant, NonlinearModel) and plant.family == family
        params = load_params(REPO / f'config/kalman_{family}.yaml', 'kalman')
        assert isinstance(estimator_from_params(params), ExtendedKalmanFilter)
        ukf = estimator_from_params({**params, 'mode': 'ukf'})
        assert isinstance(ukf, UnscentedKalmanFilter) and ukf.alpha == 1e-3


def test_modes_and_models_combine_as_documented() -> None:
    linear = load_params(REPO / 'config/kalman.yaml', 'kalman')
    assert isinstance(estimator_from_params({**linear, 'mode': 'ekf'}), ExtendedKalmanFilter)
    assert isinstance(estimator_from_params(linear), KalmanFilter)
    with pytest.raises(ConfigError, match='mode steady_state needs a linear model'):
        estimator_from_params({**TANK, 'mode': 'steady_state'})
    with pytest.raises(ConfigError, match='mode must be one of'):
        estimator_from_params({**TANK, 'mode': 'particle'})


def test_bad_nonlinear_parameters_name_the_key() -> None:
    with pytest.raises(ConfigError, match='same length'):
        plant_model_from_params({**TANK, 'model.parameter_values': [0.01]})
    with pytest.raises(ConfigError, match='model.entry_point is required'):
        plant_model_from_params({'Ts': 1.0, 'model.type': 'entry'})
    with pytest.raises(ConfigError, match="unknown parameter 'kv'"):
        plant_model_from_params({**TANK, 'model.parameter_names': ['k_pump', 'kv', 'height']})
    with pytest.raises(ConfigError, match='model.substeps'):
        plant_model_from_params({**TANK, 'model.substeps': 0})


def test_rls_from_params() -> None:
    rls = rls_from_params({'Ts': 0.1, 'delay': 3, 'forgetting': 0.98})
    assert rls.forgetting == 0.98 and rls.delay == 3 and rls.names == ('a1', 'b1')
    tracker = rls_from_params({'Ts': 0.1, 'method': 'kalman', 'order.na': 2})
    assert isinstance(tracker, KalmanParameterTracker) and tracker.names == ('a1', 'a2', 'b1')
    with pytest.raises(ConfigError, match='method must be one of'):
        rls_from_params({'Ts': 0.1, 'method': 'lms'})


def _model(T: float, rel_std: float) -> FirstOrder:
    return FirstOrder(T=T, K=2.0, dc_gain=2.0 * T, T_std=rel_std * T, K_std=rel_std * 2.0,
                      dc_gain_std=0.0, tau=0.0)


def test_adaptation_gate_criteria() -> None:
    gate = AdaptationGate(max_rel_std=0.05, min_interval=5.0, min_change=0.02, min_updates=100)
    assert gate.offer(_model(5.0, 0.01), updates=50, time=10.0) is None      # too early
    assert gate.offer(_model(5.0, 0.08), updates=200, time=10.0) is None     # not confident
    assert gate.offer(None, updates=200, time=10.0) is None                  # no model
    assert gate.offer(_model(5.0, 0.01), updates=200, time=10.0) is not None
    assert gate.offer(_model(8.0, 0.01), updates=250, time=12.0) is None     # rate limit
    assert gate.offer(_model(5.05, 0.01), updates=300, time=20.0) is None    # 1 %: no change
    sent = gate.offer(_model(8.0, 0.01), updates=300, time=20.0)
    assert sent is not None and gate.last is sent and math.isclose(sent.T, 8.0)
    with pytest.raises(ConfigError, match='adapt.max_rel_std'):
        AdaptationGate(max_rel_std=0.0)
    assert np.isfinite(sent.K)
