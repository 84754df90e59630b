"""
Pair the input u_k and measurement y_k of the same sample, as they arrive one by one.

Messages carry the time of their sample (header stamp). A sample's index is its stamp
divided by Ts, rounded. Estimators must use u_k and y_k together, so a sample is handed on
once both parts are there. The policy for parts that never come, written by hand because
it is ours (no library has it):

- A sample whose pair is still incomplete when a later sample completes, or when more than
  ``max_pending`` samples wait, is handed on as it is: without y (the estimator predicts
  through it) or without u (the previous input is held, as a ZOH plant holds it; zeros
  before the first input).
- Samples with neither part, skipped over by the stamps, are handed on as empty, so the
  estimator keeps its clock (at most ``max_gap`` of them; a longer gap restarts it).
- A part for a sample already handed on, at most ``max_late`` samples back, is late:
  dropped and counted.
- Stamps that jump back further than that mean the source restarted: the estimator
  restarts from that sample.

:func:`hold_missing_inputs` applies the same input rule to recorded arrays, so offline
runs (``run_kalman``, ``run_observer``) match the nodes.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_positive
from sysid.timebase import sample_index, sample_stamp_ns

__all__ = ['PairedSample', 'SamplePairer', 'hold_missing_inputs']

Array = NDArray[np.float64]
Part = Literal['u', 'y']


def hold_missing_inputs(u: Array) -> Array:
    """
    Replace rows of NaN (inputs that never arrived) by the previous input; zeros at first.

    Parameters
    ----------
    u : (N, m) ndarray
        Inputs, time-major.

    """
    held = np.array(u, dtype=float)
    missing = np.isnan(held).all(axis=1)
    if not missing.any():
        return held
    # Vectorized forward fill: each row takes the last present row at or before it (index
    # -1, a row of zeros, before the first one).
    source = np.where(missing, -1, np.arange(len(held)))
    np.maximum.accumulate(source, out=source)
    return np.asarray(np.vstack([np.zeros((1, held.shape[1])), held])[source + 1],
                      dtype=float)


@dataclass(frozen=True)
class PairedSample:
    """
    One sample for the estimator.

    ``u`` is the input to use (the held previous one when ``u_held``); ``y`` is None when
    the measurement never arrived; ``restart`` says the source restarted at this sample.

    """

    index: int
    stamp_ns: int
    u: Array
    y: Array | None
    u_held: bool = False
    restart: bool = False


@dataclass
class SamplePairer:
    """
    Collect u and y parts by sample index and release samples in order.

    Parameters
    ----------
    dt : float
        Sample period [s].
    inputs : int
        Number of inputs m (the held input starts at m zeros).
    max_pending : int
        How many incomplete samples may wait before the oldest is released as it is.
    max_gap : int
        Longest run of samples with no part at all that is bridged; beyond, restart.
    max_late : int
        How far back [samples] a part counts as late; further back means a restart.

    """

    dt: float
    inputs: int = 1
    max_pending: int = 500
    max_gap: int = 100
    max_late: int = 10
    last_index: int | None = None
    late: int = 0
    restarts: int = 0
    _pending: dict[int, dict[str, Array | int]] = field(default_factory=dict)
    _restart_next: bool = False
    _held_u: Array = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        self.dt = as_positive('dt', self.dt, 's (the sample period)')
        self._held_u = np.zeros(self.inputs)

    def index_of(self, stamp_ns: int) -> int:
        """Return the sample index of a stamp in nanoseconds."""
        return sample_index(stamp_ns, self.dt)

    def add(self, part: Part, stamp_ns: int, values: Array) -> list[PairedSample]:
        """Add one part; return the samples that are ready, oldest first."""
        index = self.index_of(stamp_ns)
        if self.last_index is not None and index < self.last_index - self.max_late:
            self._restart()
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
            if self.last_index is not None and pending - self.last_index - 1 > self.max_gap:
                self._restart(keep_pending=True)
            restart, self._restart_next = self._restart_next, False
            if self.last_index is not None:
                ready += [PairedSample(i, sample_stamp_ns(i, self.dt), self._held_u, None,
                                       u_held=True)
                          for i in range(self.last_index + 1, pending)]
            entry = self._pending.pop(pending)
            u = entry.get('u')
            if u is not None:
                self._held_u = u  # type: ignore[assignment]
            ready.append(PairedSample(pending, int(entry['stamp']), self._held_u,
                                      entry.get('y'), u_held=u is None,  # type: ignore
                                      restart=restart))
            self.last_index = pending
        return ready

    def _restart(self, keep_pending: bool = False) -> None:
        if not keep_pending:
            self._pending.clear()
        self.last_index = None
        self._held_u = np.zeros(self.inputs)
        self._restart_next = True
        self.restarts += 1
