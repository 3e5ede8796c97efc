"""Tests of :mod:`gaitlib.simulation.fdyn` against independent truths.

Truths: conservation laws of a free flight (centroidal momentum, kinetic energy), closed-form
small-angle motion of a double pendulum, scipy's Radau at tight tolerance, finite differences
of the residual, Pinocchio's ABA (for the matrix-R form) and RNEA (exact torques of an
analytic reference motion).
"""

from __future__ import annotations

import doctest
import math

import numpy as np
import pinocchio as pin
import pytest
from reference import (
    SumOfSines,
    build_pinocchio_planar_model,
    fourteen_segment_reference_pose,
    fourteen_segment_spec,
    seven_segment_reference_pose,
    seven_segment_spec,
)

from gaitlib.simulation import fdyn
from gaitlib.body import natural as nat
from gaitlib.body.anthropometry import TRIAL_2D_RULES, bsp_2d_from_3d, bsp_trial, trial_geometry
from gaitlib.body.model import build_trial_2d_model, build_trial_model, reference_configuration

GEO = trial_geometry(1.72)
BSP = bsp_trial(55.33, 1.72, geometry=GEO)


@pytest.fixture(scope="module")
def trial3d() -> pin.Model:
    return build_trial_model(BSP, geometry=GEO)


@pytest.fixture(scope="module")
def trial2d() -> pin.Model:
    return build_trial_2d_model(bsp_2d_from_3d(BSP, rules=TRIAL_2D_RULES), geometry=GEO)


def _no_gravity(model: pin.Model) -> pin.Model:
    m = model.copy()
    m.gravity.linear[:] = 0.0
    return m


def _standing(model: pin.Model) -> np.ndarray:
    """Reference posture with the root (lumbar joint / hip) 1 m above the ground."""
    return reference_configuration(model, root_position_m=(0.0, 0.0, 1.0))


def test_module_docstring_example_runs():
    """The "how to use" example of the module docstring (pyomeca-style executed docs)."""
    result = doctest.testmod(fdyn, verbose=False)
    assert result.attempted > 5 and result.failed == 0


# -------------------------------------------------------------------- conservation
def test_free_flight_conserves_momentum_and_energy(trial3d):
    """Zero torques, no gravity, no contact: p, L_G and T are invariants of the flight.

    The trapezoidal rule keeps them to O(h²) with no secular drift: the errors at h = 1 ms
    are ≲ 1e-6 relative and quarter when h is halved (second order), and the energy error
    returns to ~1e-10 after a full second (bounded oscillation, not drift).  RK4 is a
    fourth-order check of the same dynamics.
    """
    model = _no_gravity(trial3d)
    problem = fdyn.ForwardDynamicsProblem(model)
    q0 = _standing(model)
    v0 = np.random.default_rng(1).normal(0.0, 1.0, model.nv)
    h0, e0 = fdyn.momentum_and_energy(model, q0, v0)
    assert e0 > 10.0 and np.abs(h0).max() > 10.0  # a real tumbling flight

    def errors(traj):
        he = [fdyn.momentum_and_energy(model, q, v) for q, v in zip(traj.q, traj.v)]
        H = np.array([x[0] for x in he])
        E = np.array([x[1] for x in he])
        return np.abs(H - h0).max() / np.abs(h0).max(), np.abs(E - e0).max() / e0, abs(E[-1] - e0) / e0

    out = {}
    for dt in (1e-3, 5e-4):
        t = np.arange(0.0, 1.0 + dt / 2, dt)
        traj = fdyn.integrate_trapezoidal(problem, q0, v0, t, tol=1e-11)
        out[dt] = errors(traj)
        assert traj.newton_iterations.max() <= 3
        print(f"\ntrapezoidal h={dt:g}: rel |Δh| {out[dt][0]:.2e}, rel |ΔT| max {out[dt][1]:.2e}, "
              f"end {out[dt][2]:.2e}; Newton mean {traj.mean_newton_iterations:.2f}; {traj.wall_time_s:.2f} s")  # fmt: skip
    dh, de, de_end = out[1e-3]
    assert dh < 3e-6 and de < 2e-6 and de_end < 1e-8
    assert 3.5 < out[1e-3][0] / out[5e-4][0] < 4.5  # O(h²)
    assert 3.5 < out[1e-3][1] / out[5e-4][1] < 4.5
    rk = errors(fdyn.integrate_rk4(problem, q0, v0, np.arange(0.0, 1.0005, 1e-3)))
    print(f"rk4 h=1e-3: rel |Δh| {rk[0]:.2e}, rel |ΔT| {rk[1]:.2e}")
    assert rk[0] < 1e-10 and rk[1] < 1e-10


