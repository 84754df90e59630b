"""The sample bags in bags/, made by `make bags` with the package's plant and record nodes."""
from __future__ import annotations

from pathlib import Path
import re

import numpy as np
import pytest

from sysid.bag.reading import bag_info
from sysid.bag.signals import read_signal
from sysid.cli import main
from sysid.io.config import load_params, model_from_params

BAGS = Path(__file__).resolve().parents[2] / 'bags'
CONFIG = BAGS.parent / 'config'
MAX_BAG_BYTES = 2 * 1024 * 1024


@pytest.mark.parametrize('name', ['fopdt_prbs', 'tank_step'])
def test_sample_bags_are_small_and_closed_cleanly(name: str) -> None:
    bag = BAGS / name
    assert sum(f.stat().st_size for f in bag.iterdir()) < MAX_BAG_BYTES
    info = bag_info(bag)
    assert info.complete and info.storage == 'mcap'
    assert (bag / 'metadata.yaml').is_file()


def test_fopdt_bag_fit_recovers_t_k_tau(capsys: pytest.CaptureFixture[str]) -> None:
    """The README's command: T, K within 2 % of 5 and 2, tau within one sample of 3 s."""
    assert main(['fit', str(BAGS / 'fopdt_prbs')]) == 0
    out = capsys.readouterr().out
    value = {key: float(re.search(rf'^\s*{re.escape(label)}\s+(\S+)', out, re.M).group(1))
             for key, label in (('T', 'T [s]'), ('K', 'K'), ('tau', 'tau [s]'))}
    assert abs(value['T'] - 5.0) <= 0.02 * 5.0, out
    assert abs(value['K'] - 2.0) <= 0.02 * 2.0, out
    assert abs(value['tau'] - 3.0) <= 0.1, out


def test_fopdt_bag_has_prbs_input_and_about_20_db_snr() -> None:
    u = read_signal(BAGS / 'fopdt_prbs', 'plant/input')
    y = read_signal(BAGS / 'fopdt_prbs', 'plant/measurement')
    assert len(u.t) >= 3000 and set(np.unique(u.values)) == {-1.0, 1.0}
    np.testing.assert_allclose(np.diff(y.t), 0.1, atol=1e-9)
    noise_variance = 0.16  # config/plant_fopdt.yaml
    snr_db = 10 * np.log10((np.var(y.values) - noise_variance) / noise_variance)
    assert 18.0 < snr_db < 22.0


def test_tank_step_bag_holds_the_step_response() -> None:
    """The recorded state obeys the tank model: x[k+1] - A x[k] - B u[k] is the process noise."""
    bag = BAGS / 'tank_step'
    u = read_signal(bag, 'plant/input')
    x = read_signal(bag, 'plant/state')
    assert x.names == ('level', 'disturbance') and len(x.t) == 600
    before = u.t < 5.0 - 1e-9
    assert not u.values[before].any() and (u.values[~before] == 10.0).all()
    model = model_from_params(load_params(CONFIG / 'plant.yaml', 'plant'))
    w = x.values[1:] - x.values[:-1] @ model.A.T - u.values[:-1] @ model.B.T
    # Q = diag(1e-4, 1e-7): with 599 samples the sample std is within 10 % of the truth
    # (relative standard error 1/sqrt(2*599) = 3 %).
    np.testing.assert_allclose(w.std(axis=0), np.sqrt([1e-4, 1e-7]), rtol=0.1)
    assert x.values[-1, 0] - x.values[0, 0] > 5.0  # the level rose after the step
