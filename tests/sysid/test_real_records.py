"""
Real-data regression guards (issue 21 item 6): the linear toolbox on two DaISy records
measured on real rigs (../shared/real-data: robot arm, ball and beam) and on the simulated
cascaded-tank rig of realistic_records.py, run through ``sysid fit --json`` as a user
would. Each figure is held to the level measured at commit time (MEASURED, validation
free-run fit % and sim RMS of the held-out last third) with a margin of 3 fit points and
10 % RMS: a guard against regressions, not a tuned pass.
"""
from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

import pytest
from realistic_records import cascaded_tank_record, write_csv

from support import SHARED

REAL = SHARED / 'real-data'
REPO = Path(__file__).resolve().parents[2]
FIT_MARGIN = 3.0
RMS_MARGIN = 1.10
# BJ's automatic order choice takes over 2 minutes on 1000 samples: fixed orders here.
BJ = ['--nb', '2', '--nc', '2', '--nd', '2', '--nf', '2', '--nk', '1']
#: (record, model) -> (label, sim RMS, fit %), measured with these commands on 87e4a07+.
MEASURED = {
    ('robot-arm', 'arx'): ('arx na=4 nb=4 nk=0', 0.09075, 66.85),
    ('robot-arm', 'armax'): ('armax na=4 nb=4 nc=4 nk=0', 0.07031, 74.31),
    ('robot-arm', 'oe'): ('oe nb=4 nf=4 nk=0', 0.03458, 87.37),
    ('robot-arm', 'bj'): ('bj nb=2 nc=2 nd=2 nf=2 nk=1', 0.08028, 70.67),
    ('robot-arm', 'ss'): ('ss n4sid n=7 nk=0', 0.007590, 97.23),
    ('ball-and-beam', 'arx'): ('arx na=3 nb=3 nk=0', 0.04397, 37.42),
    ('ball-and-beam', 'armax'): ('armax na=1 nb=1 nc=1 nk=0', 0.06450, 8.20),
    ('ball-and-beam', 'oe'): ('oe nb=3 nf=3 nk=0', 0.04101, 41.64),
    ('ball-and-beam', 'bj'): ('bj nb=2 nc=2 nd=2 nf=2 nk=1', 0.05280, 24.85),
    ('ball-and-beam', 'ss'): ('ss n4sid n=2 nk=0', 0.04082, 41.90),
    ('cascaded-tanks', 'fopdt'): ('fopdt', 0.2758, 81.54),
    ('cascaded-tanks', 'arx'): ('arx na=4 nb=4 nk=2', 0.2298, 84.62),
    ('cascaded-tanks', 'armax'): ('armax na=2 nb=2 nc=2 nk=0', 0.2187, 85.36),
    ('cascaded-tanks', 'oe'): ('oe nb=2 nf=2 nk=5', 0.3083, 79.36),
    ('cascaded-tanks', 'bj'): ('bj nb=2 nc=2 nd=2 nf=2 nk=1', 0.2309, 84.54),
    ('cascaded-tanks', 'ss'): ('ss n4sid n=2 nk=1', 0.2702, 81.91),
}


def _record(name: str, folder: Path) -> list[str]:
    """The data arguments of ``sysid fit`` for one record."""
    if name == 'cascaded-tanks':
        return [str(write_csv(cascaded_tank_record(), folder / 'cascaded-tanks.csv'))]
    if not REAL.is_dir():
        pytest.skip(f'the real records are not here: {REAL} is missing (CI has ../shared '
                    'beside the clone)')
    return [str(REAL / f'{name}.csv'), '--dt', '1' if name == 'robot-arm' else '0.1']


def _fit(args: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'sysid', 'fit', *args, '--input', 'u',
                           '--output', 'y', '--json'], capture_output=True, text=True,
                          timeout=300, cwd=REPO)


@pytest.mark.parametrize(('record', 'model'), sorted(MEASURED))
def test_fit_holds_its_measured_level(record: str, model: str, tmp_path: Path,
                                      figures: list[str]) -> None:
    run = _fit([*_record(record, tmp_path), '--model', model, *(BJ if model == 'bj' else [])])
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    label, rms, fit = MEASURED[(record, model)]
    figures.append(f'{record} {out["model"]}: validation sim RMS {out["sim_rms"]:.4g}, fit '
                   f'{out["sim_fit_percent"]:.2f} % (measured {rms:.4g}, {fit:.2f} %); '
                   f'k-step fits {out["pred_fit_percent"]}')
    assert out['model'].startswith(label)
    assert out['sim_fit_percent'] >= fit - FIT_MARGIN
    assert out['sim_rms'] <= rms * RMS_MARGIN


def test_subspace_order_table_on_the_robot_arm(tmp_path: Path) -> None:
    out = json.loads(_fit([*_record('robot-arm', tmp_path), '--model', 'ss']).stdout)
    assert out['criterion'] == 'fit' and out['order_by_singular_values'] == 6
    assert [c['orders']['n'] for c in out['candidates']] == list(range(1, 11))
    assert out['order'] == 7


@pytest.mark.parametrize(('record', 'reason'), [
    ('robot-arm', 'no first-order dynamics'),
    ('ball-and-beam', 'a time constant beyond 10 times the record'),
])
def test_fopdt_refuses_the_real_records_in_one_line(record: str, reason: str,
                                                    tmp_path: Path) -> None:
    """Neither is first order (resonances; a double integrator): refused, with the reason."""
    run = _fit(_record(record, tmp_path))
    assert run.returncode == 1
    # stderr also carries the fit's progress lines ('  [ 30 %] delay search ...').
    errors = [s for s in run.stderr.splitlines() if not s.startswith('  [')]
    assert len(errors) == 1 and errors[0].startswith('sysid: error:') and reason in errors[0]
