"""Continuous-time extended Kalman filter (thesis Appendix D, Eq. 6.17–6.22), the controller
of the forward-dynamics identification of Chapter 6 (part 2).

Plant ``ẋ = f(x, t) + δ``, measurements ``y = h(x) + ε`` with δ ~ N(0, Q), ε ~ N(0, R)
(Eq. D.1–D.2). The estimate and its covariance obey (Eq. D.7–D.9, D.4)

    x̂̇ = f(x̂) + K (y − h(x̂)),   K = P Hᵀ R⁻¹,
    Ṗ = F P + P Fᵀ − P Hᵀ R⁻¹ H P + Q,

with F = ∂f/∂x and H = ∂h/∂x at the estimate. :func:`ekf_step` advances (x̂, P) over one time
step by the implicit trapezoidal rule solved by fixed-point iteration (the thesis solved P "by
fixed point iteration"), with y interpolated linearly over the step. With linear f and h the
filter is the Kalman–Bucy filter; ``tests/test_ekf.py`` checks it against the closed-form
scalar Riccati solution and the steady state of the algebraic Riccati equation.

References
----------
Grewal MS, Andrews AP (2008). Kalman Filtering: Theory and Practice Using MATLAB, 3rd ed. Wiley.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["ContinuousEKF", "EKFDivergedError", "riccati_rate", "kalman_gain", "ekf_step", "run_ekf", "sampled_ekf_step"]


class EKFDivergedError(RuntimeError):
    """The fixed-point iteration of a step did not converge."""


def kalman_gain(P: np.ndarray, H: np.ndarray, R_inv: np.ndarray) -> np.ndarray:
    """Kalman gain K = P Hᵀ R⁻¹, Eq. (D.4) / (6.22); shapes (n, n), (m, n), (m, m) → (n, m)."""
    return P @ H.T @ R_inv


def riccati_rate(P: np.ndarray, F: np.ndarray, H: np.ndarray, R_inv: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Ṗ = F P + P Fᵀ − P Hᵀ R⁻¹ H P + Q, Eq. (D.6) / (D.9) / (6.21)."""
    return F @ P + P @ F.T - P @ H.T @ R_inv @ H @ P + Q


