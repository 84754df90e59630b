"""Tests of sysid.excitation: each kind's values, random access, parameter errors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sysid.errors import ConfigError
from sysid.sim.excitation import EXCITATION_KINDS, make_excitation


@pytest.mark.parametrize('kind', EXCITATION_KINDS)
def test_value_is_random_access_and_equals_signal(kind: str, tmp_path: Path) -> None:
    played = tmp_path / 'u.csv'  # for 'file': two columns, one per input, no header
    np.savetxt(played, np.random.default_rng(0).standard_normal((300, 2)), delimiter=',')
    exc = make_excitation(kind, dt=0.1, level=0.5, amplitude=2.0, step_time=1.0, period=0.3,
                          f0=0.1, f1=2.0, sweep_time=7.0, inputs=2, seed=4,
                          file=str(played) if kind == 'file' else '')
    sig = exc.signal(300)
    assert sig.shape == (300, 2)
    for k in (299, 0, 137, 5, 70, 71):  # any order: no hidden state
        np.testing.assert_array_equal(exc.value(k), sig[k])
    np.testing.assert_array_equal(sig, exc.signal(300))


def test_constant_and_step_switch_exactly_at_step_time() -> None:
    np.testing.assert_array_equal(make_excitation('constant', dt=0.1, level=3.0).signal(4),
                                  3.0)
    # 30 * 0.1 = 3.0000000000000004 and 29 * 0.1 = 2.9000000000000004: round-off must not
    # move the step by a sample.
    u = make_excitation('step', dt=0.1, level=1.0, amplitude=2.0, step_time=3.0).signal(40)
    np.testing.assert_array_equal(u[:30, 0], 1.0)
    np.testing.assert_array_equal(u[30:, 0], 3.0)


def test_updown_is_a_square_wave() -> None:
    u = make_excitation('updown', dt=0.1, level=-1.0, amplitude=2.0, period=0.5).signal(25)
    expect = np.repeat([-1.0, 1.0, -1.0, 1.0, -1.0], 5)
    np.testing.assert_array_equal(u[:, 0], expect)


def test_prbs_is_a_held_maximum_length_sequence() -> None:
    bits, hold = 6, 4  # period 0.4 s at dt 0.1 s: every bit spans 4 samples
    exc = make_excitation('prbs', dt=0.1, level=1.0, amplitude=0.5, period=0.4,
                          prbs_bits=bits, inputs=2, seed=1)
    length = 2 ** bits - 1
    u = exc.signal(hold * length * 2)
    assert set(np.unique(u)) == {0.5, 1.5}
    held = u.reshape(-1, hold, 2)
    assert np.all(held == held[:, :1, :])
    seq = held[:, 0, :]
    np.testing.assert_array_equal(seq[:length], seq[length:])  # repeats after 2^bits - 1
    # Maximum-length property: 2^(bits-1) ones per period, and a two-valued
    # autocorrelation (N at lag 0, -1 elsewhere) of the +/-1 sequence.
    chips = (seq[:length, 0] - 1.0) / 0.5
    assert np.sum(chips > 0) == 2 ** (bits - 1)
    circ = [np.dot(chips, np.roll(chips, lag)) for lag in range(length)]
    assert circ[0] == length and np.all(np.array(circ[1:]) == -1)
    assert not np.array_equal(seq[:, 0], seq[:, 1])  # each input its own shift
    other = make_excitation('prbs', dt=0.1, period=0.4, prbs_bits=bits, seed=2).signal(200)
    assert not np.array_equal(other[:, 0] > 0, u[:200, 0] > 1.0)


def test_chirp_is_a_repeating_linear_sine_sweep() -> None:
    dt, f0, f1, sweep = 0.05, 0.1, 2.0, 10.0
    exc = make_excitation('chirp', dt=dt, level=1.0, amplitude=0.5, f0=f0, f1=f1,
                          sweep_time=sweep)
    u = exc.signal(400)[:, 0]
    t = np.arange(200) * dt
    phase = 2 * np.pi * (f0 * t + 0.5 * (f1 - f0) / sweep * t ** 2)
    np.testing.assert_allclose(u[:200], 1.0 + 0.5 * np.sin(phase), rtol=0, atol=1e-12)
    np.testing.assert_allclose(u[200:], u[:200], rtol=0, atol=1e-12)  # restarts each sweep


@pytest.mark.parametrize('kwargs, match', [
    (dict(kind='noise', dt=0.1), r'excitation\.type .*constant, step, prbs, chirp, updown'),
    (dict(kind='step', dt=0.0), r'excitation\.dt must be > 0'),
    (dict(kind='prbs', dt=0.1, period=0.0), r'excitation\.period must be > 0'),
    (dict(kind='chirp', dt=0.1, sweep_time=-1.0), r'excitation\.sweep_time must be > 0'),
    (dict(kind='chirp', dt=0.1, f1=0.0), r'excitation\.f1 must be > 0'),
    (dict(kind='chirp', dt=0.1, f0=-0.1), r'excitation\.f0 must be >= 0'),
    (dict(kind='chirp', dt=0.1, f1=6.0), r'excitation\.f1 must not exceed the Nyquist'),
    (dict(kind='step', dt=0.1, step_time=-1.0), r'excitation\.step_time must be >= 0'),
    (dict(kind='step', dt=0.1, level=float('nan')), r'excitation\.level must be a finite'),
    (dict(kind='step', dt=0.1, amplitude='big'), r'excitation\.amplitude must be a number'),
    (dict(kind='prbs', dt=0.1, inputs=0), r'excitation\.inputs must be an integer >= 1'),
    (dict(kind='prbs', dt=0.1, seed=-3), r'excitation\.seed must be an integer >= 0'),
    (dict(kind='prbs', dt=0.1, prbs_bits=40), r'excitation\.prbs_bits must be <= 24'),
])
def test_bad_parameters_raise_config_error_naming_them(kwargs: dict, match: str) -> None:
    kind = kwargs.pop('kind')
    with pytest.raises(ConfigError, match=match):
        make_excitation(kind, **kwargs)


def test_bad_sample_index() -> None:
    exc = make_excitation('constant', dt=0.1)
    with pytest.raises(ConfigError, match='sample index k'):
        exc.value(-1)
    with pytest.raises(ConfigError, match='number of samples N'):
        exc.signal(-2)
