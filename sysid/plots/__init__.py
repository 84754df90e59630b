"""Pictures drawn with matplotlib's Agg canvas (no pyplot, no screen needed)."""
from typing import TYPE_CHECKING

from sysid._lazy import lazy_getattr

if TYPE_CHECKING:
    from sysid.plots.estimates import plot_estimates
    from sysid.plots.fopdt import plot_fopdt_fit
    from sysid.plots.fusion import plot_fused

# Loaded on first use (sysid._lazy): importing one subpackage does not import all.
_EXPORTS = {
    'plot_estimates': 'sysid.plots.estimates',
    'plot_fopdt_fit': 'sysid.plots.fopdt',
    'plot_fused': 'sysid.plots.fusion',
}
__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())

__all__ = [
    'plot_estimates',
    'plot_fopdt_fit',
    'plot_fused',
]
