"""Shape and value checks with messages that name the offending argument."""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sysid.errors import ConfigError, DimensionError

__all__ = ['all_finite', 'as_count', 'as_matrix', 'as_nonnegative', 'as_number',
           'as_positive', 'as_time_series', 'as_vector',
           'check_finite', 'check_pd', 'check_psd', 'check_shape', 'initial_covariance',
           'initial_state']

Array = NDArray[np.float64]

#: Up to this size a vector is checked in Python: a node checks a few values per message,
#: where each numpy reduction costs about 2 us and the Python sum a tenth of that.
_SMALL = 64


def all_finite(value: Array) -> bool:
    """
    Whether every entry of ``value`` is finite.

    A small array is summed in Python first: a NaN or inf carries through the sum, so a
    finite sum means finite entries; only a sum that is not finite (which finite entries
    give when they overflow) is decided by numpy.

    """
    if value.size <= _SMALL and math.isfinite(sum(value.ravel().tolist())):
        return True
    return bool(np.isfinite(value).all())


def within(value: Array, limit: float) -> bool:
    """
    Whether every entry of ``value`` is finite and at most ``limit`` in magnitude.

    As :func:`all_finite`: a small array whose sum of magnitudes is within the limit
    passes without numpy; any other is decided entry by entry.

    """
    if value.size <= _SMALL and sum(map(abs, value.ravel().tolist())) <= limit:
        return True
    return bool(value.size == 0 or float(np.abs(value).max()) <= limit)


def as_number(name: str, value: Any) -> float:
    """Return value as a finite float; ConfigError naming ``name`` otherwise."""
    if isinstance(value, bool):
        raise ConfigError(f'{name} must be a number; got {value!r}')
    try:
        number = float(value)
    except (TypeError, ValueError) as err:
        raise ConfigError(f'{name} must be a number; got {value!r}') from err
    except OverflowError as err:  # an integer beyond the float range (YAML reads 1000...0)
        raise ConfigError(f'{name} must be a finite number; got an integer of '
                          f'{len(str(abs(value)))} digits') from err
    if not np.isfinite(number):
        raise ConfigError(f'{name} must be a finite number; got {value!r}')
    return number


def as_positive(name: str, value: Any, unit: str = '') -> float:
    """Return value as a finite float > 0; ConfigError naming ``name`` otherwise."""
    number = as_number(name, value)
    if number <= 0:
        raise ConfigError(f'{name} must be > 0{" " + unit if unit else ""}; got {value!r}')
    return number


def as_nonnegative(name: str, value: Any, unit: str = '') -> float:
    """Return value as a finite float >= 0; ConfigError naming ``name`` otherwise."""
    number = as_number(name, value)
    if number < 0:
        raise ConfigError(f'{name} must be >= 0{" " + unit if unit else ""}; got {value!r}')
    return number


def as_count(name: str, value: Any, low: int = 0) -> int:
    """Return value as an int >= low (bools refused); ConfigError naming ``name`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ConfigError(f'{name} must be an integer >= {low}; got {value!r}')
    return int(value)


def check_finite(name: str, value: Array) -> Array:
    """Raise ConfigError unless every entry of value is finite."""
    if not all_finite(value):
        raise ConfigError(f'{name} has non-finite entries (NaN or inf): {value.tolist()!r}')
    return value


def as_matrix(name: str, value: Any, rows: int | None = None, cols: int | None = None) -> Array:
    """
    Convert value to a finite 2-D float array, reshaping a flat list if rows or cols is known.

    Parameters
    ----------
    name : str
        Name used in error messages (a parameter name such as 'model.A').
    value : array_like
        Nested list, flat row-major list or array.
    rows, cols : int, optional
        Expected shape; a flat list of rows*cols entries is reshaped row-major.

    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise ConfigError(f'{name} must be a list of numbers; got {value!r}') from err
    except OverflowError as err:
        raise ConfigError(f'{name} must be a list of finite numbers; it has an integer beyond '
                          'the float range') from err
    if arr.ndim <= 1:
        arr = _reshape_flat(name, arr.reshape(-1), rows, cols)
    if arr.ndim != 2:
        raise DimensionError(f'{name} must be a matrix; got an array with {arr.ndim} dimensions')
    check_shape(name, arr, rows, cols)
    return check_finite(name, arr)


