"""
A MATLAB file as identification benchmarks ship them (issue 21, item 3): top-level ``uEst``,
``yEst``, ``uVal``, ``yVal`` and ``Ts`` as a 1x1 matrix. Refused before ("no time vector
and no Ts"; with --dt "Ts has 1 rows, the time 1024; skipped"); now Ts is the sample period,
each record timed from 0, fitted on one record and compared on the other with no --dt.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.io
import scipy.signal as sps

from sysid.cli import main
from sysid.datafiles import read_file

TS = 4.0


def _record(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    u = np.repeat(rng.uniform(0.0, 10.0, n // 20 + 1), 20)[:n]
    # y_k = 0.95 y_k-1 + 0.05 u_k-1: T = -Ts / ln 0.95 = 78.0 s, DC gain 1.
    return u, sps.lfilter([0.0, 0.05], [1.0, -0.95], u) + 0.02 * rng.standard_normal(n)


@pytest.fixture(scope='module')
def benchmark(tmp_path_factory: pytest.TempPathFactory) -> Path:
    rng = np.random.default_rng(1)
    (ue, ye), (uv, yv) = _record(rng, 1024), _record(rng, 900)
    path = tmp_path_factory.mktemp('mat') / 'benchmark.mat'
    scipy.io.savemat(path, {'uEst': ue[:, None], 'yEst': ye[:, None], 'uVal': uv[:, None],
                            'yVal': yv[:, None], 'Ts': np.array([[TS]])})
    return path


def test_a_top_level_ts_is_the_sample_period_of_records_of_any_length(benchmark: Path) -> None:
    data = read_file(benchmark)
    lengths = {c.name: c.t.size for c in data.channels}
    assert lengths == {'uEst': 1024, 'yEst': 1024, 'uVal': 900, 'yVal': 900}  # Ts: no channel
    for channel in data.channels:
        np.testing.assert_allclose(np.diff(channel.t), TS)
        assert channel.t[0] == 0.0
    assert data.problems == ()


def test_fit_on_the_estimation_record_and_compare_on_the_validation_one_without_dt(
        benchmark: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / 'arx.yaml'
    assert main(['fit', str(benchmark), '--input', 'uEst', '--output', 'yEst', '--model', 'arx',
                 '--out', str(model)]) == 0
    capsys.readouterr()
    assert main(['fit', str(benchmark), '--input', 'uEst', '--output', 'yEst', '--json']) == 0
    fopdt = json.loads(capsys.readouterr().out)
    assert fopdt['T'] == pytest.approx(-TS / np.log(0.95), rel=0.01)
    assert fopdt['dc_gain'] == pytest.approx(1.0, rel=0.01)
    assert main(['compare', str(benchmark), str(model), '--input', 'uVal', '--output',
                 'yVal']) == 0
    out = capsys.readouterr().out
    assert '900 samples, dt = 4 s' in out and 'arx na=1 nb=1 nk=1' in out


def test_dt_given_beside_the_files_ts_wins_and_says_so(benchmark: Path) -> None:
    from sysid.datafiles import ReadOptions
    data = read_file(benchmark, ReadOptions(dt=2.0))
    assert data.problems == ("--dt 2 s used, not the file's Ts 4 s",)
    assert np.diff(data.channels[0].t)[0] == 2.0