# ----------------------------------------------------------------- double pendulum
def _double_pendulum(m1: float, m2: float, l1: float, l2: float) -> pin.Model:
    """Two point masses on massless rods hanging from a pin about lab Y (Z up)::

            O (pin, RY)
            |  l1
            m1 (pin, RY)
            |  l2
            m2
    """
    model = pin.Model()
    j1 = model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "j1")
    model.appendBodyToJoint(j1, pin.Inertia(m1, np.array([0, 0, -l1]), np.zeros((3, 3))), pin.SE3.Identity())
    j2 = model.addJoint(j1, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0, 0, -l1])), "j2")
    model.appendBodyToJoint(j2, pin.Inertia(m2, np.array([0, 0, -l2]), np.zeros((3, 3))), pin.SE3.Identity())
    return model


def test_double_pendulum_small_angles_closed_form():
    """Linearised about hanging: ``M₀θ̈ + K₀θ = 0`` with, by hand, for absolute angles
    ``M₀ = [[(m1+m2)l1², m2 l1 l2], [m2 l1 l2, m2 l2²]]``, ``K₀ = diag((m1+m2)g l1, m2 g l2)``;
    solution = sum of the two normal modes.  (Pinocchio's q are relative: θ1 = q1,
    θ2 = q1 + q2.)  Amplitude 1e-4 rad, so the nonlinearity is ~1e-8 relative."""
    m1, m2, l1, l2, g = 1.2, 0.8, 1.0, 0.7, 9.81
    model = _double_pendulum(m1, m2, l1, l2)
    M0 = np.array([[(m1 + m2) * l1**2, m2 * l1 * l2], [m2 * l1 * l2, m2 * l2**2]])
    K0 = np.diag([(m1 + m2) * g * l1, m2 * g * l2])
    w2, modes = np.linalg.eig(np.linalg.solve(M0, K0))
    omega = np.sqrt(w2.real)
    th0, thd0 = np.array([1e-4, -0.5e-4]), np.array([0.0, 2e-4])
    c = np.linalg.solve(modes, th0)
    s = np.linalg.solve(modes, thd0) / omega

    def theta(t):
        return (modes @ (c[:, None] * np.cos(np.outer(omega, t)) + s[:, None] * np.sin(np.outer(omega, t)))).T

    to_q = np.array([[1.0, 0.0], [-1.0, 1.0]])
    t = np.arange(0.0, 2.0 + 5e-4, 1e-3)
    traj = fdyn.integrate_trapezoidal(fdyn.ForwardDynamicsProblem(model), to_q @ th0, to_q @ thd0, t)
    exact = theta(t) @ to_q.T
    err = np.abs(traj.q - exact).max() / np.abs(exact).max()
    # trapezoidal phase error ≈ (ωh)²/12 per radian of phase: ≈ 1e-4 over 2 s here
    bound = (omega.max() * 1e-3) ** 2 / 12 * omega.max() * 2.0 * 2
    print(f"\ndouble pendulum ω = {np.round(omega, 3)} rad/s: rel error {err:.2e} (bound {bound:.1e}), "
          f"Newton mean {traj.mean_newton_iterations:.2f}")  # fmt: skip
    assert err < bound
    rk = fdyn.integrate_rk4(fdyn.ForwardDynamicsProblem(model), to_q @ th0, to_q @ thd0, t)
    assert np.abs(rk.q - exact).max() / np.abs(exact).max() < 1e-5  # the nonlinearity floor


