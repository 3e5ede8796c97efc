"""The compiled CasADi plant and EKF step (gaitlib.contact.foot_casadi) against the Pinocchio/numpy
reference of gaitlib.contact.foot_contact: rotation functions vs Pinocchio, the free body vs ABA at
random states, the plant and its exact Jacobian vs the reference plant and finite differences,
and a whole EKF-controlled stance (contact starting and ending) vs the reference simulate_ekf."""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from gaitlib.contact import spheres as C
from gaitlib.contact import ekf as E
from gaitlib.contact import foot_casadi as FK
from gaitlib.contact import foot_contact as FC
from gaitlib.contact.foot_dynamics import build_foot_model, foot_acceleration

RNG = np.random.default_rng(11)
M_KG, COM = 0.9, np.array([0.06, 0.004, -0.035])
I_G = np.array([[9e-4, 1e-5, 2e-5], [1e-5, 3.5e-3, -3e-5], [2e-5, -3e-5, 3.7e-3]])
LOCAL = np.array([[-0.02, 0.0, -0.06], [0.05, -0.02, -0.065], [0.12, 0.0, -0.065], [0.06, 0.02, -0.062]])


def _spheres(c_r=0.7, plane=0.0):
    return FC.FootSpheres(LOCAL.copy(), np.full(4, 0.03), np.array([3e4, 2e4, 2.5e4, 3.5e4]), np.full(4, c_r), plane)


def _body():
    return np.concatenate([[M_KG], COM, [I_G[0, 0], I_G[1, 1], I_G[2, 2], I_G[0, 1], I_G[0, 2], I_G[1, 2]]])


def _sym_fun(build, n_in):
    args = [ca.SX.sym(f"a{i}", n) for i, n in enumerate(n_in)]
    return ca.Function("f", args, [build(*args)])


@pytest.mark.parametrize("scale", [0.0, 1e-9, 1e-4, 0.02, 0.3, 1.5, 3.0])
def test_rotation_functions_match_pinocchio(scale):
    """exp₃ and Jlog₃ (through the Taylor branch near 0 and the exact one) against Pinocchio."""
    exp3 = _sym_fun(FK.exp3_sx, [3])
    jlog = _sym_fun(FK.jlog3_exp_sx, [3])
    for _ in range(5):
        th = RNG.normal(size=3)
        th *= scale / max(np.linalg.norm(th), 1e-300)
        R = pin.exp3(th)
        np.testing.assert_allclose(np.array(exp3(th)), R, atol=1e-14)
        np.testing.assert_allclose(np.array(jlog(th)), pin.Jlog3(R), atol=1e-11)


def test_rotation_derivative_is_finite_at_zero():
    """The Jacobian of exp₃ at θ = 0 (the first step of every stance) is finite and equals the
    skew generators: ∂(R e_j)/∂θ = [e_i]× e_j."""
    th = ca.SX.sym("th", 3)
    J = ca.Function("J", [th], [ca.jacobian(ca.vec(FK.exp3_sx(th)), th)])(np.zeros(3))
    J = np.array(J)
    expected = np.column_stack([pin.skew(np.eye(3)[i]).reshape(-1, order="F") for i in range(3)])
    np.testing.assert_allclose(J, expected, atol=1e-14)


def test_free_body_acceleration_matches_pinocchio_aba():
    """Second formulation: the symbolic Newton–Euler of one free body vs ``pin.aba`` of the
    free-flyer foot (gaitlib.contact.foot_dynamics) at random states and wrenches."""
    model = build_foot_model(pin.Inertia(M_KG, COM, I_G))
    body, R, nu, w = ca.SX.sym("body", 10), ca.SX.sym("R", 3, 3), ca.SX.sym("nu", 6), ca.SX.sym("w", 6)
    g = ca.SX.sym("g", 3)
    fun = ca.Function("a", [body, g, R, nu, w], [FK.free_body_acceleration_sx(body, g, R, nu, w)])
    for _ in range(10):
        Rm = pin.exp3(RNG.normal(size=3))
        q = np.concatenate([RNG.normal(size=3), pin.Quaternion(Rm).coeffs()])
        v = RNG.normal(size=6) * 3
        F_lab, M_lab = RNG.normal(size=3) * 50, RNG.normal(size=3) * 5
        ref = foot_acceleration(model, q, v, F_lab, M_lab)
        got = np.array(fun(_body(), [0, 0, -9.81], Rm, v, np.concatenate([Rm.T @ F_lab, Rm.T @ M_lab]))).ravel()
        np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-9)


