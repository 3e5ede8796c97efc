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
