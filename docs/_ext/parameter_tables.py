"""
The ``parameters`` directive: a node's parameter table, made from its ``Spec`` table.

``estimation_nodes.params`` declares every parameter of a node once, as a tuple of
``Spec`` (name, default, description, read-only, type, range); the manual's tables are
built from those tuples at each build, so they cannot drift from what the nodes declare.
Usage in a MyST page::

    ```{parameters} KALMAN
    :only: mode x0 P0
    ```

The argument names a tuple of ``estimation_nodes.params`` (or ``module:NAME`` for one
elsewhere, such as ``estimation_nodes.live:LIVE``); ``:only:`` keeps the named
parameters, ``:skip:`` leaves out those of other tables (``MODEL NOISE``), in table order.
"""
from __future__ import annotations

import importlib
import math
from typing import Any

from docutils import nodes
from docutils.parsers.rst import directives
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective

COLUMNS = ('parameter', 'type', 'default', 'range', 'set at run time', 'meaning')
WIDTHS = (18, 10, 12, 12, 8, 40)


def spec_table(reference: str) -> tuple[Any, ...]:
    """Return the tuple of Spec named ``NAME`` (estimation_nodes.params) or ``module:NAME``."""
    module, _, name = reference.rpartition(':')
    table = getattr(importlib.import_module(module or 'estimation_nodes.params'), name)
    if not isinstance(table, tuple):
        raise ValueError(f'{reference} is not a tuple of Spec')
    return table


def _default(spec: Any) -> str:
    if spec.default is None:
        return 'unset'
    if isinstance(spec.default, bool):
        return str(spec.default).lower()
    if isinstance(spec.default, str):
        return repr(spec.default) if spec.default == '' else spec.default
    return str(spec.default)


def _range(spec: Any) -> str:
    if spec.low is None:
        return ''
    high = '' if spec.high is None or math.isinf(spec.high) else f'{spec.high:g}'
    return f'[{spec.low:g}, {high}]' if high else f'>= {spec.low:g}'


def _type(spec: Any) -> str:
    return str(spec.type.name).lower().replace('_array', '[]')


def _cell(text: str, literal: bool = False) -> nodes.entry:
    inner = nodes.literal(text=text) if literal and text else nodes.Text(text)
    return nodes.entry('', nodes.paragraph('', '', inner))


class ParametersDirective(SphinxDirective):
    """Render one Spec tuple as a table."""

    required_arguments = 1
    option_spec = {'only': directives.unchanged, 'skip': directives.unchanged}

    def run(self) -> list[nodes.Node]:
        specs = spec_table(self.arguments[0])
        if 'only' in self.options:
            wanted = self.options['only'].split()
            missing = set(wanted) - {spec.name for spec in specs}
            if missing:
                raise self.error(f'{self.arguments[0]} has no parameter {sorted(missing)}')
            specs = tuple(spec for spec in specs if spec.name in wanted)
        for other in self.options.get('skip', '').split():
            skipped = {spec.name for spec in spec_table(other)}
            specs = tuple(spec for spec in specs if spec.name not in skipped)
        return [self._table(specs)]

    def _table(self, specs: tuple[Any, ...]) -> nodes.table:
        group = nodes.tgroup(cols=len(COLUMNS))
        group += [nodes.colspec(colwidth=width) for width in WIDTHS]
        head = nodes.row('', *[_cell(title) for title in COLUMNS])
        body = nodes.tbody('', *[nodes.row(
            '', _cell(spec.name, literal=True), _cell(_type(spec)),
            _cell(_default(spec), literal=True), _cell(_range(spec)),
            _cell('no' if spec.read_only else 'yes'), _cell(spec.description))
            for spec in specs])
        group += [nodes.thead('', head), body]
        return nodes.table('', group, classes=['parameters'])


def setup(app: Sphinx) -> dict[str, Any]:
    """Register the directive."""
    app.add_directive('parameters', ParametersDirective)
    return {'version': '1', 'parallel_read_safe': True}
