"""
Input signals for identification experiments, random-access by sample index.

A node asks for u_k at sample k (:meth:`Excitation.value`); an offline run asks for the
whole (N, m) signal (:meth:`Excitation.signal`). Both go through the same vectorised code,
so they agree sample by sample. Kind 'file' plays the rows of a CSV file
(:mod:`sysid.io.excitation_file` reads it).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy import signal as sps

from sysid.checks import as_count, as_number, as_positive
from sysid.errors import ConfigError

__all__ = ['AT_END', 'CHIRP_METHODS', 'EXCITATION_KINDS', 'Excitation', 'PrbsDesign',
           'crest_factor', 'make_excitation', 'prbs_design', 'schroeder_phases']

Array = NDArray[np.float64]

EXCITATION_KINDS = ('constant', 'step', 'prbs', 'chirp', 'updown', 'rbs', 'multisine',
                    'file')
CHIRP_METHODS = ('linear', 'logarithmic')
#: What a played file does after its last row: the run ends there (default), the last
#: value is held, or the file starts again.
AT_END = ('stop', 'hold', 'repeat')
# Bits in the table of the random binary signal; it repeats after this many bits.
_RBS_BITS = 1 << 16

# Sample times k*dt that land on a switching time up to round-off count as "at" it
# (e.g. 30 * 0.1 = 3.0000000000000004 must switch at step_time = 3.0).
_EPS = 1e-9


@dataclass(frozen=True)
class Excitation:
    """
    A deterministic input signal u_k = value(k), k = 0, 1, ... (sample period dt [s]).

    Build it with :func:`make_excitation`, which checks the parameters. Every input gets
    the same signal except for 'prbs', where each input has its own shift of the
    maximum-length sequence (nearly uncorrelated inputs), and 'file' with one column per
    input.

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
    chirp_method: str = 'linear'
    harmonics: tuple[int, ...] = ()
    file: str = ''
    column: str = ''
    at_end: str = 'stop'
    _played: Array = field(default_factory=lambda: np.zeros((0, 0)), repr=False,
                           compare=False)
    _prbs: Array = field(default_factory=lambda: np.zeros((0, 0)), repr=False, compare=False)
    _scale: float = field(default=1.0, repr=False, compare=False)

    @property
    def ends_after(self) -> int | None:
        """Samples after which the signal ends (a file with at_end 'stop'), else None."""
        return self._played.shape[0] if self.kind == 'file' and self.at_end == 'stop' else None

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
        if self.kind == 'file':
            return self._from_file(k)
        t = np.asarray(k * self.dt, dtype=float)
        if self.kind in ('prbs', 'rbs'):
            index = np.floor(t / self.period + _EPS).astype(np.int64) % self._prbs.shape[1]
            bits = self._prbs[:, index].T
            return np.asarray(self.level + self.amplitude * (2.0 * bits - 1.0), dtype=float)
        return np.repeat(self._common(t)[:, None], self.inputs, axis=1)

    def _from_file(self, k: NDArray[np.int_]) -> Array:
        rows = self._played.shape[0]
        if self.at_end == 'repeat':
            return np.asarray(self._played[k % rows], dtype=float)
        if self.at_end == 'stop' and k.size and int(k.max()) >= rows:
            raise ConfigError(f'excitation.file {self.file} ends after {rows} samples '
                              f'(excitation.at_end: stop); sample {int(k.max())} was asked for')
        return np.asarray(self._played[np.minimum(k, rows - 1)], dtype=float)

    def _common(self, t: Array) -> Array:
        if self.kind == 'constant':
            return np.full(t.shape, self.level)
        if self.kind == 'step':
            shape = (t + _EPS >= self.step_time).astype(float)
        elif self.kind == 'updown':
            shape = (np.floor(t / self.period + _EPS).astype(np.int64) % 2 == 1).astype(float)
        elif self.kind == 'multisine':
            shape = _multisine(t, self.period, self.harmonics) / self._scale
        else:  # chirp: phi=-90 degrees turns scipy's cosine into a sine that starts at 0.
            shape = np.asarray(sps.chirp(np.mod(t, self.sweep_time), f0=self.f0,
                                         t1=self.sweep_time, f1=self.f1,
                                         method=self.chirp_method, phi=-90.0), dtype=float)
        return np.asarray(self.level + self.amplitude * shape, dtype=float)


def schroeder_phases(count: int) -> Array:
    """
    Schroeder's phases phi_k = -pi k (k - 1) / K, k = 1..K, for K equal-amplitude lines.

    They keep the crest factor of a multisine low (about 1.7 instead of up to sqrt(2 K)
    for equal phases); hand-written, as scipy has no multisine generator.

    """
    k = np.arange(1, count + 1)
    return np.asarray(-np.pi * k * (k - 1) / count, dtype=float)


