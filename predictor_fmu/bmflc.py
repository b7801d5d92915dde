"""Band-limited multi-frequency Fourier linear combiner (BMFLC), thesis eq. 3.16-3.26.

Model (eq. 3.16-3.19), per axis (RUD, then FE), with ``n`` frequencies ``c_i = 2 pi f_i``
evenly spaced over ``[f_low, f_high]`` Hz (both ends included)::

    tr(t) = sum_i p_i sin(c_i t) + p_{i+n} cos(c_i t) = J(t)^T phi

Fit (eq. 3.22-3.25): over the last ``M`` samples, taking every ``stride``-th one counting
back from the newest (lags 0, D, 2D, ..., (m - 1) D with ``m = M // D``: the thesis's
"M = 200, D = 10 gives 20 terms"), minimise ``sum_k ||tr_k - J_k^T phi||_U^2 + ||phi||_S^2``
with ``U = weight * I2`` and ``S = reg * I``. That is ridge regression: the minimiser
solves the normal equations ``(U J J^T + S) phi = U J TR``. Since ``J`` is block diagonal
per axis and ``U``, ``S`` are scalar, the 4n x 4n normal matrix is ``blockdiag(G, G)`` with
one 2n x 2n ``G = weight * Jw^T Jw + reg * I`` shared by both axes.

Time origin: the regressor is written in time relative to the newest sample
(``tau = t - t_now``: lags ``-j D h``, forecasts ``+k h``). Then ``G`` is the same matrix
at every step, so it is factored (Cholesky) once at construction, its condition number is
checked once, and the regressor never sees a large ``t`` however long the run. The
amplitudes in absolute time follow by a rotation of each (sin, cos) pair by ``c_i t_now``;
the rotation is orthogonal, so ``||phi||_S`` and hence the minimiser are unchanged: the
relative-time fit *is* the thesis's absolute-time fit (``absolute_amplitudes``), which the
tests check against the cvxpy + PIQP solution of eq. 3.25.

Per step the forecast of eq. 3.26 is then a fixed linear map of the fitted samples,
``preview = F @ window`` with ``F = Jfut (G^-1 weight Jw^T)`` of shape (N, m), computed at
construction from the Cholesky factor. ``lead`` shifts the forecast times to
``lead + k h``: with samples that a sensor delivers ``lead`` s late, the forecast is still
for t + k h of the loop's clock. Before ``M`` samples have been seen there is no
full window; the predictor says so (``ready``) and the caller forecasts zero.

Units: samples and forecasts in the signal's unit (N*m for tremor torque), times in s,
frequencies in Hz.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim_common.settings import ProblemList, setting

MAX_CONDITION = 1e12  # cond(G) above this loses more than 4 of 16 digits in the fit


@dataclass
class BmflcSettings:
    """BMFLC options; defaults are the thesis's tuned values (section 3.2.4)."""

    window: int = setting(150, "", "M: samples of history spanned by the fit, >= stride")
    stride: int = setting(5, "", "Delta: fit every Delta-th sample back from the newest, >= 1")
    components: int = setting(16, "", "n: frequencies per axis (sin and cos each), [1, 200]")
    f_low: float = setting(2.0, "Hz", "lowest model frequency c_1, (0, Nyquist)")
    f_high: float = setting(7.0, "Hz", "highest model frequency c_n, [f_low, Nyquist)")
    reg: float = setting(50.0, "1", "S = reg * I: ridge weight on the amplitudes, [0, 1e6]")
    weight: float = setting(1.0, "1", "U = weight * I2: weight of the fit residuals, (0, 1e6]")

    @property
    def fit_points(self) -> int:
        """m = M // Delta samples enter the fit."""
        return self.window // self.stride

    def validate(self, sample_time: float, prefix: str = "") -> list[str]:
        """Every problem (field names carry ``prefix``, e.g. ``bmflc_``), for samples every
        ``sample_time`` s."""
        p = ProblemList()
        integers_ok = p.check_integers(self, (("window", 1, 100_000, "samples"), ("stride", 1, 10_000, "samples"),
                                              ("components", 1, 200)), prefix)
        if integers_ok and self.window < self.stride:
            p.append(f"{prefix}window must be >= {prefix}stride ({self.stride} samples) so that "
                     f"at least one sample is fitted, got {self.window}")
        nyquist = 0.5 / sample_time
        p.check_range(prefix + "f_low", self.f_low, 0.0, nyquist, f"Hz (Nyquist at "
                      f"{sample_time:g} s)", low_open=True, high_open=True)
        if isinstance(self.f_low, (int, float)) and np.isfinite(self.f_low):
            p.check_range(prefix + "f_high", self.f_high, self.f_low, nyquist,
                          "Hz (from f_low to Nyquist)", high_open=True)
        else:
            p.check_range(prefix + "f_high", self.f_high, 0.0, nyquist, "Hz", low_open=True, high_open=True)
        if self.components == 1 and self.f_low != self.f_high:
            p.append(f"{prefix}f_high must equal {prefix}f_low with one component, "
                     f"got {self.f_low!r} and {self.f_high!r} Hz")
        p.check_range(prefix + "reg", self.reg, 0.0, 1e6, "(-)")
        p.check_range(prefix + "weight", self.weight, 0.0, 1e6, "(-)", low_open=True)
        return p