# ------------------------------------------------------------------- Radau agreement
def _smooth_torques(model: pin.Model, *, seed: int, Nm_per_kg: float = 0.5, root_free: int = 3):
    """Sinusoidal joint torques, amplitude ∝ the driven segment's mass; free root."""
    nv = model.nv
    rng = np.random.default_rng(seed)
    amp = Nm_per_kg * fdyn.dof_masses(model) * rng.uniform(0.3, 1.0, nv)
    amp[:root_free] = 0.0
    w, ph = rng.uniform(3.0, 10.0, nv), rng.uniform(0, 2 * np.pi, nv)
    return lambda t: amp * np.sin(w * t + ph)


def test_trapezoidal_agrees_with_radau_on_2d_model_under_gravity(trial2d):
    """2D trial model (nv = 9) falling under gravity with smooth joint torques, 1 s:
    trapezoidal (h = 1 ms) vs Radau (rtol 1e-11) agree to O(h²); halving h quarters the gap."""
    problem = fdyn.ForwardDynamicsProblem(trial2d, torque=_smooth_torques(trial2d, seed=3))
    q0 = _standing(trial2d)
    v0 = np.random.default_rng(2).normal(0.0, 0.3, trial2d.nv)
    t = np.linspace(0.0, 1.0, 11)
    ref = fdyn.solve_ivp_manifold(problem, q0, v0, t, method="Radau", rtol=1e-11, atol=1e-12)
    gaps = {}
    for dt in (1e-3, 5e-4):
        tr = fdyn.integrate_trapezoidal(problem, q0, v0, np.arange(0.0, 1.0 + dt / 2, dt))
        dq = np.abs(pin.difference(trial2d, tr.q[-1], ref.q[-1])).max()
        dv = np.abs(tr.v[-1] - ref.v[-1]).max() / np.abs(ref.v[-1]).max()
        gaps[dt] = dq
        print(f"\n2D h={dt:g}: |Δq(1 s)| {dq:.2e} (m, rad), rel |Δv| {dv:.2e}, "
              f"Newton mean {tr.mean_newton_iterations:.2f}, max {tr.newton_iterations.max()}")  # fmt: skip
        assert dv < 1e-4
    assert gaps[1e-3] < 1e-4
    assert 3.5 < gaps[1e-3] / gaps[5e-4] < 4.5
    assert ref.info["njev"] > 0 and np.abs(ref.q[-1] - q0).max() > 0.5  # it really fell


def test_solve_ivp_adapters_agree_on_3d_manifold(trial3d):
    """RK45 and Radau on the free-flyer + quaternion model (moving base point) vs RK4 at 1 ms."""
    problem = fdyn.ForwardDynamicsProblem(trial3d, torque=_smooth_torques(trial3d, seed=4, root_free=6, Nm_per_kg=0.1))
    q0 = _standing(trial3d)
    v0 = np.random.default_rng(3).normal(0.0, 1.0, trial3d.nv)
    t = np.linspace(0.0, 0.5, 6)
    rk4 = fdyn.integrate_rk4(problem, q0, v0, np.arange(0.0, 0.5 + 5e-4, 1e-3))
    for method in ("RK45", "Radau"):
        sol = fdyn.solve_ivp_manifold(problem, q0, v0, t, method=method, rtol=1e-10, atol=1e-11)
        dq = np.abs(pin.difference(trial3d, sol.q[-1], rk4.q[-1])).max()
        print(f"\n{method}: |Δq| vs RK4 {dq:.1e}, nfev {sol.n_rhs}, {sol.info}")
        assert dq < 1e-8
        assert all(pin.isNormalized(trial3d, q, 1e-10) for q in sol.q)


# ------------------------------------------------------------------------- Newton
def _step_residual(problem, q_n, v_n, a_n, u, t1, h):
    model = problem.model
    q = pin.integrate(model, q_n, u)
    v = 2 * u / h - v_n
    a = 4 * u / h**2 - 4 * v_n / h - a_n
    return problem.residual_and_tangent(t1, q, v, a, h, pin.dIntegrate(model, q_n, u, pin.ArgumentPosition.ARG1))


