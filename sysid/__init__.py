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
from sysid.kalman import (KalmanFilter, KalmanRun, KalmanStep, continuous_kalman_gain, filter_gain,
                          predictor_gain, run_kalman)
from sysid.lsq import EulerFit, LeastSquaresResult, euler_fopdt_ls, least_squares
from sysid.models import (LinearModel, first_order_plus_dead_time, fopdt_coefficients,
                          transfer_function_model)
from sysid.observers import (LuenbergerObserver, ObserverRun, ObserverStep, butterworth_poles,
                             butterworth_polynomial, discrete_poles, gain_from_polynomial,
                             luenberger_gain, observer_poles, run_observer)
from sysid.simulate import PlantSimulator, SimulationResult, simulate

__all__ = [
    'BagError',
    'BagInfo',
    'BagWriter',
    'ConfigError',
    'DimensionError',
    'EulerFit',
    'Excitation',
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
    'bag_info',
    'butterworth_poles',
    'butterworth_polynomial',
    'continuous_kalman_gain',
    'discrete_poles',
    'euler_fopdt_ls',
    'filter_gain',
    'first_order_plus_dead_time',
    'fopdt_coefficients',
    'gain_from_polynomial',
    'least_squares',
    'luenberger_gain',
    'make_excitation',
    'observer_poles',
    'parse_topic_spec',
    'predictor_gain',
    'read_raw_messages',
    'read_signal',
    'run_kalman',
    'run_observer',
    'simulate',
    'transfer_function_model',
    'write_joint_state_bag',
]
