"""Pictures drawn with matplotlib's Agg canvas (no pyplot, no screen needed)."""
from sysid.plots.estimates import plot_estimates
from sysid.plots.fopdt import plot_fopdt_fit

__all__ = ['plot_estimates', 'plot_fopdt_fit']
