"""
Nonlinear models, EKF and UKF, grey-box fitting and recursive identification.

Temporary home until the layout of issue 6 lands; the modules then move to
``sysid/models/nonlinear.py``, ``sysid/estimators/{ekf,ukf,rls}.py`` and
``sysid/ident/greybox.py``.
"""