@dataclass(frozen=True)
class ContinuousEKF:
    """The model of the filter.

    Attributes
    ----------
    f : callable (x (n,), t) → ẋ (n,)
    jac_f : callable (x, t) → F (n, n)
    h : callable (x) → y (m,)
    jac_h : callable (x) → H (m, n)
    Q : ndarray, shape (n, n)
        Process-noise covariance (diagonal in the thesis, tuned).
    R : ndarray, shape (m, m)
        Measurement-noise covariance (thesis: 1 mm² for positions, 1 mrad² for angles).
    """

    f: Callable[[np.ndarray, float], np.ndarray]
    jac_f: Callable[[np.ndarray, float], np.ndarray]
    h: Callable[[np.ndarray], np.ndarray]
    jac_h: Callable[[np.ndarray], np.ndarray]
    Q: np.ndarray
    R: np.ndarray

    def rates(self, x: np.ndarray, P: np.ndarray, y: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(x̂̇, Ṗ) of Eq. (D.7) and (D.9) at one instant."""
        R_inv = np.linalg.inv(self.R)
        H = self.jac_h(x)
        K = kalman_gain(P, H, R_inv)
        return self.f(x, t) + K @ (y - self.h(x)), riccati_rate(P, self.jac_f(x, t), H, R_inv, self.Q)


def ekf_step(ekf: ContinuousEKF, x: np.ndarray, P: np.ndarray, t_s: float, dt_s: float, y0: np.ndarray,
             y1: np.ndarray, *, tol: float = 1e-12, max_iter: int = 50) -> tuple[np.ndarray, np.ndarray, int]:
    """One step of the filter by the implicit trapezoidal rule, fixed-point iteration.

    Parameters
    ----------
    x, P : ndarray
        Estimate (n,) and covariance (n, n) at ``t_s``.
    dt_s : float
    y0, y1 : ndarray, shape (m,)
        Measurements at the start and end of the step.
    tol : float
        Convergence on the largest change of (x, P) between iterations, relative to their size.

    Returns
    -------
    x1, P1, iterations

    Raises
    ------
    EKFDivergedError
        If the iteration has not converged after ``max_iter`` sweeps (step too large for the
        filter's gains).
    """
    dx0, dP0 = ekf.rates(x, P, y0, t_s)
    x1, P1 = x + dt_s * dx0, P + dt_s * dP0
    change = np.inf
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(1, max_iter + 1):
            dx1, dP1 = ekf.rates(x1, P1, y1, t_s + dt_s)
            xn = x + 0.5 * dt_s * (dx0 + dx1)
            Pn = P + 0.5 * dt_s * (dP0 + dP1)
            Pn = 0.5 * (Pn + Pn.T)
            if not (np.all(np.isfinite(xn)) and np.all(np.isfinite(Pn))):
                break
            change = max(np.max(np.abs(xn - x1)) / (1.0 + np.max(np.abs(xn))),
                         np.max(np.abs(Pn - P1)) / (1.0 + np.max(np.abs(Pn))))
            x1, P1 = xn, Pn
            if change < tol:
                return x1, P1, k
    raise EKFDivergedError(f"EKF step at t = {t_s:.6f} s did not converge in {max_iter} fixed-point iterations "
                           f"(last relative change {change:.1e}); reduce dt_s")


def run_ekf(ekf: ContinuousEKF, x0: np.ndarray, P0: np.ndarray, t_s: np.ndarray, y: np.ndarray,
            **step_options) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The filter over a time grid ``t_s`` (N,) with measurements ``y`` (N, m) at those times.

    Returns
    -------
    X : ndarray, shape (N, n)
    P : ndarray, shape (N, n, n)
    iterations : ndarray of int, shape (N − 1,)
    """
    t_s = np.asarray(t_s, float)
    y = np.asarray(y, float)
    if y.shape[0] != t_s.shape[0]:
        raise ValueError(f"y has {y.shape[0]} rows for {t_s.shape[0]} times")
    X = np.zeros((t_s.size, np.size(x0)))
    Ps = np.zeros((t_s.size,) + np.shape(P0))
    its = np.zeros(t_s.size - 1, int)
    X[0], Ps[0] = x0, P0
    for k in range(t_s.size - 1):
        X[k + 1], Ps[k + 1], its[k] = ekf_step(ekf, X[k], Ps[k], t_s[k], t_s[k + 1] - t_s[k], y[k], y[k + 1],
                                               **step_options)
    return X, Ps, its


def sampled_ekf_step(f: Callable[[np.ndarray, float], np.ndarray], F: np.ndarray, H: np.ndarray, Q: np.ndarray,
                     R: np.ndarray, x: np.ndarray, P: np.ndarray, t_s: float, dt_s: float, y1: np.ndarray, *,
                     tol: float = 1e-10, max_iter: int = 20,
                     jac: Callable[[np.ndarray, float], np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """One step of the filter for a stiff plant, measurements at every step: the discrete
    equivalent of Eq. (D.7)–(D.9) (Grewal & Andrews 2008, §4.7 / §5.2 sampled continuous systems).

    * prediction x⁻ by the implicit trapezoidal rule x⁻ = x + (h/2)(f(x, t) + f(x⁻, t + h)),
      solved by Newton with the frozen Jacobian ``F`` (a fixed point would not converge when
      h‖F‖ > 2, e.g. the damping of a stiff contact);
    * covariance P⁻ = Φ P Φᵀ + Q h with the trapezoidal transition Φ = (I − hF/2)⁻¹(I + hF/2);
    * update with the sampled measurement noise R/h: K = P⁻Hᵀ(HP⁻Hᵀ + R/h)⁻¹ (Eq. D.4 / 6.22 as
      h → 0: K/h → P Hᵀ R⁻¹), x = x⁻ + K(y − Hx⁻), P = (I − KH)P⁻.

    As h → 0 this tends to the Kalman–Bucy filter (``tests/test_ekf.py`` checks the steady
    state against the algebraic Riccati equation and a transient against the closed form).

    Parameters
    ----------
    f : callable (x (n,), t) → ẋ (n,)
    F : ndarray, shape (n, n)
        ∂f/∂x at the step's start.
    H : ndarray, shape (m, n)
        Linear measurement matrix (y = H x).
    Q, R : ndarray, shapes (n, n), (m, m)
        Continuous-time process and measurement noise intensities.
    x, P : ndarray
        Estimate and covariance at ``t_s``.
    dt_s : float
    y1 : ndarray, shape (m,)
        Measurement at ``t_s + dt_s``.
    jac : callable (x, t) → ∂f/∂x, optional
        If given, Newton refreshes its matrix once, at the iterate of the third iteration
        (a contact that starts within the step makes the frozen ``F`` a poor tangent).

    Returns
    -------
    x1, P1, newton_iterations

    Raises
    ------
    EKFDivergedError
        If Newton has not converged in ``max_iter`` iterations or the state is non-finite.
    """
    n = x.size
    h = dt_s
    f0 = f(x, t_s)
    A = np.eye(n) - 0.5 * h * F
    xm = x + h * f0
    norm = np.inf
    for it in range(1, max_iter + 1):
        r = xm - x - 0.5 * h * (f0 + f(xm, t_s + h))
        if jac is not None and it == 3:
            A = np.eye(n) - 0.5 * h * jac(xm, t_s + h)
        dx = np.linalg.solve(A, -r)
        xm = xm + dx
        norm = float(np.max(np.abs(dx)))
        if not np.isfinite(norm):
            break
        if norm <= tol * (1.0 + float(np.max(np.abs(xm)))):
            break
    else:
        it = max_iter + 1
    if it > max_iter or not np.isfinite(norm):
        raise EKFDivergedError(f"EKF prediction at t = {t_s:.6f} s: Newton not converged in {max_iter} iterations "
                               f"(last update {norm:.1e})")
    A = np.eye(n) - 0.5 * h * F
    Phi = np.linalg.solve(A, np.eye(n) + 0.5 * h * F)
    Pm = Phi @ P @ Phi.T + Q * h
    S = H @ Pm @ H.T + R / h
    K = np.linalg.solve(S, H @ Pm).T
    x1 = xm + K @ (y1 - H @ xm)
    P1 = (np.eye(n) - K @ H) @ Pm
    return x1, 0.5 * (P1 + P1.T), it
