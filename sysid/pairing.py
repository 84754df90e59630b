"""
Pair the input u_k and measurement y_k of the same sample, as they arrive one by one.

Messages carry the time of their sample (header stamp). A sample's index is its stamp
divided by Ts, rounded. Estimators must use u_k and y_k together, so a sample is handed on
once both parts are there. The policy for parts that never come, written by hand because
it is ours (no library has it):

- A sample whose pair is still incomplete when a later sample completes, or when more than
  ``max_pending`` samples wait, is handed on as it is: without y (the estimator predicts
  through it) or without u (the estimator holds the previous input, as a ZOH plant does).
- Samples with neither part, skipped over by the stamps, are handed on as empty, so the
  estimator keeps its clock (at most ``max_gap`` of them; a longer gap restarts it).
- A part for a sample already handed on is late: dropped and counted.
- Stamps that jump back by more than ``max_pending`` samples mean the source restarted:
  the estimator restarts from that sample.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from sysid.errors import ConfigError

__all__ = ['PairedSample', 'SamplePairer']

Array = NDArray[np.float64]
Part = Literal['u', 'y']


@dataclass(frozen=True)
class PairedSample:
    """One sample for the estimator; u or y is None when that part never arrived."""

    index: int
    stamp_ns: int
    u: Array | None
    y: Array | None
    restart: bool = False


@dataclass
class SamplePairer:
    """
    Collect u and y parts by sample index and release samples in order.

    Parameters
    ----------
    dt : float
        Sample period [s].
    max_pending : int
        How many incomplete samples may wait before the oldest is released as it is.
    max_gap : int
        Longest run of samples with no part at all that is bridged; beyond, restart.

    """

    dt: float
    max_pending: int = 500
    max_gap: int = 100
    last_index: int | None = None
    late: int = 0
    restarts: int = 0
    _pending: dict[int, dict[str, Array | int]] = field(default_factory=dict)
    _restart_next: bool = False

    def __post_init__(self) -> None:
        if not (self.dt > 0):
            raise ConfigError(f'Ts must be positive; got {self.dt!r}')

    def index_of(self, stamp_ns: int) -> int:
        """Return the sample index of a stamp in nanoseconds."""
        return int(round(stamp_ns * 1e-9 / self.dt))

    def add(self, part: Part, stamp_ns: int, values: Array) -> list[PairedSample]:
        """Add one part; return the samples that are ready, oldest first."""
        index = self.index_of(stamp_ns)
        if self.last_index is not None and index < self.last_index - self.max_pending:
            self._pending.clear()
            self.last_index = None
            self._restart_next = True
            self.restarts += 1
        if self.last_index is not None and index <= self.last_index:
            self.late += 1
            return []
        entry = self._pending.setdefault(index, {'stamp': stamp_ns})
        entry[part] = values
        if 'u' in entry and 'y' in entry:
            return self._release_through(index)
        if len(self._pending) > self.max_pending:
            return self._release_through(min(self._pending))
        return []

    def _release_through(self, index: int) -> list[PairedSample]:
        ready: list[PairedSample] = []
        for pending in sorted(i for i in self._pending if i <= index):
            restart, self._restart_next = self._restart_next, False
            if self.last_index is not None:
                missing = pending - self.last_index - 1
                if missing > self.max_gap:
                    restart = True
                    self.restarts += 1
                else:
                    ready += [PairedSample(i, int(round(i * self.dt * 1e9)), None, None)
                              for i in range(self.last_index + 1, pending)]
            entry = self._pending.pop(pending)
            ready.append(PairedSample(pending, int(entry['stamp']),  # type: ignore[arg-type]
                                      entry.get('u'), entry.get('y'),  # type: ignore[arg-type]
                                      restart=restart))
            self.last_index = pending
        return ready
