"""
Tests of sysid.ident.greybox: parameter recovery, interval coverage over 100 records,
offsets and overflow, a user's entry-point model, and the errors.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sysid.errors import ConfigError, IdentificationError
from sysid.ident.greybox import default_free, equation_error_start, fit_greybox
from sysid.models.tanks import cascaded_tanks_model, model_factory, tank_model
from sysid.sim.excitation import make_excitation
from sysid.sim.nonlinear import simulate_nonlinear

DT = 2.0
TANK = {'dt': DT, 'area': 1.0, 'k_pump': 0.01, 'k_valve': 0.02, 'height': 1.0, 'substeps': 2}
TANKS2 = {'dt': DT, 'area1': 1.0, 'area2': 1.0, 'k_pump': 0.01, 'k_valve1': 0.025,
          'k_valve2': 0.02, 'height': 1.0, 'offset': 0.0, 'substeps': 2}
R = 1e-4           # level sensor noise variance [m^2] (1 cm std)


def _prbs(N: int, level: float, amplitude: float, seed: int) -> np.ndarray:
    return make_excitation('prbs', dt=DT, level=level, amplitude=amplitude, period=40.0,
                           seed=seed).signal(N)[:, 0]


@pytest.mark.slow
def test_tank_intervals_cover_the_true_parameters_90_to_99_percent(figures: list[str]) -> None:
    # 100 records of 300 samples (10 min) with 1 cm sensor noise and no process noise (the
    # output-error intervals assume white output errors). Each record has its own noise
    # and PRBS; levels span about 6 % .. 90 % of the height.
    true = {'k_pump': 0.01, 'k_valve': 0.02, 'x0[0]': 0.3}
    hits = {name: 0 for name in true}
    errors = {name: [] for name in true}
    records = 100
    for seed in range(records):
        u = _prbs(300, 1.2, 0.7, seed)
        data = simulate_nonlinear(tank_model(TANK), u, [[0.0]], [[R]], x0=[0.3], seed=seed)
        start = dict(TANK, k_pump=0.012, k_valve=0.017)       # 20 % / 15 % off
        fit = fit_greybox(tank_model, start, u, data.y[:, 0], free=default_free('tank'),
                          family='tank')
        for name, value in true.items():
            lo, hi = fit.ci[name]
            hits[name] += lo <= value <= hi
            errors[name].append((fit.estimate[name] - value) / fit.std[name])
    for name in true:
        coverage = hits[name] / records
        figures.append(f'{name}: coverage {coverage:.2f} over {records} records, mean '
                       f'standardized error {np.mean(errors[name]):+.3f}')
        # The band; the binomial standard error of a 95 % coverage over 100 records
        # is 2.2 %, so 90..99 % is the nominal value -2.3/+1.8 standard errors.
        assert 0.90 <= coverage <= 0.99, (name, coverage)
        # The standardized errors have no bias beyond 3 standard errors of their mean.
        assert abs(np.mean(errors[name])) < 3 / np.sqrt(records), name


def test_tank_fit_recovers_parameters_and_validates() -> None:
    u = _prbs(450, 1.2, 0.7, 5)
    data = simulate_nonlinear(tank_model(TANK), u, [[0.0]], [[R]], x0=[0.3], seed=5)
    fit = fit_greybox(tank_model, dict(TANK, k_pump=0.02, k_valve=0.01), u, data.y[:, 0],
                      free=['k_pump', 'k_valve'], family='tank')
    # Tolerance: 1 % relative (the standard deviations here are 0.4-0.5 %).
    assert fit.estimate['k_pump'] == pytest.approx(0.01, rel=0.01)
    assert fit.estimate['k_valve'] == pytest.approx(0.02, rel=0.01)
    assert fit.n_validation == 150 and fit.rms_validation is not None
    # The free run over the validation part errs by little more than the sensor noise.
    assert fit.rms_validation < 1.2 * np.sqrt(R)
    assert fit.parameters['area'] == 1.0 and fit.parameters['k_pump'] == fit.estimate['k_pump']


def test_tanks2_fit_with_offset_and_overflow_stays_robust(figures: list[str]) -> None:
    # The pump drives the tanks to overflow part of the time; the sensor reads 5 cm high.
    true = dict(TANKS2, offset=0.05, height=0.8)
    u = _prbs(900, 1.6, 0.9, 8)
    data = simulate_nonlinear(cascaded_tanks_model(true), u, np.zeros((2, 2)), [[R]],
                              x0=[0.2, 0.3], seed=8)
    assert np.mean(data.x[:, 1] >= 0.8) > 0.05          # the lower tank is full 5+ % of the time
    # The height starts at the highest level measured, as sysid fit starts it.
    start = dict(TANKS2, k_pump=0.012, k_valve1=0.02, k_valve2=0.024, offset=0.0,
                 height=float(data.y.max()))
    free = [*default_free('tanks2'), 'offset', 'height']
    fit = fit_greybox(cascaded_tanks_model, start, u, data.y[:, 0], free=free, family='tanks2')
    # Tolerance: 2 % on the flows and the height, 5 mm on the offset, and each within 4
    # of its standard deviations (the overflow makes the cost kinked in height).
    figures.append(', '.join(f'{n} {fit.estimate[n]:.5g} (true {true[n]:.5g}, std '
                             f'{fit.std[n]:.2g})' for n in free)
                   + f'; validation NRMSE fit {fit.nrmse_validation:.2f} %')
    for name in free:
        value = true[name]
        assert abs(fit.estimate[name] - value) < 4 * fit.std[name] + 1e-12, (name, fit.estimate)
        tol = 0.005 if name == 'offset' else 0.02 * value
        assert abs(fit.estimate[name] - value) < tol, (name, fit.estimate[name], value)
    assert fit.nrmse_validation is not None and fit.nrmse_validation > 80.0


def test_entry_point_model_with_named_free_parameters(tmp_path: Path) -> None:
    (tmp_path / 'user_valve.py').write_text(
        'import numpy as np\n'
        'from sysid.models.nonlinear import NonlinearModel\n'
        'def plant(p):\n'
        '    # a tank whose valve follows a power law h**alpha\n'
        '    f = lambda x, u: np.array([p["b"] * u[0] - p["c"] * max(x[0], 0.0) ** p["alpha"]])\n'
        '    return NonlinearModel(f=f, h=lambda x, u: x.copy(), n=1, m=1, p=1, dt=p["dt"],\n'
        '                          lower=np.zeros(1), substeps=2)\n')
    family = f'entry:{tmp_path / "user_valve.py"}:plant'
    factory = model_factory(family)
    true = {'dt': DT, 'b': 0.01, 'c': 0.02, 'alpha': 0.6}
    u = _prbs(450, 1.2, 0.7, 9)
    data = simulate_nonlinear(factory(true), u, [[0.0]], [[R]], x0=[0.3], seed=9)
    fit = fit_greybox(factory, dict(true, c=0.03, alpha=0.5), u, data.y[:, 0],
                      free=['c', 'alpha'], family=family)
    for name in ('c', 'alpha'):
        assert abs(fit.estimate[name] - true[name]) < 4 * fit.std[name], (name, fit.estimate)
    assert fit.parameters['b'] == 0.01


def test_errors_name_what_is_wrong() -> None:
    u = _prbs(200, 1.2, 0.7, 1)
    data = simulate_nonlinear(tank_model(TANK), u, [[0.0]], [[R]], x0=[0.3], seed=1)
    with pytest.raises(ConfigError, match="free parameter 'k_leak' has no starting value"):
        fit_greybox(tank_model, TANK, u, data.y[:, 0], free=['k_leak'])
    with pytest.raises(IdentificationError, match='do not determine k_pump .not separable'):
        fit_greybox(tank_model, TANK, u, data.y[:, 0], free=['area', 'k_pump', 'k_valve'],
                    strict=True)
    with pytest.raises(ConfigError, match='validation fraction'):
        fit_greybox(tank_model, TANK, u, data.y[:, 0], free=['k_pump'],
                    validation_fraction=1.0)


def test_a_quantity_the_data_do_not_determine_is_named_held_and_the_fit_goes_on() -> None:
    # The level equation depends on k_pump / area and k_valve / area only: with all three
    # free one of them is not determined. Named, held at its start, and the others fitted.
    u = _prbs(200, 1.2, 0.7, 1)
    data = simulate_nonlinear(tank_model(TANK), u, [[0.0]], [[R]], x0=[0.3], seed=1)
    fit = fit_greybox(tank_model, TANK, u, data.y[:, 0], free=['area', 'k_pump', 'k_valve'],
                      family='tank')
    assert list(fit.undetermined) == ['k_pump']
    assert 'condition number' in fit.undetermined['k_pump']
    assert fit.parameters['k_pump'] == TANK['k_pump'] and 'k_pump' not in fit.free
    assert fit.estimate['k_valve'] / fit.estimate['area'] == pytest.approx(0.02, rel=0.02)
    assert any('k_pump held at its start' in note for note in fit.notes)
    # A height the levels never reach does not change the output: held too.
    fit = fit_greybox(tank_model, dict(TANK, height=5.0), u, data.y[:, 0],
                      free=['k_pump', 'k_valve', 'height'], family='tank')
    assert fit.undetermined == {'height': 'it does not change the output over the record'}


def test_tanks2_on_a_rig_like_record_recovers_overflow_offset_and_validates(
        figures: list[str]) -> None:
    # An independent simulation of a two-tank rig (tests/sysid/realistic_records.py: its
    # own integration, not the package's model): Ts 4 s, 1024 samples, the upper tank
    # overflowing (30 % reaching the lower one), a sensor offset of 0.6 V and gain 0.8,
    # levels near empty, AR(1) noise of std 0.02 V, quantized to 5 mV. With the sensor gain
    # fixed at 1 the levels are in volts: k_pump 0.016, k_valve1 0.0447, k_valve2 0.0492,
    # height 8.0 in those units. Started as sysid fit starts it.
    from realistic_records import cascaded_tank_record
    record = cascaded_tank_record()
    k_pump, k_valve = equation_error_start(record.u, record.y, record.dt)
    start = {'dt': record.dt, 'k_pump': k_pump, 'k_valve1': k_valve, 'k_valve2': k_valve,
             'offset': 0.0, 'height': float(record.y.max()), 'overflow': 0.5}
    free = ['k_pump', 'k_valve1', 'k_valve2', 'offset', 'height', 'overflow']
    fit = fit_greybox(cascaded_tanks_model, start, record.u, record.y, free=free,
                      family='tanks2')
    noise = 0.02  # the AR(1) noise's std (the 5 mV quantization adds 1.4 mV)
    figures.append(', '.join(f'{n} {fit.estimate[n]:.4g}' for n in free)
                   + f'; validation RMS {fit.rms_validation:.4f} V (noise {noise:.3f} V), '
                     f'fit {fit.nrmse_validation:.2f} %')
    # Tolerances: the validation error within 1.3 times the noise (the free run cannot
    # follow the AR(1) noise), the physical constants within 5 % and the offset within
    # 0.02 V, the overflow fraction within 0.05.
    assert fit.rms_validation is not None and fit.rms_validation < 1.3 * noise
    for name, value in (('k_pump', 0.016), ('k_valve1', 0.0447), ('k_valve2', 0.0492),
                        ('height', 8.0)):
        assert fit.estimate[name] == pytest.approx(value, rel=0.05), name
    assert fit.estimate['offset'] == pytest.approx(0.6, abs=0.02)
    assert fit.estimate['overflow'] == pytest.approx(0.3, abs=0.05)
    assert len(fit.starts) == 8 and sum(s.rms is not None for s in fit.starts) == 3
