"""
Parameters in and out: params files -> models, estimators, excitations; fits -> files.

Identified state-space models are written and read back by :mod:`sysid.io.modelfile`.
"""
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
        operating_point,
        poles_from_params,
    )
    from sysid.io.modelfile import IdentifiedModel, read_model_file, write_model_file
    from sysid.io.paramfile import write_fopdt_params

# Loaded on first use (sysid._lazy): importing one subpackage does not import all.
_EXPORTS = {
    'excitation_from_params': 'sysid.io.config',
    'flatten': 'sysid.io.config',
    'IdentifiedModel': 'sysid.io.modelfile',
    'initial_state': 'sysid.io.config',
    'kalman_from_params': 'sysid.io.config',
    'load_params': 'sysid.io.config',
    'model_from_params': 'sysid.io.config',
    'noise_from_params': 'sysid.io.config',
    'NoiseCovariances': 'sysid.io.config',
    'observer_from_params': 'sysid.io.config',
    'operating_point': 'sysid.io.config',
    'poles_from_params': 'sysid.io.config',
    'read_model_file': 'sysid.io.modelfile',
    'write_fopdt_params': 'sysid.io.paramfile',
    'write_model_file': 'sysid.io.modelfile',
}
__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())

__all__ = [
    'IdentifiedModel',
    'NoiseCovariances',
    'excitation_from_params',
    'flatten',
    'initial_state',
    'kalman_from_params',
    'load_params',
    'model_from_params',
    'noise_from_params',
    'observer_from_params',
    'operating_point',
    'poles_from_params',
    'read_model_file',
    'write_fopdt_params',
    'write_model_file',
]
