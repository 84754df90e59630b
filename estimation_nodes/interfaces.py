"""
Which message types may be imported: registered ROS interface packages only.

A type string from a bag or from the ROS graph names a Python module to import
(``pkg/msg/Type`` -> ``pkg.msg``). Importing whatever it names would run any module on the
path (``os/path/join`` imports ``os.path``), so a type is imported only when the ament
index of this install registers it: ``share/ament_index/resource_index/rosidl_interfaces/
<pkg>`` under a prefix of ``AMENT_PREFIX_PATH`` lists ``msg/<Type>.idl`` (or ``.msg``).
That is how ``ros2 interface list`` finds interfaces; it reads files and imports nothing.
"""
from __future__ import annotations

import os
from pathlib import Path
import re

__all__ = ['UnregisteredType', 'check_registered']

_TYPE = re.compile(r'(?P<package>[A-Za-z][A-Za-z0-9_]*)/(?P<kind>msg)/(?P<name>[A-Z][A-Za-z0-9]*)')


class UnregisteredType(ImportError):
    """A message type that is malformed or not registered in the ament index."""


def check_registered(msgtype: str) -> tuple[str, str, str]:
    """
    Return (package, 'msg', name) of a message type registered in the ament index.

    Parameters
    ----------
    msgtype : str
        ``pkg/msg/Type``.

    Raises
    ------
    UnregisteredType
        The string is not of that form, or no prefix of AMENT_PREFIX_PATH registers it.

    """
    match = _TYPE.fullmatch(msgtype)
    if match is None:
        raise UnregisteredType(f'{msgtype!r} is not a ROS message type (pkg/msg/Type)')
    package, kind, name = match['package'], match['kind'], match['name']
    wanted = {f'{kind}/{name}.idl', f'{kind}/{name}.msg'}
    for prefix in filter(None, os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)):
        index = Path(prefix) / 'share' / 'ament_index' / 'resource_index' / \
            'rosidl_interfaces' / package
        try:
            entries = set(index.read_text().split())
        except OSError:
            continue
        if entries & wanted:
            return package, kind, name
    raise UnregisteredType(f'{msgtype} is not a message type registered in the ament index '
                           '(AMENT_PREFIX_PATH); install its interface package')
