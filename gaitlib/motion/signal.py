"""Signal processing of marker and coordinate histories: SSA, Butterworth, splines.

* :func:`ssa_filter` — singular spectrum analysis filter applied sequentially (thesis
  Section 4.3.1; Alonso et al. 2005): thesis defaults window L = 10, r = 2 components,
  3 passes.
* :func:`lowpass` — 4th-order zero-lag Butterworth, what most gait labs use instead (6 Hz).
* :func:`residual_analysis` — Winter's residual analysis (2009, Section 3.4.4.3): the
  cut-off of that Butterworth chosen per series from the residual between the raw and the
  filtered signal; :func:`butterworth_filter_columns` applies one cut-off per series.
* :func:`fit_spline` — smoothing B-spline of a coordinate history with analytic derivatives,
  evaluable at any rate (thesis Section 4.3.2 uses MATLAB ``spaps``, a Reinsch smoothing
  spline with a residual tolerance; we use SciPy's FITPACK smoothing spline with the same
  kind of bound on the residual).

All functions work along axis 0 (time) and accept extra trailing axes.

References
----------
Alonso FJ, Del Castillo JM, Pintado P (2005). Application of singular spectrum analysis to the
smoothing of raw kinematic signals. J Biomech 38:1085–1092.
Reinsch CH (1967). Smoothing by spline functions. Numer Math 10:177–183.
Winter DA (2009). Biomechanics and Motor Control of Human Movement, 4th ed. Wiley; Section
3.4.4.3, residual analysis.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from scipy.interpolate import BSpline, splrep
from scipy.signal import butter, filtfilt

from gaitlib.core.parallel import available_cores

__all__ = [
    "THESIS_SSA",
    "ResidualAnalysis",
    "THESIS_SSA_WINDOW_S",
    "thesis_ssa_at",
    "SSAResult",
    "SplineTrajectory",
    "central_second_difference",
    "fit_spline",
    "lowpass",
    "butterworth_filter_columns",
    "residual_analysis",
    "ssa_filter",
    "ssa_pass",
]


#: SSA options of the thesis (Section 4.3.1): window L = 10, the two leading components, three
#: passes in sequence; used on the markers and again on the independent coordinates (4.3.2).
#: The window is in samples of the thesis's 100 Hz capture (Section 4.2: "twelve 100 Hz
#: cameras"); at other rates :func:`thesis_ssa_at` keeps its span, :data:`THESIS_SSA_WINDOW_S`.
THESIS_SSA = MappingProxyType({"window": 10, "n_components": 2, "passes": 3})

#: Time span of the thesis's SSA window: L = 10 samples at 100 Hz.
THESIS_SSA_WINDOW_S = 0.1


def thesis_ssa_at(rate_hz: float) -> dict[str, int]:
    """:data:`THESIS_SSA` for data sampled at ``rate_hz``: the window spans
    :data:`THESIS_SSA_WINDOW_S` (10 samples at 100 Hz, 6 at 60 Hz, 12 at 120 Hz; at least 2).

    A window fixed in samples filters a 60 Hz capture over 0.17 s instead of 0.1 s: on the
    treadmill trial resampled to 60 Hz the joint moments then differ from the 100 Hz chain's by
    up to 10 % of their range, against 2 % with the window kept at 0.1 s
    (``tests/test_io.py``, issue 22)."""
    window = max(2, int(round(THESIS_SSA_WINDOW_S * float(rate_hz))))
    return {**THESIS_SSA, "window": window}


def lowpass(x: np.ndarray, cutoff_hz: float, rate_hz: float, *, order: int = 4) -> np.ndarray:
    """Zero-lag Butterworth low-pass along axis 0.

    ``order`` is the order of the designed filter; the forward–backward pass (``filtfilt``)
    doubles the attenuation and removes the phase lag.
    """
    if not 0 < cutoff_hz < 0.5 * rate_hz:
        raise ValueError(f"cutoff {cutoff_hz} Hz must lie in (0, Nyquist = {0.5 * rate_hz} Hz)")
    b, a = butter(order, cutoff_hz / (0.5 * rate_hz))
    return filtfilt(b, a, x, axis=0)


def _valid_runs(flat: np.ndarray) -> list[tuple[int, int]]:
    ok = np.isfinite(flat).all(axis=1)
    idx = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(idx[::2], idx[1::2])]


def _per_column_runs(x: np.ndarray, fn, min_len: int) -> np.ndarray:
    """Apply ``fn`` to every column's contiguous finite runs (length ≥ ``min_len``; shorter
    runs are kept as they are). A column without NaN is one run."""
    x = np.asarray(x, dtype=float)
    flat = x.reshape(len(x), -1)
    if np.isfinite(flat).all():
        return fn(x)
    out = flat.copy()
    for j in range(flat.shape[1]):
        for a, b in _valid_runs(flat[:, j:j + 1]):
            if b - a >= min_len:
                out[a:b, j] = fn(flat[a:b, j:j + 1])[:, 0]
    return out.reshape(x.shape)


def ssa_filter_runs(x: np.ndarray, *, window: int = 10, n_components: int = 2, passes: int = 3) -> np.ndarray:
    """:func:`ssa_filter` on data with gaps: each contiguous run of finite samples of each
    series is filtered on its own (runs shorter than ``3·window`` are kept raw); NaN stay NaN.
    Without gaps this is exactly ``ssa_filter(x).filtered``."""
    return _per_column_runs(x, lambda y: ssa_filter(y, window=window, n_components=n_components, passes=passes).filtered,
                            3 * window)


def butterworth_filter_runs(x: np.ndarray, cutoff_hz: float, rate_hz: float, *, order: int = 4) -> np.ndarray:
    """:func:`lowpass` on data with gaps, run by run (runs shorter than 28 samples, the
    ``filtfilt`` padding of a 4th-order filter, are kept raw)."""
    return _per_column_runs(x, lambda y: lowpass(y, cutoff_hz, rate_hz, order=order), 3 * (2 * order + 1) + 1)


def _min_run(order: int) -> int:
    """Shortest run :func:`lowpass` filters: the ``filtfilt`` padding of an ``order`` filter + 1."""
    return 3 * (2 * order + 1) + 1


def butterworth_filter_columns(x: np.ndarray, cutoffs_hz: np.ndarray, rate_hz: float, *,
                               order: int = 4) -> np.ndarray:
    """:func:`butterworth_filter_runs` with one cut-off per series.

    Parameters
    ----------
    x : ndarray, shape (n_frames, ...)
        Series along axis 0; NaN gaps allowed (each finite run filtered on its own).
    cutoffs_hz : ndarray, shape x.shape[1:]
        Cut-off of each series (Hz), e.g. :attr:`ResidualAnalysis.cutoff_hz`; a NaN cut-off
        leaves its series as it is.
    rate_hz : float
        Sampling rate (Hz).

    Returns
    -------
    ndarray, same shape as ``x``
    """
    x = np.asarray(x, dtype=float)
    flat = x.reshape(len(x), -1)
    fc = np.broadcast_to(np.asarray(cutoffs_hz, dtype=float), x.shape[1:]).reshape(-1)
    out = flat.copy()
    for j in range(flat.shape[1]):
        if np.isfinite(fc[j]):
            out[:, j] = butterworth_filter_runs(flat[:, j:j + 1], float(fc[j]), rate_hz, order=order)[:, 0]
    return out.reshape(x.shape)


@dataclass(frozen=True)
class ResidualAnalysis:
    """Output of :func:`residual_analysis` (Winter 2009, Section 3.4.4.3).

    Attributes
    ----------
    cutoffs_hz : ndarray, shape (n_cutoffs,)
        The cut-offs tried (Hz), increasing.
    residual : ndarray, shape (n_cutoffs, ...)
        RMS difference between the raw and the filtered series at each cut-off (units of the
        series), over the samples that were filtered.
    noise_intercept : ndarray, shape (...)
        ``a``: the straight line fitted to the residual over ``tail_hz`` (where only noise is
        left above the cut-off), extrapolated to 0 Hz — Winter's estimate of the noise.
    noise_slope : ndarray, shape (...)
        Slope of that line (units per Hz).
    cutoff_hz : ndarray, shape (...)
        The chosen cut-off: where the residual curve comes down to ``a`` (linear interpolation
        between the cut-offs tried); NaN for a series too short or too gappy to filter.
    tail_hz : tuple of float
        The band of cut-offs the noise line was fitted on (Hz).
    """

    cutoffs_hz: np.ndarray
    residual: np.ndarray
    noise_intercept: np.ndarray
    noise_slope: np.ndarray
    cutoff_hz: np.ndarray
    tail_hz: tuple[float, float]


def residual_analysis(x: np.ndarray, rate_hz: float, *, cutoffs_hz: np.ndarray | None = None,
                      tail_hz: tuple[float, float] | None = None, order: int = 4) -> ResidualAnalysis:
    """Choose the cut-off of the zero-lag Butterworth :func:`lowpass` of each series by
    Winter's residual analysis (Winter 2009, Section 3.4.4.3; the book numbers no equation).

    For each cut-off ``f_c`` tried, the residual is ``R(f_c) = sqrt(mean_i (x_i − x̂_i(f_c))²)``,
    ``x̂`` the series filtered at ``f_c``. Above the signal's band only noise is removed, and
    for white noise ``R`` falls almost linearly to 0 at the Nyquist frequency; the straight
    line fitted to ``R`` over that noise-only band (``tail_hz``) meets the ordinate at ``a``,
    the estimate of the noise's RMS. The chosen cut-off is where the residual curve comes down
    to ``a`` (Winter's horizontal line from ``a`` to the curve): there the signal distortion
    left in the residual is about as large as the noise passed — the compromise of the method.

    Parameters
    ----------
    x : ndarray, shape (n_frames, ...)
        Series along axis 0 (e.g. markers ``(n_frames, n_markers, 3)``); NaN gaps allowed:
        each finite run of a series is filtered on its own, runs shorter than the filter's
        padding (28 samples for order 4) are left out of the residual.
    rate_hz : float
        Sampling rate (Hz).
    cutoffs_hz : ndarray, shape (n_cutoffs,), optional
        Cut-offs to try, increasing, in (0, Nyquist); default 1 % to 95 % of the Nyquist
        frequency in steps of 1 % (0.5–47.5 Hz at 100 Hz).
    tail_hz : (float, float), optional
        Band of cut-offs where the residual is taken to be noise only; default 40–90 % of the
        Nyquist frequency (20–45 Hz at 100 Hz, above the content of walking kinematics).
    order : int
        Order of the designed Butterworth filter (4, as :func:`lowpass`).

    Returns
    -------
    ResidualAnalysis

    Raises
    ------
    ValueError
        Cut-offs outside (0, Nyquist), not increasing, or fewer than two of them in ``tail_hz``.

    References
    ----------
    Winter DA (2009). Biomechanics and Motor Control of Human Movement, 4th ed., Section
    3.4.4.3 (Fig. 3.13). Wiley.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> t = np.arange(1000) / 100.0
    >>> x = np.sin(2 * np.pi * 1.0 * t) + 0.2 * np.sin(2 * np.pi * 5.0 * t) + rng.normal(0, 0.01, t.size)
    >>> bool(5.0 < residual_analysis(x, 100.0).cutoff_hz < 7.5)
    True
    """
    x = np.asarray(x, dtype=float)
    nyq = 0.5 * float(rate_hz)
    grid = np.arange(1, 96) * nyq / 100.0 if cutoffs_hz is None else np.asarray(cutoffs_hz, dtype=float)
    if grid.ndim != 1 or len(grid) < 3 or np.any(np.diff(grid) <= 0) or grid[0] <= 0 or grid[-1] >= nyq:
        raise ValueError(f"residual_analysis: cutoffs_hz must increase within (0, Nyquist = {nyq:g} Hz), "
                         "at least three of them")
    lo, hi = (0.4 * nyq, 0.9 * nyq) if tail_hz is None else (float(tail_hz[0]), float(tail_hz[1]))
    tail = (grid >= lo) & (grid <= hi)
    if tail.sum() < 2:
        raise ValueError(f"residual_analysis: fewer than two cut-offs tried in the noise band {lo:g}–{hi:g} Hz")
    flat = x.reshape(len(x), -1)
    n_series = flat.shape[1]
    min_len = _min_run(order)
    whole = np.isfinite(flat).all(axis=0) & (len(flat) >= min_len)
    runs = {j: [(a, b) for a, b in _valid_runs(flat[:, j:j + 1]) if b - a >= min_len]
            for j in np.flatnonzero(~whole)}
    n_used = np.where(whole, len(flat), 0).astype(float)
    for j, rr in runs.items():
        n_used[j] = sum(b - a for a, b in rr)
    sq = np.zeros((len(grid), n_series))
    for k, fc in enumerate(grid):
        b, a = butter(order, fc / nyq)
        if whole.any():
            sq[k, whole] = ((filtfilt(b, a, flat[:, whole], axis=0) - flat[:, whole]) ** 2).sum(axis=0)
        for j, rr in runs.items():
            sq[k, j] = sum(((filtfilt(b, a, flat[a_:b_, j]) - flat[a_:b_, j]) ** 2).sum() for a_, b_ in rr)
    with np.errstate(invalid="ignore", divide="ignore"):
        res = np.sqrt(sq / n_used)  # (n_cutoffs, n_series); NaN where nothing could be filtered
    slope = np.full(n_series, np.nan)
    icpt = np.full(n_series, np.nan)
    chosen = np.full(n_series, np.nan)
    for j in np.flatnonzero(n_used > 0):
        r = res[:, j]
        slope[j], icpt[j] = np.polyfit(grid[tail], r[tail], 1)
        below = np.flatnonzero(r <= icpt[j])
        if not len(below):  # the curve never comes down to the noise line: keep the signal band
            chosen[j] = lo
        elif below[0] == 0:
            chosen[j] = grid[0]
        else:
            k = below[0]
            r0, r1 = r[k - 1], r[k]
            chosen[j] = grid[k - 1] + (r0 - icpt[j]) / (r0 - r1) * (grid[k] - grid[k - 1])
    shape = x.shape[1:]
    return ResidualAnalysis(cutoffs_hz=grid, residual=res.reshape(len(grid), *shape),
                            noise_intercept=icpt.reshape(shape), noise_slope=slope.reshape(shape),
                            cutoff_hz=chosen.reshape(shape), tail_hz=(lo, hi))


def central_second_difference(x: np.ndarray, dt_s: float) -> np.ndarray:
    """Second derivative by central differences, ``(x[i+1] − 2x[i] + x[i−1]) / dt²``; the end
    samples repeat their neighbours."""
    a = np.empty_like(x, dtype=float)
    a[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt_s**2
    a[0], a[-1] = a[1], a[-2]
    return a


def _hankelise(mat: np.ndarray) -> np.ndarray:
    """Average the anti-diagonals of an (L, K) matrix into a series of length L + K − 1."""
    L, K = mat.shape
    n = L + K - 1
    out = np.zeros(n)
    counts = np.zeros(n)
    for i in range(L):
        out[i:i + K] += mat[i]
        counts[i:i + K] += 1
    return out / counts


def ssa_pass(x: np.ndarray, *, window: int, n_components: int) -> tuple[np.ndarray, np.ndarray]:
    """One SSA reconstruction of a 1-D series.

    The series is embedded in its L × K trajectory (Hankel) matrix, K = N − L + 1, whose SVD
    gives the singular spectrum; the first ``n_components`` elementary matrices are summed and
    averaged back along anti-diagonals.

    Returns
    -------
    reconstructed : ndarray, shape (N,)
    eigenvalues : ndarray, shape (L,)
        Squared singular values, decreasing.
    """
    x = np.asarray(x, dtype=float)
    N = len(x)
    if not 1 < window < N:
        raise ValueError(f"SSA window {window} must be between 2 and the series length − 1 ({N - 1})")
    if not 1 <= n_components <= window:
        raise ValueError(f"n_components {n_components} must be in [1, window = {window}]")
    K = N - window + 1
    traj = np.lib.stride_tricks.sliding_window_view(x, K)  # (L, K): row i = x[i:i+K]
    U, s, Vt = np.linalg.svd(traj, full_matrices=False)
    approx = (U[:, :n_components] * s[:n_components]) @ Vt[:n_components]
    return _hankelise(approx), s**2


@dataclass(frozen=True)
class SSAResult:
    """Output of :func:`ssa_filter`.

    Attributes
    ----------
    filtered : ndarray
        Same shape as the input.
    eigenvalues : ndarray, shape (passes, L, n_series)
        Singular spectrum (squared singular values) of each pass, per series.
    kept_fraction : ndarray, shape (passes, n_series)
        Share of the eigenvalue sum carried by the kept components at each pass.
    """

    filtered: np.ndarray
    eigenvalues: np.ndarray
    kept_fraction: np.ndarray


def ssa_filter(x: np.ndarray, *, window: int = 10, n_components: int = 2, passes: int = 3) -> SSAResult:
    """Sequential SSA filter (thesis Section 4.3.1, which numbers no equation for it):
    ``passes`` successive SSA reconstructions, each applied to the output of the previous one.

    Every series is treated as by :func:`ssa_pass`, but all series at once and through the
    L × L lag-covariance matrix ``C = X Xᵀ`` of each trajectory matrix X (L × K) instead of
    the SVD of X: C's eigenvectors are X's left singular vectors and its eigenvalues the
    squared singular values, so the reconstruction ``U_r U_rᵀ X`` (the first r elementary
    matrices ``Σ s_i u_i v_iᵀ``) is the same, to rounding, for a fraction of the work
    (a batched 10 × 10 ``eigh`` instead of one L × K SVD per series and pass).

    Parameters
    ----------
    x : ndarray, shape (n_frames, ...)
        One or more series along axis 0 (e.g. markers ``(n_frames, n_markers, 3)``).
    window : int
        Window length L (thesis: 10 samples at 100 Hz).
    n_components : int
        Number r of leading components kept (thesis: 2).
    passes : int
        Number of sequential applications (thesis: 3).

    Returns
    -------
    SSAResult
    """
    x = np.asarray(x, dtype=float)
    if np.isnan(x).any():
        raise ValueError("SSA input contains NaN; fill marker gaps first (gaitlib.io.trial.fill_gaps)")
    N = len(x)
    if not 1 < window < N:
        raise ValueError(f"SSA window {window} must be between 2 and the series length − 1 ({N - 1})")
    if not 1 <= n_components <= window:
        raise ValueError(f"n_components {n_components} must be in [1, window = {window}]")
    series = np.ascontiguousarray(x.reshape(N, -1).T)  # (n_series, N)
    eig = np.zeros((passes, window, series.shape[0]))
    for p in range(passes):
        series, ev = _ssa_pass_all(series, window=window, n_components=n_components)
        eig[p] = ev.T
    kept = eig[:, :n_components].sum(axis=1) / eig.sum(axis=1)
    return SSAResult(filtered=series.T.reshape(x.shape), eigenvalues=eig, kept_fraction=kept)


def _ssa_pass_all(series: np.ndarray, *, window: int, n_components: int) -> tuple[np.ndarray, np.ndarray]:
    """One SSA reconstruction of every row of ``series`` (n_series, N) by the eigenvectors of
    the lag-covariance matrices (see :func:`ssa_filter`); returns the reconstructions
    (n_series, N) and the eigenvalues (n_series, L), decreasing, clipped at 0."""
    n_series, N = series.shape
    K = N - window + 1
    traj = np.lib.stride_tricks.sliding_window_view(series, K, axis=1)  # (n_series, L, K)
    cov = traj @ np.swapaxes(traj, -1, -2)  # (n_series, L, L)
    w, V = np.linalg.eigh(cov)  # ascending
    U = V[:, :, ::-1][:, :, :n_components]  # leading eigenvectors (n_series, L, r)
    approx = U @ (np.swapaxes(U, -1, -2) @ traj)  # (n_series, L, K)
    out = np.zeros((n_series, N))
    for i in range(window):  # average the anti-diagonals
        out[:, i:i + K] += approx[:, i]
    counts = np.minimum(np.minimum(np.arange(1, N + 1), window), np.arange(N, 0, -1))
    counts = np.minimum(counts, K)
    return out / counts, np.clip(w[:, ::-1], 0.0, None)


@dataclass(frozen=True)
class SplineTrajectory:
    """Smoothing splines of several coordinate histories with analytic derivatives.

    Call :meth:`position`, :meth:`velocity`, :meth:`acceleration` at any times in
    ``[t_start_s, t_end_s]``; shapes are ``(len(t), *coordinate_shape)``.
    """

    splines: tuple[BSpline, ...]  # one per flattened coordinate
    coordinate_shape: tuple[int, ...]
    t_start_s: float
    t_end_s: float
    rmse: np.ndarray  # residual RMSE of each coordinate at the samples
    #: Added to :meth:`position` when the splines were fitted to ``x − reference`` (a point of
    #: the trial rather than the lab origin, so that FITPACK works on small numbers wherever
    #: the origin is), shape ``coordinate_shape``; None: nothing added.
    reference: np.ndarray | None = None
    #: When the first three flattened coordinates were fitted along other axes (columns, in the
    #: coordinates of the result), (3, 3): they are turned back with ``x @ axes.T`` before
    #: :attr:`reference` is added; None: as fitted.
    axes: np.ndarray | None = None

    def _eval(self, t: np.ndarray, nu: int) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if t.min() < self.t_start_s - 1e-9 or t.max() > self.t_end_s + 1e-9:
            raise ValueError(f"times outside the fitted span [{self.t_start_s}, {self.t_end_s}] s")
        out = np.column_stack([spl(t, nu=nu) for spl in self.splines])
        if self.axes is not None:
            out[:, :3] = out[:, :3] @ np.asarray(self.axes, dtype=float).T
        if nu == 0 and self.reference is not None:
            out = out + np.asarray(self.reference, dtype=float).reshape(-1)
        return out.reshape(len(t), *self.coordinate_shape)

    def position(self, t: np.ndarray) -> np.ndarray:
        return self._eval(t, 0)

    def velocity(self, t: np.ndarray) -> np.ndarray:
        return self._eval(t, 1)

    def acceleration(self, t: np.ndarray) -> np.ndarray:
        return self._eval(t, 2)


def fit_spline(t_s: np.ndarray, x: np.ndarray, *, rmse_tolerance: float, degree: int = 5,
               workers: int | None = None) -> SplineTrajectory:
    """Smoothing B-splines through ``x(t)`` whose residual RMSE is at most ``rmse_tolerance``
    for every coordinate (thesis Section 4.3.2, Reinsch/``spaps`` style).

    FITPACK (``scipy.interpolate.splrep``) places the fewest knots for which the residual
    sum of squares is ≤ ``s`` (to 0.1 %); each coordinate is fitted with
    ``s = 0.998 · n · rmse_tolerance²``. The coordinates are fitted in ``workers`` threads
    (default: the cores this process may use); FITPACK releases the GIL and each fit is
    independent, so the splines are the same, bit for bit, for any number of workers.

    Parameters
    ----------
    t_s : ndarray, shape (n_frames,)
        Strictly increasing times.
    x : ndarray, shape (n_frames, ...)
    rmse_tolerance : float
        Bound on the residual RMSE (units of ``x``).
    degree : int
        Spline degree; 5 (quintic) gives continuous accelerations and jerks.
    """
    t_s = np.asarray(t_s, dtype=float)
    x = np.asarray(x, dtype=float)
    if np.any(np.diff(t_s) <= 0):
        raise ValueError("spline times must be strictly increasing")
    flat = x.reshape(len(x), -1)
    n = len(t_s)
    s = 0.998 * n * rmse_tolerance**2  # FITPACK meets s to ±0.1 %: stay below the bound

    def one(j: int) -> BSpline:
        return BSpline(*splrep(t_s, flat[:, j], k=degree, s=s))

    n_workers = min(flat.shape[1], available_cores() if workers is None else max(int(workers), 1))
    if n_workers > 1:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=n_workers) as pool:
            splines = tuple(pool.map(one, range(flat.shape[1])))
    else:
        splines = tuple(one(j) for j in range(flat.shape[1]))
    resid = np.column_stack([spl(t_s) for spl in splines]) - flat
    rmse = np.sqrt((resid**2).mean(axis=0))
    return SplineTrajectory(splines=splines, coordinate_shape=x.shape[1:], t_start_s=float(t_s[0]),
                            t_end_s=float(t_s[-1]), rmse=rmse.reshape(x.shape[1:]))


# ---------------------------------------------------------------------------------------------
# Bézier curves (thesis Appendix C)
# ---------------------------------------------------------------------------------------------


def bernstein_basis(order: int, u: np.ndarray) -> np.ndarray:
    """Bernstein basis polynomials ``B_j^n(u) = C(n, j) u^j (1 − u)^(n−j)``, Eq. (C.5).

    Parameters
    ----------
    order : int
        Degree ``n`` ≥ 0.
    u : ndarray, shape (n_samples,)
        Parameter in ``[0, 1]``.

    Returns
    -------
    ndarray, shape (n_samples, order + 1)
        Column ``j`` is ``B_j^n(u)``; the rows sum to one.

    Examples
    --------
    >>> bernstein_basis(2, np.array([0.0, 0.5, 1.0])).round(3).tolist()
    [[1.0, 0.0, 0.0], [0.25, 0.5, 0.25], [0.0, 0.0, 1.0]]
    """
    from scipy.special import comb

    if order < 0:
        raise ValueError(f"Bézier order must be >= 0, got {order}")
    u = np.atleast_1d(np.asarray(u, dtype=float))[:, None]
    j = np.arange(order + 1)[None, :]
    return comb(order, j) * u**j * (1.0 - u) ** (order - j)


def bezier_derivative_coefficients(coefficients: np.ndarray, *, times: int = 1) -> np.ndarray:
    """Bézier coefficients of the derivative with respect to ``u``, Eq. (C.6):
    ``b'_j = n (b_{j+1} − b_j)``, ``j = 0 … n − 1``, applied ``times`` times.

    Parameters
    ----------
    coefficients : ndarray, shape (n + 1,)
        Ordinates ``b_j`` of the control points (Eq. (C.1)).
    times : int
        Order of the derivative.

    Returns
    -------
    ndarray, shape (n + 1 − times,)
        Empty when ``times > n`` (the derivative is identically zero).
    """
    b = np.asarray(coefficients, dtype=float)
    for _ in range(times):
        n = len(b) - 1
        b = n * np.diff(b) if n > 0 else np.zeros(0)
    return b


@dataclass(frozen=True)
class BezierCurve:
    """A Bézier curve of one coordinate on ``[t_start_s, t_end_s]`` (thesis Appendix C).

    ``x(t) = Σ_j b_j B_j^n(u)`` with ``u = (t − t_start)/(t_end − t_start)`` (Eq. (C.3)–(C.4));
    velocity and acceleration come from the differenced coefficients (Eq. (C.6)) and the chain
    rule ``d/dt = (1/T) d/du``, ``T = t_end − t_start``.

    Attributes
    ----------
    coefficients : ndarray, shape (order + 1,)
    t_start_s, t_end_s : float
    rmse : float
        Residual RMSE of the fit at the samples it was fitted to (units of ``x``).
    """

    coefficients: np.ndarray
    t_start_s: float
    t_end_s: float
    rmse: float = float("nan")

    @property
    def order(self) -> int:
        """Degree ``n``."""
        return len(self.coefficients) - 1

    def _u(self, t: np.ndarray) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        span = self.t_end_s - self.t_start_s
        if t.min() < self.t_start_s - 1e-9 * span or t.max() > self.t_end_s + 1e-9 * span:
            raise ValueError(f"times outside the Bézier span [{self.t_start_s}, {self.t_end_s}] s")
        return np.clip((t - self.t_start_s) / span, 0.0, 1.0)

    def derivative(self, t: np.ndarray, nu: int = 0) -> np.ndarray:
        """``d^nu x / dt^nu`` at ``t``, shape (len(t),)."""
        b = bezier_derivative_coefficients(self.coefficients, times=nu)
        u = self._u(t)
        if len(b) == 0:
            return np.zeros(len(u))
        return bernstein_basis(len(b) - 1, u) @ b / (self.t_end_s - self.t_start_s) ** nu

    def position(self, t: np.ndarray) -> np.ndarray:
        return self.derivative(t, 0)

    def velocity(self, t: np.ndarray) -> np.ndarray:
        return self.derivative(t, 1)

    def acceleration(self, t: np.ndarray) -> np.ndarray:
        return self.derivative(t, 2)


def fit_bezier(t_s: np.ndarray, x: np.ndarray, order: int) -> BezierCurve:
    """Least-squares Bézier curve of degree ``order`` through samples ``x(t)`` (Appendix C).

    The domain is the span of ``t_s`` (Eq. (C.3)); the coefficients minimise the sum of squared
    residuals at the samples (linear least squares in the Bernstein basis).

    Parameters
    ----------
    t_s : ndarray, shape (n_samples,)
        Strictly increasing times (s).
    x : ndarray, shape (n_samples,)
    order : int
        Degree ``n``; needs ``n + 1 <= n_samples``.
    """
    t_s = np.asarray(t_s, dtype=float)
    x = np.asarray(x, dtype=float)
    if t_s.ndim != 1 or x.shape != t_s.shape:
        raise ValueError(f"fit_bezier: t_s and x must be 1-D of the same length, got {t_s.shape} and {x.shape}")
    if np.any(np.diff(t_s) <= 0):
        raise ValueError("fit_bezier: times must be strictly increasing")
    if order + 1 > len(t_s):
        raise ValueError(f"fit_bezier: order {order} needs at least {order + 1} samples, got {len(t_s)}")
    u = (t_s - t_s[0]) / (t_s[-1] - t_s[0])
    basis = bernstein_basis(order, u)
    coef = np.linalg.lstsq(basis, x, rcond=None)[0]
    rmse = float(np.sqrt(np.mean((basis @ coef - x) ** 2)))
    return BezierCurve(coefficients=coef, t_start_s=float(t_s[0]), t_end_s=float(t_s[-1]), rmse=rmse)


def fit_bezier_tolerance(t_s: np.ndarray, x: np.ndarray, *, rmse_tolerance: float, max_order: int = 40,
                         min_order: int = 1) -> BezierCurve:
    """The lowest-degree least-squares Bézier curve whose RMSE is ≤ ``rmse_tolerance``, Eq. (C.2).

    The thesis uses ε = 1e-4 rad for angles and 1e-4 m for the ankle position, on a 1 ms grid.

    Parameters
    ----------
    t_s, x : ndarray, shape (n_samples,)
    rmse_tolerance : float
        ε (units of ``x``).
    max_order : int
        Highest degree tried.
    min_order : int
        Lowest degree tried (2 gives a curve with an acceleration).

    Raises
    ------
    ValueError
        If no degree up to ``max_order`` meets the tolerance (the message gives the best RMSE).
    """
    best = None
    for n in range(min_order, max_order + 1):
        curve = fit_bezier(t_s, x, n)
        if curve.rmse <= rmse_tolerance:
            return curve
        best = curve if best is None or curve.rmse < best.rmse else best
    raise ValueError(f"fit_bezier_tolerance: no Bézier degree <= {max_order} reaches RMSE {rmse_tolerance:g} "
                     f"(best {best.rmse:.3g} at degree {best.order})")


__all__ += ["BezierCurve", "bernstein_basis", "bezier_derivative_coefficients", "fit_bezier",
            "fit_bezier_tolerance"]