def _multisine(t: Array, period: float, harmonics: Sequence[int]) -> Array:
    phases = schroeder_phases(len(harmonics))
    out = np.zeros(t.shape)
    for h, phi in zip(harmonics, phases):
        out += np.cos(2.0 * np.pi * h * t / period + phi)
    return out


def crest_factor(x: Any) -> float:
    """Peak over RMS of the zero-mean part of a signal: max |x - mean| / rms(x - mean)."""
    arr = np.asarray(x, dtype=float).reshape(-1)
    arr = arr - arr.mean()
    rms = float(np.sqrt(np.mean(arr ** 2)))
    return float(np.max(np.abs(arr))) / rms if rms else float('nan')


@dataclass(frozen=True)
class PrbsDesign:
    """
    A PRBS designed for a plant with time constant T and delay tau (:func:`prbs_design`).

    Attributes
    ----------
    bits : int
        Shift-register length n (period 2^n - 1 clock periods).
    clock_samples : int
        Clock period in samples (each bit held this long).
    bit_time : float
        Clock period Tc = clock_samples dt [s] (``excitation.period``).
    period_time : float
        Sequence period (2^n - 1) Tc [s].
    bandwidth_hz : float
        0.443 / Tc: the PRBS spectrum is within 3 dB of its low-frequency level up to here.
    plant_corner_hz : float
        1 / (2 pi T).

    """

    bits: int
    clock_samples: int
    bit_time: float
    period_time: float
    bandwidth_hz: float
    plant_corner_hz: float


