"""model.u0 / model.y0: read from the params, checked, and defaulting to zeros."""
from __future__ import annotations

import numpy as np
import pytest

from sysid.errors import ConfigError
from sysid.io.config import model_from_params, operating_point

PARAMS = {'Ts': 0.1, 'model.type': 'state_space', 'model.continuous': False,
          'model.A': [0.9], 'model.B': [0.1], 'model.C': [1.0]}


def test_defaults_and_values() -> None:
    model = model_from_params(PARAMS)
    u0, y0 = operating_point(PARAMS, model)
    np.testing.assert_array_equal(u0, [0.0])
    np.testing.assert_array_equal(y0, [0.0])
    u0, y0 = operating_point({**PARAMS, 'model.u0': [5.0], 'model.y0': [2.5]}, model)
    assert (u0[0], y0[0]) == (5.0, 2.5)


def test_wrong_size_is_refused() -> None:
    model = model_from_params(PARAMS)
    with pytest.raises(ConfigError, match=r'model.y0 must have 1 entries, one per output; got 2'):
        operating_point({**PARAMS, 'model.y0': [1.0, 2.0]}, model)