@pytest.mark.parametrize("derivative", ["velocity", "backward"])
def test_tangent_matrix_matches_finite_differences_and_newton_is_quadratic(trial3d, derivative):
    """Eq. (3.82) from analytic RNEA derivatives (+ PD derivatives, either error rate) =
    central differences of the residual Eq. (3.79) in the tangent step u; Newton from a crude
    start converges quadratically (‖Δu_{j+1}‖ ≲ C‖Δu_j‖²)."""
    rng = np.random.default_rng(5)
    q_n = pin.integrate(trial3d, _standing(trial3d), rng.normal(0.0, 0.3, trial3d.nv))
    v_n, a_n = rng.normal(0.0, 1.0, trial3d.nv), rng.normal(0.0, 3.0, trial3d.nv)
    q_ref = pin.integrate(trial3d, q_n, rng.normal(0.0, 0.1, trial3d.nv))
    pd = fdyn.PDController(trial3d, lambda t: (q_ref, np.zeros(trial3d.nv)), kp=np.full(trial3d.nv, 300.0),
                           kd=np.full(trial3d.nv, 20.0), derivative=derivative)  # fmt: skip
    problem = fdyn.ForwardDynamicsProblem(trial3d, torque=_smooth_torques(trial3d, seed=1, root_free=6), controller=pd)
    h, t1 = 0.01, 0.31
    pd.reset(t1 - h, q_n, v_n)  # Eq. (4.15): e_{k-1} = e(q_n)
    u = h * v_n + rng.normal(0.0, 1e-3, trial3d.nv)
    _, tangent = _step_residual(problem, q_n, v_n, a_n, u, t1, h)
    eps = 1e-6
    fd = np.column_stack([
        (_step_residual(problem, q_n, v_n, a_n, u + eps * e, t1, h)[0]
         - _step_residual(problem, q_n, v_n, a_n, u - eps * e, t1, h)[0]) / (2 * eps)
        for e in np.eye(trial3d.nv)
    ])  # fmt: skip
    rel = np.abs(tangent - fd).max() / np.abs(fd).max()
    print(f"\ntangent vs FD: rel {rel:.1e}")
    assert rel < 1e-7
    # Newton from u = 0 (a poor predictor) with a large step
    u = np.zeros(trial3d.nv)
    norms = []
    for _ in range(8):
        r, T = _step_residual(problem, q_n, v_n, a_n, u, t1, h)
        du = np.linalg.solve(T, -r)
        u += du
        norms.append(np.linalg.norm(du))
        if norms[-1] < 1e-13:
            break
    print("Newton ‖Δu‖:", " ".join(f"{x:.1e}" for x in norms))
    assert len(norms) <= 6
    for a, b in zip(norms[:-2], norms[1:-1]):
        assert b <= 10.0 * a * a  # quadratic contraction (C ≈ curvature / stiffness)


def test_newton_failure_names_step_and_time(trial2d):
    problem = fdyn.ForwardDynamicsProblem(trial2d)
    with pytest.raises(fdyn.NewtonConvergenceError, match=r"step 0 \(t = 0 → 0.001 s.*1 iterations") as exc:
        fdyn.integrate_trapezoidal(problem, _standing(trial2d), np.zeros(trial2d.nv), [0.0, 1e-3, 2e-3],
                                   tol=1e-30, max_iter=1)  # fmt: skip
    assert exc.value.step == 0 and exc.value.t_s == pytest.approx(1e-3)


