"""
Nonparametric estimates: impulse and frequency responses without a model structure.

The impulse response comes from correlation analysis, the frequency response from the
empirical transfer-function estimate (ETFE) and from Welch spectral analysis.

Spectra and coherence come from ``scipy.signal`` (``welch``, ``csd``, ``coherence``) and
FFTs from numpy; the prewhitening filter is an AR model fitted by least squares
(:func:`sysid.ident.lsq.least_squares`). Written here: the correlation-analysis estimator and its
confidence band, which scipy does not offer.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal as sps
from scipy import stats

from sysid.errors import ConfigError, IdentificationError
from sysid.ident.lsq import least_squares

__all__ = ['FrequencyResponse', 'ImpulseResponse', 'etfe', 'impulse_correlation', 'welch_tf']

Array = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


def _pair(u: ArrayLike, y: ArrayLike) -> tuple[Array, Array]:
    uu = np.asarray(u, dtype=float).reshape(-1)
    yy = np.asarray(y, dtype=float).reshape(-1)
    if uu.size != yy.size:
        raise IdentificationError(f'u and y must have the same number of samples; got '
                                  f'{uu.size} and {yy.size}')
    if not (np.all(np.isfinite(uu)) and np.all(np.isfinite(yy))):
        raise IdentificationError('u and y must be finite; remove NaN samples first')
    if np.ptp(uu) == 0:
        raise IdentificationError('the input is constant; a nonparametric estimate needs an '
                                  'exciting input (PRBS, multisine, noise)')
    return uu - uu.mean(), yy - yy.mean()


@dataclass(frozen=True)
class ImpulseResponse:
    """
    Impulse response g[0..L-1] from correlation analysis, with a confidence band.

    Attributes
    ----------
    t : (L,) ndarray
        Lag times k dt [s].
    g : (L,) ndarray
        Estimated impulse response (output units per input unit per sample).
    std : (L,) ndarray
        Standard error of each g[k].
    level : float
        Coverage of the band.
    lower, upper : (L,) ndarray
        g -/+ z std.
    prewhitening_order : int
        Order of the AR filter that whitened the input.

    """

    t: Array
    g: Array
    std: Array
    level: float
    lower: Array
    upper: Array
    prewhitening_order: int


def impulse_correlation(u: ArrayLike, y: ArrayLike, *, dt: float = 1.0, lags: int = 50,
                        prewhiten: int = 10, level: float = 0.99) -> ImpulseResponse:
    """
    Estimate the impulse response by correlation analysis with a prewhitened input.

    An AR(prewhiten) model A_u(q) u = w is fitted to u; u and y are both filtered by A_u,
    so the filtered input is nearly white and g[k] = R_yw(k) / R_ww(0) (the Wiener-Hopf
    equation with a white input). The band: for white Gaussian w independent of the noise,
    var g[k] = (var(y_f) / var(w) + g[k]^2) / N, two-sided at ``level``. (The correlation
    estimate is noisier than a least-squares FIR fit, which would remove the other lags'
    contributions; the band says so honestly.) Mean values are removed first.

    Parameters
    ----------
    u, y : (N,) array_like
        Input and output samples.
    dt : float
        Sample period [s].
    lags : int
        Number of lags L (0..L-1).
    prewhiten : int
        Order of the prewhitening AR filter (0: none).
    level : float
        Coverage of the band in (0, 1).

    Returns
    -------
    ImpulseResponse
        Estimate and band.

    """
    uu, yy = _pair(u, y)
    N = uu.size
    if not 0 < lags < N // 4:
        raise ConfigError(f'lags must be between 1 and N/4 = {N // 4}; got {lags}')
    if not 0 < level < 1:
        raise ConfigError(f'level must be in (0, 1); got {level!r}')
    ar = np.ones(1)
    if prewhiten > 0:
        t = np.arange(prewhiten, N)
        phi = np.column_stack([-uu[t - i] for i in range(1, prewhiten + 1)])
        ar = np.concatenate([[1.0], least_squares(phi, uu[t]).theta])
    w = sps.lfilter(ar, [1.0], uu)[prewhiten:]
    yf = sps.lfilter(ar, [1.0], yy)[prewhiten:]
    n = w.size
    var_w = float(w @ w) / n
    g = np.array([float(yf[k:] @ w[:n - k]) / (n * var_w) for k in range(lags)])
    # Variance of a sample cross-correlation with white Gaussian w: every other lag's
    # contribution g_j w(t - j) and the noise add (1/N) var(y_f)/var(w); the lag itself
    # adds g_k^2/N (the variance of w^2).
    var_yf = float(yf @ yf) / n
    std = np.sqrt((var_yf / var_w + g ** 2) / n)
    z = float(stats.norm.ppf(0.5 + level / 2.0))
    lag_times = np.arange(lags, dtype=np.float64) * float(dt)
    return ImpulseResponse(t=lag_times, g=g, std=std, level=level,
                           lower=g - z * std, upper=g + z * std, prewhitening_order=prewhiten)


@dataclass(frozen=True)
class FrequencyResponse:
    """
    A frequency-response estimate G(e^{i w dt}).

    Attributes
    ----------
    f : (K,) ndarray
        Frequencies [Hz], 0 < f <= Nyquist.
    G : (K,) complex ndarray
        Frequency response.
    coherence : (K,) ndarray or None
        Magnitude-squared coherence (Welch only).
    method : str
        'etfe' or 'welch'.

    """

    f: Array
    G: ComplexArray
    coherence: Array | None
    method: str

    @property
    def magnitude_db(self) -> Array:
        """20 log10 |G|."""
        return np.asarray(20.0 * np.log10(np.maximum(np.abs(self.G), 1e-300)), dtype=float)

    @property
    def phase_deg(self) -> Array:
        """Unwrapped phase [deg]."""
        return np.asarray(np.degrees(np.unwrap(np.angle(self.G))), dtype=float)


def etfe(u: ArrayLike, y: ArrayLike, *, dt: float = 1.0, smoothing: int = 0,
         min_input_fraction: float = 1e-6) -> FrequencyResponse:
    """
    Empirical transfer-function estimate G = Y(f) / U(f) of one record (numpy FFT).

    With ``smoothing`` > 0, numerator U* Y and denominator |U|^2 are averaged over a
    Hann window of 2 smoothing + 1 bins before dividing (a smoothed spectral estimate).
    Bins where |U|^2 is below ``min_input_fraction`` of its largest value are left out:
    a periodic input such as a multisine excites only its lines.

    Parameters
    ----------
    u, y : (N,) array_like
        Input and output samples.
    dt : float
        Sample period [s].
    smoothing : int
        Half width of the frequency window in bins (0: raw ETFE).
    min_input_fraction : float
        Relative input power below which a bin is dropped.

    Returns
    -------
    FrequencyResponse
        Estimate at the kept FFT bins above 0 Hz.

    """
    uu, yy = _pair(u, y)
    U, Y = np.fft.rfft(uu), np.fft.rfft(yy)
    f = np.fft.rfftfreq(uu.size, dt)
    num, den = np.conj(U) * Y, np.abs(U) ** 2
    if smoothing > 0:
        win = np.hanning(2 * smoothing + 3)[1:-1]
        win /= win.sum()
        num = np.convolve(num, win, mode='same')
        den = np.convolve(den, win, mode='same')
    keep = (f > 0) & (den > min_input_fraction * den.max())
    return FrequencyResponse(f=f[keep], G=np.asarray(num[keep] / den[keep]), coherence=None,
                             method='etfe')


def welch_tf(u: ArrayLike, y: ArrayLike, *, dt: float = 1.0,
             segment: int = 256) -> FrequencyResponse:
    """
    Welch estimate G = P_uy / P_uu with the coherence (``scipy.signal.csd``, ``welch``).

    Parameters
    ----------
    u, y : (N,) array_like
        Input and output samples.
    dt : float
        Sample period [s].
    segment : int
        Samples per Welch segment (Hann window, 50 % overlap).

    Returns
    -------
    FrequencyResponse
        Estimate above 0 Hz with the magnitude-squared coherence.

    """
    uu, yy = _pair(u, y)
    seg = min(segment, uu.size)
    fs = 1.0 / dt
    f, p_uu = sps.welch(uu, fs=fs, nperseg=seg)
    _, p_uy = sps.csd(uu, yy, fs=fs, nperseg=seg)
    _, coh = sps.coherence(uu, yy, fs=fs, nperseg=seg)
    keep = (f > 0) & (p_uu > 1e-12 * p_uu.max())
    return FrequencyResponse(f=f[keep], G=np.asarray(p_uy[keep] / p_uu[keep]),
                             coherence=np.asarray(coh[keep], dtype=float), method='welch')
