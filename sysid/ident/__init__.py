"""
Identification: aligned IO data, least squares, FOPDT, polynomial and subspace models.

Also nonparametric estimates, preprocessing steps and validation (compare, residuals).
"""
from sysid.ident.compare import (
                                 compare_model,
                                 Comparison,
                                 estimate_initial_state,
                                 predict_k_step,
                                 residual_analysis,
                                 ResidualAnalysis,
)
from sysid.ident.data import align_io, IOData
from sysid.ident.euler import euler_fopdt_ls, EulerFit
from sysid.ident.fopdt import fit_fopdt, FOPDT_METHODS, FopdtFit
from sysid.ident.lsq import least_squares, LeastSquaresResult
from sysid.ident.noise import fopdt_noise_from_residuals
from sysid.ident.nonparametric import (
                                 etfe,
                                 FrequencyResponse,
                                 impulse_correlation,
                                 ImpulseResponse,
                                 welch_tf,
)
from sysid.ident.order_selection import arx_delay, OrderCandidate, OrderSelection, select_order
from sysid.ident.polymodel import POLYNOMIAL_STRUCTURES, PolynomialModel
from sysid.ident.polynomial import fit_armax, fit_arx, fit_bj, fit_oe, fit_polynomial
from sysid.ident.preprocess import (
                                 bandpass,
                                 clip_outliers,
                                 detrend,
                                 downsample,
                                 lowpass,
                                 prepare,
                                 Prepared,
                                 remove_delay,
                                 resample,
                                 split,
)
from sysid.ident.subspace import fit_subspace, SUBSPACE_METHODS, SubspaceModel
from sysid.ident.validation import input_correlation, nrmse_fit, whiteness_test, WhitenessResult

__all__ = [
    'Comparison',
    'EulerFit',
    'FOPDT_METHODS',
    'FopdtFit',
    'FrequencyResponse',
    'IOData',
    'ImpulseResponse',
    'LeastSquaresResult',
    'OrderCandidate',
    'OrderSelection',
    'POLYNOMIAL_STRUCTURES',
    'PolynomialModel',
    'Prepared',
    'ResidualAnalysis',
    'SUBSPACE_METHODS',
    'SubspaceModel',
    'WhitenessResult',
    'align_io',
    'arx_delay',
    'bandpass',
    'clip_outliers',
    'compare_model',
    'detrend',
    'downsample',
    'estimate_initial_state',
    'etfe',
    'euler_fopdt_ls',
    'fit_armax',
    'fit_arx',
    'fit_bj',
    'fit_fopdt',
    'fit_oe',
    'fit_polynomial',
    'fit_subspace',
    'fopdt_noise_from_residuals',
    'impulse_correlation',
    'input_correlation',
    'least_squares',
    'lowpass',
    'nrmse_fit',
    'predict_k_step',
    'prepare',
    'remove_delay',
    'resample',
    'residual_analysis',
    'select_order',
    'split',
    'welch_tf',
    'whiteness_test',
]