def test_bad_inputs_are_rejected(trial3d):
    q0 = _standing(trial3d)
    with pytest.raises(fdyn.FdynInputError, match=r"torque\(0\): expected shape \(27,\)"):
        fdyn.integrate_trapezoidal(fdyn.ForwardDynamicsProblem(trial3d, torque=lambda t: np.zeros(3)),
                                   q0, np.zeros(27), [0.0, 1e-3])  # fmt: skip
    bad_q = q0.copy()
    bad_q[3:7] = [0.0, 0.0, 0.0, 2.0]
    with pytest.raises(fdyn.FdynInputError, match="non-unit quaternion"):
        fdyn.integrate_rk4(fdyn.ForwardDynamicsProblem(trial3d), bad_q, np.zeros(27), [0.0, 1e-3])
    with pytest.raises(fdyn.FdynInputError, match="has njoints = 9"):
        fdyn.ForwardDynamicsProblem(trial3d, external_forces=lambda t, q, v: [pin.Force.Zero()]).acceleration(
            0.0, q0, np.zeros(27))  # fmt: skip
    with pytest.raises(fdyn.FdynInputError, match="strictly increasing"):
        fdyn.integrate_trapezoidal(fdyn.ForwardDynamicsProblem(trial3d), q0, np.zeros(27), [0.0, 0.0])
    with pytest.raises(fdyn.FdynInputError, match="no frame 'E_nose'"):
        fdyn.VerticalSpringDamperGround(trial3d, ["E_nose"])
    with pytest.raises(fdyn.FdynInputError, match="derivative='velocity'"):
        pd = fdyn.PDController.thesis(trial3d, lambda t: (q0, np.zeros(27)))
        fdyn.solve_ivp_manifold(fdyn.ForwardDynamicsProblem(trial3d, controller=pd), q0, np.zeros(27), [0, 0.01])
    with pytest.raises(fdyn.FdynInputError, match="integrate_rk4 needs a continuous-time"):
        fdyn.integrate_rk4(fdyn.ForwardDynamicsProblem(trial3d, controller=pd), q0, np.zeros(27), [0, 0.01])


# -------------------------------------------------------------------------- matrix R
@pytest.mark.parametrize(
    "spec_fn, pose_fn",
    [(seven_segment_spec, seven_segment_reference_pose), (fourteen_segment_spec, fourteen_segment_reference_pose)],
)
def test_matrix_r_accelerations_equal_pinocchio_aba(spec_fn, pose_fn):
    """``Rᵀ M R z̈ = Rᵀ(Q − M S c) + τ`` (Eqs. (3.73)–(3.76)) gives Pinocchio's ``aba`` z̈."""
    spec = spec_fn()
    model, pmodel = nat.build_natural_model(spec), build_pinocchio_planar_model(spec)
    pose = pose_fn()
    drivers = SumOfSines.random(pose, np.r_[0.05, 0.05, np.full(pose.size - 2, 0.35)], seed=9)
    data = pmodel.createData()
    rng = np.random.default_rng(0)
    worst = 0.0
    q_prev = None
    for t in (0.0, 0.23, 0.61):
        z, zd, _ = drivers(t)
        tau = rng.normal(0.0, 20.0, model.n_dof)
        st = fdyn.natural_forward_dynamics(model, z, zd, tau, q0=q_prev)
        q_prev = st.q
        truth = pin.aba(pmodel, data, z, zd, tau)
        worst = max(worst, np.abs(st.zdd - truth).max() / np.abs(truth).max())
        # the reduced mass matrix is Pinocchio's joint-space inertia
        np.testing.assert_allclose(st.reduced_mass, pin.crba(pmodel, data, z), rtol=0, atol=1e-10 * 100)
    print(f"\n{spec.name}: max rel |z̈_R − z̈_aba| = {worst:.1e}")
    assert worst <= 1e-9


def test_natural_rhs_integrates_like_pinocchio():
    """The matrix-R right-hand side under solve_ivp follows the Pinocchio RK4 motion."""
    from scipy.integrate import solve_ivp

    spec = seven_segment_spec()
    model, pmodel = nat.build_natural_model(spec), build_pinocchio_planar_model(spec)
    z0 = seven_segment_reference_pose()
    torque = _smooth_torques(pmodel, seed=2)
    sol = solve_ivp(fdyn.natural_rhs(model, torque), (0.0, 0.2), np.r_[z0, np.zeros(model.n_dof)],
                    method="RK45", rtol=1e-9, atol=1e-11)  # fmt: skip
    rk = fdyn.integrate_rk4(fdyn.ForwardDynamicsProblem(pmodel, torque=torque), z0, np.zeros(model.n_dof),
                            np.arange(0.0, 0.2 + 5e-4, 1e-3))  # fmt: skip
    gap = np.abs(sol.y[: model.n_dof, -1] - rk.q[-1]).max()
    print(f"\nmatrix-R solve_ivp vs Pinocchio RK4 after 0.2 s: {gap:.1e}")
    assert gap < 1e-8 and np.abs(rk.q[-1] - z0).max() > 0.05


