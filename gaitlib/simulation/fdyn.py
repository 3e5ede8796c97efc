"""Forward dynamics: integrators on the configuration manifold, PD tracking, matrix-R form.

Conventions (axes, units, ground-reaction sign) are those of :mod:`gaitlib`.  Everything here
works on a Pinocchio model (``q`` of size ``nq`` with unit quaternions for free-flyer and
spherical joints, ``v``/``a``/``τ`` of size ``nv``), except :func:`natural_forward_dynamics`,
which is the thesis's second formulation in 2D natural coordinates (:mod:`gaitlib.body.natural`).

Problem
    :class:`ForwardDynamicsProblem` bundles a model with three optional inputs:
    ``torque(t) -> τ`` (nv,) in N·m / N (for a floating base the root entries are the
    resultant wrench applied at the root joint, normally zero: the thesis applies the
    external forces through the feet), ``external_forces(t, q, v) -> [pin.Force] * njoints``
    (Pinocchio convention: the force on each joint's body, expressed in that joint's *local*
    frame; index 0, the universe, is ignored) and ``controller(t, q, v) -> τ_c`` (nv,).  The
    acceleration is ``pin.aba(model, data, q, v, τ + τ_c, fext)``.
Manifold
    Positions are never added to: a step is the tangent vector ``u`` with
    ``q_{n+1} = pin.integrate(q_n, u)``; errors are ``pin.difference``.
Integrators
    :func:`integrate_trapezoidal` — the thesis's implicit trapezoidal rule with positions as
    primary variables and Newton–Raphson on the residual of the equations of motion
    (Section 3.5.4, Eqs. (3.77)–(3.84)); :func:`integrate_rk4` — explicit RK4 in tangent
    coordinates of the step's start (Runge–Kutta–Munthe-Kaas: fourth order on the manifold);
    :func:`solve_ivp_manifold` — the same ODE handed to :func:`scipy.integrate.solve_ivp`
    (RK45, Radau, BDF, …) with state ``y = [δ, v]``, ``q = integrate(q_base, δ)``.
Controller
    :class:`PDController` on every DOF (Eqs. (4.14)–(4.16)), error ``pin.difference(q, q_ref)``.
    The thesis's gain rule ``K_p^i = K̃_p m_i`` uses ``m_i`` = **the mass of the segment** the
    actuator drives (the text under Eq. (4.16)); :func:`dof_masses` gives it per DOF (and, as
    an alternative, the mass-matrix diagonal).  The thesis controls the *absolute* segment
    angles; our ``q`` holds the joint (relative) rotations, so the same gains act on
    different coordinates.

Examples
--------
A free-flying trial model with no gravity and no inputs keeps its momentum and energy:

>>> import numpy as np, pinocchio as pin
>>> from gaitlib.body.anthropometry import bsp_trial, trial_geometry
>>> from gaitlib.body.model import build_trial_model, reference_configuration
>>> from gaitlib.simulation import fdyn
>>> geo = trial_geometry(1.72)
>>> model = build_trial_model(bsp_trial(55.33, 1.72, geometry=geo), geometry=geo)
>>> model.gravity.linear[:] = 0.0
>>> problem = fdyn.ForwardDynamicsProblem(model)
>>> q0 = reference_configuration(model, root_position_m=(0, 0, 1.0))
>>> v0 = np.random.default_rng(0).normal(0.0, 0.5, model.nv)
>>> traj = fdyn.integrate_trapezoidal(problem, q0, v0, np.arange(0.0, 0.1, 1e-3))
>>> traj.q.shape, int(traj.newton_iterations.max()) <= 4
((100, 35), True)
>>> h0, e0 = fdyn.momentum_and_energy(model, q0, v0)
>>> h1, e1 = fdyn.momentum_and_energy(model, traj.q[-1], traj.v[-1])
>>> bool(abs(e1 - e0) / e0 < 1e-5 and np.abs(h1 - h0).max() < 1e-4)
True

References
----------
García de Jalón, J. and Bayo, E. (1994). *Kinematic and Dynamic Simulation of Multibody
Systems: The Real-Time Challenge*. Springer.
Dopico, D. (2004). *Formulaciones semi-recursivas y de penalización para la dinámica en tiempo
real de sistemas multicuerpo*. PhD thesis, Universidade da Coruña.
Munthe-Kaas, H. (1998). Runge–Kutta methods on Lie groups. *BIT* 38, 92–111.
Carpentier, J. and Mansard, N. (2018). Analytical derivatives of rigid body dynamics
algorithms. *Robotics: Science and Systems*.
Thesis, Sections 3.5.3–3.5.4, Eqs. (3.65)–(3.84); Section 4.7, Eqs. (4.14)–(4.16).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from gaitlib.body import natural as _nat
from gaitlib.core.errors import GaitlibError

__all__ = [
    "FdynInputError",
    "IntegrationError",
    "NewtonConvergenceError",
    "TorqueInput",
    "ExternalForces",
    "Controller",
    "ForwardDynamicsProblem",
    "Trajectory",
    "integrate_trapezoidal",
    "integrate_rk4",
    "solve_ivp_manifold",
    "dof_masses",
    "PDController",
    "THESIS_KP_PER_KG",
    "THESIS_TD_S",
    "VerticalSpringDamperGround",
    "momentum_and_energy",
    "NaturalForwardState",
    "natural_forward_dynamics",
    "natural_rhs",
]

F64 = NDArray[np.float64]

#: K̃_p of Eq. (4.16): N/(kg·m) for linear, N·m/(kg·rad) for angular actuators (thesis §4.7).
THESIS_KP_PER_KG = 400.0
#: T_d of the thesis's PD controller, K_d = K_p T_d (thesis §4.7) [s].
THESIS_TD_S = 2.5e-5

_ARG0, _ARG1 = pin.ArgumentPosition.ARG0, pin.ArgumentPosition.ARG1


class FdynInputError(GaitlibError, ValueError):
    """An input (state, torque, force list, time grid) has the wrong shape or is not finite."""


class IntegrationError(GaitlibError, RuntimeError):
    """A step failed (non-finite state, singular chart: e.g. an explicit method beyond its
    stability limit on a stiff problem).

    Attributes
    ----------
    step : int
        Index of the step (from ``t_s[step]`` to ``t_s[step + 1]``).
    t_s : float
        Time at the end of the failed step [s].
    """

    def __init__(self, message: str, *, step: int, t_s: float) -> None:
        super().__init__(message)
        self.step = step
        self.t_s = t_s


class NewtonConvergenceError(IntegrationError):
    """The Newton–Raphson iteration of an implicit step did not reach its tolerance.

    Attributes
    ----------
    step, t_s
        As :class:`IntegrationError`.
    last_update_norm : float
        ``‖Δu‖`` of the last iteration (m and rad mixed, as the thesis's ``‖Δz‖``).
    """

    def __init__(self, message: str, *, step: int, t_s: float, last_update_norm: float) -> None:
        super().__init__(message, step=step, t_s=t_s)
        self.last_update_norm = last_update_norm


TorqueInput = Callable[[float], ArrayLike]
"""``torque(t_s) -> τ`` of shape (nv,) [N·m or N]."""

ExternalForces = Callable[[float, F64, F64], "Sequence[pin.Force] | None"]
"""``external_forces(t_s, q, v) -> forces`` (njoints,), each a ``pin.Force`` in the joint's local
frame (Pinocchio's ``fext`` convention), or ``None`` for none."""


class Controller(Protocol):
    """A feedback law ``controller(t_s, q, v) -> τ_c`` (nv,) [N·m or N].

    Optional methods used when present: ``derivatives(t_s, q, v) -> (∂τ_c/∂q, ∂τ_c/∂v)``
    (nv, nv) each, in Pinocchio's tangent convention, for the tangent matrix; ``reset(t_s, q,
    v)`` at the start of an integration and ``accept(t_s, q, v)`` after each accepted step
    (for discrete-time laws such as Eq. (4.15)).
    """

    def __call__(self, t_s: float, q: F64, v: F64) -> ArrayLike: ...


def _vector(x: ArrayLike, size: int, what: str) -> F64:
    arr = np.asarray(x, dtype=float).reshape(-1) if np.ndim(x) else np.asarray([x], dtype=float)
    if arr.shape != (size,):
        raise FdynInputError(f"{what}: expected shape ({size},), got {np.shape(x)}")
    if not np.all(np.isfinite(arr)):
        raise FdynInputError(f"{what}: contains non-finite values")
    return arr


# ------------------------------------------------------------------------------- problem
class ForwardDynamicsProblem:
    """Equations of motion ``M(q) a + b(q, v) = τ(t) + τ_c(t, q, v) + Jᵀ f_ext`` of a model.

    One preallocated ``pin.Data`` serves every evaluation (no model or data copies per step).

    Parameters
    ----------
    model : pin.Model
        Any Pinocchio model; gravity is ``model.gravity`` (set it to zero for a free flight).
    torque : callable, optional
        ``torque(t_s) -> τ`` (nv,) [N·m, N]; default zero.
    external_forces : callable, optional
        ``external_forces(t_s, q, v)`` → sequence of ``njoints`` ``pin.Force`` (joint-local
        frames) or ``None``.  May have a ``derivatives(t_s, q, v) -> (∂Q/∂q, ∂Q/∂v)`` method
        giving the (approximate) derivatives of the generalized force it produces, used in the
        tangent matrix of :func:`integrate_trapezoidal` and the Jacobian of
        :func:`solve_ivp_manifold`.
    controller : Controller, optional
        Feedback torques added to ``torque``.

    Attributes
    ----------
    model : pin.Model
    data : pin.Data
    euclidean : bool
        ``True`` when ``nq == nv`` (no quaternions, no unbounded revolute joints), so that
        ``integrate(q, u) = q + u``.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        torque: TorqueInput | None = None,
        external_forces: ExternalForces | None = None,
        controller: Controller | None = None,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.torque = torque
        self.external_forces = external_forces
        self.controller = controller
        self.euclidean = model.nq == model.nv
        self._zero = np.zeros(model.nv)
        self._eye = np.eye(model.nv)

    # -- inputs ---------------------------------------------------------------------------
    def applied_torque(self, t_s: float, q: F64, v: F64) -> tuple[F64, F64 | None]:
        """Total generalized input ``τ(t) + τ_c(t, q, v)`` and the controller part (or None)."""
        nv = self.model.nv
        tau = self._zero if self.torque is None else _vector(self.torque(t_s), nv, f"torque({t_s:g})")
        ctrl = None
        if self.controller is not None:
            ctrl = _vector(self.controller(t_s, q, v), nv, f"controller({t_s:g})")
            tau = tau + ctrl
        return tau, ctrl

    def forces(self, t_s: float, q: F64, v: F64) -> Sequence[pin.Force] | None:
        """External forces (joint-local ``pin.Force`` per joint) or ``None``."""
        if self.external_forces is None:
            return None
        f = self.external_forces(t_s, q, v)
        if f is not None and len(f) != self.model.njoints:
            raise FdynInputError(
                f"external_forces({t_s:g}) returned {len(f)} forces; model {self.model.name!r} "
                f"has njoints = {self.model.njoints} (index 0 = universe)"
            )
        return f

    def input_derivatives(self, t_s: float, q: F64, v: F64) -> tuple[F64, F64] | None:
        """``(∂Q/∂q, ∂Q/∂v)`` of the state-dependent applied forces, or ``None`` if there are none."""
        out: tuple[F64, F64] | None = None
        for src in (self.controller, self.external_forces):
            d = getattr(src, "derivatives", None)
            if d is None:
                continue
            dq, dv = d(t_s, q, v)
            out = (np.asarray(dq), np.asarray(dv)) if out is None else (out[0] + dq, out[1] + dv)
        return out

    # -- dynamics -------------------------------------------------------------------------
    def acceleration(self, t_s: float, q: F64, v: F64) -> F64:
        """Forward dynamics ``a = aba(q, v, τ, f_ext)``, shape (nv,) [m/s², rad/s²]."""
        tau, _ = self.applied_torque(t_s, q, v)
        f = self.forces(t_s, q, v)
        if f is None:
            return pin.aba(self.model, self.data, q, v, tau).copy()
        return pin.aba(self.model, self.data, q, v, tau, f).copy()

    def residual_and_tangent(
        self, t_s: float, q: F64, v: F64, a: F64, h_s: float, dq_du: F64 | None = None
    ) -> tuple[F64, F64]:
        """Scaled residual Eq. (3.79)/(3.83) and tangent matrix Eq. (3.82) of a trapezoidal step.

        With ``u`` the step's tangent vector (``q = integrate(q_n, u)``, ``v = 2u/h − v_n``,
        ``a = 4u/h² − 4v_n/h − a_n``, Eq. (3.78)) the residual of the equations of motion is
        ``f = (h²/4)·(rnea(q, v, a, f_ext) − τ − τ_c)`` and

        ``f_u = M + (h/2)·C + (h²/4)·K·∂q/∂u``,

        Eq. (3.82) in joint coordinates (``R = 𝟙``, ``Ṙ = 0``), with ``K = ∂rnea/∂q − ∂Q/∂q``
        and ``C = ∂rnea/∂v − ∂Q/∂v`` from Pinocchio's analytic RNEA derivatives (plus the
        inputs' ``derivatives`` if they provide them) and ``∂q/∂u = dIntegrate(q_n, u)``.

        Parameters
        ----------
        t_s : float
            Time at the end of the step [s].
        q, v, a : ndarray
            State at the end of the step for the current iterate, (nq,), (nv,), (nv,).
        h_s : float
            Step size [s].
        dq_du : ndarray, shape (nv, nv), optional
            ``pin.dIntegrate(model, q_n, u, ARG1)``; identity if omitted.

        Returns
        -------
        f : ndarray, shape (nv,)
            Residual scaled by h²/4 [N·m·s² or N·s²].
        f_u : ndarray, shape (nv, nv)
            Tangent matrix [kg·m², kg, …].
        """
        model, data = self.model, self.data
        tau, _ = self.applied_torque(t_s, q, v)
        f = self.forces(t_s, q, v)
        if f is None:
            dtdq, dtdv, _ = pin.computeRNEADerivatives(model, data, q, v, a)
        else:
            dtdq, dtdv, _ = pin.computeRNEADerivatives(model, data, q, v, a, f)
        s = 0.25 * h_s * h_s
        resid = s * (data.tau - tau)
        M = np.triu(data.M)
        M += np.triu(M, 1).T
        K, C = dtdq, dtdv
        extra = self.input_derivatives(t_s, q, v)
        if extra is not None:
            K, C = K - extra[0], C - extra[1]
        if dq_du is not None:
            K = K @ dq_du
        return resid, M + (0.5 * h_s) * C + s * K


# ------------------------------------------------------------------------------ results
@dataclass(frozen=True)
class Trajectory:
    """A simulated motion; arrays are ``(n_frames, …)``.

    Attributes
    ----------
    t_s : ndarray, shape (n_frames,)
    q : ndarray, shape (n_frames, nq)
    v : ndarray, shape (n_frames, nv)
    a : ndarray, shape (n_frames, nv) or None
        Accelerations (``None`` for :func:`solve_ivp_manifold`).
    control : ndarray, shape (n_frames, nv) or None
        Controller output τ_c (analogue of thesis Fig. 4.20), ``None`` without a controller.
    newton_iterations : ndarray of int, shape (n_frames − 1,)
        Newton–Raphson iterations per step (empty for explicit methods).
    n_rhs : int
        Evaluations of the equations of motion (ABA, RNEA or RNEA derivatives).
    method : str
    wall_time_s : float
    """

    t_s: F64
    q: F64
    v: F64
    a: F64 | None
    control: F64 | None
    newton_iterations: NDArray[np.int64]
    n_rhs: int
    method: str
    wall_time_s: float
    info: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def mean_newton_iterations(self) -> float:
        """Mean Newton iterations per step (NaN for explicit methods)."""
        return float(self.newton_iterations.mean()) if self.newton_iterations.size else math.nan


def _time_grid(t_s: ArrayLike) -> F64:
    t = np.asarray(t_s, dtype=float).reshape(-1)
    if t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise FdynInputError(f"t_s must be ≥ 2 finite, strictly increasing instants, got shape {t.shape}")
    return t


def _initial_state(problem: ForwardDynamicsProblem, q0: ArrayLike, v0: ArrayLike) -> tuple[F64, F64]:
    m = problem.model
    q = _vector(q0, m.nq, "q0")
    v = _vector(v0, m.nv, "v0")
    if not pin.isNormalized(m, q, 1e-8):
        raise FdynInputError(f"q0 is not on the configuration manifold of {m.name!r} (non-unit quaternion)")
    return q, v


def _hook(problem: ForwardDynamicsProblem, name: str, t: float, q: F64, v: F64) -> None:
    """Call ``reset``/``accept`` on the controller and on the external forces (a contact model
    with memory, e.g. the impact speed of each sphere, updates it on an accepted step)."""
    for src in (problem.controller, problem.external_forces):
        fn = getattr(src, name, None)
        if fn is not None:
            fn(t, q, v)


def _control(problem: ForwardDynamicsProblem, t: float, q: F64, v: F64) -> F64 | None:
    return None if problem.controller is None else problem.applied_torque(t, q, v)[1]


# ------------------------------------------------------------------------ trapezoidal
def _start(problem: ForwardDynamicsProblem, q0, v0, t_s):
    """Common start of the time-stepping integrators: checked time grid and initial state,
    output arrays with the first row filled (acceleration and controller output at t₀)."""
    t = _time_grid(t_s)
    q, v = _initial_state(problem, q0, v0)
    model = problem.model
    n, nv = t.size, model.nv
    Q, V, A = np.empty((n, model.nq)), np.empty((n, nv)), np.empty((n, nv))
    ctrl_out = np.empty((n, nv)) if problem.controller is not None else None
    _hook(problem, "reset", t[0], q, v)
    a = problem.acceleration(t[0], q, v)
    Q[0], V[0], A[0] = q, v, a
    if ctrl_out is not None:
        ctrl_out[0] = _control(problem, t[0], q, v)
    return t, q, v, a, Q, V, A, ctrl_out


def integrate_trapezoidal(
    problem: ForwardDynamicsProblem,
    q0: ArrayLike,
    v0: ArrayLike,
    t_s: ArrayLike,
    *,
    tol: float = 1e-10,
    max_iter: int = 20,
    stop: Callable[[float, F64, F64], bool] | None = None,
    on_failure: Literal["raise", "truncate"] = "raise",
) -> Trajectory:
    """Implicit trapezoidal rule, positions as primary variables, Newton–Raphson (thesis §3.5.4).

    Each step solves for the tangent vector ``u`` (``q_{n+1} = integrate(q_n, u)``) with

    * predictor Eq. (3.84): ``u⁰ = h v_n + (h²/2) a_n``;
    * velocities and accelerations from the trapezoidal rule, Eq. (3.77)–(3.78):
      ``u = (h/2)(v_n + v_{n+1})``, ``v_{n+1} = 2u/h − v_n``, ``a_{n+1} = 4u/h² − 4v_n/h − a_n``;
    * Newton–Raphson Eq. (3.80)–(3.81) on the residual of the equations of motion at
      ``n + 1`` (Eq. (3.83)), tangent matrix Eq. (3.82) from Pinocchio's analytic RNEA
      derivatives (:meth:`ForwardDynamicsProblem.residual_and_tangent`), until ``‖Δu‖ ≤ tol``.

    The scheme is second order, A-stable and non-dissipative: without inputs it keeps
    energy and momenta to O(h²) with no secular drift.

    Parameters
    ----------
    problem : ForwardDynamicsProblem
    q0 : array_like, shape (nq,)
        Initial configuration (unit quaternions).
    v0 : array_like, shape (nv,)
        Initial velocity [m/s, rad/s].
    t_s : array_like, shape (n_frames,)
        Output instants = step boundaries [s] (steps may vary).
    tol : float
        Tolerance on ``‖Δu‖`` [m, rad] (the thesis's ``‖Δz‖``).
    max_iter : int
        Newton iterations allowed per step.
    stop : callable, optional
        ``stop(t_s, q, v) -> bool`` checked after every accepted step; when it returns
        ``True`` the integration ends there (e.g. an open-loop run that has left the measured
        motion for good) and ``info["stopped_s"]`` holds that time.
    on_failure : {"raise", "truncate"}
        What a Newton failure does: raise :class:`NewtonConvergenceError`, or end the
        trajectory at the last converged step with the error's message in
        ``info["failure"]`` and its time in ``info["failure_s"]``.

    Returns
    -------
    Trajectory
        With ``a`` (Eq. (3.78)), ``control`` and ``newton_iterations`` per step (truncated
        if ``stop`` or a tolerated failure ended it early).

    Raises
    ------
    NewtonConvergenceError
        Naming the step and its time, if ``‖Δu‖ > tol`` after ``max_iter`` iterations or the
        iterate becomes non-finite.
    FdynInputError
        For a bad initial state, time grid or input shape.
    """
    start = time.perf_counter()
    if on_failure not in ("raise", "truncate"):
        raise FdynInputError(f"on_failure={on_failure!r}: use 'raise' or 'truncate'")
    t, q, v, a, Q, V, A, ctrl_out = _start(problem, q0, v0, t_s)
    model = problem.model
    n, nv = t.size, model.nv
    iters = np.zeros(n - 1, dtype=np.int64)
    info: dict[str, Any] = {}
    n_done = 1
    n_rhs = 1
    euclid = problem.euclidean
    for k in range(n - 1):
        h = t[k + 1] - t[k]
        t1 = t[k + 1]
        u = h * v + (0.5 * h * h) * a  # predictor, Eq. (3.84)
        c1, c2 = 2.0 / h, 4.0 / (h * h)
        norm = math.inf
        for it in range(1, max_iter + 1):
            q1 = q + u if euclid else pin.integrate(model, q, u)
            v1 = c1 * u - v
            a1 = c2 * u - (2.0 * c1) * v - a  # Eq. (3.78)
            jac = None if euclid else pin.dIntegrate(model, q, u, _ARG1)
            r, ft = problem.residual_and_tangent(t1, q1, v1, a1, h, jac)
            n_rhs += 1
            du = np.linalg.solve(ft, -r)  # Eq. (3.80)
            u += du  # Eq. (3.81)
            norm = float(np.sqrt(du @ du))
            if not math.isfinite(norm):
                break
            if norm <= tol:
                break
        else:
            it = max_iter + 1
        if it > max_iter or not math.isfinite(norm):
            err = NewtonConvergenceError(
                f"trapezoidal step {k} (t = {t[k]:.6g} → {t1:.6g} s, h = {h:.3g} s) of model "
                f"{model.name!r}: Newton–Raphson not converged after {min(it, max_iter)} iterations "
                f"(‖Δu‖ = {norm:.3e} > tol = {tol:.1e})",
                step=k,
                t_s=float(t1),
                last_update_norm=norm,
            )
            if on_failure != "truncate":
                raise err
            info["failure"], info["failure_s"] = str(err), float(t1)
            break
        iters[k] = it
        q = q + u if euclid else pin.integrate(model, q, u)
        a = c2 * u - (2.0 * c1) * v - a  # Eq. (3.78), with v = v_n
        v = c1 * u - v
        Q[k + 1], V[k + 1], A[k + 1] = q, v, a
        if ctrl_out is not None:
            ctrl_out[k + 1] = _control(problem, t1, q, v)
        _hook(problem, "accept", t1, q, v)
        n_done = k + 2
        if stop is not None and stop(float(t1), q, v):
            info["stopped_s"] = float(t1)
            break
    if n_done < n:
        t, Q, V, A, iters = t[:n_done], Q[:n_done], V[:n_done], A[:n_done], iters[: n_done - 1]
        ctrl_out = None if ctrl_out is None else ctrl_out[:n_done]
    return Trajectory(t, Q, V, A, ctrl_out, iters, n_rhs, "trapezoidal", time.perf_counter() - start, info)


# ------------------------------------------------------------------------- explicit RK4
def _require_continuous(problem: ForwardDynamicsProblem, who: str) -> None:
    if getattr(problem.controller, "derivative", "velocity") == "backward":
        raise FdynInputError(f"{who} needs a continuous-time controller (derivative='velocity'), not Eq. (4.15)")


def _tangent_rate(problem: ForwardDynamicsProblem, q_base: F64, delta: F64, v: F64) -> F64:
    """``δ̇`` with ``q = integrate(q_base, δ)``: solve ``dIntegrate(q_base, δ)·δ̇ = v``."""
    if problem.euclidean:
        return v
    return np.linalg.solve(pin.dIntegrate(problem.model, q_base, delta, _ARG1), v)


def integrate_rk4(problem: ForwardDynamicsProblem, q0: ArrayLike, v0: ArrayLike, t_s: ArrayLike) -> Trajectory:
    """Classic explicit RK4 in tangent coordinates of each step's start (RKMK, 4th order).

    Within a step the state is ``(δ, v)`` with ``q = integrate(q_n, δ)``, ``δ(t_n) = 0`` and
    ``δ̇ = dIntegrate(q_n, δ)⁻¹ v``; the four stages are the textbook ones.  A reference for
    the implicit integrator (no Newton, four ABA calls per step).

    Parameters
    ----------
    problem : ForwardDynamicsProblem
        Its controller must be continuous-time (a backward-difference PD, Eq. (4.15), is
        rejected: stage evaluations at intermediate times would see a stale memory).
    q0, v0 : array_like, shapes (nq,), (nv,)
    t_s : array_like, shape (n_frames,)
        Step boundaries [s].

    Returns
    -------
    Trajectory

    Raises
    ------
    IntegrationError
        If the state becomes non-finite (e.g. a step beyond the stability limit).
    FdynInputError
        For a discrete-time controller or bad inputs.
    """
    start = time.perf_counter()
    _require_continuous(problem, "integrate_rk4")
    t, q, v, a, Q, V, A, ctrl_out = _start(problem, q0, v0, t_s)
    model = problem.model
    n, nv = t.size, model.nv
    integ = (lambda qb, d: qb + d) if problem.euclidean else (lambda qb, d: pin.integrate(model, qb, d))
    acc = problem.acceleration
    n_rhs = 1
    for k in range(n - 1):
        h, t0 = t[k + 1] - t[k], t[k]
        try:
            k1d, k1v = v, a
            d2, v2 = 0.5 * h * k1d, v + 0.5 * h * k1v
            k2d, k2v = _tangent_rate(problem, q, d2, v2), acc(t0 + 0.5 * h, integ(q, d2), v2)
            d3, v3 = 0.5 * h * k2d, v + 0.5 * h * k2v
            k3d, k3v = _tangent_rate(problem, q, d3, v3), acc(t0 + 0.5 * h, integ(q, d3), v3)
            d4, v4 = h * k3d, v + h * k3v
            k4d, k4v = _tangent_rate(problem, q, d4, v4), acc(t0 + h, integ(q, d4), v4)
            q = integ(q, (h / 6.0) * (k1d + 2.0 * k2d + 2.0 * k3d + k4d))
            v = v + (h / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
            a = acc(t[k + 1], q, v)
            n_rhs += 4
        except np.linalg.LinAlgError:
            a = np.full(nv, np.nan)
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(a))):
            raise IntegrationError(
                f"rk4 step {k} (t = {t0:.6g} → {t[k + 1]:.6g} s, h = {h:.3g} s) of model {model.name!r}: "
                "the state became non-finite (explicit RK4 beyond its stability limit? try a smaller "
                "step or integrate_trapezoidal)",
                step=k,
                t_s=float(t[k + 1]),
            )
        Q[k + 1], V[k + 1], A[k + 1] = q, v, a
        if ctrl_out is not None:
            ctrl_out[k + 1] = _control(problem, t[k + 1], q, v)
        _hook(problem, "accept", t[k + 1], q, v)
    iters = np.zeros(0, dtype=np.int64)
    return Trajectory(t, Q, V, A, ctrl_out, iters, n_rhs, "rk4", time.perf_counter() - start)


# ---------------------------------------------------------------------- solve_ivp adapter
def solve_ivp_manifold(
    problem: ForwardDynamicsProblem,
    q0: ArrayLike,
    v0: ArrayLike,
    t_eval: ArrayLike,
    *,
    method: str = "RK45",
    rtol: float = 1e-6,
    atol: float = 1e-9,
    max_tangent_norm: float = 1.0,
    analytic_jacobian: bool = True,
    **options: Any,
) -> Trajectory:
    """Integrate the problem with :func:`scipy.integrate.solve_ivp` on the manifold.

    State choice: ``y = [δ, v]`` (2·nv,) with ``q = integrate(q_base, δ)`` and
    ``δ̇ = dIntegrate(q_base, δ)⁻¹ v``.  The base point moves: a terminal event stops the solver
    when ``‖δ‖_∞`` exceeds ``max_tangent_norm`` and it is restarted from the current ``q`` with
    ``δ = 0`` (so the chart never approaches its singularity at a 2π rotation).  For a model
    with ``nq == nv`` (e.g. the sagittal models), ``δ = q − q0`` is plain ``q`` and no restart
    occurs.

    For implicit methods (Radau, BDF, LSODA) the Jacobian is supplied analytically from
    ``pin.computeABADerivatives`` (``∂a/∂δ = ∂a/∂q·dIntegrate``, ``∂a/∂v``, plus ``M⁻¹∂Q/∂q``
    of inputs that provide ``derivatives``; the ``∂δ̇/∂δ`` block is neglected — exact at
    ``δ = 0`` and for Euclidean models — which only affects the solver's Newton rate).

    Parameters
    ----------
    problem : ForwardDynamicsProblem
        Controllers must be continuous-time (no ``accept`` memory).
    q0, v0 : array_like, shapes (nq,), (nv,)
    t_eval : array_like, shape (n_frames,)
        Output instants; the integration runs from ``t_eval[0]`` to ``t_eval[-1]`` [s].
    method : str
        Any :func:`solve_ivp` method.
    rtol, atol : float
        Solver tolerances.
    max_tangent_norm : float
        Restart threshold on ``‖δ‖_∞`` [rad, m].
    analytic_jacobian : bool
        Pass the analytic Jacobian to implicit methods.
    **options
        Passed on to :func:`solve_ivp` (e.g. ``max_step``).

    Returns
    -------
    Trajectory
        ``a`` is ``None``; ``n_rhs`` counts ``fun`` evaluations; ``info`` holds ``restarts``,
        ``njev`` and ``nlu``.

    Raises
    ------
    RuntimeError
        If :func:`solve_ivp` fails (its message is included).
    """
    start = time.perf_counter()
    t = _time_grid(t_eval)
    q_base, v = _initial_state(problem, q0, v0)
    _require_continuous(problem, "solve_ivp_manifold")
    model, nv = problem.model, problem.model.nv
    euclid = problem.euclidean
    base = [q_base]

    def q_of(delta: F64) -> F64:
        return base[0] + delta if euclid else pin.integrate(model, base[0], delta)

    def fun(tt: float, y: F64) -> F64:
        d, vv = y[:nv], y[nv:]
        q = q_of(d)
        return np.concatenate([_tangent_rate(problem, base[0], d, vv), problem.acceleration(tt, q, vv)])

    def jac(tt: float, y: F64) -> F64:
        d, vv = y[:nv], y[nv:]
        q = q_of(d)
        tau, _ = problem.applied_torque(tt, q, vv)
        f = problem.forces(tt, q, vv)
        if f is None:
            pin.computeABADerivatives(model, problem.data, q, vv, tau)
        else:
            pin.computeABADerivatives(model, problem.data, q, vv, tau, f)
        dadq, dadv = problem.data.ddq_dq.copy(), problem.data.ddq_dv.copy()
        extra = problem.input_derivatives(tt, q, vv)
        if extra is not None:
            minv = np.triu(problem.data.Minv)
            minv += np.triu(minv, 1).T
            dadq += minv @ extra[0]
            dadv += minv @ extra[1]
        out = np.zeros((2 * nv, 2 * nv))
        if euclid:
            out[:nv, nv:] = problem._eye
        else:
            jint = pin.dIntegrate(model, base[0], d, _ARG1)
            out[:nv, nv:] = np.linalg.inv(jint)
            dadq = dadq @ jint
        out[nv:, :nv], out[nv:, nv:] = dadq, dadv
        return out

    def event(tt: float, y: F64) -> float:
        return max_tangent_norm - float(np.abs(y[:nv]).max())

    event.terminal = True  # type: ignore[attr-defined]
    kw: dict[str, Any] = dict(options)
    if analytic_jacobian and method in ("Radau", "BDF", "LSODA"):
        kw["jac"] = jac
    Q, V = np.empty((t.size, model.nq)), np.empty((t.size, nv))
    t0, y = t[0], np.concatenate([np.zeros(nv), v])
    filled, restarts, nfev, njev, nlu = 0, 0, 0, 0, 0
    while True:
        pending = t[filled:]
        sol = solve_ivp(
            fun, (t0, t[-1]), y, method=method, t_eval=pending, rtol=rtol, atol=atol,
            events=None if euclid else event, **kw,
        )  # fmt: skip
        nfev, njev, nlu = nfev + sol.nfev, njev + sol.njev, nlu + sol.nlu
        if sol.status < 0:
            raise RuntimeError(f"solve_ivp({method}) failed at t = {t0:.6g} s on {model.name!r}: {sol.message}")
        n_out = np.asarray(sol.t).size
        for j in range(n_out):
            Q[filled + j], V[filled + j] = q_of(sol.y[:nv, j]), sol.y[nv:, j]
        filled += n_out
        if sol.status == 0 or filled >= t.size:
            break
        t0, ye = float(sol.t_events[0][-1]), sol.y_events[0][-1]
        base[0] = q_of(ye[:nv])
        y = np.concatenate([np.zeros(nv), ye[nv:]])
        restarts += 1
        if filled < t.size and t[filled] <= t0:  # an output instant coincides with the restart
            Q[filled], V[filled] = base[0], ye[nv:]
            filled += 1
    ctrl = None
    if problem.controller is not None:
        ctrl = np.array([problem.applied_torque(ti, qi, vi)[1] for ti, qi, vi in zip(t, Q, V)])
    info = {"restarts": restarts, "njev": njev, "nlu": nlu}
    return Trajectory(t, Q, V, None, ctrl, np.zeros(0, dtype=np.int64), nfev, f"solve_ivp:{method}",
                      time.perf_counter() - start, info)  # fmt: skip


# ---------------------------------------------------------------------------- controller
def dof_masses(
    model: pin.Model, *, kind: Literal["segment", "mass_matrix"] = "segment", q: ArrayLike | None = None
) -> F64:
    """The mass ``m_i`` associated with each DOF for the gain rule Eq. (4.16), shape (nv,).

    Parameters
    ----------
    model : pin.Model
    kind : {"segment", "mass_matrix"}
        ``"segment"`` (the thesis: "proportional to the mass of the segment") — the mass of
        the body carried by the DOF's joint [kg], for the root's translations too;
        ``"mass_matrix"`` — the diagonal ``M_ii(q)`` [kg or kg·m²], an alternative that scales
        with the inertia actually moved.
    q : array_like, shape (nq,), optional
        Configuration for ``"mass_matrix"`` (default ``pin.neutral``).

    Returns
    -------
    ndarray, shape (nv,)
    """
    if kind == "segment":
        m = np.empty(model.nv)
        for j in range(1, model.njoints):
            jm = model.joints[j]
            m[jm.idx_v : jm.idx_v + jm.nv] = model.inertias[j].mass
        return m
    if kind == "mass_matrix":
        qq = pin.neutral(model) if q is None else _vector(q, model.nq, "q")
        return np.diag(pin.crba(model, model.createData(), qq)).copy()
    raise FdynInputError(f"kind={kind!r}: use 'segment' or 'mass_matrix'")


Reference = Callable[[float], tuple[ArrayLike, ArrayLike]]
"""``reference(t_s) -> (q_ref (nq,), v_ref (nv,))``."""


class PDController:
    """PD tracking on every DOF, Eqs. (4.14)–(4.16), on the configuration manifold.

    ``e = pin.difference(q, q_ref(t))`` (Eq. (4.14); the tangent vector taking ``q`` to
    ``q_ref``), ``τ_c = K_p e + K_d ė``.  The error rate is either ``v_ref − v``
    (``derivative="velocity"``, continuous, usable by every integrator) or the backward
    difference of Eq. (4.15), ``(e_k − e_{k−1})/Δt`` with ``ė(t_0) = 0``, which uses the error
    at the last accepted step (``derivative="backward"``, only for step-by-step integrators).

    Parameters
    ----------
    model : pin.Model
    reference : callable
        ``reference(t_s) -> (q_ref, v_ref)``.
    kp : array_like, shape (nv,)
        Proportional gains [N/m, N·m/rad].
    kd : array_like, shape (nv,)
        Derivative gains [N·s/m, N·m·s/rad].
    derivative : {"velocity", "backward"}
    active : array_like of bool, shape (nv,), optional
        DOFs with an actuator (default all: 6 root + joint DOFs, as the thesis's 57).
    """

    def __init__(
        self,
        model: pin.Model,
        reference: Reference,
        *,
        kp: ArrayLike,
        kd: ArrayLike,
        derivative: Literal["velocity", "backward"] = "velocity",
        active: ArrayLike | None = None,
    ) -> None:
        if derivative not in ("velocity", "backward"):
            raise FdynInputError(f"derivative={derivative!r}: use 'velocity' or 'backward'")
        nv = model.nv
        mask = np.ones(nv) if active is None else np.asarray(active, dtype=bool).astype(float)
        self.model = model
        self.reference = reference
        self.kp = _vector(kp, nv, "kp") * mask
        self.kd = _vector(kd, nv, "kd") * mask
        self.derivative = derivative
        self._e_prev: F64 | None = None
        self._t_prev = math.nan

    @classmethod
    def thesis(
        cls,
        model: pin.Model,
        reference: Reference,
        *,
        kp_per_kg: float = THESIS_KP_PER_KG,
        td_s: float = THESIS_TD_S,
        mass: Literal["segment", "mass_matrix"] = "segment",
        derivative: Literal["velocity", "backward"] = "backward",
        active: ArrayLike | None = None,
    ) -> PDController:
        """The thesis's gains: ``K_p^i = K̃_p m_i`` (Eq. (4.16)), ``K_d = K_p T_d``.

        Parameters
        ----------
        kp_per_kg : float
            K̃_p [N/(kg·m), N·m/(kg·rad)]; thesis 400.
        td_s : float
            T_d [s]; thesis 2.5e-5.
        mass : {"segment", "mass_matrix"}
            Which ``m_i`` (:func:`dof_masses`); the thesis's is ``"segment"``.
        derivative : {"velocity", "backward"}
            Thesis: backward difference, Eq. (4.15).
        """
        kp = kp_per_kg * dof_masses(model, kind=mass)
        return cls(model, reference, kp=kp, kd=kp * td_s, derivative=derivative, active=active)

    def error(self, t_s: float, q: F64) -> F64:
        """``e = difference(q, q_ref(t))``, Eq. (4.14), shape (nv,) [m, rad]."""
        q_ref = _vector(self.reference(t_s)[0], self.model.nq, f"reference({t_s:g})[0]")
        return pin.difference(self.model, q, q_ref)

    def __call__(self, t_s: float, q: F64, v: F64) -> F64:
        q_ref, v_ref = self.reference(t_s)
        e = pin.difference(self.model, q, np.asarray(q_ref, dtype=float))
        if self.derivative == "velocity":
            de = np.asarray(v_ref, dtype=float) - v
        elif self._e_prev is None or not t_s > self._t_prev:
            de = np.zeros_like(e)  # ė(t_0) = 0, Eq. (4.15)
        else:
            de = (e - self._e_prev) / (t_s - self._t_prev)
        return self.kp * e + self.kd * de

    def derivatives(self, t_s: float, q: F64, v: F64) -> tuple[F64, F64]:
        """``(∂τ_c/∂q, ∂τ_c/∂v)``, each (nv, nv), for the tangent matrix / solver Jacobian."""
        q_ref = np.asarray(self.reference(t_s)[0], dtype=float)
        de_dq = pin.dDifference(self.model, q, q_ref, _ARG0)
        if self.derivative == "velocity":
            return self.kp[:, None] * de_dq, -np.diag(self.kd)
        dt = t_s - self._t_prev
        gain = self.kp + (self.kd / dt if self._e_prev is not None and dt > 0 else 0.0)
        return gain[:, None] * de_dq, np.zeros((self.model.nv, self.model.nv))

    def reset(self, t_s: float, q: F64, v: F64) -> None:
        """Start of an integration: ``e_{−1} = e(t_0)`` so that ``ė(t_0) = 0``."""
        self._e_prev, self._t_prev = None, t_s
        if self.derivative == "backward":
            self._e_prev = self.error(t_s, q)

    def accept(self, t_s: float, q: F64, v: F64) -> None:
        """After an accepted step: remember ``e(t_k)`` for Eq. (4.15)."""
        if self.derivative == "backward":
            self._e_prev, self._t_prev = self.error(t_s, q), t_s


# ------------------------------------------------------------------------------ ground
class VerticalSpringDamperGround:
    """Vertical spring–damper contact under chosen points (a simple ground, not a contact model).

    At each point P below the ground plane ``z = z_g`` the ground pushes up with
    ``F_z = max(0, k (z_g − z_P) − c ż_P)`` [N] (lab +Z), no friction.  Returned as Pinocchio
    ``fext`` (joint-local frames); ``derivatives`` gives the approximate generalized stiffness
    and damping ``−k J_zᵀJ_z``, ``−c J_zᵀJ_z`` of the active points.

    Parameters
    ----------
    model : pin.Model
    frames : sequence of str
        Frame names of the contact points, e.g. ``("E_heel_r", "E_toe_r", "E_heel_l", "E_toe_l")``.
    stiffness_N_per_m, damping_Ns_per_m : float
        Per point.
    ground_height_m : float
        ``z_g`` [m].
    """

    def __init__(
        self,
        model: pin.Model,
        frames: Sequence[str],
        *,
        stiffness_N_per_m: float = 5e4,
        damping_Ns_per_m: float = 5e2,
        ground_height_m: float = 0.0,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.frame_ids = []
        for name in frames:
            if not model.existFrame(name):
                raise FdynInputError(f"VerticalSpringDamperGround: model {model.name!r} has no frame {name!r}")
            self.frame_ids.append(model.getFrameId(name))
        self.k, self.c, self.z_g = float(stiffness_N_per_m), float(damping_Ns_per_m), float(ground_height_m)
        self._zero = [pin.Force.Zero() for _ in range(model.njoints)]

    def vertical_forces(self, q: F64, v: F64) -> F64:
        """``F_z`` at each point [N], shape (n_points,)."""
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v)
        out = np.zeros(len(self.frame_ids))
        for i, fid in enumerate(self.frame_ids):
            p = pin.updateFramePlacement(model, data, fid).translation
            pen = self.z_g - p[2]
            if pen > 0.0:
                vz = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear[2]
                out[i] = max(0.0, self.k * pen - self.c * vz)
        return out

    def __call__(self, t_s: float, q: F64, v: F64) -> list[pin.Force] | None:
        fz = self.vertical_forces(q, v)
        if not np.any(fz > 0.0):
            return None
        forces = [pin.Force.Zero() for _ in range(self.model.njoints)]
        for fid, f in zip(self.frame_ids, fz):
            if f > 0.0:
                frame = self.model.frames[fid]
                p = self.data.oMf[fid].translation
                lin = np.array([0.0, 0.0, f])
                world = pin.Force(lin, np.cross(p, lin))  # at the lab origin
                forces[frame.parentJoint] += self.data.oMi[frame.parentJoint].actInv(world)
        return forces

    def derivatives(self, t_s: float, q: F64, v: F64) -> tuple[F64, F64]:
        """Approximate ``(∂Q/∂q, ∂Q/∂v)`` of the generalized contact force, (nv, nv) each."""
        fz = self.vertical_forces(q, v)
        nv = self.model.nv
        dq, dv = np.zeros((nv, nv)), np.zeros((nv, nv))
        if np.any(fz > 0.0):
            pin.computeJointJacobians(self.model, self.data, q)
            for fid, f in zip(self.frame_ids, fz):
                if f > 0.0:
                    jz = pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)[2]
                    jj = np.outer(jz, jz)
                    dq -= self.k * jj
                    dv -= self.c * jj
        return dq, dv


def momentum_and_energy(model: pin.Model, q: ArrayLike, v: ArrayLike) -> tuple[F64, float]:
    """Centroidal momentum ``[p, L_G]`` (6,) [kg·m/s, kg·m²/s] and kinetic energy [J].

    ``p`` is the linear momentum and ``L_G`` the angular momentum about the centre of mass,
    both in lab axes (``pin.computeCentroidalMomentum``); ``T = ½ vᵀ M v``.
    """
    data = model.createData()
    q, v = _vector(q, model.nq, "q"), _vector(v, model.nv, "v")
    h = pin.computeCentroidalMomentum(model, data, q, v)
    return np.concatenate([h.linear, h.angular]), float(pin.computeKineticEnergy(model, data, q, v))


# ---------------------------------------------------------------- natural coordinates, R
@dataclass(frozen=True)
class NaturalForwardState:
    """Forward dynamics in natural coordinates at one instant.

    Attributes
    ----------
    zdd : ndarray, shape (g,)
        Independent accelerations (root ẍ, z̈ [m/s²], angles [rad/s²]).
    q, qd, qdd : ndarray, shape (n,)
        Dependent coordinates, velocities (Eq. (3.65)) and accelerations (Eq. (3.64)).
    reduced_mass : ndarray, shape (g, g)
        ``M̃ = Rᵀ M R``, Eq. (3.75).
    """

    zdd: F64
    q: F64
    qd: F64
    qdd: F64
    reduced_mass: F64


def natural_forward_dynamics(
    model: _nat.NaturalModel,
    z: ArrayLike,
    zd: ArrayLike,
    tau: ArrayLike,
    *,
    q0: ArrayLike | None = None,
    tol: float = 1e-12,
) -> NaturalForwardState:
    """Matrix-R forward dynamics ``Rᵀ M R z̈ = Rᵀ(Q − M S c) + τ``, Eqs. (3.65)–(3.76).

    The driver constraints of the inverse problem are released; the driver efforts ``τ``
    (``[F_x, F_z, M_y, τ_1, …]`` as :class:`gaitlib.body.natural.DriverEfforts`, the order and sign
    of Pinocchio's ``τ``) act on the dependent coordinates as ``Bᵀτ`` and project to
    ``RᵀBᵀτ = τ`` because ``B R = 𝟙`` (Eq. (3.59)).  ``S c`` (Eq. (3.72)) is the acceleration
    for ``z̈ = 0``: ``Φ_q⁻¹ [c_s; 0]`` (Eq. (3.64)).

    Parameters
    ----------
    model : gaitlib.body.natural.NaturalModel
        Constant M and gravity Q.
    z, zd : array_like, shape (g,)
        Independent coordinates and velocities (root x, z [m]; angles [rad]).
    tau : array_like, shape (g,)
        Generalized efforts on z [N, N·m].
    q0 : array_like, shape (n,), optional
        Starting guess for the position solve (e.g. the previous instant).
    tol : float
        Position-solve tolerance on ‖Δq‖.

    Returns
    -------
    NaturalForwardState
    """
    g = model.n_dof
    z, zd, tau = _vector(z, g, "z"), _vector(zd, g, "zd"), _vector(tau, g, "tau")
    q, _ = _nat.solve_position(model, z, q0=q0, tol=tol)
    qd = _nat.solve_velocity(model, q, zd)  # Eq. (3.65)
    R, _ = _nat.velocity_transformation(model, q)
    sc = _nat.solve_acceleration(model, q, qd, zd, np.zeros(g))  # S c, Eq. (3.72)
    M = model.mass_matrix
    m_red = R.T @ M @ R  # Eq. (3.75)
    q_red = R.T @ (model.gravity_forces - M @ sc) + tau  # Eq. (3.76) + driver efforts
    zdd = np.linalg.solve(m_red, q_red)  # Eq. (3.74)
    return NaturalForwardState(zdd, q, qd, R @ zdd + sc, m_red)


def natural_rhs(model: _nat.NaturalModel, torque: TorqueInput) -> Callable[[float, F64], F64]:
    """First-order right-hand side ``y = [z, ż] ↦ [ż, z̈]`` for :func:`solve_ivp` (matrix-R).

    The last position solution warm-starts the next call.

    Parameters
    ----------
    model : gaitlib.body.natural.NaturalModel
    torque : callable
        ``torque(t_s) -> τ`` (g,) [N, N·m].
    """
    g = model.n_dof
    last: list[F64 | None] = [None]

    def rhs(t_s: float, y: F64) -> F64:
        st = natural_forward_dynamics(model, y[:g], y[g:], torque(t_s), q0=last[0])
        last[0] = st.q
        return np.concatenate([y[g:], st.zdd])

    return rhs
