"""Estimator design: Kalman gains, observer pole patterns and pole placement."""
from typing import TYPE_CHECKING

from sysid._lazy import lazy_getattr

if TYPE_CHECKING:
    from sysid.design.kalman_gains import continuous_kalman_gain, filter_gain, predictor_gain
    from sysid.design.placement import gain_from_polynomial, luenberger_gain
    from sysid.design.poles import (
        butterworth_poles,
        butterworth_polynomial,
        discrete_poles,
        OBSERVER_DESIGNS,
        observer_poles,
    )

# Loaded on first use (sysid._lazy): importing one subpackage does not import all.
_EXPORTS = {
    'butterworth_poles': 'sysid.design.poles',
    'butterworth_polynomial': 'sysid.design.poles',
    'continuous_kalman_gain': 'sysid.design.kalman_gains',
    'discrete_poles': 'sysid.design.poles',
    'filter_gain': 'sysid.design.kalman_gains',
    'gain_from_polynomial': 'sysid.design.placement',
    'luenberger_gain': 'sysid.design.placement',
    'OBSERVER_DESIGNS': 'sysid.design.poles',
    'observer_poles': 'sysid.design.poles',
    'predictor_gain': 'sysid.design.kalman_gains',
}
__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())

__all__ = [
    'OBSERVER_DESIGNS',
    'butterworth_poles',
    'butterworth_polynomial',
    'continuous_kalman_gain',
    'discrete_poles',
    'filter_gain',
    'gain_from_polynomial',
    'luenberger_gain',
    'observer_poles',
    'predictor_gain',
]
