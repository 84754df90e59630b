"""Parameters in and out: params files -> models, estimators, excitations; fits -> files."""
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
                             poles_from_params,
                             timing_from_params,
)
from sysid.io.paramfile import write_fopdt_params

__all__ = ['NoiseCovariances', 'continuous_model_from_params', 'excitation_from_params',
           'flatten', 'initial_state', 'kalman_from_params', 'load_params', 'model_from_params',
           'noise_from_params', 'observer_from_params', 'poles_from_params',
           'timing_from_params', 'write_fopdt_params']
