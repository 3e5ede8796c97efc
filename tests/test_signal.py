"""gaitlib.motion.signal: SSA against its defining properties, spline derivatives against the exact
derivatives of a known signal and against finite differences."""

import numpy as np
import pytest

from gaitlib.motion import signal


def test_ssa_reproduces_a_signal_of_rank_two_exactly():
    """A sinusoid's trajectory matrix has rank 2: r = 2 reconstructs it to round-off and the
    kept share of the eigenvalue sum is 1."""
    t = np.arange(300) / 100.0
    x = 0.3 * np.sin(2 * np.pi * 0.9 * t + 0.4)
    res = signal.ssa_filter(x, window=10, n_components=2, passes=3)
    np.testing.assert_allclose(res.filtered, x, atol=1e-12)
    np.testing.assert_allclose(res.kept_fraction, 1.0, atol=1e-12)


def test_ssa_pass_matches_a_naive_hankel_reconstruction():
    rng = np.random.default_rng(0)
    x = np.cumsum(rng.normal(size=60))
    L, r = 8, 2
    K = len(x) - L + 1
    X = np.array([x[i:i + K] for i in range(L)])
    U, s, Vt = np.linalg.svd(X, full_matrices=False)
    A = (U[:, :r] * s[:r]) @ Vt[:r]
    naive = np.array([np.mean([A[i, n - i] for i in range(L) if 0 <= n - i < K]) for n in range(len(x))])
    rec, ev = signal.ssa_pass(x, window=L, n_components=r)
    np.testing.assert_allclose(rec, naive, atol=1e-12)
    np.testing.assert_allclose(ev, s**2)


def test_ssa_removes_noise_and_works_on_marker_arrays():
    rng = np.random.default_rng(1)
    t = np.arange(400) / 100.0
    clean = 0.05 * np.sin(2 * np.pi * 0.9 * t)[:, None, None] * np.ones((1, 2, 3))
    noisy = clean + rng.normal(scale=1e-3, size=clean.shape)
    res = signal.ssa_filter(noisy)
    assert res.filtered.shape == noisy.shape and res.kept_fraction.shape == (3, 6)
    assert np.sqrt(np.mean((res.filtered - clean) ** 2)) < 0.4e-3  # well below the 1 mm noise


def test_ssa_rejects_bad_input():
    with pytest.raises(ValueError, match="NaN"):
        signal.ssa_filter(np.array([0.0, np.nan] * 20))
    with pytest.raises(ValueError, match="window"):
        signal.ssa_pass(np.zeros(5), window=10, n_components=2)


def test_spline_derivatives_are_the_exact_ones_of_a_smooth_signal():
    t = np.arange(0, 3, 0.01)
    w = 2 * np.pi * 0.9
    x = np.column_stack([np.sin(w * t), 0.2 * np.cos(0.5 * w * t)])
    spl = signal.fit_spline(t, x, rmse_tolerance=1e-7)
    tt = np.linspace(0.3, 2.7, 2401)  # evaluated at 1 ms, away from the ends
    np.testing.assert_allclose(spl.position(tt)[:, 0], np.sin(w * tt), atol=1e-6)
    np.testing.assert_allclose(spl.velocity(tt)[:, 0], w * np.cos(w * tt), atol=1e-4)
    np.testing.assert_allclose(spl.acceleration(tt)[:, 0], -w**2 * np.sin(w * tt), atol=2e-3)
    assert (spl.rmse <= 1e-7).all()


def test_spline_fit_is_the_same_in_threads_as_in_one_loop():
    """The threaded fit (FITPACK releases the GIL) gives each coordinate the spline of a plain
    serial ``splrep`` loop, bit for bit, for 1, 2 and 4 workers."""
    from scipy.interpolate import splrep

    rng = np.random.default_rng(3)
    t = np.arange(0, 4, 0.01)
    x = np.cumsum(rng.normal(scale=1e-3, size=(len(t), 2, 3)), axis=0)
    s = 0.998 * len(t) * (2e-4) ** 2
    serial = [splrep(t, x.reshape(len(t), -1)[:, j], k=5, s=s) for j in range(6)]
    for workers in (1, 2, 4):
        spl = signal.fit_spline(t, x, rmse_tolerance=2e-4, workers=workers)
        assert spl.coordinate_shape == (2, 3)
        for j, (knots, coef, k) in enumerate(serial):
            np.testing.assert_array_equal(spl.splines[j].t, knots)
            np.testing.assert_array_equal(spl.splines[j].c, coef)
            assert spl.splines[j].k == k == 5