def _reference_plant(sph, R0, ankle, impact):
    """ẋ of gaitlib.contact.foot_contact.simulate_ekf written from the library's numpy/Pinocchio pieces."""
    model = build_foot_model(pin.Inertia(M_KG, COM, I_G))

    def f(x):
        Rr = pin.exp3(x[3:6])
        Rw = R0 @ Rr
        vl, w = Rw @ x[6:9], Rw @ x[9:12]
        g = ankle + FC.contact_wrench(sph, Rw, x[:3], vl, w, impact)
        a = foot_acceleration(model, np.concatenate([x[:3], pin.Quaternion(Rw).coeffs()]), x[6:], g[:3], g[3:])
        return np.concatenate([vl, pin.Jlog3(Rr) @ x[9:12], a])

    return f


def _state_in_contact():
    x = np.zeros(12)
    x[:3] = [0.1, 0.0, 0.088]
    x[3:6] = [0.02, -0.06, 0.01]
    x[6:] = [0.3, 0.05, -0.2, 0.4, -0.8, 0.1]
    return x


def test_plant_and_exact_jacobian_match_the_reference():
    """f vs the Pinocchio/numpy plant (two spheres in contact, one with its impact speed in
    memory, one without); F = ∂f/∂x vs central differences of the reference plant."""
    sph = _spheres()
    R0 = pin.rpy.rpyToMatrix(0.01, 0.05, 0.2)
    ankle = np.array([3.0, -2.0, -60.0, 1.0, 4.0, 0.3])
    impact = np.array([0.5, np.nan, np.nan, 0.3])
    x = _state_in_contact()
    f_ref = _reference_plant(sph, R0, ankle, impact)
    Rw = R0 @ pin.exp3(x[3:6])
    fn = FC.normal_forces(sph, Rw, x[:3], Rw @ x[6:9], Rw @ x[9:], impact)[0]
    assert (fn > 0).sum() >= 2
    plant = FK.foot_plant_function(4)
    sph_m = np.vstack([sph.centre_local_m.T, sph.radius_m, sph.K_N_m1_5, sph.c_r])
    touching = (~np.isnan(impact)).astype(float)
    xdot, F = plant(x, ankle, _body(), [0, 0, -9.81], R0.reshape(-1, order="F"), sph_m,
                    [sph.plane_height_m, sph.min_impact_speed_m_s], np.nan_to_num(impact), touching)
    np.testing.assert_allclose(np.array(xdot).ravel(), f_ref(x), rtol=1e-10, atol=1e-9)
    h = 1e-6
    F_fd = np.column_stack([(f_ref(x + h * e) - f_ref(x - h * e)) / (2 * h) for e in np.eye(12)])
    np.testing.assert_allclose(np.array(F), F_fd, rtol=1e-5, atol=1e-3 * np.abs(F_fd).max() * 1e-3)


def _synthetic_stance(model, sph):
    """A foot lowered onto the plane and lifted again (capture at 200 Hz, 0.25 s): heel spheres
    touch first, all four carry load mid-way, then leave; the ankle wrench is what the
    measured motion needs minus a rough plate (so the filter has work to do)."""
    t = np.arange(0.0, 0.25 + 1e-9, 0.005)
    s = t / t[-1]
    z = 0.115 - 0.035 * np.sin(np.pi * s)
    pitch = -0.08 + 0.16 * s
    x = 0.05 + 0.1 * s
    q = np.zeros((t.size, 7))
    v = np.zeros((t.size, 6))
    for k in range(t.size):
        R = pin.rpy.rpyToMatrix(0.0, pitch[k], 0.0)
        q[k] = np.concatenate([[x[k], 0.0, z[k]], pin.Quaternion(R).coeffs()])
        vl = np.array([0.4, 0.0, -0.035 * np.pi / t[-1] * np.cos(np.pi * s[k])])
        v[k] = np.concatenate([R.T @ vl, [0.0, 0.16 / t[-1], 0.0]])
    load = 500.0 * np.sin(np.pi * s) ** 2
    ankle = np.column_stack([np.zeros(t.size), np.zeros(t.size), -load,
                             np.zeros(t.size), -0.03 * load, np.zeros(t.size)])
    return FC.Stance("right", t, q, v, np.zeros((t.size, 6)), ankle, None, model)


