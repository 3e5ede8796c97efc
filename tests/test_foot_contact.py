"""The foot on its contact model (gaitlib.contact.foot_contact) and the sampled EKF step."""

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_are

from gaitlib.contact import spheres as C
from gaitlib.contact import ekf as E
from gaitlib.simulation import fdyn
from gaitlib.contact import foot_contact as FC
from gaitlib.contact.foot_dynamics import build_foot_model

M_KG, COM = 0.8, np.array([0.05, 0.0, -0.03])
I_G = np.diag([8e-4, 3e-3, 3.2e-3])


def _spheres(c_r=1.0):
    local = np.array([[-0.02, 0.0, -0.06], [0.05, -0.02, -0.065], [0.12, 0.0, -0.065], [0.06, 0.02, -0.062]])
    return FC.FootSpheres(local, np.full(4, 0.03), np.array([3e4, 2e4, 2.5e4, 3.5e4]), np.full(4, c_r))


def test_normal_forces_match_the_vectorised_model():
    """The one-state normal force equals gaitlib.contact.spheres.sphere_forces on the same pose."""
    R = pin.rpy.rpyToMatrix(0.05, -0.1, 0.3)
    p, v, w = np.array([0.1, 0.0, 0.085]), np.array([0.2, 0.0, -0.3]), np.array([0.5, -1.0, 0.2])
    sph = _spheres(0.6)
    params = np.zeros((4, 9))
    params[:, 0:2] = sph.centre_local_m[:, :2]
    params[:, 2], params[:, 3], params[:, 4] = sph.radius_m, sph.K_N_m1_5, sph.c_r
    kin = C.FootKinematics(t_s=np.zeros(1), origin_m=p[None], rotation=np.array([np.eye(3)]) @ R[None],
                           velocity_m_s=v[None], omega_rad_s=w[None], in_contact=np.ones(1, bool),
                           sphere_z_m=-0.06, anchors_m=np.zeros((4, 2)), belt_velocity_m_s=np.zeros(3))
    sph_same_z = FC.FootSpheres(np.column_stack([sph.centre_local_m[:, :2], np.full(4, -0.06)]), sph.radius_m,
                                sph.K_N_m1_5, sph.c_r)
    ref = C.sphere_forces(kin, params, friction="none", impact_speed_m_s=0.4)
    fn, point, delta, _ = FC.normal_forces(sph_same_z, R, p, v, w, np.full(4, 0.4))
    assert (delta > 0).sum() >= 2
    np.testing.assert_allclose(fn, ref.normal_N[0], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(point, ref.point_m[0], atol=1e-12)


def _newton_euler_rhs(sph, F_ank, M_ank):
    """Second formulation: lab-frame Newton–Euler of the foot with state (p_O, R, v_G, ω):
    m a_G = F + m g + Σ f_i,  I ω̇ + ω × I ω = Σ (r_i − G) × f_i + M + (O − G) × F."""
    g = np.array([0.0, 0.0, -9.81])

    def rhs(_t, y):
        p, R, vG, w = y[:3], y[3:12].reshape(3, 3), y[12:15], y[15:18]
        rG = R @ COM
        vO = vG - np.cross(w, rG)
        fn, point, _, _ = FC.normal_forces(sph, R, p, vO, w, np.full(4, np.nan))
        f = np.zeros((4, 3))
        f[:, 2] = fn
        G = p + rG
        F = F_ank + M_KG * g + f.sum(0)
        M = M_ank + np.cross(p - G, F_ank) + np.cross(point - G, f).sum(0)
        I = R @ I_G @ R.T
        wdot = np.linalg.solve(I, M - np.cross(w, I @ w))
        Rdot = pin.skew(w) @ R
        return np.concatenate([vO, Rdot.ravel(), F / M_KG, wdot])

    return rhs


def test_trapezoidal_foot_on_spheres_matches_newton_euler():
    """Smooth case (c_r = 1, the spheres stay in contact, constant ankle wrench): the free
    foot by the library's implicit trapezoidal rule at 1 ms (contact inside Newton through the
    finite-difference tangent) vs a lab-frame Newton–Euler formulation by tight RK45."""
    sph = _spheres(1.0)
    model = build_foot_model(pin.Inertia(M_KG, COM, I_G))
    R0 = pin.rpy.rpyToMatrix(0.02, -0.05, 0.0)
    p0 = np.array([0.0, 0.0, 0.088])
    F_ank, M_ank = np.array([1.0, -0.5, -40.0]), np.array([0.2, 0.4, 0.05])
    t = np.arange(0.0, 0.1 + 1e-12, 1e-3)
    forces = FC.FootContactForces(sph, t, np.tile(np.concatenate([F_ank, M_ank]), (t.size, 1)))
    q0 = np.concatenate([p0, pin.Quaternion(R0).coeffs()])
    traj = fdyn.integrate_trapezoidal(fdyn.ForwardDynamicsProblem(model, external_forces=forces), q0, np.zeros(6), t)
    assert traj.newton_iterations.max() <= 6
    y0 = np.concatenate([p0, R0.ravel(), np.zeros(6)])
    sol = solve_ivp(_newton_euler_rhs(sph, F_ank, M_ank), (0, 0.1), y0, t_eval=t, rtol=1e-10, atol=1e-12)
    fn_end = FC.normal_forces(sph, sol.y[3:12, -1].reshape(3, 3), sol.y[:3, -1], np.zeros(3), np.zeros(3),
                              np.full(4, np.nan))[0]
    assert np.any(fn_end > 0)                       # still on the plane at the end
    pos_err = np.abs(traj.q[:, :3] - sol.y[:3].T).max()
    assert 1e-3 < np.ptp(sol.y[2])                  # it moved (mm) …
    assert pos_err < 2e-4, (pos_err, np.ptp(sol.y[2]))  # … and the two agree to 0.2 mm
    R_end = pin.Quaternion(traj.q[-1, 3:7]).toRotationMatrix()
    assert np.linalg.norm(pin.log3(R_end.T @ sol.y[3:12, -1].reshape(3, 3))) < 5e-3  # after a large tumble


@pytest.mark.parametrize("c_r", [1.0, 0.95])
def test_bouncing_foot_keeps_its_impact_speed_in_memory(c_r):
    """No gravity, one sphere under the COM, the foot falls at 1 m/s: the accept hook of the
    integrator records δ̇₀ = 1 m/s, so the rebound speed is 1 m/s for c_r = 1 and ≈ c_r for
    c_r < 1 (Eq. 6.2; the same check as the contact model's own bounce test)."""
    model = build_foot_model(pin.Inertia(1.0, np.zeros(3), np.eye(3) * 1e-3), gravity_mps2=0.0)
    sph = FC.FootSpheres(np.array([[0.0, 0.0, -0.05]]), np.array([0.03]), np.array([4e4]), np.array([c_r]))
    t = np.arange(0.0, 0.12, 1e-4)
    forces = FC.FootContactForces(sph, t, np.zeros((t.size, 6)))
    q0 = np.array([0.0, 0.0, 0.081, 0, 0, 0, 1.0])
    traj = fdyn.integrate_trapezoidal(fdyn.ForwardDynamicsProblem(model, external_forces=forces), q0,
                                      np.array([0, 0, -1.0, 0, 0, 0]), t)
    assert traj.q[:, 2].min() < 0.08                # it hit the plane
    assert traj.v[-1, 2] == pytest.approx(c_r, abs=0.005 if c_r < 1 else 1e-4)


def test_sampled_ekf_step_tends_to_kalman_bucy():
    """Linear plant (double integrator, position measured): the sampled-data filter's covariance
    reaches the steady state of the continuous algebraic Riccati equation (Kalman–Bucy) as h → 0,
    and its gain P Hᵀ R⁻¹ with it."""
    Fm = np.array([[0.0, 1.0], [-4.0, -0.4]])
    H = np.array([[1.0, 0.0]])
    Q, R = np.diag([1e-4, 1.0]), np.array([[1e-2]])
    P_care = solve_continuous_are(Fm.T, H.T, Q, R)
    errs = []
    for h in (1e-2, 1e-3):
        x, P = np.zeros(2), np.zeros((2, 2))
        for k in range(int(8.0 / h)):
            x, P, _ = E.sampled_ekf_step(lambda xx, tt: Fm @ xx, Fm, H, Q, R, x, P, k * h, h, np.zeros(1))
        errs.append(np.abs(P - P_care).max() / np.abs(P_care).max())
    assert errs[1] < 0.02 and errs[1] < 0.2 * errs[0]
