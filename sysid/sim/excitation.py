"""
Input signals for identification experiments, random-access by sample index.

A node asks for u_k at sample k (:meth:`Excitation.value`); an offline run asks for the
whole (N, m) signal (:meth:`Excitation.signal`). Both go through the same vectorised code,
so they agree sample by sample.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import signal as sps

from sysid.checks import as_count, as_number, as_positive
from sysid.errors import ConfigError

__all__ = ['EXCITATION_KINDS', 'Excitation', 'make_excitation']

Array = NDArray[np.float64]

EXCITATION_KINDS = ('constant', 'step', 'prbs', 'chirp', 'updown')

# Sample times k*dt that land on a switching time up to round-off count as "at" it
# (e.g. 30 * 0.1 = 3.0000000000000004 must switch at step_time = 3.0).
_EPS = 1e-9


@dataclass(frozen=True)
class Excitation:
    """
    A deterministic input signal u_k = value(k), k = 0, 1, ... (sample period dt [s]).

    Build it with :func:`make_excitation`, which checks the parameters. Every input gets
    the same signal except for 'prbs', where each input has its own shift of the
    maximum-length sequence (nearly uncorrelated inputs).

    """

    kind: str
    dt: float
    level: float = 0.0
    amplitude: float = 1.0
    step_time: float = 0.0
    period: float = 1.0
    f0: float = 0.01
    f1: float = 1.0
    sweep_time: float = 100.0
    seed: int = 0
    inputs: int = 1
    prbs_bits: int = 10
    _prbs: Array = field(default_factory=lambda: np.zeros((0, 0)), repr=False, compare=False)

    def value(self, k: int) -> Array:
        """
        Return the input u_k of sample k.

        Parameters
        ----------
        k : int
            Sample index, >= 0 (time k*dt [s] from the start of the run).

        Returns
        -------
        (m,) ndarray
            Input vector, m = ``inputs``.

        """
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
            raise ConfigError(f'the sample index k must be a non-negative integer; got {k!r}')
        return np.asarray(self._at(np.array([int(k)]))[0], dtype=float)

    def signal(self, N: int) -> Array:
        """
        Return the first N samples, time-major.

        Parameters
        ----------
        N : int
            Number of samples, >= 0.

        Returns
        -------
        (N, m) ndarray
            u_0 .. u_{N-1}, row k equal to ``value(k)``.

        """
        if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 0:
            raise ConfigError(f'the number of samples N must be a non-negative integer; got {N!r}')
        return self._at(np.arange(int(N)))

    def _at(self, k: NDArray[np.int_]) -> Array:
        t = np.asarray(k * self.dt, dtype=float)
        if self.kind == 'prbs':
            index = np.floor(t / self.period + _EPS).astype(np.int64) % self._prbs.shape[1]
            bits = self._prbs[:, index].T
            return np.asarray(self.level + self.amplitude * (2.0 * bits - 1.0), dtype=float)
        return np.repeat(self._common(t)[:, None], self.inputs, axis=1)

    def _common(self, t: Array) -> Array:
        if self.kind == 'constant':
            return np.full(t.shape, self.level)
        if self.kind == 'step':
            shape = (t + _EPS >= self.step_time).astype(float)
        elif self.kind == 'updown':
            shape = (np.floor(t / self.period + _EPS).astype(np.int64) % 2 == 1).astype(float)
        else:  # chirp: phi=-90 degrees turns scipy's cosine into a sine that starts at 0.
            shape = np.asarray(sps.chirp(np.mod(t, self.sweep_time), f0=self.f0,
                                         t1=self.sweep_time, f1=self.f1, method='linear',
                                         phi=-90.0), dtype=float)
        return np.asarray(self.level + self.amplitude * shape, dtype=float)


def _number(name: str, value: Any) -> float:
    return as_number(f'excitation.{name}', value)


def _positive(name: str, value: Any, unit: str) -> float:
    return as_positive(f'excitation.{name}', value, unit)


def _integer(name: str, value: Any, low: int) -> int:
    return as_count(f'excitation.{name}', value, low)


def _prbs_table(bits: int, inputs: int, seed: int) -> Array:
    """
    One period (2^bits - 1 bits) of ``scipy.signal.max_len_seq`` per input, (inputs, L).

    The seed picks each input's non-zero initial register state, i.e. a shift of the
    sequence, with ``numpy.random.default_rng(seed)``.
    """
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(inputs):
        state = rng.integers(0, 2, size=bits)
        if not state.any():
            state[0] = 1
        rows.append(sps.max_len_seq(bits, state=state)[0].astype(float))
    return np.array(rows)


def make_excitation(kind: str, *, dt: float, level: float = 0.0, amplitude: float = 1.0,
                    step_time: float = 0.0, period: float = 1.0, f0: float = 0.01,
                    f1: float = 1.0, sweep_time: float = 100.0, seed: int = 0,
                    inputs: int = 1, prbs_bits: int = 10) -> Excitation:
    """
    Build and check an excitation signal.

    Kinds (t = k*dt):

    - 'constant': u = level.
    - 'step': level for t < step_time, level + amplitude from step_time on.
    - 'prbs': level +/- amplitude; a maximum-length pseudo-random binary sequence from
      ``scipy.signal.max_len_seq`` (``prbs_bits`` register bits, period 2^bits - 1 bits,
      repeating), each bit held for ``period`` s; ``seed`` selects the register's start
      state, so different seeds give shifted sequences.
    - 'chirp': level + amplitude * sin(phase) of a linear sweep from f0 to f1 Hz over
      sweep_time s (``scipy.signal.chirp``), restarting every sweep_time s.
    - 'updown': square wave, level for period s, then level + amplitude for period s, ...

    Parameters
    ----------
    kind : str
        One of 'constant', 'step', 'prbs', 'chirp', 'updown'.
    dt : float
        Sample period [s], > 0.
    level : float
        Base value [input units].
    amplitude : float
        Step height, PRBS deviation or sine amplitude [input units].
    step_time : float
        Time of the step [s], >= 0.
    period : float
        PRBS bit length or half period of 'updown' [s], > 0.
    f0, f1 : float
        Start and end frequency of the chirp [Hz]; 0 <= f0, 0 < f1, both <= 1/(2 dt).
    sweep_time : float
        Duration of one chirp sweep [s], > 0.
    seed : int
        PRBS seed, >= 0.
    inputs : int
        Number of inputs m, >= 1.
    prbs_bits : int
        Length of the PRBS shift register, 2..24.

    Returns
    -------
    Excitation
        Signal with ``value(k) -> (m,)`` and ``signal(N) -> (N, m)``.

    """
    if kind not in EXCITATION_KINDS:
        raise ConfigError(f'excitation.type (the excitation kind) must be one of '
                          f'{", ".join(EXCITATION_KINDS)}; got {kind!r}')
    dt_s = _positive('dt', dt, 's (the sample period)')
    nyquist = 0.5 / dt_s
    f0_hz, f1_hz = _number('f0', f0), _positive('f1', f1, 'Hz')
    if f0_hz < 0:
        raise ConfigError(f'excitation.f0 must be >= 0 Hz; got {f0!r}')
    for name, value in (('f0', f0_hz), ('f1', f1_hz)):
        if kind == 'chirp' and value > nyquist:
            raise ConfigError(f'excitation.{name} must not exceed the Nyquist frequency '
                              f'1/(2 dt) = {nyquist:g} Hz; got {value!r}')
    step_s = _number('step_time', step_time)
    if step_s < 0:
        raise ConfigError(f'excitation.step_time must be >= 0 s; got {step_time!r}')
    bits = _integer('prbs_bits', prbs_bits, 2)
    if bits > 24:
        raise ConfigError(f'excitation.prbs_bits must be <= 24; got {prbs_bits!r}')
    m, seed_i = _integer('inputs', inputs, 1), _integer('seed', seed, 0)
    table = _prbs_table(bits, m, seed_i) if kind == 'prbs' else np.zeros((0, 0))
    return Excitation(kind=kind, dt=dt_s, level=_number('level', level),
                      amplitude=_number('amplitude', amplitude), step_time=step_s,
                      period=_positive('period', period, 's'), f0=f0_hz, f1=f1_hz,
                      sweep_time=_positive('sweep_time', sweep_time, 's'), seed=seed_i,
                      inputs=m, prbs_bits=bits, _prbs=table)
