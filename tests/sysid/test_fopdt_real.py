"""
The FOPDT delay search on real-like records (issue 21 item 2): negative gain, an operating
point far from zero, slow drift and coloured noise, as a heat exchanger's record has them.

The reference is a plain output-error FOPDT fit written here with scipy alone (whole-sample
delays, an output offset, least squares per delay): the package's fit must validate within
2 NRMSE points of it.
"""
from __future__ import annotations

from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from realistic_records import HEAT_EXCHANGER, heat_exchanger_record, Record, write_csv
from scipy import optimize
from scipy import signal as sps

from sysid import fit_fopdt, IOData, simulate_fopdt
from sysid.errors import IdentificationError

ESTIMATION = 2.0 / 3.0  # fit_fopdt's default split


def plain_oe_fopdt(rec: Record, max_delay: int = 30) -> tuple[float, int, np.ndarray]:
    """
    Output-error y = c + x, x[k+1] = a x[k] + b (u[k-d] - mean u) per whole delay d.

    Returns the validation NRMSE [%] of the best delay, the delay, and (T, K, x0, c).
    """
    u, y, dt = rec.u, rec.y, rec.dt
    n_est = int(round(u.size * ESTIMATION))
    u0 = float(np.mean(u[:n_est]))
    start = max_delay + 1

    def simulate(p: np.ndarray, d: int) -> np.ndarray:
        T, K, x0, c = p
        a = np.exp(-dt / T)
        lagged = u[start - 1 - d:u.size - 1 - d] - u0  # u[k-1-d] for k = start..N-1
        forced = sps.lfilter([0.0, K * T * (1.0 - a)], [1.0, -a], np.concatenate(
            [[0.0], lagged]))[1:]
        return c + forced + x0 * a ** np.arange(u.size - start)

    best = None
    for d in range(max_delay + 1):
        p0 = np.array([10.0 * dt, -0.1, 0.0, float(np.mean(y[:n_est]))])
        res = optimize.least_squares(
            lambda p: (simulate(p, d) - y[start:])[:n_est - start], p0,
            bounds=([0.1 * dt, -np.inf, -np.inf, -np.inf], np.inf))
        if best is None or res.cost < best[0]:
            best = (res.cost, d, res.x)
    assert best is not None
    sim = simulate(best[2], best[1])[n_est - start:]
    val = y[n_est:]
    nrmse = 100.0 * (1.0 - np.linalg.norm(val - sim) / np.linalg.norm(val - val.mean()))
    return float(nrmse), best[1], best[2]


@pytest.fixture(scope='module')
def exchanger() -> Record:
    return heat_exchanger_record()


def test_heat_exchanger_fit_is_within_two_points_of_a_plain_oe_fit(
        exchanger: Record, figures: list[str]) -> None:
    plain, d_plain, p_plain = plain_oe_fopdt(exchanger)
    fit = fit_fopdt(IOData.from_arrays(exchanger.u, exchanger.y, exchanger.dt))
    figures.append(f'heat exchanger (simulated): plain OE FOPDT (scipy, d = {d_plain}) '
                   f'validation {plain:.2f} %, T = {p_plain[0]:.4g} s, DC gain '
                   f'{p_plain[0] * p_plain[1]:.4g}')
    figures.append(f'  fit_fopdt: validation {fit.nrmse_validation:.2f} %, T = {fit.T:.4g} s, '
                   f'tau = {fit.tau:.4g} s, DC gain {fit.dc_gain:.4g}, y0 = {fit.y0:.4g}, '
                   f'u0 = {fit.u0:.4g}')
    assert fit.nrmse_validation is not None
    assert fit.nrmse_validation >= plain - 2.0
    # The plant: DC gain -9 over two lags (20 s, 3 s) and a 5 s delay.
    assert fit.dc_gain < 0 and 3.0 <= fit.tau <= 9.0
    assert fit.dc_gain == pytest.approx(HEAT_EXCHANGER['gain'], rel=0.25)
    assert any('operating point' in note for note in fit.notes)


def test_offset_free_record_keeps_the_fit_without_offset() -> None:
    """No operating point in the data: no offset parameter (the reference figures hold)."""
    rng = np.random.default_rng(3)
    u = np.repeat(rng.choice([-1.0, 1.0], 200), 10)
    y = simulate_fopdt(5.0, 2.0, 3.0, 0.0, u, 0.1) + 0.1 * rng.standard_normal(u.size)
    fit = fit_fopdt(IOData.from_arrays(u, y, 0.1))
    assert fit.y0 == 0.0 and fit.u0 == 0.0
    assert fit.T == pytest.approx(5.0, rel=0.05) and fit.tau == pytest.approx(3.0, abs=0.1)


