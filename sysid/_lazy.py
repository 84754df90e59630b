"""
Lazy re-exports for the package ``__init__`` files (PEP 562 module ``__getattr__``).

``from sysid import KalmanFilter`` keeps working, but ``import sysid.timebase`` (what a
node does) no longer imports every subpackage with it: python-control, scipy.signal,
rosbags and the identification code load when a name that needs them is first used.
"""
from __future__ import annotations

import importlib
from typing import Any, Callable

__all__ = ['lazy_getattr']


def lazy_getattr(package: str, exports: dict[str, str],
                 namespace: dict[str, Any]) -> Callable[[str], Any]:
    """
    Return a module ``__getattr__`` that imports each exported name on first use.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : dict of str to str
        Exported name -> the module that defines it.
    namespace : dict
        The package's ``globals()``; a loaded name is stored there, so the next access
        does not come back here.

    Returns
    -------
    callable
        The ``__getattr__`` of the package.

    """
    def __getattr__(name: str) -> Any:
        try:
            module = exports[name]
        except KeyError:
            raise AttributeError(f'module {package!r} has no attribute {name!r}') from None
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    return __getattr__