def _reshape_flat(name: str, flat: Array, rows: int | None, cols: int | None) -> Array:
    size = flat.size
    if rows is None and cols is None:
        side = int(round(np.sqrt(size)))
        if side * side != size or size == 0:
            raise DimensionError(
                f'{name} must be square, given as a flat row-major list of n*n numbers; '
                f'got {size} numbers')
        return flat.reshape(side, side)
    if rows is not None and cols is not None:
        if size != rows * cols:
            raise DimensionError(
                f'{name} must have shape ({rows}, {cols}), i.e. {rows * cols} numbers in '
                f'row-major order; got {size}')
        return flat.reshape(rows, cols)
    known = rows if rows is not None else cols
    assert known is not None
    if known == 0 or size % known:
        raise DimensionError(
            f'{name} must have {"rows" if rows is not None else "columns"} = {known}; '
            f'got {size} numbers, which is not a multiple of {known}')
    return flat.reshape(known, size // known) if rows is not None else \
        flat.reshape(size // known, known)


def check_shape(name: str, arr: Array, rows: int | None = None, cols: int | None = None) -> Array:
    """Raise DimensionError unless arr has the given number of rows and columns."""
    want = (rows if rows is not None else arr.shape[0], cols if cols is not None else arr.shape[1])
    if arr.shape != want:
        raise DimensionError(f'{name} must have shape {want}; got {arr.shape}')
    return arr


def as_vector(name: str, value: Any, size: int | None = None, copy: bool = True) -> Array:
    """
    Convert value to a finite 1-D float array of the given size.

    With ``copy=False`` a 1-D float64 array comes back itself (checked), not a copy: for a
    caller that only reads it, once per sample.

    """
    if not copy and type(value) is np.ndarray and value.ndim == 1 and \
            value.dtype == np.float64:
        arr = value
    else:
        try:
            arr = np.array(value, dtype=float).reshape(-1)
        except (TypeError, ValueError) as err:
            raise ConfigError(f'{name} must be a list of numbers; got {value!r}') from err
        except OverflowError as err:
            raise ConfigError(f'{name} must be a list of finite numbers; it has an integer '
                              'beyond the float range') from err
    if size is not None and arr.size != size:
        raise DimensionError(f'{name} must have {size} entries; got {arr.size}')
    return check_finite(name, arr)


def check_psd(name: str, mat: Array, tol: float = 1e-10) -> Array:
    """Raise ConfigError unless mat is symmetric positive semi-definite."""
    _check_symmetric(name, mat)
    low = float(np.min(np.linalg.eigvalsh(mat))) if mat.size else 0.0
    if low < -tol * max(1.0, float(np.max(np.abs(mat)))):
        raise ConfigError(
            f'{name} must be positive semi-definite; its smallest eigenvalue is {low:.6g}')
    return mat


def check_pd(name: str, mat: Array) -> Array:
    """Raise ConfigError unless mat is symmetric positive definite."""
    _check_symmetric(name, mat)
    low = float(np.min(np.linalg.eigvalsh(mat)))
    if low <= 0.0:
        raise ConfigError(
            f'{name} must be positive definite; its smallest eigenvalue is {low:.6g}')
    return mat


def _check_symmetric(name: str, mat: Array) -> None:
    if mat.shape[0] != mat.shape[1]:
        raise DimensionError(f'{name} must be square; got shape {mat.shape}')
    if not np.allclose(mat, mat.T, rtol=1e-9, atol=1e-12):
        raise ConfigError(f'{name} must be symmetric; got {mat.tolist()!r}')


def as_time_series(name: str, value: Any, columns: int, missing_rows: bool = False) -> Array:
    """
    Return value as a finite (N, columns) float array, time-major; (N,) accepted for one column.

    With ``missing_rows``, rows that are all NaN (a sample that never arrived) are kept.

    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1 and columns == 1:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2 or arr.shape[1] != columns:
        raise DimensionError(f'{name} must have shape (N, {columns}) (time-major, one column '
                             f'per signal); got {arr.shape}')
    bad = ~np.isfinite(arr)
    if missing_rows:
        bad &= ~np.isnan(arr).all(axis=1, keepdims=True)
    if bad.any():
        raise ConfigError(f'{name} has non-finite entries (NaN or inf)')
    return arr


def initial_state(x0: Any, n: int) -> Array:
    """Return the start state of an estimator or simulator: ``x0`` checked, default zeros."""
    return np.zeros(n) if x0 is None else as_vector('x0', x0, n)


def initial_covariance(P0: Any, n: int) -> Array:
    """Return the start covariance P(0|-1): ``P0`` checked PSD, default identity."""
    return np.eye(n) if P0 is None else check_psd('P0', as_matrix('P0', P0, rows=n, cols=n))
