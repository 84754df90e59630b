"""
sysid report: the HTML of the sample FOPDT bag parsed, every figure and table checked, the
params file download equal to what sysid fit --out writes, and its faults one line.

The browser test (headless Chromium: no console error, a screenshot that is not blank)
runs in ``make test-browser``, marked ``browser``; it is skipped where Chromium is missing.
"""
from __future__ import annotations

import base64
from html.parser import HTMLParser
import json
import os
from pathlib import Path
import re
import shutil
import subprocess

import numpy as np
import pytest

from sysid.cli import main
from sysid.report.html import FIGURES, MODEL_FIGURES

from support import REPO

BAG = REPO / 'bags' / 'fopdt_prbs'


class _Elements(HTMLParser):
    """Every element with an id, its attributes, the text of <pre>, and external sources."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: dict[str, dict[str, str | None]] = {}
        self.external: list[str] = []
        self.rows: dict[str, int] = {}
        self._table: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        attributes = dict(attrs)
        if attributes.get('id'):
            self.ids[str(attributes['id'])] = attributes
        for key in ('src', 'href'):
            value = attributes.get(key) or ''
            if re.match(r'(https?:)?//', value):
                self.external.append(value)
        if tag == 'table':
            self._table = attributes.get('id')
        if tag == 'tr' and self._table:
            self.rows[self._table] = self.rows.get(self._table, 0) + 1


@pytest.fixture(scope='module')
def report_html(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('report') / 'report.html'
    assert main(['report', str(BAG), '--out', str(out)]) == 0
    return out


def test_report_has_every_figure_and_table_and_no_network(report_html: Path) -> None:
    text = report_html.read_text(encoding='utf-8')
    parsed = _Elements()
    parsed.feed(text)
    for fig in FIGURES + tuple(f'{f}-0' for f in MODEL_FIGURES):
        assert fig in parsed.ids, fig
        assert f'Plotly.newPlot(                        "{fig}"' in text or \
            re.search(rf'Plotly\.newPlot\(\s*"{fig}"', text), fig
    for table, rows in (('table-summary', 8), ('table-fits', 2), ('table-parameters-0', 5)):
        assert parsed.rows.get(table, 0) >= rows, table
    assert parsed.external == [], 'a report must open without network'
    assert '<script src' not in text and '<link' not in text
    for name in ('T', 'K', 'tau', 'dc_gain'):
        assert re.search(rf'<td>{name}</td><td>[-0-9.e]+</td><td>[-0-9.e]+ \.\. [-0-9.e]+</td>',
                         text), name


def test_report_params_download_is_the_file_sysid_fit_writes(report_html: Path,
                                                              tmp_path: Path) -> None:
    parsed = _Elements()
    parsed.feed(report_html.read_text(encoding='utf-8'))
    href = str(parsed.ids['download-0']['href'])
    assert href.startswith('data:application/x-yaml;base64,')
    downloaded = base64.b64decode(href.split(',', 1)[1]).decode('utf-8')
    fitted = tmp_path / 'fit.yaml'
    assert main(['fit', str(BAG), '--out', str(fitted)]) == 0
    strip = lambda text: [ln for ln in text.splitlines() if not ln.startswith('#')]  # noqa: E731
    assert strip(downloaded) == strip(fitted.read_text(encoding='utf-8'))


def test_report_of_a_model_file_beside_the_fit(tmp_path: Path) -> None:
    model = tmp_path / 'arx.yaml'
    assert main(['fit', str(BAG), '--model', 'arx', '--out', str(model)]) == 0
    out = tmp_path / 'two.html'
    assert main(['report', str(BAG), '--model', 'fopdt', '--model', str(model),
                 '--out', str(out)]) == 0
    parsed = _Elements()
    parsed.feed(out.read_text(encoding='utf-8'))
    assert {'fig-step-1', 'table-parameters-1', 'download-1'} <= set(parsed.ids)
    assert parsed.rows['table-fits'] == 3


@pytest.mark.parametrize('argv, message', [
    (['--out', 'report.txt'], 'name it with .html'),
    (['--model', 'missing.yaml'], 'missing.yaml'),
    (['--lags', '0'], '--lags'),
])
def test_report_faults_are_one_line(argv: list[str], message: str, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    args = ['report', str(BAG), '--out', str(tmp_path / 'r.html')] + argv
    assert main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('sysid: error:') and message in err[0], err


def _chromium() -> str | None:
    return shutil.which('chromium') or shutil.which('chromium-browser')


@pytest.mark.browser
@pytest.mark.skipif(_chromium() is None, reason='Chromium is not installed '
                    '(make test-browser installs it)')
def test_report_opens_in_headless_chromium(report_html: Path, tmp_path: Path) -> None:
    """No console error while the page loads and draws; the screenshot shows plots."""
    from PIL import Image
    shot = tmp_path / 'report.png'
    common = [str(_chromium()), '--headless', '--no-sandbox', '--disable-gpu',
              '--virtual-time-budget=10000', '--window-size=1200,1800',
              f'--user-data-dir={tmp_path / "profile"}']
    env = {**os.environ, 'HOME': str(tmp_path)}
    log = subprocess.run(common + ['--enable-logging=stderr', '--v=0', '--dump-dom',
                                   report_html.as_uri()],
                         capture_output=True, text=True, timeout=120, env=env)
    console = [ln for ln in log.stderr.splitlines() if 'CONSOLE' in ln and
               ('ERROR' in ln or 'Uncaught' in ln)]
    assert console == [], console
    assert log.stdout.count('class="main-svg"') >= 2 * (len(FIGURES) + len(MODEL_FIGURES))
    subprocess.run(common + [f'--screenshot={shot}', report_html.as_uri()],
                   capture_output=True, timeout=120, env=env, check=True)
    pixels = np.asarray(Image.open(shot).convert('L'), dtype=float)
    assert pixels.std() > 10, 'blank screenshot'
    assert (pixels < 128).mean() > 0.005, 'no lines drawn'
    target = os.environ.get('SYSID_REPORT_SCREENSHOT')
    if target:
        shutil.copy(shot, target)


def test_json_of_the_compare_traces_is_finite(report_html: Path) -> None:
    text = report_html.read_text(encoding='utf-8')
    start = text.index('Plotly.newPlot(', text.index('id="fig-compare"'))
    data = text[text.index('[', start):]
    traces = json.JSONDecoder().raw_decode(data)[0]
    assert len(traces) == 2 and all(np.isfinite(traces[1]['y']))
