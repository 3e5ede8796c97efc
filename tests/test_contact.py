"""The sphere–plane contact model (thesis Section 6.1) and its identification (Section 6.2.1).

Truth comes from: a slow per-frame loop written from the equations (``tests/reference.py``),
closed-form static and stuck-bristle cases, and synthetic data of known parameters.
"""

from __future__ import annotations

import concurrent.futures as cf
from dataclasses import replace

import numpy as np
import pytest

from gaitlib.contact import spheres as C
from gaitlib.studies.uncertainty import InProcessExecutor
from reference import contact_forces_per_frame


def _rotation(rv: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of rotation vectors (n, 3) by Rodrigues' formula."""
    out = np.zeros((len(rv), 3, 3))
    for k, w in enumerate(rv):
        th = np.linalg.norm(w)
        Kx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / max(th, 1e-15)
        out[k] = np.eye(3) + np.sin(th) * Kx + (1 - np.cos(th)) * Kx @ Kx
    return out


def _wobbly_foot(n: int = 60, belt: float = 1.1, seed: int = 3) -> C.FootKinematics:
    """A foot with arbitrary (not mutually consistent) smooth position, attitude, velocities,
    pressed into a moving belt and lifted again: every branch of the model is visited."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 100.0
    ph = 2 * np.pi * t / t[-1]
    origin = np.column_stack([0.1 - belt * t + 0.01 * np.sin(ph), 0.01 * np.cos(2 * ph), 0.075 + 0.02 * np.cos(ph)])
    rv = np.column_stack([0.1 * np.sin(ph), 0.3 * np.cos(ph), 0.2 * np.sin(2 * ph)])
    vel = np.column_stack([-belt + 0.3 * np.cos(ph), 0.2 * rng.standard_normal(n), -0.2 * np.sin(ph)])
    omega = rng.standard_normal((n, 3))
    contact = np.ones(n, bool)
    contact[n // 2 - 3:n // 2] = False   # events say: off the ground for three frames
    return C.FootKinematics(t_s=t, origin_m=origin, rotation=_rotation(rv), velocity_m_s=vel, omega_rad_s=omega,
                            in_contact=contact, sphere_z_m=-0.0525, anchors_m=np.array([[0, 0], [0, 0], [0, 0], [0.12, -0.01]]),
                            belt_velocity_m_s=np.array([-belt, 0.0, 0.0]))


def _params(seed: int = 0) -> np.ndarray:
    b = C.contact_bounds()
    rng = np.random.default_rng(seed)
    p = b.lower + rng.uniform(0.2, 0.9, b.lower.shape) * (b.upper - b.lower)
    p[:, 8] = 30.0      # c_stick
    return p


@pytest.mark.parametrize("friction", ["none", "coulomb", "bristle"])
def test_vectorised_model_matches_the_per_frame_reference(friction):
    kin = _wobbly_foot()
    batch = np.stack([_params(0), _params(1), _params(2)])
    forces = C.sphere_forces(kin, batch, friction=friction)
    touched = 0
    for p in range(len(batch)):
        ref = contact_forces_per_frame(kin, batch[p], friction=friction)
        np.testing.assert_allclose(forces.force_N[p], ref[..., :3], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(forces.point_m[p], ref[..., 3:], rtol=1e-12, atol=1e-12)
        touched += int((ref[..., 2] > 0).sum())
    assert touched > 100                                  # the test data really are in contact
    if friction != "none":
        assert np.abs(forces.force_N[..., :2]).max() > 1.0  # and produce tangential forces


def test_foot_wrench_equals_a_sum_over_spheres():
    kin = _wobbly_foot()
    f = C.sphere_forces(kin, _params(0), friction="bristle")
    point = np.array([0.3, -0.1, 0.0])
    w = C.foot_wrench(f, np.broadcast_to(point, (len(kin.t_s), 3)))
    F = f.force_N.sum(axis=1)
    M = sum(np.cross(f.point_m[:, j] - point, f.force_N[:, j]) for j in range(4))
    np.testing.assert_allclose(w, np.hstack([F, M]), atol=1e-10)


def _static_foot(height_m: float, n: int = 5, belt: float = 0.0) -> C.FootKinematics:
    return C.FootKinematics(t_s=np.arange(n) * 0.01, origin_m=np.tile([0.0, 0.0, height_m], (n, 1)),
                            rotation=np.tile(np.eye(3), (n, 1, 1)), velocity_m_s=np.zeros((n, 3)),
                            omega_rad_s=np.zeros((n, 3)), in_contact=np.ones(n, bool), sphere_z_m=-0.0525,
                            anchors_m=np.zeros((4, 2)), belt_velocity_m_s=np.array([-belt, 0.0, 0.0]))


@pytest.mark.parametrize("load_N,K", [(300.0, 20000.0), (700.0, 55000.0)])
def test_static_sphere_carries_its_load_at_the_indentation_of_eq_6_1(load_N, K):
    """Free-body diagram: one sphere at rest on the plane, weight W down, plane force F_n up.

              | W
           ( o )  r, centre at height r − δ
        ====|=====  plane z = 0
            ↑ F_n = K δ^{3/2}     ⇒  δ = (W/K)^{2/3}
    """
    r = 0.04
    delta = (load_N / K) ** (2.0 / 3.0)
    kin = _static_foot(height_m=(r - delta) + 0.0525)
    p = np.zeros((1, 9))
    p[0, :5] = [0.0, 0.0, r, K, 0.3]
    f = C.sphere_forces(kin, p, friction="bristle")
    np.testing.assert_allclose(f.indentation_m[:, 0], delta, rtol=1e-12)
    np.testing.assert_allclose(f.force_N[:, 0], np.tile([0.0, 0.0, load_N], (5, 1)), rtol=1e-10, atol=1e-9)
    # force at the lowest point, right below the centre: no moment about the centre's projection
    w = C.foot_wrench(f, np.zeros((5, 3)))
    np.testing.assert_allclose(w[:, 3:], 0.0, atol=1e-9)


def test_stuck_bristle_pulls_back_with_minus_k_stick_times_stretch():
    """A sphere loaded on a belt moving at 1.1 m/s is dragged 2 mm forward relative to the
    belt, then rides with it: the bristle is stretched by s = 2 mm and stuck (v_t = 0, κ = 1),
    so F_t = −k_stick s along the stretch (Eq. 6.11–6.12, ṡ = 0)."""
    belt, n, s = 1.1, 12, 0.002
    t = np.arange(n) * 0.01
    shift = np.clip((t - 0.01) / 0.04, 0, 1) * s           # 0 → 2 mm between 10 and 50 ms
    dshift = np.where((t > 0.01) & (t < 0.05), s / 0.04, 0.0)
    kin = _static_foot(height_m=0.04 - 0.01 + 0.0525, n=n, belt=belt)
    kin = replace(kin, origin_m=np.column_stack([-belt * t + shift, np.zeros(n), kin.origin_m[:, 2]]),
                  velocity_m_s=np.column_stack([-belt + dshift, np.zeros(n), np.zeros(n)]))
    p = np.zeros((1, 9))
    p[0] = [0.0, 0.0, 0.04, 50000.0, 0.5, 0.8, 0.02, 20000.0, 50.0]
    f = C.sphere_forces(kin, p, friction="bristle")
    fn = f.force_N[-1, 0, 2]
    assert 20000.0 * s < 0.8 * fn                           # below the sliding limit: it sticks
    np.testing.assert_allclose(f.force_N[6:, 0, 0], -20000.0 * s, rtol=1e-9)
    np.testing.assert_allclose(f.force_N[6:, 0, 1], 0.0, atol=1e-12)


def test_bristle_saturates_at_the_coulomb_limit_and_slides():
    kin = _static_foot(height_m=0.04 - 0.008 + 0.0525, n=30, belt=1.0)   # foot fixed, belt runs under it
    p = np.zeros((1, 9))
    p[0] = [0.0, 0.0, 0.04, 50000.0, 0.5, 0.6, 0.02, 80000.0, 10.0]
    f = C.sphere_forces(kin, p, friction="bristle")
    ft = np.linalg.norm(f.force_N[:, 0, :2], axis=1)
    fn = f.force_N[:, 0, 2]
    assert np.all(ft <= 0.6 * fn * (1 + 1e-12))
    # the belt runs backwards under the foot and drags it backwards (−X) at the sliding limit
    np.testing.assert_allclose(f.force_N[5:, 0, 0], -0.6 * fn[5:], rtol=1e-9)
    c = C.sphere_forces(kin, p, friction="coulomb")
    np.testing.assert_allclose(c.force_N[:, 0, 0], -0.6 * fn / np.sqrt(1 + (0.02 / 1.0) ** 2), rtol=1e-12)


def test_no_force_above_the_plane_or_off_the_ground_by_events():
    kin = _static_foot(height_m=0.2)
    p = np.zeros((1, 9))
    p[0, :5] = [0, 0, 0.04, 50000.0, 0.5]
    assert not C.sphere_forces(kin, p, friction="bristle").force_N.any()
    low = _static_foot(height_m=0.07)
    low = replace(low, in_contact=np.zeros(5, bool))
    assert not C.sphere_forces(low, p, friction="bristle").force_N.any()


def test_hysteresis_damping_follows_eq_6_5():
    """Loading at δ̇ = δ̇₀: F_n = K δ^{3/2}(1 + 3(1 − c_r²)/4)."""
    n = 4
    kin = _static_foot(height_m=0.04 - 0.005 + 0.0525, n=n)
    kin = replace(kin, velocity_m_s=np.tile([0.0, 0.0, -0.4], (n, 1)))
    p = np.zeros((1, 9))
    p[0, :5] = [0, 0, 0.04, 40000.0, 0.6]
    f = C.sphere_forces(kin, p, friction="none")
    expected = 40000.0 * 0.005**1.5 * (1 + 3 * (1 - 0.36) / 4)
    np.testing.assert_allclose(f.force_N[:, 0, 2], expected, rtol=1e-12)


def test_nrmse_and_objective_are_eq_6_13_6_14():
    rng = np.random.default_rng(0)
    ref = rng.standard_normal((50, 6)) * [10, 20, 300, 5, 40, 2]
    val = ref + rng.standard_normal((50, 6))
    by_hand = np.array([np.sqrt(np.mean((val[:, i] - ref[:, i]) ** 2)) / (ref[:, i].max() - ref[:, i].min())
                        for i in range(6)])
    np.testing.assert_allclose(C.nrmse(ref, val), by_hand, rtol=1e-12)


def test_bounds_are_table_6_2():
    b = C.contact_bounds()
    assert b.lower.shape == b.upper.shape == (4, 9)
    i = C.PARAMS.index
    assert (b.lower[2, i("x_m")], b.upper[2, i("x_m")]) == (0.118, 0.138)
    assert b.upper[0, i("r_m")] == 0.04 and b.lower[1, i("r_m")] == 0.025
    assert np.all(b.upper[:, i("K_N_m1_5")] == 0.6e5) and np.all(b.upper[:, i("k_stick_N_m")] == 1e5)
    assert np.all(b.upper[:, i("c_stick_N_s_m")] == 1e2) and b.z_m == -0.0525
    assert "Table 6.2" in b.citation


def test_layout_round_trip_and_bounds():
    lay = C.Layout(spheres=(1, 3), params=C.PARAMS, z_offset_bounds_m=(-0.05, 0.02))
    assert lay.size == 2 * 2 * 9 + 2
    lo, hi = lay.bounds()
    x = 0.5 * (lo + hi)
    per = lay.unpack(x)
    dz = lay.z_offsets(x)
    back = lay.pack({f: per[f][0] for f in lay.feet}, {f: float(dz[f][0]) for f in lay.feet})
    np.testing.assert_array_equal(back, x)
    assert per["right"].shape == (1, 2, 9)


def test_synthetic_identification_recovers_one_sphere():
    """One sphere pressed by the synthetic foot: CMA-ES finds x′, y′, r, K, c_r of the truth."""
    kin = C.synthetic_foot()
    kin = replace(kin, anchors_m=kin.anchors_m[[2]])
    truth = C.SYNTHETIC_TRUTH[[1]]
    layout = C.Layout(feet=("right",), spheres=(2,))
    full = np.zeros((1, 9))
    full[0, :5] = truth
    x_true = layout.pack({"right": full})
    point = np.zeros((kin.t_s.size, 3))
    ref = C.Problem((C.Segment({"right": kin}, np.zeros((kin.t_s.size, 6)), point),), layout).model_wrench(x_true[None])[0]
    prob = C.Problem((C.Segment({"right": kin}, ref, point),), layout)
    fit = C.identify(prob, max_evaluations=3000, seed=3)
    assert fit.objective < 1e-4
    np.testing.assert_allclose(fit.x[:4], x_true[:4], rtol=1e-2, atol=2e-4)   # x′, y′, r, K


def test_identification_is_seeded_and_executor_independent():
    prob, _ = C.synthetic_problem()
    a = C.identify(prob, max_evaluations=300, seed=5)
    b = C.identify(prob, max_evaluations=300, seed=5, executor=InProcessExecutor(), chunks=3)
    with cf.ThreadPoolExecutor(2) as ex:
        c = C.identify(prob, max_evaluations=300, seed=5, executor=ex, chunks=2)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.x, c.x)
    assert a.evaluations >= 300


def test_belt_speed_from_stance_motion():
    from gaitlib.motion.events import Phase

    t = np.arange(200) / 100.0
    v = np.zeros((200, 3))
    v[:, 0] = np.where((t > 0.4) & (t < 1.2), -1.09, 2.0)
    phases = [Phase("single", 0.4, 1.2, stance="right")]
    assert C.belt_speed_from_motion(t, v, phases, "right") == pytest.approx(1.09)
    with pytest.raises(ValueError, match="left foot"):
        C.belt_speed_from_motion(t, v, phases, "left")


def test_bad_inputs_are_rejected():
    kin = _static_foot(0.07)
    with pytest.raises(ValueError, match="friction"):
        C.sphere_forces(kin, np.zeros((1, 9)), friction="viscous")
    with pytest.raises(ValueError, match="params must have shape"):
        C.sphere_forces(kin, np.zeros((1, 5)))
    with pytest.raises(ValueError, match="unknown contact parameters"):
        C.Layout(params=("x_m", "stiffness"))
    with pytest.raises(ValueError, match="subset of 1..4"):
        C.Layout(spheres=(0, 5))
    with pytest.raises(ValueError, match="layout needs"):
        C.Layout().unpack(np.zeros(3))
    seg = C.Segment({"right": kin}, np.zeros((5, 6)), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="6 weights"):
        C.Problem((seg,), C.Layout(feet=("right",)), h=(1, 1))
    with pytest.raises(ValueError, match="no kinematics for feet"):
        C.Problem((seg,), C.Layout())


@pytest.mark.parametrize("c_r", [1.0, 0.95])
def test_bouncing_sphere_loses_the_energy_eq_6_2_predicts(c_r):
    """A 1 kg sphere hits the plane at 1 m/s (no gravity): with c_r = 1 it leaves at 1 m/s (the
    hysteresis term vanishes, the contact is conservative); with c_r < 1 the rebound speed is
    close to c_r, as Lankarani–Nikravesh derived χ (Eq. 6.2) for restitution near one
    (kinetic-energy loss ½mv²(1 − c_r²))."""
    from scipy.integrate import solve_ivp

    r, v0 = 0.04, 1.0
    p = np.zeros((1, 9))
    p[0, :5] = [0.0, 0.0, r, 40000.0, c_r]

    def rhs(_t, y):
        kin = replace(_static_foot(height_m=y[0], n=1), velocity_m_s=np.array([[0.0, 0.0, y[1]]]))
        f = C.sphere_forces(kin, p, friction="none", impact_speed_m_s=v0)
        return [y[1], f.force_N[0, 0, 2]]

    def leaves(_t, y):
        return y[0] - (r + 0.0525) - 1e-9

    leaves.terminal, leaves.direction = True, 1
    sol = solve_ivp(rhs, (0.0, 0.2), [r + 0.0525 + 1e-9, -v0], events=leaves, rtol=1e-11, atol=1e-13, max_step=1e-4)
    v_out = sol.y_events[0][0][1]
    if c_r == 1.0:
        assert v_out == pytest.approx(v0, rel=1e-7)
    else:
        assert v_out == pytest.approx(c_r, abs=0.005)
        assert 0.5 * v_out**2 < 0.5 * v0**2


def test_hertz_stiffness_eq_6_3_6_4():
    """Two identical materials (E, ν): E* = E / (2(1 − ν²)); a rigid plane: E* = E/(1 − ν²)."""
    E, nu, R = 2.0e6, 0.45, 0.04
    assert C.hertz_stiffness(R, E, nu, E, nu) == pytest.approx(4 / 3 * E / (2 * (1 - nu**2)) * np.sqrt(R), rel=1e-12)
    assert C.hertz_stiffness(R, E, nu, 1e30, 0.3) == pytest.approx(4 / 3 * E / (1 - nu**2) * np.sqrt(R), rel=1e-12)
    with pytest.raises(ValueError, match="positive"):
        C.hertz_stiffness(0.0, E, nu, E, nu)