def model_frequencies(settings: BmflcSettings) -> np.ndarray:
    """The n model frequencies (Hz), evenly spaced over [f_low, f_high]."""
    return np.linspace(settings.f_low, settings.f_high, settings.components)


def regressor(times, frequencies) -> np.ndarray:
    """Rows ``[sin(c_1 t) .. sin(c_n t), cos(c_1 t) .. cos(c_n t)]`` for each time (s):
    one axis's block of eq. 3.18, shape (len(times), 2n)."""
    phase = 2.0 * np.pi * np.multiply.outer(np.asarray(times, dtype=float), frequencies)
    return np.hstack([np.sin(phase), np.cos(phase)])


class QpSolveError(RuntimeError):
    """The reference QP solver did not reach an optimal solution."""


class IllConditionedFit(ValueError):
    """The BMFLC normal matrix cannot be factored reliably for these settings."""


class BmflcPredictor:
    """BMFLC fit and forecast over a fixed window of equally spaced samples.

    Setup at construction (regressor, Cholesky of G, forecast map); then ``forecast``
    per step. Stateless between steps: the caller keeps the history (see
    ``predictor_fmu.predictor.TremorHistory``).

    Args:
        settings: BMFLC options (validated here).
        sample_time: spacing of the samples (s), also the forecast step h.
        horizon: number of forecast steps N (t + h .. t + N h).
        lead: age of the newest sample (s, >= 0): forecasts are for lead + k h after it.
    """

    def __init__(self, settings: BmflcSettings, sample_time: float, horizon: int, lead: float = 0.0):
        import scipy.linalg

        ProblemList(settings.validate(sample_time)).raise_if_any("BMFLC settings")
        if not lead >= 0.0:
            raise ValueError(f"BMFLC lead must be >= 0 s, got {lead!r}")
        self.settings = settings
        self.sample_time = float(sample_time)
        self.horizon = int(horizon)
        self.frequencies = model_frequencies(settings)
        m, stride = settings.fit_points, settings.stride
        # lags of the fitted samples, oldest first, in time relative to the newest sample
        self.fit_times = -self.sample_time * stride * np.arange(m - 1, -1, -1)
        self.forecast_times = lead + self.sample_time * np.arange(1, self.horizon + 1)
        J_fit = regressor(self.fit_times, self.frequencies)
        gram = settings.weight * J_fit.T @ J_fit + settings.reg * np.eye(J_fit.shape[1])
        condition = np.linalg.cond(gram)
        if not np.isfinite(condition) or condition > MAX_CONDITION:
            raise IllConditionedFit(
                f"BMFLC normal matrix is ill-conditioned (cond = {condition:.3g} > {MAX_CONDITION:g}) "
                f"for {m} fitted samples and {2 * settings.components} amplitudes per axis: "
                f"raise bmflc_reg above 0 or fit more samples (bmflc_window / bmflc_stride)")
        self.cholesky = scipy.linalg.cho_factor(gram, lower=True)
        self.condition = float(condition)
        # amplitudes = fit_map @ window; forecast = forecast_map @ window
        self.fit_map = scipy.linalg.cho_solve(self.cholesky, settings.weight * J_fit.T)
        self.forecast_map = regressor(self.forecast_times, self.frequencies) @ self.fit_map
        # the history slice holding the fitted samples: the last M, every stride-th from the end
        self.span = settings.window
        self.window_slice = slice(self.span - 1 - stride * (m - 1), self.span, stride)

    def fitted_samples(self, last_samples: np.ndarray) -> np.ndarray:
        """The m fitted samples (oldest first) out of the last M samples, shape (M, axes)."""
        return last_samples[self.window_slice]

    def forecast(self, last_samples: np.ndarray) -> np.ndarray:
        """Forecast (N, axes) for t + h .. t + N h from the last M samples (M, axes),
        oldest first, the newest taken at t - lead."""
        return self.forecast_map @ last_samples[self.window_slice]

    def amplitudes(self, last_samples: np.ndarray) -> np.ndarray:
        """Fitted amplitudes (2n, axes) in time relative to the newest sample: column j is
        ``[p_1..p_n (sin), p_{n+1}..p_2n (cos)]`` of axis j."""
        return self.fit_map @ last_samples[self.window_slice]

    def absolute_amplitudes(self, last_samples: np.ndarray, t_now: float) -> np.ndarray:
        """The thesis's phi (eq. 3.19, length 4n: RUD block, then FE block) for a regressor
        in absolute time, the newest sample taken at ``t_now`` (s)."""
        relative = self.amplitudes(last_samples)
        n = len(self.frequencies)
        phase = 2.0 * np.pi * self.frequencies * t_now
        c, s = np.cos(phase)[:, None], np.sin(phase)[:, None]
        sin_part, cos_part = relative[:n], relative[n:]
        # [sin ct; cos ct] = [[c, s], [-s, c]] [sin c tau; cos c tau]  =>  phi_abs = R phi_rel
        absolute = np.vstack([c * sin_part + s * cos_part, c * cos_part - s * sin_part])
        return absolute.T.reshape(-1)