def test_spline_derivatives_match_finite_differences_of_itself():
    rng = np.random.default_rng(2)
    t = np.arange(0, 2, 0.01)
    x = np.cumsum(rng.normal(scale=1e-3, size=(len(t), 3)), axis=0)
    spl = signal.fit_spline(t, x, rmse_tolerance=5e-4)
    tt = np.linspace(0.1, 1.9, 50)
    h = 1e-5
    fd_v = (spl.position(tt + h) - spl.position(tt - h)) / (2 * h)
    fd_a = (spl.velocity(tt + h) - spl.velocity(tt - h)) / (2 * h)
    np.testing.assert_allclose(spl.velocity(tt), fd_v, rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(spl.acceleration(tt), fd_a, rtol=1e-4, atol=1e-5)
    assert (spl.rmse <= 5e-4 * 1.0001).all()
    with pytest.raises(ValueError, match="outside"):
        spl.position([5.0])


def test_lowpass_and_second_difference():
    t = np.arange(0, 4, 0.01)
    slow = np.sin(2 * np.pi * 1.0 * t)
    fast = 0.1 * np.sin(2 * np.pi * 20.0 * t)
    y = signal.lowpass(slow + fast, 6.0, 100.0)
    assert np.abs(y - slow)[50:-50].max() < 0.01
    a = signal.central_second_difference(t**2, 0.01)
    np.testing.assert_allclose(a, 2.0)
    with pytest.raises(ValueError, match="Nyquist"):
        signal.lowpass(y, 60.0, 100.0)


def test_ssa_by_lag_covariance_equals_ssa_by_svd():
    """The batched eigen-decomposition of X Xᵀ gives the SVD version's reconstruction and
    spectrum (seeded random walk + sinusoids + noise, several series, thesis settings and others)."""
    from reference import ssa_filter_by_svd

    rng = np.random.default_rng(11)
    t = np.linspace(0.0, 12.0, 1206)
    x = (np.cumsum(rng.normal(scale=0.01, size=(1206, 4, 3)), axis=0) + np.sin(2 * np.pi * 0.9 * t)[:, None, None]
         + 1.0 + rng.normal(scale=0.003, size=(1206, 4, 3)))
    for opts in ({"window": 10, "n_components": 2, "passes": 3}, {"window": 25, "n_components": 4, "passes": 2}):
        res = signal.ssa_filter(x, **opts)
        ref, eig = ssa_filter_by_svd(x, **opts)
        assert np.abs(res.filtered - ref).max() < 1e-10
        np.testing.assert_allclose(res.eigenvalues[:, :opts["n_components"]], eig[:, :opts["n_components"]], rtol=1e-10)
        np.testing.assert_allclose(res.eigenvalues, eig, rtol=0, atol=1e-10 * eig.max())
        np.testing.assert_allclose(res.kept_fraction, eig[:, :opts["n_components"]].sum(axis=1) / eig.sum(axis=1),
                                   rtol=1e-12)


# --- Winter's residual analysis (2009, Section 3.4.4.3) -----------------------------------


def _noise_residual(cutoffs_hz, rate_hz, sigma, order=4):
    """Residual RMS that white noise of RMS ``sigma`` leaves at each cut-off of the zero-lag
    Butterworth, from the filter's defining gain alone: ``filtfilt`` applies
    ``|H|² = 1 / (1 + (tan(πf/fs) / tan(πf_c/fs))^(2·order))`` (bilinear transform with
    pre-warping), so ``R² = σ² · mean over (0, Nyquist) of (1 − |H|²)²``."""
    f = np.linspace(0.0, 0.5 * rate_hz, 20001)[:-1]
    out = []
    for fc in cutoffs_hz:
        ratio = np.tan(np.pi * f / rate_hz) / np.tan(np.pi * fc / rate_hz)
        gain = 1.0 / (1.0 + ratio ** (2 * order))
        out.append(sigma * np.sqrt(np.mean((1.0 - gain) ** 2)))
    return np.array(out)


def test_residual_of_white_noise_is_the_filters_own():
    """Noise alone (σ = 1 mm, 200 s at 100 Hz, seeded): the residual curve is the one the
    Butterworth gain predicts, and its noise line meets 0 Hz where the predicted curve's does
    (≈ 1.13 σ: the curve is concave, so Winter's intercept overestimates σ a little)."""
    rng = np.random.default_rng(3)
    sigma = 1e-3
    x = rng.normal(0.0, sigma, (20000, 2))
    ra = signal.residual_analysis(x, 100.0)
    predicted = _noise_residual(ra.cutoffs_hz, 100.0, sigma)
    ok = (ra.cutoffs_hz >= 2.0) & (ra.cutoffs_hz <= 45.0)  # above: a few Hz of noise, few degrees of freedom
    np.testing.assert_allclose(ra.residual[ok], np.column_stack([predicted[ok]] * 2), rtol=0.03)
    tail = (ra.cutoffs_hz >= 20.0) & (ra.cutoffs_hz <= 45.0)
    assert ra.tail_hz == (20.0, 45.0)
    slope, icpt = np.polyfit(ra.cutoffs_hz[tail], predicted[tail], 1)
    np.testing.assert_allclose(ra.noise_intercept, icpt, rtol=0.02)
    np.testing.assert_allclose(ra.noise_slope, slope, rtol=0.03)
    assert 1.10 * sigma < icpt < 1.16 * sigma


@pytest.mark.parametrize("f_max_hz", [4.0, 6.0, 10.0])
def test_residual_analysis_cuts_just_above_the_signals_band(f_max_hz):
    """Sines from 1 Hz up to ``f_max_hz`` (the highest with 3 to 30 times the noise's
    amplitude, the lower ones larger) + white noise σ = 1 mm, 3 s at 100 Hz, 5 seeds per case:
    the chosen cut-off lies in [f_max, 1.7 f_max] (measured 1.05–1.65 f_max: higher the larger
    the top sine, as the residual must come down to ≈ 1.13 σ), and the noise intercept within
    1.0–1.3 σ."""
    sigma = 1e-3
    t = np.arange(300) / 100.0
    freqs = np.linspace(1.0, f_max_hz, 4)
    for ratio in (3.0, 10.0, 30.0):
        for seed in range(5):
            rng = np.random.default_rng(seed)
            x = sum(ratio * sigma * f_max_hz / f * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
                    for f in freqs) + rng.normal(0.0, sigma, t.size)
            ra = signal.residual_analysis(x, 100.0)
            assert f_max_hz <= ra.cutoff_hz <= 1.7 * f_max_hz, (ratio, seed, ra.cutoff_hz)
            assert 1.0 * sigma < ra.noise_intercept < 1.3 * sigma


def test_residual_analysis_on_markers_with_a_gap():
    """Marker-shaped input (n, 2, 3): one cut-off per coordinate; a coordinate with a NaN gap
    is analysed on its runs and gets about the same cut-off as without the gap; filtering with
    the chosen cut-offs is ``lowpass`` column by column, gaps kept."""
    rng = np.random.default_rng(5)
    t = np.arange(600) / 100.0
    clean = (0.05 * np.sin(2 * np.pi * 1.0 * t) + 0.01 * np.sin(2 * np.pi * 5.0 * t))[:, None, None] * np.ones((1, 2, 3))
    x = clean + rng.normal(0.0, 1e-3, clean.shape)
    ra = signal.residual_analysis(x, 100.0)
    assert ra.cutoff_hz.shape == (2, 3) and ra.residual.shape == (95, 2, 3)
    assert ((ra.cutoff_hz > 5.0) & (ra.cutoff_hz < 8.0)).all(), ra.cutoff_hz
    gappy = x.copy()
    gappy[290:300, 1, 2] = np.nan
    rg = signal.residual_analysis(gappy, 100.0)
    assert abs(rg.cutoff_hz[1, 2] - ra.cutoff_hz[1, 2]) < 0.5
    np.testing.assert_array_equal(rg.cutoff_hz[0], ra.cutoff_hz[0])
    y = signal.butterworth_filter_columns(gappy, rg.cutoff_hz, 100.0)
    np.testing.assert_allclose(y[:, 0, 1], signal.lowpass(x[:, 0, 1], rg.cutoff_hz[0, 1], 100.0), atol=1e-14)
    np.testing.assert_allclose(y[300:, 1, 2], signal.lowpass(x[300:, 1, 2], rg.cutoff_hz[1, 2], 100.0), atol=1e-14)
    assert np.isnan(y[290:300, 1, 2]).all()
    keep = signal.butterworth_filter_columns(x, np.full((2, 3), np.nan), 100.0)
    np.testing.assert_array_equal(keep, x)


def test_residual_analysis_rejects_bad_cutoffs():
    x = np.zeros(200)
    with pytest.raises(ValueError, match="Nyquist"):
        signal.residual_analysis(x, 100.0, cutoffs_hz=np.array([1.0, 2.0, 60.0]))
    with pytest.raises(ValueError, match="noise band"):
        signal.residual_analysis(x, 100.0, cutoffs_hz=np.array([1.0, 2.0, 3.0]))
