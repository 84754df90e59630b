"""
The identification toolbox: polynomial, subspace and nonparametric models, excitation
design, preprocessing, validation and model analysis.

These modules move to ``sysid/ident/`` when the package layout of issue 6 lands; their
public names are re-exported from :mod:`sysid` so that ``from sysid import fit_arx``
keeps working across the move.
"""