# ------------------------------------------------------------------------------- PD
def test_dof_masses_are_segment_masses(trial3d):
    """m_i of Eq. (4.16) = mass of the segment the DOF drives (pelvis for the 6 root DOF)."""
    m = fdyn.dof_masses(trial3d)
    assert m.shape == (27,)
    np.testing.assert_allclose(m[:6], BSP["pelvis"].mass_kg)
    np.testing.assert_allclose(m[6:9], BSP["hat"].mass_kg)
    np.testing.assert_allclose(m[-3:], BSP["foot_l"].mass_kg)
    pd = fdyn.PDController.thesis(trial3d, lambda t: (None, None))
    np.testing.assert_allclose(pd.kp, 400.0 * m)
    np.testing.assert_allclose(pd.kd, 400.0 * m * 2.5e-5)
    diag = fdyn.dof_masses(trial3d, kind="mass_matrix")
    assert diag[0] == pytest.approx(pin.computeTotalMass(trial3d))


def _reference_motion(model: pin.Model, q_base: np.ndarray, *, seed: int, scale: float):
    """q_ref(t) = integrate(q_base, s(t)) with s a sum of sines; exact v_ref, a_ref for the
    Euclidean 2D model (nq == nv)."""
    assert model.nq == model.nv
    sines = SumOfSines.random(np.zeros(model.nv), np.full(model.nv, scale), seed=seed)

    def ref(t):
        s, sd, sdd = sines(t)
        return q_base + s, sd, sdd

    return ref


def test_pd_tracks_an_analytic_reference(trial2d):
    """Exact torques τ = rnea(q_ref, v_ref, a_ref) (root entries = the external wrench the
    thesis applies at the lumbar joint) reproduce the motion open loop at 1 ms; from a
    perturbed start the open-loop error grows, the thesis PD (Eq. (4.14)–(4.16), backward-
    difference error rate Eq. (4.15)) holds it near the initial level, and the same PD with
    T_d = 20 ms brings it down."""
    model = trial2d
    ref = _reference_motion(model, _standing(model), seed=4, scale=0.3)
    data = model.createData()
    tau_exact = lambda t: pin.rnea(model, data, *ref(t))  # noqa: E731
    t = np.arange(0.0, 1.0 + 5e-4, 1e-3)
    q_ref = np.array([ref(ti)[0] for ti in t])
    q0, v0, _ = ref(0.0)

    def err(traj):
        return np.abs(traj.q - q_ref).max(axis=1)

    open_exact = err(fdyn.integrate_trapezoidal(fdyn.ForwardDynamicsProblem(model, torque=tau_exact), q0, v0, t))
    dq0 = np.r_[0.01, -0.01, 0.02, np.full(model.nv - 3, 0.02)]
    q_pert = q0 + dq0
    open_pert = err(fdyn.integrate_trapezoidal(fdyn.ForwardDynamicsProblem(model, torque=tau_exact), q_pert, v0, t))
    runs = {}
    for name, td in (("thesis", fdyn.THESIS_TD_S), ("damped", 0.02)):
        pd = fdyn.PDController.thesis(model, lambda tt: ref(tt)[:2], td_s=td)
        tr = fdyn.integrate_trapezoidal(fdyn.ForwardDynamicsProblem(model, torque=tau_exact, controller=pd), q_pert, v0, t)
        runs[name] = (err(tr), tr)
    print(f"\nopen loop, exact start: max error {open_exact.max():.1e} (m, rad)")
    print(f"open loop, perturbed by {np.abs(dq0).max():g}: error at 1 s {open_pert[-1]:.2e}")
    for name, (e, tr) in runs.items():
        print(f"PD {name}: max error {e.max():.2e}, error in the last 0.2 s {e[-200:].max():.2e}, "
              f"Newton mean {tr.mean_newton_iterations:.2f}")  # fmt: skip
    assert open_exact.max() < 1e-4
    assert open_pert[-1] > 0.1
    assert runs["thesis"][0].max() < 2.5 * np.abs(dq0).max()
    assert runs["damped"][0][-200:].max() < 0.1 * np.abs(dq0).max()
    # the controller does nothing when the state is on the reference
    pd0 = fdyn.PDController.thesis(model, lambda tt: ref(tt)[:2])
    on_ref = fdyn.integrate_trapezoidal(fdyn.ForwardDynamicsProblem(model, torque=tau_exact, controller=pd0), q0, v0, t)
    tau_peak = max(np.abs(tau_exact(ti)).max() for ti in t[::10])
    print(f"PD on reference: |τ_c| max {np.abs(on_ref.control).max():.1e} N·m (|τ| peak {tau_peak:.0f})")
    assert np.abs(on_ref.control).max() < 1e-3 * tau_peak


