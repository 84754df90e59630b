"""Model objects: the linear state-space model, the FOPDT model, transfer functions."""
from sysid.models.analysis import d2c, ModelSummary, pade_delay, split_delay, summarize
from sysid.models.fopdt import first_order_plus_dead_time, fopdt_coefficients, simulate_fopdt
from sysid.models.statespace import (
                                     LinearModel,
                                     noise_covariances,
                                     observability_rank,
                                     require_observable,
)
from sysid.models.transfer import transfer_function_model

__all__ = [
    'LinearModel',
    'ModelSummary',
    'd2c',
    'first_order_plus_dead_time',
    'fopdt_coefficients',
    'noise_covariances',
    'observability_rank',
    'pade_delay',
    'require_observable',
    'simulate_fopdt',
    'split_delay',
    'summarize',
    'transfer_function_model',
]
