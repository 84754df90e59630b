"""
Names the library promises: every dotted ``sysid.`` path named in the docs and docstrings
exists, and each package's three lists of public names agree (issue 22, item 5).
"""
from __future__ import annotations

import ast
import importlib
from pathlib import Path
import re

import pytest

from support import REPO

#: A dotted path in backticks, as docstrings (``sysid.x``, :func:`sysid.x`) and the
#: Markdown docs (`sysid.x`) name modules and objects.
NAMED = re.compile(r'`~?(sysid(?:\.[A-Za-z_]\w*)+)')
SOURCES = sorted([*REPO.glob('sysid/**/*.py'), *REPO.glob('estimation_nodes/*.py'),
                  REPO / 'README.md', *REPO.glob('docs/**/*.md')])
PACKAGES = sorted(p.parent for p in REPO.glob('sysid/**/__init__.py'))


def _named() -> dict[str, str]:
    names: dict[str, str] = {}
    for path in SOURCES:
        for match in NAMED.finditer(path.read_text()):
            names.setdefault(match.group(1), str(path.relative_to(REPO)))
    return names


def _resolves(name: str) -> bool:
    parts = name.split('.')
    for cut in range(len(parts), 0, -1):
        try:
            target = importlib.import_module('.'.join(parts[:cut]))
        except ImportError:
            continue
        try:
            for attr in parts[cut:]:
                target = getattr(target, attr)
        except AttributeError:
            return False
        return True
    return False


def test_every_named_dotted_path_exists() -> None:
    names = _named()
    assert len(names) > 100  # the pattern still finds what the docs name
    missing = {name: where for name, where in names.items() if not _resolves(name)}
    assert not missing, missing


def _export_lists(init: Path) -> tuple[dict[str, str], dict[str, str], set[str]]:
    """The TYPE_CHECKING imports, _EXPORTS and __all__ of a package's __init__.py."""
    tree = ast.parse(init.read_text())
    typed: dict[str, str] = {}
    exports: dict[str, str] = {}
    listed: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.If) and getattr(node.test, 'id', '') == 'TYPE_CHECKING':
            for sub in node.body:
                if isinstance(sub, ast.ImportFrom):
                    typed.update({alias.asname or alias.name: str(sub.module)
                                  for alias in sub.names})
        elif isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name):
            if node.targets[0].id == '_EXPORTS':
                exports = ast.literal_eval(node.value)
            elif node.targets[0].id == '__all__':
                listed = set(ast.literal_eval(node.value))
    return typed, exports, listed


@pytest.mark.parametrize('package', PACKAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_the_three_lists_of_public_names_agree(package: Path) -> None:
    typed, exports, listed = _export_lists(package / '__init__.py')
    if not exports:  # a package that re-exports nothing lazily
        return
    assert set(exports) == listed, set(exports) ^ listed
    assert typed == exports, {name: (typed.get(name), exports.get(name))
                              for name in set(typed) | set(exports)
                              if typed.get(name) != exports.get(name)}
