"""Identification: aligned IO data, least squares, the FOPDT fit, noise and validation."""
from sysid.ident.data import align_io, IOData
from sysid.ident.euler import euler_fopdt_ls, EulerFit
from sysid.ident.fopdt import fit_fopdt, FOPDT_METHODS, FopdtFit
from sysid.ident.lsq import least_squares, LeastSquaresResult
from sysid.ident.noise import fopdt_noise_from_residuals
from sysid.ident.validation import input_correlation, nrmse_fit, whiteness_test, WhitenessResult

__all__ = ['EulerFit', 'FOPDT_METHODS', 'FopdtFit', 'IOData', 'LeastSquaresResult',
           'WhitenessResult', 'align_io', 'euler_fopdt_ls', 'fit_fopdt',
           'fopdt_noise_from_residuals', 'input_correlation', 'least_squares', 'nrmse_fit',
           'whiteness_test']
