"""
Validation of identified models: fit figures, residual tests, simulation and prediction.

``measures`` holds the figures and tests on plain arrays (NRMSE fit, whiteness, input
correlation), which the FOPDT, grey-box and order-selection code use; ``compare`` runs a
:class:`~sysid.ident.identified_model.IdentifiedModel` on a record (free run from an
estimated initial state, k-step prediction, residual analysis). The FOPDT acceptance rule
stays with the FOPDT family (:mod:`sysid.ident.fopdt.acceptance`): it reads FOPDT fields.
Public names are re-exported by :mod:`sysid.ident`.
"""
