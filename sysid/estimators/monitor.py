"""Run-time consistency monitor: the normalized innovation squared (NIS) over a window."""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from sysid.estimators.chisquare import chi2_ppf

__all__ = ['NisMonitor', 'RateMeter']


@dataclass
class NisMonitor:
    """
    Mean NIS of the last ``window`` samples against its 95% chi-square interval.

    For a consistent filter, NIS_k = e_k^T S_k^-1 e_k is chi-square with p degrees of
    freedom, so the mean of N values lies in chi2.ppf([0.025, 0.975], N p) / N with 95%
    probability (taking the values as independent, which innovations of a consistent filter
    are).

    """

    p: int
    window: int = 100
    _values: deque[float] = field(default_factory=deque)

    def add(self, nis: float) -> None:
        """Add the NIS of one corrected sample."""
        self._values.append(float(nis))
        while len(self._values) > self.window:
            self._values.popleft()

    def interval(self) -> tuple[float, float]:
        """Return the 95% interval of the window mean for the current number of values."""
        count = max(len(self._values), 1)
        low, high = chi2_ppf([0.025, 0.975], count * self.p) / count
        return float(low), float(high)

    def summary(self) -> dict[str, object]:
        """Key/values for diagnostics: last NIS, window mean, interval, whether inside."""
        if not self._values:
            return {'nis_last': 'none', 'nis_mean': 'none'}
        mean = float(np.mean(self._values))
        low, high = self.interval()
        return {'nis_last': f'{self._values[-1]:.4g}', 'nis_mean': f'{mean:.4g}',
                'nis_window': len(self._values),
                'nis_mean_95_interval': f'[{low:.4g}, {high:.4g}]',
                'nis_consistent': low <= mean <= high}


@dataclass
class RateMeter:
    """Mean rate [1/s] of a counter between two readings, e.g. samples per second."""

    _last_count: int = 0
    _last_time: float | None = None

    def rate(self, count: int, now: float) -> float:
        """Rate since the previous call (0.0 on the first call); ``now`` in seconds."""
        previous, self._last_time = self._last_time, now
        delta, self._last_count = count - self._last_count, count
        if previous is None or now <= previous:
            return 0.0
        return delta / (now - previous)
