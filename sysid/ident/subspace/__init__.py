"""
The subspace family: N4SID, MOESP and CVA identification of innovation-form models.

``fit`` holds :func:`~sysid.ident.subspace.fit.fit_subspace` (the LQ-reduced Hankel data,
the weightings, the order from the singular values), ``model`` the identified
:class:`~sysid.ident.subspace.model.SubspaceModel` and
:func:`~sysid.ident.subspace.model.filter_state_space`, the
simulation that validation uses for every linear model. The several-output workflow from
recorded signals (:mod:`sysid.ident.mimo`) stays beside the families: it aligns signals
and scores outputs with :mod:`sysid.ident.validation.compare`, which itself simulates with
``model``. Public names are re-exported by :mod:`sysid.ident`.
"""
