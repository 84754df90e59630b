"""
The identification toolbox: polynomial, subspace and nonparametric models and more.

Excitation design lives in :mod:`sysid.excitation`; here are preprocessing, validation
and model analysis besides the model families.

These modules move to ``sysid/ident/`` when the package layout of issue 6 lands; their
public names are re-exported from :mod:`sysid` so that ``from sysid import fit_arx``
keeps working across the move.
"""
