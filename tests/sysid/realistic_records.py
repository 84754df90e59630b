"""
Simulated records that behave like real laboratory measurements (issue 21).

The package's own tests mostly fit data it simulated with the model it then fits. These
generators make records with what real rigs add: operating points far from zero, a
negative gain, slow drift, coloured noise, a plant that is not quite the model (a second
lag, saturation), and levels that come near zero. They are plain numpy (no sysid import),
so that a fit's result cannot be confounded with the generator, and they write the CSV
files a user would have.

- :func:`heat_exchanger_record`: liquid flow in, outlet temperature out; negative gain,
  delay 5 s at Ts = 1 s, 4000 samples, offset, drift, AR(1) noise; CSV time column ``ts``.
- :func:`cascaded_tank_record`: pump voltage in, lower-tank level sensor [V] out; Ts = 4 s,
  1024 samples, upper tank overflowing at its top, sensor offset, near-empty levels,
  coloured noise.

Run as a script to write both CSV files into a folder: ``python realistic_records.py DIR``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import sys

import numpy as np
from numpy.typing import NDArray
from scipy import signal as sps

__all__ = ['Record', 'cascaded_tank_record', 'heat_exchanger_record', 'write_csv']

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Record:
    """A simulated measurement: times [s], input, output, and what made it."""

    t: Array
    u: Array
    y: Array
    dt: float
    description: str


def write_csv(record: Record, path: str | Path, time_column: str = 't') -> Path:
    """Write t, u, y as a CSV file with a header line; return the path."""
    out = Path(path)
    table = np.column_stack([record.t, record.u, record.y])
    np.savetxt(out, table, delimiter=',', header=f'{time_column},u,y', comments='',
               fmt='%.10g')
    return out


def _held_steps(rng: np.random.Generator, n: int, lo: float, hi: float, hold: tuple[int, int]
                ) -> Array:
    """A random staircase: levels uniform in [lo, hi], each held hold[0]..hold[1] samples."""
    out = np.empty(n)
    k = 0
    while k < n:
        length = int(rng.integers(hold[0], hold[1] + 1))
        out[k:k + length] = rng.uniform(lo, hi)
        k += length
    return out


def _ar1(rng: np.random.Generator, n: int, pole: float, std: float) -> Array:
    """Coloured noise: white noise through 1/(1 - pole q^-1), scaled to the given std."""
    white = rng.standard_normal(n) * std * np.sqrt(1.0 - pole * pole)
    return np.asarray(sps.lfilter([1.0], [1.0, -pole], white), dtype=float)


#: The heat exchanger's plant, for tests that compare with the truth.
HEAT_EXCHANGER = {'gain': -9.0, 'T': 20.0, 'T2': 3.0, 'tau': 5.0, 'u0': 1.0, 'y0': 85.0}


def heat_exchanger_record(seed: int = 21, n: int = 4000, dt: float = 1.0) -> Record:
    """
    Liquid flow in [l/s], outlet temperature out [deg C], like a steam heat exchanger.

    The plant is two lags, 20 s and 3 s, a delay of 5 s and a DC gain of -9 deg C per l/s
    (more flow, colder outlet) around 85 deg C at 1 l/s; the flow is a random staircase
    0.6 .. 1.4 l/s held 15 .. 90 s. Added: a slow drift (a 0.8 deg C sine of period 3000 s
    plus a small random walk) and AR(1) noise (pole 0.85, std 0.25 deg C). A first-order
    model with delay approximates it (the 3 s lag shows up in the delay).
    """
    rng = np.random.default_rng(seed)
    p = HEAT_EXCHANGER
    u = _held_steps(rng, n, 0.6, 1.4, (15, 90))
    # Continuous two-lag plant, sampled with a zero-order hold; delay in whole samples.
    num = [p['gain']]
    den = np.polymul([p['T'], 1.0], [p['T2'], 1.0])
    bd, ad, _ = sps.cont2discrete((num, den), dt, method='zoh')
    delay = int(round(p['tau'] / dt))
    du = np.concatenate([np.full(delay, u[0]), u[:n - delay]]) - p['u0']
    # Start at the equilibrium of the first input level (the rig ran before the record):
    # linear, so the steady part plus the response to the change from it, from rest.
    deviation = p['gain'] * du[0] + sps.lfilter(np.ravel(bd), ad, du - du[0])
    k = np.arange(n)
    drift = 0.8 * np.sin(2 * np.pi * k * dt / 3000.0) + np.cumsum(rng.normal(0, 0.01, n))
    y = p['y0'] + deviation + drift + _ar1(rng, n, 0.85, 0.25)
    return Record(t=k * dt, u=u, y=y, dt=dt,
                  description='heat-exchanger-like: two lags 20 s and 3 s, delay 5 s, DC gain '
                              '-9, offset 85, drift, AR(1) noise')


#: The cascaded-tank rig's parameters (levels in cm, Ts 4 s).
CASCADED_TANKS = {'k_pump': 0.02, 'k_valve1': 0.05, 'k_valve2': 0.055, 'height': 10.0,
                  'overflow_to_lower': 0.3, 'sensor_gain': 0.8, 'sensor_offset': 0.6}


def cascaded_tank_record(seed: int = 4, n: int = 1024, dt: float = 4.0) -> Record:
    """
    Pump voltage in [V], lower-tank level sensor out [V], like the two-tank benchmark rig.

    Levels h1 (upper) and h2 (lower) [cm] follow Torricelli outflows, integrated with
    sub-steps of 0.25 s: dh1/dt = k_pump u - k_valve1 sqrt(h1), dh2/dt = k_valve1 sqrt(h1)
    - k_valve2 sqrt(h2) + overflow. The upper tank overflows at ``height``: its level is
    clipped there and a fraction ``overflow_to_lower`` of the excess reaches the lower
    tank. Levels stay >= 0. The input is a staircase 0 .. 10 V that leaves the tanks
    nearly empty at times and overfills the upper one at others. The sensor reads
    offset + gain h2 plus AR(1) noise (pole 0.7, std 0.02 V) and is quantized to 5 mV.
    """
    rng = np.random.default_rng(seed)
    p = CASCADED_TANKS
    u = _held_steps(rng, n, 0.0, 10.0, (20, 60))
    u[:30] = 0.5  # the rig starts nearly empty
    sub = 16
    h = dt / sub
    h1, h2 = 0.2, 0.2
    levels = np.empty(n)
    for k in range(n):
        levels[k] = h2
        for _ in range(sub):
            q1 = p['k_valve1'] * np.sqrt(max(h1, 0.0))
            q2 = p['k_valve2'] * np.sqrt(max(h2, 0.0))
            h1 += h * (p['k_pump'] * u[k] - q1)
            spill = max(h1 - p['height'], 0.0)
            h1 -= spill
            h2 = max(h2 + h * (q1 - q2) + p['overflow_to_lower'] * spill, 0.0)
    y = p['sensor_offset'] + p['sensor_gain'] * levels + _ar1(rng, n, 0.7, 0.02)
    y = np.round(y / 0.005) * 0.005
    return Record(t=np.arange(n) * dt, u=u, y=y, dt=dt,
                  description='cascaded tanks: upper overflow at 10 cm (30 % to the lower '
                              'tank), sensor offset 0.6 V and gain 0.8 V/cm, near-empty '
                              'levels, AR(1) noise, Ts 4 s')


def main(argv: list[str]) -> int:
    """Write heat-exchanger.csv (time column ts) and cascaded-tanks.csv into argv[0]."""
    folder = Path(argv[0] if argv else '.')
    folder.mkdir(parents=True, exist_ok=True)
    print(write_csv(heat_exchanger_record(), folder / 'heat-exchanger.csv', 'ts'))
    print(write_csv(cascaded_tank_record(), folder / 'cascaded-tanks.csv'))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
