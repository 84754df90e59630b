"""Model objects: the linear state-space model, the FOPDT model, transfer functions."""
from typing import TYPE_CHECKING

from sysid._lazy import lazy_getattr

if TYPE_CHECKING:
    from sysid.models.fopdt import first_order_plus_dead_time, fopdt_coefficients, simulate_fopdt
    from sysid.models.statespace import (
                                         LinearModel,
                                         noise_covariances,
                                         observability_rank,
                                         require_observable,
    )
    from sysid.models.transfer import transfer_function_model

# Loaded on first use (sysid._lazy): importing one subpackage does not import all.
_EXPORTS = {
    'first_order_plus_dead_time': 'sysid.models.fopdt',
    'fopdt_coefficients': 'sysid.models.fopdt',
    'LinearModel': 'sysid.models.statespace',
    'noise_covariances': 'sysid.models.statespace',
    'observability_rank': 'sysid.models.statespace',
    'require_observable': 'sysid.models.statespace',
    'simulate_fopdt': 'sysid.models.fopdt',
    'transfer_function_model': 'sysid.models.transfer',
}
__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())

__all__ = [
    'LinearModel',
    'first_order_plus_dead_time',
    'fopdt_coefficients',
    'noise_covariances',
    'observability_rank',
    'require_observable',
    'simulate_fopdt',
    'transfer_function_model',
]
