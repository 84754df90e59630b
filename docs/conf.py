"""Sphinx configuration of the estimation_nodes manual (`make docs`)."""
from __future__ import annotations

from pathlib import Path
import sys

DOCS = Path(__file__).resolve().parent
sys.path[:0] = [str(DOCS.parent), str(DOCS / '_ext')]

project = 'estimation_nodes'
author = 'estimation_nodes developers'
copyright = '2026, estimation_nodes developers'  # noqa: A001 (Sphinx's name)

extensions = [
    'myst_parser',
    'sphinx.ext.autodoc',
    'numpydoc',
    'parameter_tables',
]
source_suffix = {'.md': 'markdown', '.rst': 'restructuredtext'}
root_doc = 'index'
exclude_patterns = ['_build']

# Markdown pages: headings get GitHub-style anchors (page.md#a-heading) down to level 4.
myst_heading_anchors = 4
myst_enable_extensions = ['colon_fence']

# The API pages: numpydoc reads the numpy-convention docstrings (ruff's pydocstyle
# checks that convention); autosummary tables of class members are left out, they
# would repeat the member list autodoc already writes.
numpydoc_show_class_members = False
numpydoc_validation_checks: set[str] = set()
autodoc_member_order = 'bysource'
autodoc_typehints = 'none'

html_theme = 'alabaster'
html_title = 'estimation_nodes'
html_static_path: list[str] = []

# The packages re-export their public names (__all__) from the modules that define them.
autodoc_default_options = {'imported-members': True}


def _load_lazy_exports() -> None:
    """Resolve every name a sysid package exports lazily (sysid._lazy), so autodoc sees it.

    autodoc lists a module's members from its namespace, where a lazily re-exported name
    appears only once it has been used.
    """
    import importlib
    import pkgutil

    import sysid

    for info in pkgutil.iter_modules(sysid.__path__, 'sysid.'):
        if info.ispkg:
            package = importlib.import_module(info.name)
            for name in getattr(package, '__all__', ()):
                getattr(package, name)


_load_lazy_exports()


def _escape_bars(app: object, what: str, name: str, obj: object, options: object,
                 lines: list[str]) -> None:
    """Keep the docstrings' ``|x|`` (absolute values, norms) as text.

    reStructuredText reads ``|name|`` as a substitution; the docstrings use no
    substitutions and no grid tables, so every bar is a character.
    """
    lines[:] = [line.replace('|', r'\|') for line in lines]


def setup(app: object) -> None:
    """Connect the docstring hook."""
    app.connect('autodoc-process-docstring', _escape_bars)  # type: ignore[attr-defined]
