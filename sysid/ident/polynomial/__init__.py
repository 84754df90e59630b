"""
The polynomial family: ARX, ARMAX, output error (OE) and Box-Jenkins (BJ) models.

``model`` holds :class:`~sysid.ident.polynomial.model.PolynomialModel` (the structure, its
simulation and state-space form), ``fit`` the fits. The ARX regressors stay beside it in
:mod:`sysid.ident.arx` (the FOPDT delay search uses them too), and
:mod:`sysid.ident.order_selection` beside it because it selects subspace orders as well.
Public names are re-exported by :mod:`sysid.ident`.
"""
