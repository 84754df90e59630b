"""
The README and the manual (issue 22, item 4): the README stays short and points into
docs/, and the manual's parameter tables come from the nodes' Spec tables, not by hand.

ROS-free: the Spec tables are read from the source with ast (the build itself, `make
docs`, imports them).
"""
from __future__ import annotations

import ast
from pathlib import Path
import re

from support import REPO

DOCS = REPO / 'docs'
README = REPO / 'README.md'
#: A ```{parameters} NAME``` directive of the manual (docs/_ext/parameter_tables.py).
DIRECTIVE = re.compile(r'^```\{parameters\} (\S+)', re.MULTILINE)
#: The Spec tables of the nodes a user configures, as the directive names them.
NODE_TABLES = {'PLANT', 'KALMAN', 'OBSERVER', 'RLS', 'RECORD', 'REPLAY',
               'estimation_nodes.live:LIVE'}


def _pages() -> dict[str, str]:
    return {str(path.relative_to(REPO)): path.read_text() for path in DOCS.glob('**/*.md')
            if '_build' not in path.parts}


def _module_tuples(path: Path) -> set[str]:
    """Names assigned at module level in a source file (the Spec tables among them)."""
    return {target.id for node in ast.parse(path.read_text()).body
            if isinstance(node, ast.Assign) for target in node.targets
            if isinstance(target, ast.Name)}


def test_readme_is_short_and_keeps_the_commands_and_the_install() -> None:
    text = README.read_text()
    assert len(text.splitlines()) <= 250
    for kept in ('make demo', 'make test', 'make setup install', 'colcon build',
                 'make docs'):
        assert kept in text, kept


def test_readme_links_into_docs_resolve() -> None:
    links = re.findall(r'\]\((docs/[^)#]+)', README.read_text())
    assert len(links) >= 10
    missing = [link for link in links if not (REPO / link).exists()]
    assert not missing, missing


def test_every_page_is_in_the_index() -> None:
    index = (DOCS / 'index.md').read_text()
    pages = {path.stem for path in DOCS.glob('*.md')} | {path.stem for path in DOCS.glob('*.rst')}
    assert not {page for page in pages - {'index'} if f'\n{page}\n' not in index}


def test_parameter_tables_are_generated_not_written() -> None:
    pages = _pages()
    handwritten = {name for name, text in pages.items()
                   if re.search(r'^\| *parameter\b', text, re.MULTILINE)}
    assert not handwritten, f'hand-written parameter tables in {handwritten}'
    named = {match for text in pages.values() for match in DIRECTIVE.findall(text)}
    assert NODE_TABLES <= named, NODE_TABLES - named


def test_directives_name_spec_tables_that_exist() -> None:
    params = _module_tuples(REPO / 'estimation_nodes' / 'params.py')
    for text in _pages().values():
        for reference in DIRECTIVE.findall(text):
            module, _, name = reference.rpartition(':')
            source = (REPO / (module.replace('.', '/') + '.py')) if module else None
            assert name in (_module_tuples(source) if source else params), reference


#: A path in the repository that a page names (not one under an install prefix such as
#: ``share/...`` or an output folder such as ``out/...``: those are preceded by a ``/``).
REPO_PATH = re.compile(r'(?<![/\w.])((?:tests|sysid|estimation_nodes|bench|config|launch|docs)'
                       r'/[\w/*.-]+\.(?:py|md|yaml|txt|json|png|svg))\b')


def test_every_repository_path_named_exists() -> None:
    texts = {**_pages(), 'README.md': README.read_text()}
    named = {(match, page) for page, text in texts.items() for match in REPO_PATH.findall(text)}
    assert len(named) > 20  # the pattern still finds what the pages name
    missing = sorted((path, page) for path, page in named if not list(REPO.glob(path)))
    assert not missing, missing
