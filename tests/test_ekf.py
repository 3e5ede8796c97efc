"""The continuous EKF (Appendix D) on linear systems, where it is the Kalman–Bucy filter whose
covariance has closed forms."""

import numpy as np
import pytest
from scipy.linalg import expm, solve_continuous_are

from gaitlib.contact.ekf import ContinuousEKF, EKFDivergedError, ekf_step, run_ekf


def _linear(F: np.ndarray, H: np.ndarray, Q: np.ndarray, R: np.ndarray) -> ContinuousEKF:
    return ContinuousEKF(f=lambda x, t: F @ x, jac_f=lambda x, t: F, h=lambda x: H @ x, jac_h=lambda x: H, Q=Q, R=R)


def test_scalar_covariance_follows_the_closed_form_riccati_solution():
    """ṗ = 2ap − p²/r + q, p(0) = 0 ⇒ p(t) = (p₊ − p₋ C e^{−γt}) / (1 − C e^{−γt}) with p± the
    roots of the right-hand side, C = p₊/p₋ and γ = (p₊ − p₋)/r."""
    a, q, r = -0.7, 2.0, 0.05
    ekf = _linear(np.array([[a]]), np.eye(1), np.array([[q]]), np.array([[r]]))
    t = np.linspace(0.0, 1.0, 1001)
    _, P, _ = run_ekf(ekf, np.zeros(1), np.zeros((1, 1)), t, np.zeros((t.size, 1)))
    root = np.sqrt(a**2 + q / r)
    pp, pm = r * (a + root), r * (a - root)
    C, g = pp / pm, (pp - pm) / r
    exact = (pp - pm * C * np.exp(-g * t)) / (1 - C * np.exp(-g * t))
    np.testing.assert_allclose(P[:, 0, 0], exact, rtol=2e-5, atol=1e-9)   # trapezoidal rule, O(h²)


def test_matrix_covariance_reaches_the_algebraic_riccati_solution():
    """Constant-velocity model, position measured: P(t) → the CARE solution, and the filter's
    estimate error then obeys ė = (F − KH) e (checked against the matrix exponential)."""
    F = np.array([[0.0, 1.0], [0.0, 0.0]])
    H = np.array([[1.0, 0.0]])
    Q = np.diag([1e-4, 1e-2])
    R = np.array([[1e-3]])
    ekf = _linear(F, H, Q, R)
    t = np.linspace(0.0, 10.0, 10001)
    x0 = np.array([0.02, -0.1])                       # initial estimate error against y ≡ 0
    X, P, its = run_ekf(ekf, x0, np.zeros((2, 2)), t, np.zeros((t.size, 1)))
    P_inf = solve_continuous_are(F.T, H.T, Q, R)
    np.testing.assert_allclose(P[-1], P_inf, rtol=1e-6)
    # from t = 8 s (P converged) the error decays by the constant closed-loop matrix
    K = P_inf @ H.T @ np.linalg.inv(R)
    k3 = 8000
    e_exact = expm((F - K @ H) * (t[-1] - t[k3])) @ X[k3]
    np.testing.assert_allclose(X[-1], e_exact, rtol=1e-4, atol=1e-12)
    assert its.max() < 10


def test_estimate_tracks_a_moving_truth():
    """A harmonic oscillator measured without noise: the estimate started 5 cm off converges."""
    w = 2 * np.pi
    F = np.array([[0.0, 1.0], [-w**2, 0.0]])
    H = np.array([[1.0, 0.0]])
    ekf = _linear(F, H, np.diag([1e-6, 1e-4]), np.array([[1e-6]]))
    t = np.linspace(0.0, 2.0, 2001)
    truth = np.column_stack([0.1 * np.cos(w * t), -0.1 * w * np.sin(w * t)])
    X, _, _ = run_ekf(ekf, truth[0] + [0.05, 0.0], np.eye(2) * 1e-3, t, truth[:, :1])
    assert np.abs(X[-200:] - truth[-200:]).max() < 1e-3


def test_too_large_a_step_is_reported():
    ekf = _linear(np.array([[-1.0]]), np.eye(1), np.array([[1.0]]), np.array([[1e-8]]))
    with pytest.raises(EKFDivergedError, match="did not converge"):
        ekf_step(ekf, np.ones(1), np.ones((1, 1)), 0.0, 1.0, np.zeros(1), np.zeros(1))
    with pytest.raises(ValueError, match="rows"):
        run_ekf(ekf, np.ones(1), np.ones((1, 1)), np.arange(3.0), np.zeros((2, 1)))
