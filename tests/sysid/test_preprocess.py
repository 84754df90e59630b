"""Preprocessing steps: what each does to the samples, the operating point and the provenance."""
from __future__ import annotations

import numpy as np
import pytest

from sysid.errors import ConfigError
from sysid.ident.data import IOData
from sysid.ident.preprocess import (
    bandpass,
    clip_outliers,
    detrend,
    downsample,
    lowpass,
    prepare,
    remove_delay,
    resample,
    split,
)


def data(N: int = 1000, dt: float = 0.1) -> IOData:
    rng = np.random.default_rng(0)
    u = 5.0 + np.sign(rng.standard_normal(N))
    y = 2.0 + np.convolve(u - 5.0, np.ones(5) / 5, mode='full')[:N] + 0.01 * rng.standard_normal(N)
    return IOData.from_arrays(u, y, dt)


def test_detrend_keeps_the_operating_point() -> None:
    raw = data()
    rec = detrend(prepare(raw))
    assert abs(rec.data.u.mean()) < 1e-12 and abs(rec.data.y.mean()) < 1e-12
    np.testing.assert_allclose(rec.data.u + rec.u0, raw.u, atol=1e-12)
    np.testing.assert_allclose(rec.data.y + rec.y0, raw.y, atol=1e-12)
    assert rec.steps[-1].startswith('detrend mean')
    lin = detrend(prepare(IOData.from_arrays(raw.u + raw.t, raw.y, raw.dt)), 'linear')
    assert abs(np.polyfit(lin.data.t, lin.data.u, 1)[0]) < 1e-9
    assert 'slopes 0.998/s (u)' in lin.steps[-1]  # 1/s plus what the binary input adds


def test_filters_keep_low_frequencies_and_the_mean() -> None:
    t = np.arange(2000) * 0.1
    slow, fast = np.sin(2 * np.pi * 0.05 * t), np.sin(2 * np.pi * 2.0 * t)
    rec = prepare(IOData.from_arrays(3.0 + slow + fast, slow + fast, 0.1))
    low = lowpass(rec, 0.5)
    inner = slice(200, 1800)  # away from the ends of the zero-phase filter
    np.testing.assert_allclose(low.data.y[inner], slow[inner], atol=0.01)
    assert low.data.u.mean() == pytest.approx(3.0, abs=0.01)
    band = bandpass(rec, 1.0, 3.0)
    np.testing.assert_allclose(band.data.y[inner], fast[inner], atol=0.02)
    with pytest.raises(ConfigError, match='Nyquist'):
        lowpass(rec, 6.0)


def test_downsample_resample_split_and_delay() -> None:
    rec = prepare(data())
    down = downsample(rec, 4)
    assert down.data.dt == pytest.approx(0.4) and down.data.N == 250
    res = resample(rec, 0.25)
    assert res.data.dt == 0.25 and res.data.N == int(99.9 / 0.25) + 1
    est, val = split(rec, 0.25)
    assert (est.data.N, val.data.N) == (750, 250)
    shifted = remove_delay(rec, 3)
    np.testing.assert_array_equal(shifted.data.y, rec.data.y[3:])
    np.testing.assert_array_equal(shifted.data.u, rec.data.u[:-3])
    assert shifted.delay == 3 and 'remove delay: 3 samples' in shifted.steps[-1]


def test_outliers_are_clipped_and_reported() -> None:
    t = np.arange(1000) * 0.1
    clean = np.sin(0.2 * t) + 0.01 * np.random.default_rng(1).standard_normal(1000)
    y = clean.copy()
    y[[100, 500, 900]] += [5.0, -4.0, 6.0]
    rec = clip_outliers(prepare(IOData.from_arrays(np.sign(np.sin(t)), y, 0.1)))
    assert '3 sample(s)' in rec.steps[-1] and 'at 10 s, 50 s, 90 s' in rec.steps[-1]
    assert np.max(np.abs(rec.data.y - clean)) < 0.05