def prbs_design(time_constant: float, dt: float, *, delay: float = 0.0,
                bandwidth_factor: float = 3.0) -> PrbsDesign:
    """
    Design rule for a maximum-length PRBS exciting a plant of time constant T.

    1. Bandwidth: a PRBS with clock period Tc has a power spectrum within 3 dB of its
       low-frequency level up to about 0.443/Tc (its sinc^2 envelope). Cover
       ``bandwidth_factor`` times the plant's corner frequency 1/(2 pi T):
       Tc <= 0.443 2 pi T / bandwidth_factor, rounded down to whole samples (>= 1).
    2. Low frequencies (Landau's rule): the longest pulse n Tc must outlast the rise of
       the plant, 2.2 T + tau (10-90 % rise of a first-order lag plus its delay), so the
       data show its static gain: n = ceil((2.2 T + tau) / Tc), between 3 and 24.

    Parameters
    ----------
    time_constant : float
        Dominant time constant T of the plant [s].
    dt : float
        Sample period [s].
    delay : float
        Plant delay tau [s].
    bandwidth_factor : float
        How far above the plant's corner frequency the excitation should reach.

    Returns
    -------
    PrbsDesign
        Register length, clock period and the resulting figures.

    """
    T = as_positive('time_constant', time_constant, 's')
    dt_s = as_positive('dt', dt, 's')
    factor = as_positive('bandwidth_factor', bandwidth_factor)
    tau = as_number('delay', delay)
    if tau < 0:
        raise ConfigError(f'delay must be >= 0 s; got {delay!r}')
    clock = max(1, int(math.floor(0.443 * 2.0 * math.pi * T / factor / dt_s + 1e-9)))
    tc = clock * dt_s
    bits = min(24, max(3, int(math.ceil((2.2 * T + tau) / tc - 1e-9))))
    return PrbsDesign(bits=bits, clock_samples=clock, bit_time=tc,
                      period_time=(2 ** bits - 1) * tc, bandwidth_hz=0.443 / tc,
                      plant_corner_hz=1.0 / (2.0 * math.pi * T))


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
                    inputs: int = 1, prbs_bits: int = 10, chirp_method: str = 'linear',
                    harmonics: Sequence[int] = (), file: str = '', column: str = '',
                    at_end: str = 'stop') -> Excitation:
    """
    Build and check an excitation signal.

    Kinds (t = k*dt):

    - 'constant': u = level.
    - 'step': level for t < step_time, level + amplitude from step_time on.
    - 'prbs': level +/- amplitude; a maximum-length pseudo-random binary sequence from
      ``scipy.signal.max_len_seq`` (``prbs_bits`` register bits, period 2^bits - 1 bits,
      repeating), each bit held for ``period`` s; ``seed`` selects the register's start
      state, so different seeds give shifted sequences.
    - 'chirp': level + amplitude * sin(phase) of a linear or logarithmic
      (``chirp_method``) sweep from f0 to f1 Hz over sweep_time s (``scipy.signal.chirp``),
      restarting every sweep_time s; the logarithmic sweep needs f0 > 0.
    - 'updown': square wave, level for period s, then level + amplitude for period s, ...
    - 'rbs': random binary signal, level +/- amplitude with a fair random sign per bit of
      ``period`` s (``numpy.random.default_rng(seed)``; repeats after 65536 bits).
    - 'multisine': level + amplitude * sum_k cos(2 pi h_k t / period + phi_k) / peak, the
      lines at the ``harmonics`` h_k of 1/period Hz with Schroeder's phases
      (:func:`schroeder_phases`), scaled so that its peak over a period is ``amplitude``.
      ``period`` should be a whole number of samples for an exact line spectrum.
    - 'file': row k of the CSV ``file`` is u_k, played as written (level and amplitude do
      not apply): ``column`` picks the column(s) (names or 0-based indices, comma
      separated; default the only data column), a time column's step must equal dt
      (:func:`sysid.io.excitation_file.read_excitation_csv`); after the last row
      ``at_end`` 'stop' ends the signal (:attr:`Excitation.ends_after`; the plant node
      stops there), 'hold' keeps the last row, 'repeat' starts again.

    Parameters
    ----------
    kind : str
        One of 'constant', 'step', 'prbs', 'chirp', 'updown', 'rbs', 'multisine', 'file'.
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
    chirp_method : str
        'linear' or 'logarithmic'.
    harmonics : sequence of int
        Multisine lines as multiples of 1/period (distinct, each >= 1, below Nyquist);
        default the first ten (or fewer, up to Nyquist).
    file : str
        'file': the CSV file to play.
    column : str
        'file': the column(s) to play.
    at_end : str
        'file': 'stop', 'hold' or 'repeat' after the last row.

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
    if chirp_method not in CHIRP_METHODS:
        raise ConfigError(f'excitation.chirp_method must be linear or logarithmic; got '
                          f'{chirp_method!r}')
    if kind == 'chirp' and chirp_method == 'logarithmic' and f0_hz <= 0:
        raise ConfigError(f'a logarithmic chirp needs excitation.f0 > 0 Hz; got {f0!r}')
    period_s = _positive('period', period, 's')
    lines = tuple(int(h) for h in harmonics)
    scale = 1.0
    if kind == 'multisine' and not lines:
        # Default: the first ten lines, or as many as fit below Nyquist.
        lines = tuple(range(1, min(10, int(math.floor(nyquist * period_s + 1e-9))) + 1))
    if kind == 'multisine':
        if not lines or len(set(lines)) != len(lines) or min(lines) < 1:
            raise ConfigError(f'excitation.harmonics must list distinct integers >= 1 for a '
                              f'multisine; got {list(harmonics)!r}')
        if max(lines) / period_s > nyquist:
            raise ConfigError(f'the highest multisine line {max(lines) / period_s:g} Hz '
                              f'exceeds the Nyquist frequency {nyquist:g} Hz')
        grid = np.arange(max(int(round(period_s / dt_s)), 1), dtype=float) * dt_s
        scale = float(np.max(np.abs(_multisine(grid, period_s, lines)))) or 1.0
    played = _played(kind, file, column, at_end, dt_s, m)
    if kind == 'prbs':
        table = _prbs_table(bits, m, seed_i)
    elif kind == 'rbs':
        rng = np.random.default_rng(seed_i)
        table = rng.integers(0, 2, size=(m, _RBS_BITS)).astype(float)
    else:
        table = np.zeros((0, 0))
    return Excitation(kind=kind, dt=dt_s, level=_number('level', level),
                      amplitude=_number('amplitude', amplitude), step_time=step_s,
                      period=period_s, f0=f0_hz, f1=f1_hz,
                      sweep_time=_positive('sweep_time', sweep_time, 's'), seed=seed_i,
                      inputs=m, prbs_bits=bits, chirp_method=chirp_method, harmonics=lines,
                      file=str(file), column=str(column), at_end=at_end, _played=played,
                      _prbs=table, _scale=scale)


def _played(kind: str, file: str, column: str, at_end: str, dt: float, inputs: int) -> Array:
    """Return the rows of a played file, one column per input ((0, 0) for other kinds)."""
    if at_end not in AT_END:
        raise ConfigError(f'excitation.at_end must be one of {", ".join(AT_END)}; got '
                          f'{at_end!r}')
    if kind != 'file':
        return np.zeros((0, 0))
    if not str(file).strip():
        raise ConfigError('excitation.type file needs excitation.file, the CSV file to play')
    from sysid.io.excitation_file import read_excitation_csv
    values = read_excitation_csv(file, str(column), dt=dt, inputs=inputs).values
    return np.repeat(values, inputs, axis=1) if values.shape[1] == 1 else values
