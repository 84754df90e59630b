"""Models given as transfer functions, converted to state space by python-control."""
from __future__ import annotations

from typing import Sequence

import control

from sysid.errors import ConfigError
from sysid.models.statespace import LinearModel

__all__ = ['transfer_function_model']


def transfer_function_model(num: Sequence[float], den: Sequence[float],
                            dt: float | None = None) -> LinearModel:
    """Single-input single-output model from transfer-function coefficients (descending)."""
    if len(den) == 0 or den[0] == 0:
        raise ConfigError(f'den must start with a non-zero coefficient; got {list(den)!r}')
    if len(num) > len(den):
        raise ConfigError('num must not have a higher degree than den (improper transfer '
                          'function)')
    sys = control.tf2ss(control.tf(list(num), list(den), 0 if dt is None else dt))
    return LinearModel.from_matrices(sys.A, sys.B, sys.C, sys.D, dt=dt)
