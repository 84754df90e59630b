"""
The linear state-space model: one class used by simulation, estimation and identification.

Conventions: time-major arrays (N samples by n signals); ``dt`` in seconds, ``None`` for a
continuous-time model. Discrete models follow

    x[k+1] = A x[k] + B u[k] + G w[k],    y[k] = C x[k] + D u[k] + v[k]

with w ~ N(0, Q) and v ~ N(0, R). G is always the discrete-time noise input matrix (as in
``control.dlqe``), default identity on the plant states.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any, Sequence, TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from sysid.checks import as_matrix, as_positive, check_pd, check_psd
from sysid.errors import ConfigError
from sysid.models.expm import expm

if TYPE_CHECKING:
    import control

__all__ = ['MAX_STATES', 'LinearModel', 'noise_covariances', 'observability_matrix',
           'observability_rank', 'require_observable']

Array = NDArray[np.float64]

#: Largest state count a model may have: A alone takes n^2 * 8 bytes (200 MB at 5000), and
#: a covariance-propagating estimator three such matrices per step.
MAX_STATES = 5000
#: Largest |entry| of a model matrix: beyond it, products such as A P A^T can overflow.
MAX_ENTRY = 1e100


_SIGNAL_KINDS = {'x': 'state', 'u': 'input', 'y': 'output'}


def _names(given: Sequence[str] | None, prefix: str, count: int, what: str) -> tuple[str, ...]:
    if given is None or len(given) == 0:
        return tuple(f'{prefix}{i}' for i in range(count)) if count > 1 else (prefix,)
    names = tuple(str(n) for n in given)
    if len(names) != count:
        raise ConfigError(f'{what} must list {count} names (one per {_SIGNAL_KINDS[prefix]}); '
                          f'got {len(names)}: {list(names)!r}')
    if len(set(names)) != len(names):
        raise ConfigError(f'{what} must not repeat a name; got {list(names)!r}')
    return names


def _absent(matrix: Any) -> bool:
    """Whether an optional matrix is not given (None or empty); a ragged list is given."""
    if matrix is None:
        return True
    try:
        return bool(np.size(matrix) == 0)
    except ValueError:  # ragged nested lists: as_matrix says what is wrong
        return False


def _control_names(names: Sequence[str]) -> list[str]:
    """Return names as python-control takes them: it refuses a '.' (its subsystem mark)."""
    return [name.replace('.', '_') for name in names]


@dataclass(frozen=True)
class LinearModel:
    """
    Continuous or discrete linear state-space model with named signals.

    Build it with :meth:`from_matrices`, which checks shapes and values; the fields are
    then read-only arrays. ``delay_states`` counts the trailing states that hold past
    inputs (an input delay turned into shift states by :meth:`with_input_delay`).

    """

    A: Array
    B: Array
    C: Array
    D: Array
    G: Array
    dt: float | None = None
    state_names: tuple[str, ...] = field(default=())
    input_names: tuple[str, ...] = field(default=())
    output_names: tuple[str, ...] = field(default=())
    delay_states: int = 0

    @classmethod
    def from_matrices(cls, A: Any, B: Any, C: Any, D: Any = None, G: Any = None,
                      dt: float | None = None, state_names: Sequence[str] | None = None,
                      input_names: Sequence[str] | None = None,
                      output_names: Sequence[str] | None = None,
                      prefix: str = '') -> LinearModel:
        """
        Check and assemble a model; flat row-major lists are reshaped.

        Parameters
        ----------
        A : (n, n) array_like
            State matrix (a flat list of n*n numbers is accepted).
        B : (n, m) array_like
            Input matrix.
        C : (p, n) array_like
            Output matrix.
        D : (p, m) array_like, optional
            Feed-through matrix, default zeros.
        G : (n, g) array_like, optional
            Discrete-time process-noise input matrix, default identity.
        dt : float, optional
            Sample period [s]; None for a continuous-time model.
        state_names, input_names, output_names : sequence of str, optional
            Signal names; defaults x0.., u0.., y0.. (or x, u, y when there is one).
        prefix : str
            Prefix for parameter names in error messages, e.g. 'model.'.

        """
        a = as_matrix(prefix + 'A', A)
        n = a.shape[0]
        b = as_matrix(prefix + 'B', B, rows=n)
        c = as_matrix(prefix + 'C', C, cols=n)
        m, p = b.shape[1], c.shape[0]
        d = np.zeros((p, m)) if _absent(D) else as_matrix(prefix + 'D', D, rows=p, cols=m)
        g = np.eye(n) if _absent(G) else as_matrix(prefix + 'G', G, rows=n)
        period = None if dt is None else as_positive('dt', dt, 's (the sample period)')
        for name, matrix in zip('ABCDG', (a, b, c, d, g)):
            largest = float(np.max(np.abs(matrix), initial=0.0))
            if largest > MAX_ENTRY:
                raise ConfigError(f'{prefix}{name} has an entry of magnitude {largest:.3g}, '
                                  f'beyond {MAX_ENTRY:.0e}; rescale the units of the model')
        return cls(a, b, c, d, g, period,
                   _names(state_names, 'x', n, prefix + 'state_names'),
                   _names(input_names, 'u', m, prefix + 'input_names'),
                   _names(output_names, 'y', p, prefix + 'output_names'))

    def __post_init__(self) -> None:
        for name in 'ABCDG':
            getattr(self, name).setflags(write=False)

    @property
    def n(self) -> int:
        """Number of states, delay states included."""
        return int(self.A.shape[0])

    @property
    def m(self) -> int:
        """Number of inputs."""
        return int(self.B.shape[1])

    @property
    def p(self) -> int:
        """Number of outputs."""
        return int(self.C.shape[0])

    @property
    def plant_order(self) -> int:
        """Number of states that are not input-delay states."""
        return self.n - self.delay_states

    @cached_property
    def has_feedthrough(self) -> bool:
        """Whether y_k depends on u_k (D has an entry other than 0); asked per message."""
        return bool(self.D.any())

    @property
    def is_discrete(self) -> bool:
        """True for a sampled model (dt set)."""
        return self.dt is not None

    def require_discrete(self, what: str) -> float:
        """
        Return the sample period; ConfigError saying that ``what`` needs a discrete model.

        Parameters
        ----------
        what : str
            What needs it, for the message, e.g. 'the Kalman filter'.

        """
        if self.dt is None:
            raise ConfigError(f'{what} needs a discrete model (set its sample period Ts); '
                              'discretize the continuous model first')
        return self.dt

    def to_control(self) -> control.StateSpace:
        """Return the python-control StateSpace (dt=0 for continuous time)."""
        import control
        return control.ss(self.A, self.B, self.C, self.D, 0 if self.dt is None else self.dt,
                          states=_control_names(self.state_names),
                          inputs=_control_names(self.input_names),
                          outputs=_control_names(self.output_names))

    def discretize(self, dt: float) -> LinearModel:
        """
        Zero-order-hold discretization at sample period dt [s] (python-control ``c2d``).

        G is left as it is: it is the discrete-time noise input matrix by convention.

        """
        if self.dt is not None:
            raise ConfigError('the model is already discrete; discretize a continuous model')
        dt = as_positive('dt', dt, 's (the sample period)')
        # The ZOH of control.c2d (scipy.signal.cont2discrete): expm of [[A, B], [0, 0]] dt,
        # written out here (and expm with numpy, sysid.models.expm) so that a node need not
        # import python-control or scipy at start-up; equal to round-off.
        n, m = self.A.shape[0], self.B.shape[1]
        block = np.vstack((np.hstack((self.A, self.B)), np.zeros((m, n + m))))
        with np.errstate(all='ignore'):  # an overflow shows as non-finite entries, checked next
            ms = expm(dt * block)[:n, :]
        if not np.all(np.isfinite(ms)):
            raise ConfigError(f'the ZOH discretization at Ts = {dt:g} s overflows (exp(A Ts) '
                              'is not finite); rescale the model or shorten Ts')
        return replace(self, A=np.array(ms[:, :n], dtype=float),
                       B=np.array(ms[:, n:], dtype=float), C=np.array(self.C, dtype=float),
                       D=np.array(self.D, dtype=float), G=self.G.copy(), dt=float(dt))

    def with_input_delay(self, samples: int) -> LinearModel:
        """
        Delay every input by ``samples`` sample periods using shift states.

        The new states hold u[k-1] ... u[k-d] (d = samples, m values each) after the plant
        states, so that x[k+1] = A x[k] + B u[k-d] and y[k] = C x[k] + D u[k-d]. They start at
        zero, i.e. the input is taken as zero before the first sample.

        """
        self.require_discrete('an input delay in samples')
        if samples < 0:
            raise ConfigError(f'the input delay must not be negative; got {samples} samples')
        if samples == 0:
            return self
        n, m, p, d = self.n, self.m, self.p, samples
        nz = m * d
        if n + nz > MAX_STATES:  # refuse before allocating (n + nz)^2 numbers
            raise ConfigError(
                f'an input delay of {d} samples (at Ts = {self.dt:g} s) gives {n + nz} states '
                f'({nz} delay states); at most {MAX_STATES} are supported (the state matrix '
                f'alone would take {8.0 * float(n + nz) * float(n + nz):.3g} bytes); shorten '
                'the delay or '
                'raise Ts')
        a = np.zeros((n + nz, n + nz))
        a[:n, :n] = self.A
        a[:n, n + nz - m:] = self.B
        a[n + m:, n:n + nz - m] = np.eye(nz - m)
        b = np.zeros((n + nz, m))
        b[n:n + m, :] = np.eye(m)
        c = np.zeros((p, n + nz))
        c[:, :n] = self.C
        c[:, n + nz - m:] = self.D
        g = np.vstack([self.G, np.zeros((nz, self.G.shape[1]))])
        names = self.state_names + tuple(f'{u}_delay_{i}' for i in range(1, d + 1)
                                         for u in self.input_names)
        return replace(self, A=a, B=b, C=c, D=np.zeros((p, m)), G=g, state_names=names,
                       delay_states=self.delay_states + nz)

    def observability_matrix(self) -> Array:
        """Return [C; C A; ...; C A^(n-1)] (python-control ``obsv``)."""
        return observability_matrix(self.A, self.C)

    def is_observable(self) -> bool:
        """
        Return True if the plant states are observable (the staircase test).

        Input-delay states hold known past inputs: they need no observation (their
        error dies in d steps), so only the plant part is tested.

        """
        npl = self.plant_order
        return observability_rank(self.A[:npl, :npl], self.C[:, :npl]) == npl


def observability_rank(A: Array, C: Array) -> int:
    """
    Dimension of the observable subspace of (A, C), by the orthogonal staircase reduction.

    The dual of the controllability staircase (Van Dooren; SLICOT AB01OD): a rank-revealing
    factorization of C^T splits off the directions C sees, the rest of A is transformed
    orthogonally and the step repeats on the part those directions drive. The factorization
    is numpy's SVD rather than scipy's column-pivoted QR (numpy has no pivoted QR), so that
    a node's start-up needs no scipy (bench/NOTES.md); singular values decide the rank at
    least as reliably as the pivoted diagonal of R. Each rank decision uses the tolerance
    n^2 eps max(||A||_F, ||C||_F), so it follows the scale of the model. Unlike the rank
    of [C; C A; ...; C A^(n-1)], whose entries grow or shrink like the powers of A, it
    finds observable long chains (200 states) and near-integer fractional delays
    observable.

    Parameters
    ----------
    A : (n, n) array_like
        State matrix.
    C : (p, n) array_like
        Output matrix.

    Returns
    -------
    int
        n for an observable pair.

    """
    a = np.asarray(A, dtype=float).T
    b = np.asarray(C, dtype=float).T
    n = a.shape[0]
    if n == 0:
        return 0
    scale = max(float(np.linalg.norm(a)), float(np.linalg.norm(b)), np.finfo(float).tiny)
    tol = n * n * np.finfo(float).eps * scale
    found = 0
    while a.shape[0] and b.size:
        # The first `rank` left singular vectors span what this block of C sees.
        u, singular, _ = np.linalg.svd(b)
        rank = int(np.sum(singular > tol))
        if rank == 0:
            break
        found += rank
        if rank >= a.shape[0]:
            break
        a_t = u.T @ a @ u
        a, b = a_t[rank:, rank:], a_t[rank:, :rank]
    return found


def require_observable(A: Array, C: Array, what: str = 'estimator', *,
                       delay_states: int = 0) -> None:
    """
    Raise ConfigError unless the plant part of (A, C) is observable.

    Parameters
    ----------
    A : (n, n) ndarray
        State matrix.
    C : (p, n) ndarray
        Output matrix.
    what : str
        Name of the estimator for the message.
    delay_states : int
        Trailing input-delay states: they carry known past inputs, are nilpotent (their
        error dies in d steps) and need no observation, so only the leading n -
        delay_states states are tested (:func:`observability_rank`).

    """
    npl = A.shape[0] - delay_states
    rank = observability_rank(A[:npl, :npl], C[:, :npl])
    if rank < npl:
        states = f'{npl} plant states' if delay_states else f'n = {npl}'
        raise ConfigError(
            f'(A, C) is not observable: the staircase test finds an observable subspace of '
            f'rank {rank} < {states}, so the {what} cannot reconstruct the state; measure '
            'more outputs or remove the unobservable states')


def noise_covariances(model: LinearModel, Q: Any, R: Any, *,
                      r_definite: bool) -> tuple[Array, Array]:
    """
    Check the noise covariances of a model: Q (g, g) PSD, R (p, p) PSD or definite.

    Parameters
    ----------
    model : LinearModel
        Model whose G (n, g) and C (p, n) fix the sizes.
    Q : (g, g) array_like
        Process-noise covariance of w in x[k+1] = A x + B u + G w (flat row-major list
        accepted) [state units^2 per G column].
    R : (p, p) array_like
        Measurement-noise covariance of v in y = C x + D u + v [output units^2].
    r_definite : bool
        Require R positive definite (an estimator inverts it); else PSD (a simulator
        accepts R = 0, no measurement noise).

    Returns
    -------
    Q, R : ndarray
        Checked float matrices.

    """
    g, p = model.G.shape[1], model.p
    q = check_psd('noise.Q', as_matrix('noise.Q', Q, rows=g, cols=g))
    r = as_matrix('noise.R', R, rows=p, cols=p)
    return q, (check_pd if r_definite else check_psd)('noise.R', r)


def observability_matrix(A: Array, C: Array) -> Array:
    """[C; C A; ...; C A^(n-1)], as ``control.obsv`` builds it (without importing control)."""
    n, p = A.shape[0], C.shape[0]
    out = np.zeros((n * p, n))
    out[:p, :] = C
    for k in range(1, n):
        out[k * p:(k + 1) * p, :] = np.dot(out[(k - 1) * p:k * p, :], A)
    return out
