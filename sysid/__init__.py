"""
sysid: ROS-free state estimation and system identification for small linear plants.

Array convention: time-major, ``(N, n)`` for N samples of n signals; matrices follow
python-control (``A`` is n x n, ``B`` n x m, ``C`` p x n). Times are float seconds;
bag timestamps (integer nanoseconds) are converted once, in :mod:`sysid.bagio`.
Nothing here imports rclpy: every number a node publishes comes from these functions.
"""
from sysid.bagio import (BagInfo, BagWriter, RawMessage, Signal, TopicInfo, bag_info,
                          parse_topic_spec, read_raw_messages, read_signal,
                          write_joint_state_bag)
from sysid.errors import BagError, ConfigError, DimensionError, IdentificationError, SysidError
from sysid.excitation import Excitation, make_excitation
from sysid.ident import (FopdtFit, IOData, align_io, fit_fopdt, fopdt_noise_from_residuals,
                         simulate_fopdt)
from sysid.kalman import (KalmanFilter, KalmanRun, KalmanStep, continuous_kalman_gain, filter_gain,
                          predictor_gain, run_kalman)
from sysid.lsq import EulerFit, LeastSquaresResult, euler_fopdt_ls, least_squares
from sysid.models import (LinearModel, first_order_plus_dead_time, fopdt_coefficients,
                          transfer_function_model)
from sysid.observers import (LuenbergerObserver, ObserverRun, ObserverStep, butterworth_poles,
                             butterworth_polynomial, discrete_poles, gain_from_polynomial,
                             luenberger_gain, observer_poles, run_observer)
from sysid.paramfile import write_fopdt_params
from sysid.simulate import PlantSimulator, SimulationResult, simulate
from sysid.validation import WhitenessResult, input_correlation, nrmse_fit, whiteness_test

__all__ = [
    'BagError',
    'BagInfo',
    'BagWriter',
    'ConfigError',
    'DimensionError',
    'EulerFit',
    'Excitation',
    'FopdtFit',
    'IOData',
    'IdentificationError',
    'KalmanFilter',
    'KalmanRun',
    'KalmanStep',
    'LeastSquaresResult',
    'LinearModel',
    'LuenbergerObserver',
    'ObserverRun',
    'ObserverStep',
    'PlantSimulator',
    'RawMessage',
    'Signal',
    'SimulationResult',
    'SysidError',
    'TopicInfo',
    'WhitenessResult',
    'align_io',
    'bag_info',
    'butterworth_poles',
    'butterworth_polynomial',
    'continuous_kalman_gain',
    'discrete_poles',
    'euler_fopdt_ls',
    'filter_gain',
    'first_order_plus_dead_time',
    'fit_fopdt',
    'fopdt_coefficients',
    'fopdt_noise_from_residuals',
    'gain_from_polynomial',
    'input_correlation',
    'least_squares',
    'luenberger_gain',
    'make_excitation',
    'nrmse_fit',
    'observer_poles',
    'parse_topic_spec',
    'predictor_gain',
    'read_raw_messages',
    'read_signal',
    'run_kalman',
    'run_observer',
    'simulate',
    'simulate_fopdt',
    'transfer_function_model',
    'whiteness_test',
    'write_fopdt_params',
    'write_joint_state_bag',
]
