"""
Identification: aligned IO data, least squares, FOPDT, polynomial and subspace models.

Also nonparametric estimates, preprocessing steps and validation (compare, residuals).
"""
from typing import TYPE_CHECKING

from sysid._lazy import lazy_getattr

if TYPE_CHECKING:
    from sysid.ident.data import align_io, IOData
    from sysid.ident.fopdt.euler import euler_fopdt_ls, EulerFit
    from sysid.ident.fopdt.fit import fit_fopdt, FOPDT_METHODS, FopdtFit
    from sysid.ident.fopdt.noise import fopdt_noise_from_residuals
    from sysid.ident.lsq import least_squares, LeastSquaresResult
    from sysid.ident.mimo import (
        align_mimo,
        fit_subspace_mimo,
        MimoData,
        MimoFit,
        OutputScore,
        score_outputs,
    )
    from sysid.ident.nonparametric import (
        etfe,
        FrequencyResponse,
        impulse_correlation,
        ImpulseResponse,
        welch_tf,
    )
    from sysid.ident.order_selection import arx_delay, OrderCandidate, OrderSelection, select_order
    from sysid.ident.polynomial.fit import fit_armax, fit_arx, fit_bj, fit_oe, fit_polynomial
    from sysid.ident.polynomial.model import POLYNOMIAL_STRUCTURES, PolynomialModel
    from sysid.ident.preprocess import (
        bandpass,
        clip_outliers,
        detrend,
        downsample,
        lowpass,
        normalize,
        prepare,
        Prepared,
        remove_delay,
        resample,
        split,
    )
    from sysid.ident.subspace.fit import fit_subspace, SUBSPACE_METHODS
    from sysid.ident.subspace.model import SubspaceModel
    from sysid.ident.validation.compare import (
        compare_model,
        Comparison,
        estimate_initial_state,
        predict_k_step,
        residual_analysis,
        ResidualAnalysis,
    )
    from sysid.ident.validation.measures import (
        input_correlation,
        nrmse_fit,
        whiteness_test,
        WhitenessResult,
    )

# Loaded on first use (sysid._lazy): importing one subpackage does not import all.
_EXPORTS = {
    'align_io': 'sysid.ident.data',
    'arx_delay': 'sysid.ident.order_selection',
    'bandpass': 'sysid.ident.preprocess',
    'clip_outliers': 'sysid.ident.preprocess',
    'compare_model': 'sysid.ident.validation.compare',
    'Comparison': 'sysid.ident.validation.compare',
    'detrend': 'sysid.ident.preprocess',
    'downsample': 'sysid.ident.preprocess',
    'estimate_initial_state': 'sysid.ident.validation.compare',
    'etfe': 'sysid.ident.nonparametric',
    'euler_fopdt_ls': 'sysid.ident.fopdt.euler',
    'EulerFit': 'sysid.ident.fopdt.euler',
    'fit_armax': 'sysid.ident.polynomial.fit',
    'fit_arx': 'sysid.ident.polynomial.fit',
    'fit_bj': 'sysid.ident.polynomial.fit',
    'fit_fopdt': 'sysid.ident.fopdt.fit',
    'fit_oe': 'sysid.ident.polynomial.fit',
    'fit_polynomial': 'sysid.ident.polynomial.fit',
    'fit_subspace': 'sysid.ident.subspace.fit',
    'FOPDT_METHODS': 'sysid.ident.fopdt.fit',
    'fopdt_noise_from_residuals': 'sysid.ident.fopdt.noise',
    'FopdtFit': 'sysid.ident.fopdt.fit',
    'FrequencyResponse': 'sysid.ident.nonparametric',
    'impulse_correlation': 'sysid.ident.nonparametric',
    'ImpulseResponse': 'sysid.ident.nonparametric',
    'input_correlation': 'sysid.ident.validation.measures',
    'IOData': 'sysid.ident.data',
    'least_squares': 'sysid.ident.lsq',
    'LeastSquaresResult': 'sysid.ident.lsq',
    'lowpass': 'sysid.ident.preprocess',
    'MimoData': 'sysid.ident.mimo',
    'MimoFit': 'sysid.ident.mimo',
    'align_mimo': 'sysid.ident.mimo',
    'fit_subspace_mimo': 'sysid.ident.mimo',
    'OutputScore': 'sysid.ident.mimo',
    'score_outputs': 'sysid.ident.mimo',
    'normalize': 'sysid.ident.preprocess',
    'nrmse_fit': 'sysid.ident.validation.measures',
    'OrderCandidate': 'sysid.ident.order_selection',
    'OrderSelection': 'sysid.ident.order_selection',
    'POLYNOMIAL_STRUCTURES': 'sysid.ident.polynomial.model',
    'PolynomialModel': 'sysid.ident.polynomial.model',
    'predict_k_step': 'sysid.ident.validation.compare',
    'prepare': 'sysid.ident.preprocess',
    'Prepared': 'sysid.ident.preprocess',
    'remove_delay': 'sysid.ident.preprocess',
    'resample': 'sysid.ident.preprocess',
    'residual_analysis': 'sysid.ident.validation.compare',
    'ResidualAnalysis': 'sysid.ident.validation.compare',
    'select_order': 'sysid.ident.order_selection',
    'split': 'sysid.ident.preprocess',
    'SUBSPACE_METHODS': 'sysid.ident.subspace.fit',
    'SubspaceModel': 'sysid.ident.subspace.model',
    'welch_tf': 'sysid.ident.nonparametric',
    'whiteness_test': 'sysid.ident.validation.measures',
    'WhitenessResult': 'sysid.ident.validation.measures',
}
__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())

__all__ = [
    'Comparison',
    'EulerFit',
    'FOPDT_METHODS',
    'FopdtFit',
    'FrequencyResponse',
    'IOData',
    'ImpulseResponse',
    'LeastSquaresResult',
    'MimoData',
    'MimoFit',
    'OrderCandidate',
    'OrderSelection',
    'OutputScore',
    'POLYNOMIAL_STRUCTURES',
    'PolynomialModel',
    'Prepared',
    'ResidualAnalysis',
    'SUBSPACE_METHODS',
    'SubspaceModel',
    'WhitenessResult',
    'align_io',
    'align_mimo',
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
    'fit_subspace_mimo',
    'fopdt_noise_from_residuals',
    'impulse_correlation',
    'input_correlation',
    'least_squares',
    'lowpass',
    'normalize',
    'nrmse_fit',
    'predict_k_step',
    'prepare',
    'remove_delay',
    'resample',
    'residual_analysis',
    'score_outputs',
    'select_order',
    'split',
    'welch_tf',
    'whiteness_test',
]
