"""
State estimators behind one contract, their offline runner, pairing and monitors.

The contract is :mod:`sysid.estimators.base`; :mod:`sysid.estimators.pairing` pairs the
u and y samples as they arrive, :mod:`sysid.estimators.monitor` watches a running filter.
"""
from typing import TYPE_CHECKING

from sysid._lazy import lazy_getattr

if TYPE_CHECKING:
    from sysid.estimators.base import Estimator, hold_missing_inputs, run_estimator, StepResult
    from sysid.estimators.evaluation import align_by_stamp, rmse
    from sysid.estimators.kalman import (
        KALMAN_MODES,
        KalmanFilter,
        KalmanRun,
        KalmanStep,
        run_kalman,
    )
    from sysid.estimators.luenberger import (
        LuenbergerObserver,
        ObserverRun,
        ObserverStep,
        run_observer,
    )
    from sysid.estimators.monitor import NisMonitor, RateMeter
    from sysid.estimators.pairing import (
        StampedSample,
        StampPairer,
        Timing,
    )
    from sysid.estimators.session import EstimationSession, run_stamped
    from sysid.estimators.stamped import StampedEstimator, StampedRun

# Loaded on first use (sysid._lazy): importing one subpackage does not import all.
_EXPORTS = {
    'run_stamped': 'sysid.estimators.session',
    'EstimationSession': 'sysid.estimators.session',
    'Timing': 'sysid.estimators.pairing',
    'StampedSample': 'sysid.estimators.pairing',
    'StampedRun': 'sysid.estimators.stamped',
    'StampedEstimator': 'sysid.estimators.stamped',
    'StampPairer': 'sysid.estimators.pairing',
    'align_by_stamp': 'sysid.estimators.evaluation',
    'Estimator': 'sysid.estimators.base',
    'hold_missing_inputs': 'sysid.estimators.base',
    'KALMAN_MODES': 'sysid.estimators.kalman',
    'KalmanFilter': 'sysid.estimators.kalman',
    'KalmanRun': 'sysid.estimators.kalman',
    'KalmanStep': 'sysid.estimators.kalman',
    'LuenbergerObserver': 'sysid.estimators.luenberger',
    'NisMonitor': 'sysid.estimators.monitor',
    'ObserverRun': 'sysid.estimators.luenberger',
    'ObserverStep': 'sysid.estimators.luenberger',
    'RateMeter': 'sysid.estimators.monitor',
    'rmse': 'sysid.estimators.evaluation',
    'run_estimator': 'sysid.estimators.base',
    'run_kalman': 'sysid.estimators.kalman',
    'run_observer': 'sysid.estimators.luenberger',
    'StepResult': 'sysid.estimators.base',
}
__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())

__all__ = [
    'EstimationSession',
    'Estimator',
    'KALMAN_MODES',
    'KalmanFilter',
    'KalmanRun',
    'KalmanStep',
    'LuenbergerObserver',
    'NisMonitor',
    'ObserverRun',
    'ObserverStep',
    'RateMeter',
    'StampPairer',
    'StampedEstimator',
    'StampedRun',
    'StampedSample',
    'StepResult',
    'Timing',
    'align_by_stamp',
    'hold_missing_inputs',
    'rmse',
    'run_estimator',
    'run_kalman',
    'run_observer',
    'run_stamped',
]
