"""Parameters in and out: params files -> models, estimators, excitations; fits -> files."""
from typing import TYPE_CHECKING

from sysid._lazy import lazy_getattr

if TYPE_CHECKING:
    from sysid.io.config import (
                                 excitation_from_params,
                                 flatten,
                                 initial_state,
                                 kalman_from_params,
                                 load_params,
                                 model_from_params,
                                 noise_from_params,
                                 NoiseCovariances,
                                 observer_from_params,
                                 poles_from_params,
    )
    from sysid.io.paramfile import write_fopdt_params

# Loaded on first use (sysid._lazy): importing one subpackage does not import all.
_EXPORTS = {
    'excitation_from_params': 'sysid.io.config',
    'flatten': 'sysid.io.config',
    'initial_state': 'sysid.io.config',
    'kalman_from_params': 'sysid.io.config',
    'load_params': 'sysid.io.config',
    'model_from_params': 'sysid.io.config',
    'noise_from_params': 'sysid.io.config',
    'NoiseCovariances': 'sysid.io.config',
    'observer_from_params': 'sysid.io.config',
    'poles_from_params': 'sysid.io.config',
    'write_fopdt_params': 'sysid.io.paramfile',
}
__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())

__all__ = ['NoiseCovariances', 'excitation_from_params', 'flatten', 'initial_state',
           'kalman_from_params', 'load_params', 'model_from_params', 'noise_from_params',
           'observer_from_params', 'poles_from_params', 'write_fopdt_params']
