"""
Parameters in and out: params files -> models, estimators, excitations; fits -> files.

Identified state-space models are written and read back by :mod:`sysid.io.modelfile`.
"""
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
from sysid.io.modelfile import IdentifiedModel, read_model_file, write_model_file
from sysid.io.paramfile import write_fopdt_params

__all__ = ['IdentifiedModel', 'NoiseCovariances', 'continuous_model_from_params',
           'excitation_from_params', 'flatten', 'initial_state', 'kalman_from_params',
           'load_params', 'model_from_params', 'noise_from_params', 'observer_from_params',
           'operating_point', 'poles_from_params', 'read_model_file', 'timing_from_params',
           'write_fopdt_params', 'write_model_file']