def test_offset_forced_off_and_on(exchanger: Record) -> None:
    data = IOData.from_arrays(exchanger.u, exchanger.y, exchanger.dt)
    with_offset = fit_fopdt(data, offset=True)
    assert with_offset.y0 != 0.0 and with_offset.dc_gain < 0
    try:
        without = fit_fopdt(data, offset=False)
    except IdentificationError:
        return  # refusing is honest; a fit is too, but it must be the worse one
    assert (without.nrmse_validation or -1e9) < (with_offset.nrmse_validation or 0.0)


def test_cli_fits_the_heat_exchanger_csv(exchanger: Record, tmp_path: Path,
                                         figures: list[str]) -> None:
    path = write_csv(exchanger, tmp_path / 'heat-exchanger.csv', 'ts')
    run = subprocess.run([sys.executable, '-m', 'sysid', 'fit', str(path), '--input', 'u',
                          '--output', 'y', '--time-column', 'ts'],
                         capture_output=True, text=True, timeout=120,
                         cwd=Path(__file__).resolve().parents[2])
    assert run.returncode == 0, run.stderr
    assert 'operating point' in run.stdout
    line = next(s for s in run.stdout.splitlines() if 'NRMSE fit' in s)
    figures.append(f'sysid fit heat-exchanger.csv --input u --output y --time-column ts: '
                   f'{line.strip()}')


def test_the_params_file_of_an_offset_fit_carries_its_operating_point(
        exchanger: Record, tmp_path: Path) -> None:
    # A params file without u0, y0 described deviations while the nodes read it as absolute
    # values: a kalman node on this record would have started 86 degrees off.
    from sysid.io.config import load_params, model_from_params, operating_point
    from sysid.io.paramfile import write_fopdt_params
    data = IOData.from_arrays(exchanger.u, exchanger.y, exchanger.dt)
    fit = fit_fopdt(data)
    path = write_fopdt_params(tmp_path / 'hx.yaml', fit)
    for node in ('plant', 'kalman'):
        params = load_params(path, node)
        u0, y0 = operating_point(params, model_from_params(params))
        assert (u0[0], y0[0]) == (fit.u0, fit.y0) and 80.0 < fit.y0 < 90.0
    plain = write_fopdt_params(tmp_path / 'plain.yaml', fit_fopdt(two_path_record()))
    assert 'u0:' not in plain.read_text()  # no operating point, no keys


def two_path_record(seed: int = 18) -> IOData:
    """A slow delayed path (T 5 s, tau 2 s) plus a fast direct one of opposite sign."""
    from sysid import make_excitation
    rng = np.random.default_rng(seed)
    u = make_excitation('prbs', dt=0.1, period=1.5, seed=seed).signal(1500)[:, 0]
    slow = simulate_fopdt(5.0, 2.0, 2.0, 0.0, u, 0.1)
    fast = simulate_fopdt(0.3, -rng.uniform(5, 30), 0.0, 0.0, u, 0.1)
    return IOData.from_arrays(u, slow + fast + rng.normal(0, 0.5, u.size), 0.1)


def test_refusal_lists_every_delay_tried_and_what_it_gave() -> None:
    # Before: 'the data do not determine T, K and tau separately (singular Jacobian)' from
    # the one refinement that stayed inside its range with T = 2e4 s (an integrator).
    with pytest.raises(IdentificationError) as err:
        fit_fopdt(two_path_record(), max_delay=2.5)
    text = str(err.value)
    assert text.startswith('no refinement ended at a first-order minimum')
    assert 'T 1.984e+04 s' in text  # the one inside its range: an integrator
    for d in (14, 15, 16):
        assert f'from d = {d}: tau ' in text
    assert text.count('RMS error') == 6 and '\n' not in text


def test_a_minimum_inside_the_range_is_kept_when_the_second_round_runs_out() -> None:
    """Round 1 found tau inside; round 2 (whole range) ran to its end: keep round 1's."""
    from types import SimpleNamespace

    from sysid.ident.fopdt.methods import _pick, _Refinement
    rec = heat_exchanger_record(n=600)
    u, y = rec.u - rec.u[:400].mean(), rec.y
    inside = SimpleNamespace(x=np.array([20.0, -0.45, 5.0, 0.0, 85.0]), cost=10.0, status=2)
    at_end = SimpleNamespace(x=np.array([20.0, -0.45, 40.0, 0.0, 85.0]), cost=9.0, status=2)
    edge = SimpleNamespace(x=np.array([20.0, -0.45, 10.6, 0.0, 85.0]), cost=9.5, status=2)
    refinements = [_Refinement(5, 12, inside), _Refinement(6, 12, edge),
                   _Refinement(5, 41, at_end)]
    picked = _pick(refinements, u, y, 1.0, 400, 40, None, True)
    assert picked.result is inside
