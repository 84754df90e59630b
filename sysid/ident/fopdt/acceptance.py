"""
Whether an identified FOPDT model may be used: significance and validation fit.

A model is refused for a params file (``sysid fit --out``) when

- T or K is not significant: its 95 % interval contains 0 (the data cannot tell the
  parameter from nothing: an output unrelated to the input gives this), or
- the validation fit is not better than the mean: NRMSE <= 0 % (the model predicts the
  held-out output no better than its constant mean; the estimation part's fit when there
  is no validation part).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sysid.ident.fopdt.fit import FopdtFit

__all__ = ['model_problems']


def model_problems(fit: FopdtFit) -> list[str]:
    """
    Return one line per reason the model should not be used; empty if it may be.

    Parameters
    ----------
    fit : FopdtFit
        Result of :func:`sysid.ident.fopdt.fit.fit_fopdt`.

    Returns
    -------
    list of str
        The rules of the module docstring that the fit breaks, with its figures.

    """
    problems = []
    for key in ('T', 'K'):
        low, high = fit.ci[key]
        if low <= 0.0 <= high:
            problems.append(f'{key} = {getattr(fit, key):.4g} is not significant: its 95 % '
                            f'interval [{low:.4g}, {high:.4g}] contains 0')
    which, nrmse = ('validation', fit.nrmse_validation) if fit.nrmse_validation is not None \
        else ('estimation', fit.nrmse_estimation)
    if not nrmse > 0.0:
        problems.append(f'the {which} fit (NRMSE {nrmse:.2f} %) is not better than the mean '
                        'of the output (0 %)')
    return problems
