"""Model objects: the linear state-space model, the FOPDT model, transfer functions."""
from typing import TYPE_CHECKING

from sysid._lazy import lazy_getattr

if TYPE_CHECKING:
    from sysid.models.analysis import d2c, ModelSummary, pade_delay, split_delay, summarize
    from sysid.models.fopdt import first_order_plus_dead_time, fopdt_coefficients, simulate_fopdt
    from sysid.models.statespace import (
        LinearModel,
        noise_covariances,
        observability_matrix,
        observability_rank,
        require_observable,
    )
    from sysid.models.transfer import transfer_function_model

# Loaded on first use (sysid._lazy): importing one subpackage does not import all.
_EXPORTS = {
    'd2c': 'sysid.models.analysis',
    'first_order_plus_dead_time': 'sysid.models.fopdt',
    'fopdt_coefficients': 'sysid.models.fopdt',
    'LinearModel': 'sysid.models.statespace',
    'ModelSummary': 'sysid.models.analysis',
    'noise_covariances': 'sysid.models.statespace',
    'observability_matrix': 'sysid.models.statespace',
    'observability_rank': 'sysid.models.statespace',
    'pade_delay': 'sysid.models.analysis',
    'require_observable': 'sysid.models.statespace',
    'simulate_fopdt': 'sysid.models.fopdt',
    'split_delay': 'sysid.models.analysis',
    'summarize': 'sysid.models.analysis',
    'transfer_function_model': 'sysid.models.transfer',
}
__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())

__all__ = [
    'LinearModel',
    'ModelSummary',
    'd2c',
    'first_order_plus_dead_time',
    'fopdt_coefficients',
    'noise_covariances',
    'observability_matrix',
    'observability_rank',
    'pade_delay',
    'require_observable',
    'simulate_fopdt',
    'split_delay',
    'summarize',
    'transfer_function_model',
]
