"""The main job, end to end (shorter than the README's run): tables, plots, identification."""
from __future__ import annotations

import os
from pathlib import Path
import re
import subprocess

from node_support import node_executable


def test_demo_runs_end_to_end(ros_domain: int, tmp_path: Path) -> None:
    out = tmp_path / 'demo'
    result = subprocess.run([str(node_executable('demo')), '--out', str(out), '--duration',
                             '30', '--fopdt-samples', '2000'], capture_output=True, text=True,
                            timeout=240, env=dict(os.environ))
    assert result.returncode == 0, result.stdout + result.stderr
    text = result.stdout
    for label in ('raw measurement', 'Kalman time-varying', 'Kalman steady-state',
                  'Luenberger observer'):
        assert re.search(rf'^\s*{label}\s+\d+\.\d+', text, re.M), text
    # the three sensors fused by the live node beat the filter of either level sensor alone
    # (the plant's noise is seeded and the stamps are whole samples: the numbers repeat)
    fusion = {label: float(re.search(rf'^\s*{re.escape(label)}\s+(\d+\.\d+)\s+\d+\.\d+',
                                     text, re.M).group(1))
              for label in ('fused (kalman node)', 'ultrasonic alone', 'pressure alone',
                            'flow alone', 'one topic (ultrasonic)')}
    assert fusion['fused (kalman node)'] < min(fusion['ultrasonic alone'],
                                               fusion['pressure alone']), fusion
    assert (out / 'fusion_rmse.txt').read_text().count('\n') == 7
    for png in ('tank_estimates.png', 'fusion_estimates.png', 'fopdt_fit.png'):
        assert (out / png).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    fitted = {key: float(re.search(rf'^\s*{key}\s+(\S+)', text, re.M).group(1))
              for key in ('T', 'K', 'tau')}
    assert abs(fitted['T'] - 5.0) < 0.1 and abs(fitted['K'] - 2.0) < 0.04
    assert abs(fitted['tau'] - 3.0) <= 0.1
    ratio = float(re.search(r'ratio (\d+\.\d+)', text).group(1))
    assert ratio <= 1.10, f'identified-model Kalman RMSE is {ratio:.3f} x the true-model one'
    assert (out / 'fopdt_identified.yaml').is_file()
