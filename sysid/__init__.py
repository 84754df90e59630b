"""
sysid: ROS-free state estimation and system identification for small linear plants.

Array convention: time-major, ``(N, n)`` for N samples of n signals; matrices follow
python-control (``A`` is n x n, ``B`` n x m, ``C`` p x n). Times are float seconds;
bag timestamps (integer nanoseconds) are converted once, in :mod:`sysid.bagio`.
Nothing here imports rclpy: every number a node publishes comes from these functions.
"""
from sysid.errors import BagError, ConfigError, DimensionError, IdentificationError, SysidError
from sysid.models import (LinearModel, first_order_plus_dead_time, fopdt_coefficients,
                          transfer_function_model)

__all__ = [
    'BagError',
    'ConfigError',
    'DimensionError',
    'IdentificationError',
    'LinearModel',
    'SysidError',
    'first_order_plus_dead_time',
    'fopdt_coefficients',
    'transfer_function_model',
]
