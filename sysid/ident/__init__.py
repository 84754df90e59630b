"""Identification: aligned IO data, least squares, the FOPDT fit, noise and validation."""
from typing import TYPE_CHECKING

from sysid._lazy import lazy_getattr

if TYPE_CHECKING:
    from sysid.ident.data import align_io, IOData
    from sysid.ident.euler import euler_fopdt_ls, EulerFit
    from sysid.ident.fopdt import fit_fopdt, FOPDT_METHODS, FopdtFit
    from sysid.ident.lsq import least_squares, LeastSquaresResult
    from sysid.ident.noise import fopdt_noise_from_residuals
    from sysid.ident.validation import (
        input_correlation,
        nrmse_fit,
        whiteness_test,
        WhitenessResult,
    )

# Loaded on first use (sysid._lazy): importing one subpackage does not import all.
_EXPORTS = {
    'align_io': 'sysid.ident.data',
    'euler_fopdt_ls': 'sysid.ident.euler',
    'EulerFit': 'sysid.ident.euler',
    'fit_fopdt': 'sysid.ident.fopdt',
    'FOPDT_METHODS': 'sysid.ident.fopdt',
    'fopdt_noise_from_residuals': 'sysid.ident.noise',
    'FopdtFit': 'sysid.ident.fopdt',
    'input_correlation': 'sysid.ident.validation',
    'IOData': 'sysid.ident.data',
    'least_squares': 'sysid.ident.lsq',
    'LeastSquaresResult': 'sysid.ident.lsq',
    'nrmse_fit': 'sysid.ident.validation',
    'whiteness_test': 'sysid.ident.validation',
    'WhitenessResult': 'sysid.ident.validation',
}
__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())

__all__ = ['EulerFit', 'FOPDT_METHODS', 'FopdtFit', 'IOData', 'LeastSquaresResult',
           'WhitenessResult', 'align_io', 'euler_fopdt_ls', 'fit_fopdt',
           'fopdt_noise_from_residuals', 'input_correlation', 'least_squares', 'nrmse_fit',
           'whiteness_test']
