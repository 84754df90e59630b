"""
The plant node plays a CSV file (excitation.type: file) through real DDS.

The tank of config/plant.yaml (Ts = 0.1 s) plays 150 samples of a signal with six
significant digits (written with %.10g, so it reads back exactly): the published
plant/input must equal the file's column to the last bit, sample k stamped k Ts after the
first; with at_end stop the run ends after the file's last row even when ``samples`` asks
for more; bad files stop the node at start with exit 2 and one line.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from estimation_nodes.pipeline import NodeSpec, run_pipeline

from node_support import config_file, run_node

ROWS = 150


def signal_file(path: Path) -> tuple[Path, np.ndarray]:
    values = np.round(np.random.default_rng(4).uniform(-5.0, 5.0, ROWS), 6)
    t = np.arange(ROWS) * 0.1
    np.savetxt(path, np.column_stack([t, values, -values]), delimiter=',',
               header='t,other,pump', comments='', fmt='%.10g')
    return path, values


def test_plant_publishes_the_file_as_its_input(ros_domain: int, tmp_path: Path) -> None:
    path, values = signal_file(tmp_path / 'u.csv')
    plant = NodeSpec('plant', [config_file('plant.yaml')],
                     params={'excitation.type': 'file', 'excitation.file': str(path),
                             'excitation.column': 'other', 'real_time_factor': '20.0'})
    series = run_pipeline(ros_domain, plant, [], ROWS, tmp_path / 'run')
    inputs = series['plant/input']
    assert inputs.names == ('pump',)
    np.testing.assert_array_equal(inputs.values()[:, 0], values)
    stamps = np.array(inputs.stamps)
    np.testing.assert_array_equal((stamps - stamps[0]) // 10**8, np.arange(ROWS))
    # The state moved with that input (the tank integrates 0.02 u): not a constant run.
    assert np.ptp(series['plant/state'].values()[:, 0]) > 0.05


def test_at_end_stop_ends_the_run_after_the_last_row(ros_domain: int, tmp_path: Path) -> None:
    path, _ = signal_file(tmp_path / 'u.csv')
    result = run_node('plant', '--params-file', str(config_file('plant.yaml')),
                      '-p', 'excitation.type:=file', '-p', f'excitation.file:={path}',
                      '-p', "excitation.column:='1'", '-p', 'samples:=1000',
                      '-p', 'real_time_factor:=50.0', timeout=60.0)
    assert result.returncode == 0, result.stderr
    assert f'published {ROWS} samples; every reliable subscriber has them; done' in \
        result.stderr + result.stdout


@pytest.mark.parametrize('overrides, expected', [
    (['excitation.file:=/nonexistent/u.csv'],
     'plant: error: excitation.file /nonexistent/u.csv: no such file'),
    (['excitation.file:={path}', 'excitation.column:=valve'],
     "plant: error: excitation.file {path} has no column 'valve' (excitation.column); its "
     "columns: 't', 'other', 'pump'"),
    (['excitation.file:={path}', 'excitation.column:=pump', 'Ts:=0.2'],
     'plant: error: excitation.file {path}: the time step is 0.1 s at line 3 but Ts is 0.2 s'),
    (['excitation.file:={bad}'],
     "plant: error: excitation.file {bad}, line 3, column 'u': 'high' is not a number"),
    (['excitation.file:={path}', 'excitation.column:=1'],
     "plant: error: excitation.column must be a string; got 1 (an integer); quote it: '1'"),
    (['excitation.at_end:=loop', 'excitation.file:={path}', 'excitation.column:=pump'],
     "plant: error: excitation.at_end must be one of stop, hold, repeat; got 'loop'"),
])
def test_bad_files_stop_the_plant_with_one_line(ros_domain: int, tmp_path: Path,
                                                overrides: list[str], expected: str) -> None:
    path, _ = signal_file(tmp_path / 'u.csv')
    bad = tmp_path / 'bad.csv'
    bad.write_text('u\n1.0\nhigh\n')
    args = ['--params-file', str(config_file('plant.yaml')), '-p', 'excitation.type:=file']
    for override in overrides:
        args += ['-p', override.format(path=path, bad=bad)]
    result = run_node('plant', *args, timeout=60.0)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1 and 'Traceback' not in result.stderr, lines
    assert lines[0].startswith(expected.format(path=path, bad=bad)), lines[0]
