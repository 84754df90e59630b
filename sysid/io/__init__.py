"""
Parameters in and out: params files -> models, estimators, excitations; fits -> files.

Identified state-space models are written and read back by :mod:`sysid.io.modelfile`.
"""
from typing import TYPE_CHECKING

from sysid._lazy import lazy_getattr

if TYPE_CHECKING:
    from sysid.io.config import (
        continuous_model_from_params,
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
        timing_from_params,
    )
    from sysid.io.excitation_file import PlayedFile, read_excitation_csv
    from sysid.io.modelfile import IdentifiedModel, read_model_file, write_model_file
    from sysid.io.paramfile import write_fopdt_params

# Loaded on first use (sysid._lazy): importing one subpackage does not import all.
_EXPORTS = {
    'timing_from_params': 'sysid.io.config',
    'continuous_model_from_params': 'sysid.io.config',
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
    'PlayedFile': 'sysid.io.excitation_file',
    'read_excitation_csv': 'sysid.io.excitation_file',
    'read_model_file': 'sysid.io.modelfile',
    'write_fopdt_params': 'sysid.io.paramfile',
    'write_model_file': 'sysid.io.modelfile',
}
__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())

__all__ = [
    'IdentifiedModel',
    'NoiseCovariances',
    'PlayedFile',
    'continuous_model_from_params',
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
    'read_excitation_csv',
    'read_model_file',
    'timing_from_params',
    'write_fopdt_params',
    'write_model_file',
]