def test_compiled_stance_matches_the_reference_simulation():
    """The whole EKF-controlled stance: compiled mapaccum vs the reference simulate_ekf, through
    contact onset and release (δ̇₀ memory). The reference's only approximation is its
    forward-difference F: as its step shrinks 10× the difference shrinks with it (the compiled
    path is the reference's limit), down to 1e-7 m and 1e-3 N."""
    model = build_foot_model(pin.Inertia(M_KG, COM, I_G))
    sph = _spheres(0.6)
    st = _synthetic_stance(model, sph)
    fast = FC.simulate_ekf_compiled(st, sph)
    diffs = []
    for fd in (1e-7, 1e-8):
        ref = FC.simulate_ekf(st, sph, fd_step=fd)
        np.testing.assert_allclose(fast.t_s, ref.t_s)
        diffs.append([np.abs(fast.x[:, :3] - ref.x[:, :3]).max(), np.abs(fast.x[:, 3:6] - ref.x[:, 3:6]).max(),
                      np.abs(fast.x[:, 6:] - ref.x[:, 6:]).max(), np.abs(fast.wrench - ref.wrench).max()])
    fz = ref.wrench[:, 2]
    assert fz[0] == 0.0 and fz.max() > 100.0 and fz[-1] == 0.0       # contact made and released
    d7, d8 = np.array(diffs)
    assert np.all(d8 < 0.3 * d7), (d7, d8)
    assert d8[0] < 1e-7 and d8[1] < 1e-7 and d8[2] < 1e-4 and d8[3] < 1e-3, d8   # m, rad, m/s, N
    # the uncompiled CasADi function (no gcc) gives the same numbers as the compiled one
    vm = FC.simulate_ekf_compiled(st, sph, compile=False)
    np.testing.assert_allclose(vm.x, fast.x, rtol=0, atol=1e-9)


def test_unconverged_newton_is_reported():
    """One Newton iteration cannot reach the reference's tolerance on a stiff contact."""
    model = build_foot_model(pin.Inertia(M_KG, COM, I_G))
    sph = _spheres(0.6)
    st = _synthetic_stance(model, sph)
    with pytest.raises(E.EKFDivergedError, match="Newton not converged in 1 iterations"):
        FC.simulate_ekf_compiled(st, sph, n_newton=1, compile=False)


def test_fda_problem_scores_alike_on_both_paths():
    """FDAProblem's default (compiled) and reference (``compiled=False``) paths give the same
    objective (Eq. 6.15) for the same candidate."""
    model = build_foot_model(pin.Inertia(M_KG, COM, I_G))
    sph = _spheres(0.6)
    st = _synthetic_stance(model, sph)
    R_first = pin.Quaternion(st.q[0, 3:7]).toRotationMatrix()
    kin = C.FootKinematics(t_s=st.t_s, origin_m=st.q[:, :3], rotation=np.repeat(R_first[None], st.t_s.size, 0),
                           velocity_m_s=np.zeros((st.t_s.size, 3)), omega_rad_s=np.zeros((st.t_s.size, 3)),
                           in_contact=np.ones(st.t_s.size, bool), sphere_z_m=-0.063, anchors_m=np.zeros((4, 2)),
                           belt_velocity_m_s=np.zeros(3))
    load = np.zeros((st.t_s.size, 6))
    load[:, 2] = -st.ankle_wrench[:, 2]
    st = FC.Stance("right", st.t_s, st.q, st.v, load, st.ankle_wrench, kin, model)
    lay = C.Layout(feet=("right",), spheres=(1, 2, 3, 4), params=C.NORMAL_PARAMS)
    per = np.zeros((4, len(C.PARAMS)))
    per[:, 0:2], per[:, 2], per[:, 3], per[:, 4] = LOCAL[:, :2], 0.03, 3e4, 0.6
    x = lay.pack({"right": per})
    fast, ref = FC.FDAProblem(st, lay), FC.FDAProblem(st, lay, compiled=False)
    assert fast.compiled and not ref.compiled
    np.testing.assert_allclose(fast.spheres(x).centre_local_m, np.column_stack([LOCAL[:, :2], np.full(4, -0.063)]))
    e_fast, e_ref = fast.errors(x[None]), ref.errors(x[None])
    assert np.all(np.isfinite(e_fast)) and e_fast[0, 2] > 0.01          # a simulated, imperfect fit
    np.testing.assert_allclose(e_fast, e_ref, rtol=1e-3)   # the reference's default FD step (1e-6) sets this
    assert fast.objective(x[None])[0] == pytest.approx(ref.objective(x[None])[0], rel=1e-3)
    assert np.all(fast.simulate(x).iterations == FK.N_NEWTON)


def test_bad_options_and_compiler_failures_are_reported(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="n_exact"):
        FK.ekf_step_function(4, n_newton=3, n_exact=4)
    monkeypatch.setenv("GAITLIB_CASADI_CACHE", str(tmp_path))
    x = ca.SX.sym("x")
    with pytest.raises(FK.CompileError, match="gcc failed on square.c"):
        FK.compile_function(ca.Function("square", [x], [x * x]), flags=("-fno-such-flag-xyz",))
    compiled, _, cached = FK.compile_function(ca.Function("square", [x], [x * x]))
    assert not cached and float(compiled(3.0)) == 9.0
    assert FK.compile_function(ca.Function("square", [x], [x * x]))[2]      # second time: from the disk cache
