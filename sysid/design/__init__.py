"""Estimator design: Kalman gains, observer pole patterns and pole placement."""
from sysid.design.kalman_gains import continuous_kalman_gain, filter_gain, predictor_gain
from sysid.design.placement import gain_from_polynomial, luenberger_gain
from sysid.design.poles import (
                                butterworth_poles,
                                butterworth_polynomial,
                                discrete_poles,
                                OBSERVER_DESIGNS,
                                observer_poles,
)

__all__ = ['OBSERVER_DESIGNS', 'butterworth_poles', 'butterworth_polynomial',
           'continuous_kalman_gain', 'discrete_poles', 'filter_gain', 'gain_from_polynomial',
           'luenberger_gain', 'observer_poles', 'predictor_gain']
