"""
The Foxglove layout of the live view, for the default names.

The names: ``/plant/...``, ``/kalman/...``, ``/observer/...``. Built with the SDK's layout
model (:mod:`foxglove.layouts`) so the file is one the app loads. Shipped as
``share/estimation_nodes/foxglove/estimators.json``; write it again with
``python -m estimation_nodes.live_layout layouts/estimators.json``.

Each Plot series is a ``series`` list of ``{label, value}`` (:mod:`sysid.view.channels`),
drawn as one line per entry, so the layout fits any plant whatever its states are called.
"""
from __future__ import annotations

import sys
from typing import Sequence

import foxglove.layouts as fl

__all__ = ['ESTIMATORS', 'layout', 'layout_topics', 'main']

#: The estimators the shipped layout shows.
ESTIMATORS = ('kalman', 'observer')


def _series(topic: str) -> fl.PlotSeries:
    return fl.PlotSeries(value=f'{topic}.series', dynamic_label_field='label',
                         dynamic_value_field='value')


def _plot(title: str, topics: Sequence[str]) -> fl.SplitItem:
    return fl.SplitItem(content=fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=[_series(t) for t in topics], show_legend=True, legend_display='top',
        is_synced=True)))


def layout() -> fl.Layout:
    """Build the layout: states, innovations, NIS with its gate, covariance, diagnostics."""
    states = ['/plant/state', '/plant/measurement',
              *(f'/{e}/estimate' for e in ESTIMATORS), '/kalman/estimate_band']
    plots = fl.SplitContainer(direction='column', items=[
        _plot('state: true, measured, estimates, kalman +-2 sigma', states),
        _plot('innovations', [f'/{e}/innovation' for e in ESTIMATORS]),
        _plot('kalman NIS with its gate', ['/kalman/nis']),
        _plot('input', ['/plant/input'])])
    side = fl.SplitContainer(direction='column', items=[
        fl.SplitItem(content=fl.TablePanel(title='diagnostics', config=fl.TableConfig(
            topic_path='/diagnostics.status'))),
        _plot('kalman covariance P(k|k)', ['/kalman/covariance'])])
    return fl.Layout(content=fl.SplitContainer(direction='row', items=[
        fl.SplitItem(proportion=2, content=plots), fl.SplitItem(proportion=1, content=side)]))


def layout_topics(document: object) -> set[str]:
    """Every topic a layout document (parsed JSON) names in a path (``/topic.field``)."""
    found: set[str] = set()
    if isinstance(document, dict):
        for key, value in document.items():
            if key in ('value', 'topicPath', 'topicToRender') and isinstance(value, str):
                found.add(value.split('.', 1)[0])
            else:
                found |= layout_topics(value)
    elif isinstance(document, list):
        for item in document:
            found |= layout_topics(item)
    return found


def main(argv: Sequence[str] | None = None) -> int:
    """Write the layout to the file named on the command line."""
    args = sys.argv[1:] if argv is None else list(argv)
    if len(args) != 1:
        print('usage: python -m estimation_nodes.live_layout OUT.json', file=sys.stderr)
        return 2
    with open(args[0], 'w', encoding='utf-8') as out:
        out.write(layout().to_json() + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
