"""
The identified linear model that validation, MIMO scoring and the model files share.

:func:`sysid.io.modelfile.read_model_file` reads one from a params file and
:func:`sysid.ident.mimo.with_delay` makes one from a fit. It lives here, below ``io``,
so that ``ident`` uses it without importing the file layer.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sysid.models.statespace import LinearModel

__all__ = ['IdentifiedModel']

Array = NDArray[np.float64]


@dataclass(frozen=True)
class IdentifiedModel:
    """
    An identified linear model with what validation needs: noise, operating point, K.

    Attributes
    ----------
    model : LinearModel
        Discrete model (deviation coordinates).
    Q, R : ndarray
        Noise covariances (of the kalman section, when read from a file).
    u0, y0 : ndarray
        Operating point (m,), (p,).
    K : (n, p) ndarray
        Innovation (one-step predictor) gain: the ``sysid`` section's, else the steady-state
        Kalman predictor gain of (Q, R).
    info : dict
        The rest of the ``sysid`` section (structure, orders, ...), flat.
    path : str
        Where it was read from (a label such as 'fit' when it was not).

    """

    model: LinearModel
    Q: Array
    R: Array
    u0: Array
    y0: Array
    K: Array
    info: dict[str, Any]
    path: str

    @property
    def name(self) -> str:
        """Label for tables: the structure if recorded, else the file name."""
        return str(self.info.get('label') or Path(self.path).name)
