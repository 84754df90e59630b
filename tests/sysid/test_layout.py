"""
The shape of the library (issue 22, items 2 and 5): identification in families below the
file layer, and module names that say what a module holds.
"""
from __future__ import annotations

import ast
from pathlib import Path

from support import REPO

IDENT = REPO / 'sysid' / 'ident'


def _sysid_imports(path: Path) -> set[str]:
    """Every sysid module a file imports, at module level or deferred."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {name for name in found if name.startswith('sysid')}


def test_identification_does_not_import_the_file_layer() -> None:
    upward = {str(path.relative_to(REPO)): sorted(name for name in _sysid_imports(path)
                                                  if name.startswith('sysid.io'))
              for path in IDENT.rglob('*.py')}
    assert not {path: names for path, names in upward.items() if names}


def test_the_model_files_hand_out_the_identification_layers_model() -> None:
    from sysid.ident.identified_model import IdentifiedModel
    from sysid.io.modelfile import IdentifiedModel as ReadModel
    assert ReadModel is IdentifiedModel


def test_identification_is_in_families() -> None:
    families = {path.name for path in IDENT.iterdir() if (path / '__init__.py').is_file()}
    assert {'fopdt', 'polynomial', 'subspace', 'validation'} <= families
    for family in families:  # each says what it holds and why its seams are where they are
        assert ast.get_docstring(ast.parse((IDENT / family / '__init__.py').read_text()))


def test_module_names_say_what_they_hold() -> None:
    # Not how fast they are, not a package that is gone, and not a subcommand's name for
    # a helper of the command line (helpers of sysid.cli start with an underscore).
    speed = sorted(str(p.relative_to(REPO)) for p in (REPO / 'sysid').rglob('fast*.py'))
    gone = sorted(p.name for p in (REPO / 'tests').rglob('test_toolbox_*.py'))
    records = sorted(str(p.relative_to(REPO)) for p in (REPO / 'sysid').rglob('records.py'))
    helpers = {'greybox.py', 'datafile.py'} & {p.name for p in (REPO / 'sysid/cli').iterdir()}
    assert (speed, gone, records, helpers) == ([], [], [], set())