def fit_amplitudes_qp(samples: np.ndarray, times: np.ndarray, settings: BmflcSettings) -> np.ndarray:
    """Reference solution: the thesis's QP (eq. 3.25) in absolute time, solved by cvxpy
    with PIQP. ``samples`` (m, 2) [RUD, FE] at ``times`` (s); returns phi (4n,).

    Used by the tests and the benchmark baseline, never in the loop."""
    import cvxpy as cp

    frequencies = model_frequencies(settings)
    block = regressor(times, frequencies)                      # (m, 2n)
    n2 = block.shape[1]
    zeros = np.zeros_like(block)
    # J_phi^T stacked over the samples: rows RUD_k, FE_k, columns phi (eq. 3.18, 3.24c)
    J_T = np.empty((2 * len(times), 2 * n2))
    J_T[0::2] = np.hstack([block, zeros])
    J_T[1::2] = np.hstack([zeros, block])
    TR = np.asarray(samples, dtype=float).reshape(-1)          # [tr_RUD_k, tr_FE_k, ...]
    u = settings.weight
    H = u * J_T.T @ J_T + settings.reg * np.eye(2 * n2)
    f = u * J_T.T @ TR
    phi = cp.Variable(2 * n2)
    problem = cp.Problem(cp.Minimize(cp.quad_form(phi, cp.psd_wrap(H)) - 2 * f @ phi))
    problem.solve(solver=cp.PIQP, eps_abs=1e-12, eps_rel=1e-12)
    if problem.status != cp.OPTIMAL:
        raise QpSolveError(f"the BMFLC QP did not solve: cvxpy/PIQP status {problem.status}")
    return np.asarray(phi.value)
