"""
Range checks of the command-line options, made before any work starts.

argparse converts each option to its type (``type=int``, ``type=float``); a value that is
not a number of that type is its usage error (exit 2). Every number is then checked here
against the range that the option's command states in :data:`RULES`, and a value out of
range is one line ``sysid: error: --OPTION must be ...; got VALUE`` (exit 1). Checks that
depend on the data (a horizon against the samples, a cut-off against the Nyquist
frequency) come later, from the code that reads the data, in the same one-line form.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
from typing import Mapping

from sysid.errors import ConfigError

__all__ = ['MAX_ORDER', 'MAX_PADE_ORDER', 'MAX_SAMPLES', 'RULES', 'Range', 'check_options']

#: Largest polynomial order, subspace order, horizon or delay [samples] an option takes;
#: such models need far more samples than a bag holds, and the fits check that too.
MAX_ORDER = 10_000
#: Largest Pade order: python-control's Pade coefficients overflow or divide by zero
#: beyond about 20, and an order above 10 already matches the delay to round-off.
MAX_PADE_ORDER = 20
#: Largest number of samples ``sysid excite`` writes (2^40; the memory budget is tighter).
MAX_SAMPLES = 2**40
#: Largest number of worker processes of a batch fit.
MAX_JOBS = 1024


@dataclass(frozen=True)
class Range:
    """
    The values an option takes: a finite number in [low, high] (or (low, high] when open).

    ``integer`` options are ints already (argparse ``type=int``); ``low_open`` makes the
    lower bound exclusive (> 0 rather than >= 0).

    """

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    integer: bool = False

    def problem(self, value: float) -> str | None:
        """Why ``value`` is outside this range, or None."""
        kind = 'an integer' if self.integer else 'a finite number'
        if not math.isfinite(value):
            return f'must be {kind}'
        too_low = value <= self.low if self.low_open else value < self.low
        if too_low or value > self.high:
            return f'must be {kind} {self._text()}'
        return None

    def _text(self) -> str:
        low = '>' if self.low_open else '>='
        parts = [f'{low} {self._number(self.low)}'] if math.isfinite(self.low) else []
        if math.isfinite(self.high):
            parts.append(f'<= {self._number(self.high)}')
        return ' and '.join(parts)

    def _number(self, bound: float) -> str:
        return str(int(bound)) if self.integer else f'{bound:g}'


POSITIVE = Range(0.0, low_open=True)
NONNEGATIVE = Range(0.0)
FINITE = Range()
COUNT = Range(1, MAX_ORDER, integer=True)
ORDER = Range(0, MAX_ORDER, integer=True)

#: The range of every numeric option, by subcommand and argparse dest. --tau and
#: --max-delay are checked by the fit against the data (in samples of its dt).
RULES: Mapping[str, Mapping[str, Range]] = {
    'fit': {'dt': POSITIVE, 'validation_fraction': Range(0.0, 1.0 - 1e-9), 'segment': COUNT,
            'jobs': Range(1, MAX_JOBS, integer=True),
            **{key: ORDER for key in ('na', 'nb', 'nc', 'nd', 'nf', 'nk', 'max_nk')},
            'order': COUNT, 'horizon': COUNT, 'max_order': COUNT, 'lowpass': POSITIVE,
            'downsample': COUNT, 'clip_outliers': POSITIVE},
    'compare': {'dt': POSITIVE},
    'resid': {'dt': POSITIVE, 'lags': COUNT},
    'show': {'dt': POSITIVE, 'pade': Range(1, MAX_PADE_ORDER, integer=True)},
    'convert': {'dt': POSITIVE},
    'fuse': {'skip': NONNEGATIVE},
    'excite': {'dt': POSITIVE, 'samples': Range(1, MAX_SAMPLES, integer=True),
               'level': FINITE, 'amplitude': FINITE, 'period': POSITIVE,
               'bits': Range(2, 24, integer=True), 'seed': Range(0, 2**63 - 1, integer=True),
               'f0': NONNEGATIVE, 'f1': POSITIVE, 'sweep_time': POSITIVE,
               'step_time': NONNEGATIVE, 'design_T': POSITIVE, 'design_delay': NONNEGATIVE},
}


def check_options(command: str, args: argparse.Namespace) -> None:
    """Raise ConfigError naming the first option of ``command`` whose value is out of range."""
    for dest, rule in RULES[command].items():
        value = getattr(args, dest, None)
        if value is None or isinstance(value, bool):
            continue
        try:
            number = float(value)
        except OverflowError:  # an int beyond float range
            number = math.inf
        problem = rule.problem(number)
        if problem is not None:
            raise ConfigError(f'--{dest.replace("_", "-")} {problem}; got {value!r}')
