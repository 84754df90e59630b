"""
State estimators behind one contract, their offline runner, pairing and monitors.

The contract is :mod:`sysid.estimators.base`; :mod:`sysid.estimators.pairing` pairs the
u and y samples as they arrive (by real stamps: StampPairer, run_stamped),
:mod:`sysid.estimators.monitor` watches a running filter.
"""
from sysid.estimators.base import Estimator, run_estimator, StepResult
from sysid.estimators.evaluation import align_by_stamp, rmse
from sysid.estimators.kalman import KALMAN_MODES, KalmanFilter, KalmanRun, KalmanStep, run_kalman
from sysid.estimators.luenberger import LuenbergerObserver, ObserverRun, ObserverStep, run_observer
from sysid.estimators.monitor import NisMonitor, RateMeter
from sysid.estimators.pairing import (
                                      hold_missing_inputs,
                                      PairedSample,
                                      run_stamped,
                                      SamplePairer,
                                      StampedEstimator,
                                      StampedRun,
                                      StampedSample,
                                      StampPairer,
                                      Timing,
)

__all__ = ['Estimator', 'KALMAN_MODES', 'KalmanFilter', 'KalmanRun', 'KalmanStep',
           'LuenbergerObserver', 'NisMonitor', 'ObserverRun', 'ObserverStep', 'PairedSample',
           'RateMeter', 'SamplePairer', 'StampPairer', 'StampedEstimator', 'StampedRun',
           'StampedSample', 'StepResult', 'Timing', 'align_by_stamp', 'hold_missing_inputs',
           'rmse', 'run_estimator', 'run_kalman', 'run_observer', 'run_stamped']