def test_pd_on_the_quaternion_manifold(trial3d):
    """Free-flyer + spherical joints: the PD error is pin.difference, so a rotated start
    (0.2 rad about every joint) is pulled back to a fixed reference posture within 1.5 s."""
    model = _no_gravity(trial3d)
    q_ref = _standing(model)
    kp = 400.0 * fdyn.dof_masses(model, kind="mass_matrix", q=q_ref)  # ω = 20 rad/s per DOF
    pd = fdyn.PDController(model, lambda t: (q_ref, np.zeros(model.nv)), kp=kp, kd=0.1 * kp)  # ζ ≈ 1
    q0 = pin.integrate(model, q_ref, np.full(model.nv, 0.2))
    tr = fdyn.integrate_trapezoidal(fdyn.ForwardDynamicsProblem(model, controller=pd), q0, np.zeros(model.nv),
                                    np.arange(0.0, 1.5005, 2e-3))  # fmt: skip
    e = [np.abs(pin.difference(model, q, q_ref)).max() for q in (tr.q[0], tr.q[-1])]
    print(f"\n3D PD: error {e[0]:.2f} → {e[1]:.1e}, Newton mean {tr.mean_newton_iterations:.2f}")
    assert e[1] < 0.02 * e[0]
    assert all(pin.isNormalized(model, q, 1e-12) for q in tr.q[::50])


def test_ground_supports_the_standing_body(trial3d):
    """Spring–damper ground under heels and toes + PD on the joints (root unactuated): after
    settling, the vertical ground force equals the body weight (m g, by hand).  (The thesis
    gains, 400·m_segment, give the ankles ≈ 300 N·m/rad < m g h ≈ 500 N·m/rad: too weak to
    hold a stance without feed-forward torques, so stiffer gains are used here.)"""
    model = trial3d
    q_ref = _standing(model)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q_ref)
    sole = min(data.oMf[model.getFrameId(f)].translation[2] for f in ("E_heel_r", "E_toe_r"))
    ground = fdyn.VerticalSpringDamperGround(model, ["E_heel_r", "E_toe_r", "E_heel_l", "E_toe_l"],
                                             ground_height_m=sole + 0.003, damping_Ns_per_m=2e3)  # fmt: skip
    active = np.r_[np.zeros(6), np.ones(model.nv - 6)]
    pd = fdyn.PDController(model, lambda t: (q_ref, np.zeros(model.nv)), kp=np.full(model.nv, 3000.0),
                           kd=np.full(model.nv, 60.0), active=active)  # fmt: skip
    problem = fdyn.ForwardDynamicsProblem(model, external_forces=ground, controller=pd)
    tr = fdyn.integrate_trapezoidal(problem, q_ref, np.zeros(model.nv), np.arange(0.0, 1.0005, 1e-3))
    weight = pin.computeTotalMass(model) * 9.81
    fz = ground.vertical_forces(tr.q[-1], tr.v[-1]).sum()
    print(f"\nground: ΣF_z {fz:.1f} N vs m g {weight:.1f} N; Newton mean {tr.mean_newton_iterations:.2f}, "
          f"max {tr.newton_iterations.max()}; {tr.wall_time_s:.2f} s")  # fmt: skip
    assert fz == pytest.approx(weight, rel=1e-3)
    assert math.isclose(tr.q[-1][2], q_ref[2], abs_tol=0.02)
