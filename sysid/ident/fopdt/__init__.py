"""
The first-order-plus-dead-time family: :func:`sysid.ident.fopdt.fit.fit_fopdt` and its parts.

``fit`` (the entry point and :class:`~sysid.ident.fopdt.fit.FopdtFit`), ``methods`` (Euler
least squares and output error), ``euler`` (the course's least squares at a given delay),
``output_error`` (the output error's Jacobian and compressed problem), ``noise`` (Q and R from
the residuals), ``uncertainty`` (covariances and 95 % intervals) and ``acceptance`` (whether
a fit may be used). They hold only FOPDT code: the ARX regressors and delay costs the delay
search uses are shared with the polynomial family, so they stay beside it in
:mod:`sysid.ident.arx`. Public names are re-exported by :mod:`sysid.ident`.
"""
