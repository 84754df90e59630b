"""
Normalization as a preprocessing step, and the models scaled back to physical units.

Plant (known answer): y = 0.002 + 1e-4 (q^-1 + 0.5 q^-2) / (1 - 1.5 q^-1 + 0.7 q^-2)
(u - 200) + noise, u = 200 +/- 50 random binary (bits of 2 samples, seed 2), dt = 0.1 s, 3000
samples; noise: white of std 1e-4 for ARX (equation error, seed 0) and output error of std
5e-4 otherwise (seed 1). The signals are far from unit size (u ~ 200, y ~ 0.01), the case
that normalization is for; the fits are equivariant under the scaling, so a fit on
normalized data, scaled back, must equal the fit on the raw data up to round-off (least
squares, subspace) or the optimizer's tolerance (prediction error).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import signal as sps

from sysid import write_joint_state_bag
from sysid.cli import main
from sysid.errors import IdentificationError
from sysid.ident.data import IOData
from sysid.ident.polynomial.fit import fit_polynomial
from sysid.ident.preprocess import detrend, normalize, prepare, split
from sysid.ident.subspace.fit import fit_subspace
from sysid.io.modelfile import read_model_file
from sysid.sim.excitation import make_excitation

N, DT, U0, Y0, GAIN = 3000, 0.1, 200.0, 0.002, 1e-4
A_TRUE, B_TRUE = [1.0, -1.5, 0.7], [1.0, 0.5]
ORDERS = {'arx': dict(na=2, nb=2), 'armax': dict(na=2, nb=2, nc=1), 'oe': dict(nb=2, nf=2),
          'bj': dict(nb=2, nc=1, nd=1, nf=2)}


def record(equation_error: bool) -> IOData:
    u = make_excitation('rbs', dt=DT, level=U0, amplitude=50.0, period=2 * DT,
                        seed=2).signal(N)[:, 0]
    du = u - U0
    if equation_error:
        e = 1e-4 * np.random.default_rng(0).standard_normal(N)
        dy = sps.lfilter([0.0, *[GAIN * b for b in B_TRUE]], A_TRUE, du) + \
            sps.lfilter([1.0], A_TRUE, e)
    else:
        dy = sps.lfilter([0.0, *[GAIN * b for b in B_TRUE]], A_TRUE, du) + \
            5e-4 * np.random.default_rng(1).standard_normal(N)
    return IOData.from_arrays(u, Y0 + dy, DT)


def free_run(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
             u: np.ndarray) -> np.ndarray:
    """y = C x + D u from x = 0 (deviations), (N, p)."""
    x = np.zeros(A.shape[0])
    out = np.empty((u.shape[0], C.shape[0]))
    for k, uk in enumerate(u):
        out[k] = C @ x + D @ uk
        x = A @ x + B @ uk
    return out


def test_normalize_divides_by_the_std_and_keeps_the_way_back() -> None:
    raw = record(True)
    rec = normalize(detrend(prepare(raw)))
    assert np.std(rec.data.u) == pytest.approx(1.0, abs=1e-12)
    assert np.std(rec.data.y) == pytest.approx(1.0, abs=1e-12)
    assert rec.u_scale == pytest.approx(np.std(raw.u), rel=1e-12)
    assert rec.y_scale == pytest.approx(np.std(raw.y), rel=1e-12)
    np.testing.assert_allclose(rec.raw_u, raw.u, rtol=1e-12)
    np.testing.assert_allclose(rec.raw_y, raw.y, rtol=1e-12, atol=1e-15)
    assert rec.steps[-1].startswith(f'normalize: u / {np.std(raw.u):.6g}, y / ')
    # Detrend after normalize gives the same operating point in physical units.
    other = detrend(normalize(prepare(raw)))
    assert other.u0 == pytest.approx(rec.u0, rel=1e-12)
    assert other.y0 == pytest.approx(rec.y0, rel=1e-12)
    np.testing.assert_allclose(other.raw_y, raw.y, rtol=1e-12, atol=1e-15)
    est, val = split(rec, 0.3)
    assert val.u_scale == rec.u_scale and val.y_scale == rec.y_scale
    constant = IOData.from_arrays(np.ones(50), np.arange(50.0), DT)
    with pytest.raises(IdentificationError, match='the input is constant'):
        normalize(prepare(constant))


@pytest.mark.parametrize('structure', ['arx', 'armax', 'oe', 'bj'])
def test_polynomial_models_come_back_in_physical_units(structure: str) -> None:
    data = record(structure in ('arx', 'armax'))
    plain = detrend(prepare(data))
    scaled = normalize(plain)
    ref = fit_polynomial(structure, plain.data.u, plain.data.y, dt=DT, nk=1, u0=plain.u0,
                         y0=plain.y0, **ORDERS[structure])
    norm = fit_polynomial(structure, scaled.data.u, scaled.data.y, dt=DT, nk=1,
                          u0=scaled.u0, y0=scaled.y0, **ORDERS[structure])
    back = norm.rescaled(scaled.u_scale, scaled.y_scale)
    # Known answer: B = 1e-4 (1 + 0.5 q^-1) after nk = 1, A F = 1 - 1.5 q^-1 + 0.7 q^-2
    # (2 % on b: output noise std 5e-4 against a signal of std ~4e-3; 0.01 on the poles).
    np.testing.assert_allclose(back.B, GAIN * np.array(B_TRUE), rtol=0.02, atol=2e-6)
    np.testing.assert_allclose(np.convolve(back.A, back.F), A_TRUE, atol=0.01)
    # Against the fit on the raw deviations: least squares is equivariant (round-off);
    # the prediction-error fits stop at their optimizer's tolerance (1e-6 relative).
    tol = 1e-9 if structure == 'arx' else 1e-5
    np.testing.assert_allclose(back.parameters, ref.parameters, rtol=tol,
                               atol=tol * np.abs(ref.parameters).max())
    np.testing.assert_allclose(back.std, ref.std, rtol=100 * tol)
    assert back.noise_variance == pytest.approx(ref.noise_variance, rel=100 * tol)
    assert back.u0 == ref.u0 and back.y0 == ref.y0
    np.testing.assert_allclose(back.simulate(data.u), ref.simulate(data.u), rtol=0,
                               atol=100 * tol * np.std(data.y))
    assert back.provenance[-1].startswith('scaled back to physical units')


def test_subspace_model_comes_back_in_physical_units() -> None:
    data = record(False)
    plain = detrend(prepare(data))
    scaled = normalize(plain)
    ref = fit_subspace(plain.data.u, plain.data.y, dt=DT, order=2, feedthrough=False,
                       u0=[plain.u0], y0=[plain.y0])
    back = fit_subspace(scaled.data.u, scaled.data.y, dt=DT, order=2, feedthrough=False,
                        u0=[scaled.u0], y0=[scaled.y0]).rescaled([scaled.u_scale],
                                                                 [scaled.y_scale])
    # The state basis differs (a similarity); poles, Markov parameters, the noise model's
    # C K and R do not (round-off: 1e-9 relative).
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(back.model.A)),
                               np.sort_complex(np.linalg.eigvals(ref.model.A)), atol=1e-9)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(back.model.A)),
                               np.sort_complex(np.roots(A_TRUE)), atol=0.01)
    np.testing.assert_allclose(back.model.C @ back.K, ref.model.C @ ref.K, rtol=1e-9)
    np.testing.assert_allclose(back.R, ref.R, rtol=1e-9)
    np.testing.assert_allclose(back.simulate(data.u), ref.simulate(data.u), rtol=0,
                               atol=1e-9 * np.std(data.y))
    markov = back.model.C @ back.model.B
    assert markov[0, 0] == pytest.approx(GAIN * B_TRUE[0], rel=0.02)


@pytest.fixture(scope='module')
def bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, IOData]:
    data = record(False)
    path = tmp_path_factory.mktemp('normalize') / 'bag'
    write_joint_state_bag(path, {'plant/input': (data.t, ['u'], data.u[:, None]),
                                 'plant/measurement': (data.t, ['y'], data.y[:, None])})
    return path, data


@pytest.mark.parametrize('model, orders', [
    ('arx', ['--na', '2', '--nb', '2', '--nk', '1']),
    ('oe', ['--nb', '2', '--nf', '2', '--nk', '1']),
    ('ss', ['--order', '2', '--nk', '1']),
])
def test_params_file_after_normalize_simulates_like_the_plain_one(
        bag: tuple[Path, IOData], tmp_path: Path, capsys: pytest.CaptureFixture[str],
        model: str, orders: list[str]) -> None:
    path, data = bag
    files, reports = {}, {}
    for flag in ('', '--normalize'):
        out = tmp_path / f'{model}{flag}.yaml'
        assert main(['fit', str(path), '--model', model, *orders, *([flag] if flag else []),
                     '--out', str(out)]) == 0
        files[flag], reports[flag] = out, capsys.readouterr().out
    assert 'step: normalize: u / ' in reports['--normalize']
    assert 'step: normalize' not in reports[''] and 'scaled back' not in reports['']
    text = files['--normalize'].read_text()
    assert '# step: normalize: u / ' in text  # the provenance in the params file
    plain, norm = (read_model_file(files[f]) for f in ('', '--normalize'))
    np.testing.assert_allclose(norm.u0, plain.u0, rtol=1e-12)
    np.testing.assert_allclose(norm.y0, plain.y0, rtol=1e-12)
    u = data.u[:, None] - plain.u0
    sims = [im.y0 + free_run(im.model.A, im.model.B, im.model.C, im.model.D, u)
            for im in (plain, norm)]
    # Free run from rest over the whole record, as the plant node would: equal to 1e-6 of
    # the output's std (the OE fit's optimizer tolerance; ARX and ss agree to ~1e-12).
    err = float(np.max(np.abs(sims[1] - sims[0])))
    assert err <= 1e-6 * np.std(data.y), err
    np.testing.assert_allclose(norm.R, plain.R, rtol=1e-5)
    np.testing.assert_allclose(norm.model.C @ norm.K, plain.model.C @ plain.K, rtol=1e-4,
                               atol=1e-9)


def test_normalize_is_refused_for_fopdt(capsys: pytest.CaptureFixture[str]) -> None:
    bag = Path(__file__).resolve().parents[2] / 'bags' / 'fopdt_prbs'
    assert main(['fit', str(bag), '--normalize']) == 1
    assert capsys.readouterr().err.strip().startswith(
        'sysid: error: --normalize is an option of --model arx|armax|oe|bj|ss')
