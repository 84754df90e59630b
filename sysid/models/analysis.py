"""
Model conversion and analysis: poles, zeros, damping, DC gain, TF <-> SS, c2d / d2c, Pade.

python-control does the work (``poles``, ``zeros``, ``damp``, ``dcgain``, ``ss2tf``,
``c2d``, ``pade``, ``step_response``, ``frequency_response``). Only d2c is written here,
because python-control has no inverse of the zero-order hold: it is the matrix logarithm
of the ZOH block matrix (``scipy.linalg.logm``).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import control
import numpy as np
from numpy.typing import NDArray
from scipy import linalg

from sysid.errors import ConfigError
from sysid.models.statespace import LinearModel

__all__ = ['ModelSummary', 'd2c', 'pade_delay', 'plot_step_bode', 'split_delay', 'summarize']

Array = NDArray[np.float64]


def d2c(model: LinearModel) -> control.StateSpace:
    """
    Continuous model whose ZOH sampling at model.dt is ``model`` (inverse of ``c2d``).

    exp([[A_c, B_c], [0, 0]] dt) = [[A, B], [0, I]], so [[A_c, B_c], [0, 0]] is the
    principal matrix logarithm over dt. It exists (real) when no eigenvalue of A is zero
    or on the negative real axis.

    Parameters
    ----------
    model : LinearModel
        Discrete model.

    Returns
    -------
    control.StateSpace
        Continuous model (C and D unchanged).

    Raises
    ------
    ConfigError
        The model is continuous, or A has an eigenvalue on (-inf, 0] (delay states at
        z = 0, for instance).

    """
    if model.dt is None:
        raise ConfigError('d2c needs a discrete model')
    eig = np.linalg.eigvals(model.A)
    if np.any((np.abs(eig.imag) < 1e-9) & (eig.real <= 1e-9)):
        raise ConfigError('d2c: A has an eigenvalue on the non-positive real axis (delay '
                          'states or sign-alternating modes); no continuous ZOH equivalent')
    n, m = model.n, model.m
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:], block[n:, n:] = model.A, model.B, np.eye(m)
    log = np.real(linalg.logm(block)) / model.dt
    return control.ss(log[:n, :n], log[:n, n:], model.C, model.D)


def pade_delay(delay: float, order: int = 2) -> control.TransferFunction:
    """Pade approximation of e^(-s delay) of the given order (python-control ``pade``)."""
    if delay < 0 or order < 1:
        raise ConfigError(f'pade needs delay >= 0 and order >= 1; got {delay!r}, {order!r}')
    num, den = control.pade(delay, order)
    return control.tf(num, den)


@dataclass(frozen=True)
class ModelSummary:
    """
    What ``sysid show`` prints.

    Attributes
    ----------
    poles, zeros : ndarray
        Discrete poles and transmission zeros (first input to first output).
    natural_frequency, damping : ndarray
        Of each pole's continuous equivalent s = log(z)/dt [rad/s], [-] (``control.damp``).
    dc_gain : float
        G(1) of the first input-output pair.
    transfer_function : control.TransferFunction
        G(z).
    continuous : control.StateSpace or None
        d2c of the delay-free part, None when it does not exist.
    note : str
        Why ``continuous`` is missing.
    delay_samples : int
        Pure delay z^-d factored out of G (poles at z = 0 that only delay the input).
    reduced : control.TransferFunction
        G(z) z^d: the transfer function without the delay.

    """

    poles: NDArray[np.complex128]
    zeros: NDArray[np.complex128]
    natural_frequency: Array
    damping: Array
    dc_gain: float
    transfer_function: control.TransferFunction
    continuous: control.StateSpace | None
    note: str
    delay_samples: int = 0
    reduced: control.TransferFunction | None = None


def split_delay(tf: control.TransferFunction,
                rtol: float = 1e-8) -> tuple[int, control.TransferFunction]:
    """
    Factor G(z) = z^-d G_r(z), the pure delay out of a transfer function.

    Coefficients below rtol of the largest are dropped, then the common powers of z (the
    trailing zero coefficients of the denominator beyond the numerator's) are cancelled.

    Parameters
    ----------
    tf : control.TransferFunction
        Discrete SISO transfer function.
    rtol : float
        Relative size below which a coefficient counts as zero (round-off of ss2tf).

    Returns
    -------
    (int, control.TransferFunction)
        d and G_r.

    """
    num = np.array(tf.num[0][0], dtype=float)
    den = np.array(tf.den[0][0], dtype=float)
    num[np.abs(num) < rtol * np.max(np.abs(num), initial=0.0)] = 0.0
    den[np.abs(den) < rtol * np.max(np.abs(den), initial=0.0)] = 0.0

    def trailing(c: Array) -> int:
        nz = np.flatnonzero(c)
        return int(c.size - 1 - nz[-1]) if nz.size else 0

    num = np.trim_zeros(num, 'f')
    if num.size == 0:
        return 0, tf
    common = min(trailing(num), trailing(den))
    num, den = num[:num.size - common], den[:den.size - common]
    num = np.trim_zeros(num, 'f')
    # At most the relative degree: with a feedthrough (D != 0) the output follows the
    # input at once, and the powers of z left in the denominator are no delay.
    d = min(trailing(den), den.size - num.size)
    den = den[:den.size - d]
    return d, control.tf(num, den, tf.dt)


def summarize(model: LinearModel) -> ModelSummary:
    """
    Poles, zeros, damping, DC gain, transfer function and continuous equivalent.

    Parameters
    ----------
    model : LinearModel
        Discrete model.

    """
    sys = model.to_control()
    siso = sys[0, 0] if (model.m > 1 or model.p > 1) else sys
    tf = control.ss2tf(siso)
    delay, reduced = split_delay(tf)
    # Poles, zeros and damping of the delay-free part: the d poles at z = 0 only delay.
    rsys = control.tf2ss(reduced)
    wn, zeta, poles = control.damp(rsys, doprint=False)
    cont: control.StateSpace | None = None
    note = ''
    if rsys.nstates == 0:
        note = 'a static gain'
    else:
        try:
            cont = d2c(LinearModel.from_matrices(rsys.A, rsys.B, rsys.C, rsys.D, dt=model.dt))
        except ConfigError as err:
            note = str(err)
    return ModelSummary(poles=np.asarray(poles, dtype=complex),
                        zeros=np.asarray(control.zeros(reduced), dtype=complex),
                        natural_frequency=np.asarray(wn, dtype=float),
                        damping=np.asarray(zeta, dtype=float),
                        dc_gain=float(np.real(control.dcgain(siso))), transfer_function=tf,
                        continuous=cont, note=note, delay_samples=delay, reduced=reduced)


def plot_step_bode(model: LinearModel, step_png: str | Path, bode_png: str | Path,
                   overlays: dict[str, tuple[Array, NDArray[np.complex128]]] | None = None
                   ) -> tuple[Path, Path]:
    """
    Write the step response and the Bode diagram as PNGs (matplotlib without pyplot).

    Parameters
    ----------
    model : LinearModel
        Discrete model.
    step_png, bode_png : str or pathlib.Path
        Files to write.
    overlays : dict, optional
        More frequency responses to draw on the Bode plot: label -> (f [Hz], G).

    Returns
    -------
    (pathlib.Path, pathlib.Path)
        The two files.

    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    sys = model.to_control()
    siso = sys[0, 0] if (model.m > 1 or model.p > 1) else sys
    dt = model.dt or 1.0
    steps = max(50, int(np.ceil(_settle(model) / dt)))
    resp = control.step_response(siso, T=np.arange(steps) * dt)
    fig = Figure(figsize=(7, 4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.step(resp.time, np.asarray(resp.outputs).reshape(-1), where='post')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('y (unit step of u)')
    ax.set_title('step response')
    ax.grid(True)
    fig.savefig(step_png, dpi=100)
    nyq = np.pi / dt
    omega = np.logspace(np.log10(nyq) - 3, np.log10(nyq) - 1e-3, 400)
    fr = control.frequency_response(siso, omega)
    g = np.asarray(fr.complex).reshape(-1)
    fig = Figure(figsize=(7, 6))
    FigureCanvasAgg(fig)
    mag, ph = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
    f = omega / (2 * np.pi)
    mag.semilogx(f, 20 * np.log10(np.abs(g)), label='model')
    ph.semilogx(f, np.degrees(np.unwrap(np.angle(g))), label='model')
    for label, (fo, go) in (overlays or {}).items():
        mag.semilogx(fo, 20 * np.log10(np.maximum(np.abs(go), 1e-300)), '.', ms=3,
                     label=label)
        ph.semilogx(fo, np.degrees(np.unwrap(np.angle(go))), '.', ms=3, label=label)
    mag.set_ylabel('|G| [dB]')
    ph.set_ylabel('phase [deg]')
    ph.set_xlabel('f [Hz]')
    mag.legend()
    for ax in (mag, ph):
        ax.grid(True, which='both')
    fig.savefig(bode_png, dpi=100)
    return Path(step_png), Path(bode_png)


def _settle(model: LinearModel) -> float:
    """About five time constants of the slowest pole [s] (at most 10^4 samples)."""
    dt = model.dt or 1.0
    radius = float(np.max(np.abs(np.linalg.eigvals(model.A)))) if model.n else 0.0
    if radius <= 0 or radius >= 1:
        return 100 * dt
    return float(min(5.0 * dt / -np.log(radius), 1e4 * dt))
