"""Tests of :mod:`gaitlib.body.natural` against independent truths (Pinocchio, hand calculations)."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
import pytest
from reference import (
    SumOfSines,
    build_pinocchio_planar_model,
    fourteen_segment_reference_pose,
    fourteen_segment_spec,
    planar_kinetic_energy,
    seven_segment_reference_pose,
    seven_segment_spec,
)

from gaitlib.body import natural as nat

MODELS = {
    "leg_hat_7": (seven_segment_spec, seven_segment_reference_pose),
    "thesis_2d_14": (fourteen_segment_spec, fourteen_segment_reference_pose),
}


def _drivers(pose: np.ndarray, seed: int) -> SumOfSines:
    """±5 cm root excursions and ±0.35 rad angle excursions about ``pose``."""
    scale = np.r_[0.05, 0.05, np.full(pose.size - 2, 0.35)]
    return SumOfSines.random(pose, scale, seed=seed)


@pytest.fixture(scope="module", params=list(MODELS))
def case(request):
    spec_fn, pose_fn = MODELS[request.param]
    spec = spec_fn()
    return spec, nat.build_natural_model(spec), build_pinocchio_planar_model(spec), pose_fn()


def _points_from_pinocchio(spec, pmodel, z):
    """Lab (X, Z) of every named point from Pinocchio's joint placements."""
    data = pmodel.createData()
    pin.forwardKinematics(pmodel, data, np.asarray(z))
    out = {}
    for k, s in enumerate(spec.segments):
        o_m = data.oMi[k + 1]
        local = {s.proximal: (0.0, 0.0), s.distal: (s.length_m, 0.0)}
        local.update({e[0]: (e[1], e[2]) for e in s.extra_points})
        for name, (a, b) in local.items():
            p = o_m.act(np.array([a, 0.0, b]))
            out[name] = p[[0, 2]]
    return out


# ------------------------------------------------------------------- key cross-check
def test_ida_matches_pinocchio_rnea(case):
    """Natural-coordinates IDA (Eq. (3.54)) = Pinocchio RNEA on a smooth analytic motion."""
    spec, model, pmodel, pose = case
    drivers = _drivers(pose, seed=7)
    t = np.linspace(0.0, 1.0, 201)
    start = time.perf_counter()
    traj = nat.inverse_dynamics_trajectory(model, drivers, t)
    per_frame_ms = (time.perf_counter() - start) / t.size * 1e3
    data = pmodel.createData()
    tau = np.array([pin.rnea(pmodel, data, *drivers(ti)) for ti in t])
    peak = np.abs(tau).max(axis=0)
    rel = np.abs(traj.generalized - tau).max(axis=0) / peak
    print(
        f"\n{spec.name}: n_q={model.n_q}, g={model.n_dof}; max relative |natural − RNEA| = "
        f"{rel.max():.2e} (forces {rel[:2].max():.1e}, moments/torques {rel[2:].max():.1e}); "
        f"peak |τ| = {peak[3:].max():.1f} N·m, |F| = {peak[:2].max():.1f} N; "
        f"{per_frame_ms:.2f} ms/frame; NR iterations ≤ {traj.iterations.max()}"
    )
    assert rel.max() <= 1e-8
    assert peak[3:].max() > 10.0  # the motion is dynamic, not a trivial zero comparison
    # matrix-R route (Eq. (4.6)) gives the same actuation at a sample frame
    f = 57
    eff_r = nat.inverse_dynamics(model, traj.q[f], traj.qdd[f], method="matrix_r")
    np.testing.assert_allclose(eff_r.generalized, traj.generalized[f], rtol=1e-9, atol=1e-9)


def test_model_sizes_match_thesis_2d_model():
    """Section 3.1.2: 15 points, 44 coordinates, 16 DOF, 28 scleronomic constraints."""
    model = nat.build_natural_model(fourteen_segment_spec())
    assert (len(model.point_names), model.n_q, model.n_dof) == (15, 44, 16)
    assert model.n_constraints_scleronomic == 28


# ------------------------------------------------------------------------ kinematics
def test_position_solve_from_perturbed_guess(case):
    """‖Φ‖ < 1e-9 after Eq. (3.5), and the points are where Pinocchio puts them."""
    spec, model, pmodel, pose = case
    z = _drivers(pose, seed=3)(0.37)[0]
    rng = np.random.default_rng(0)
    q0 = nat.chain_configuration(model, z) + rng.normal(0.0, 0.03, model.n_q)
    q, iters = nat.solve_position(model, z, q0=q0)
    residual = np.linalg.norm(model.functions["phi"](q, z).full())
    assert residual < 1e-9
    assert 2 <= iters <= 10
    truth = _points_from_pinocchio(spec, pmodel, z)
    pts = nat.point_positions(model, q)
    for i, name in enumerate(model.point_names):
        np.testing.assert_allclose(pts[i], truth[name], atol=1e-12, err_msg=name)


def test_velocity_and_acceleration_match_finite_differences(case):
    """Eq. (3.6)/(3.7) against central differences of the solved positions/velocities."""
    _, model, _, pose = case
    drivers = _drivers(pose, seed=11)
    t0, h = 0.41, 1e-5

    def state(t):
        z, zd, _ = drivers(t)
        q, _ = nat.solve_position(model, z, tol=1e-13)
        return q, nat.solve_velocity(model, q, zd)

    (qm, vm), (q0, v0), (qp, vp) = state(t0 - h), state(t0), state(t0 + h)
    zd, zdd = drivers(t0)[1:]
    a0 = nat.solve_acceleration(model, q0, v0, zd, zdd)
    np.testing.assert_allclose(v0, (qp - qm) / (2 * h), rtol=0, atol=1e-7 * np.abs(v0).max())
    np.testing.assert_allclose(a0, (vp - vm) / (2 * h), rtol=0, atol=1e-6 * np.abs(a0).max())


def test_velocity_transformation(case):
    """R spans the admissible velocities, B R = I (Eq. (3.59)), and q̇ = R ż (Eq. (3.58))."""
    _, model, _, pose = case
    z, zd, _ = _drivers(pose, seed=5)(0.2)
    q, _ = nat.solve_position(model, z)
    r, s = nat.velocity_transformation(model, q)
    jac = model.functions["phi_q"](q).full()
    ms = model.n_constraints_scleronomic
    np.testing.assert_allclose(jac[:ms] @ r, 0.0, atol=1e-12)
    np.testing.assert_allclose(jac[ms:] @ r, np.eye(model.n_dof), atol=1e-12)
    np.testing.assert_allclose(jac[:ms] @ s, np.eye(ms), atol=1e-12)
    np.testing.assert_allclose(r @ zd, nat.solve_velocity(model, q, zd), atol=1e-12)


# --------------------------------------------------------------------- mass matrices
def test_element_mass_matrix_2d_kinetic_energy():
    """½ q̇_eᵀ M_e q̇_e (Eq. (3.49)) = ½ m v_G² + ½ I_G ω² for random rigid planar motions."""
    rng = np.random.default_rng(42)
    for _ in range(50):
        mass, length = rng.uniform(0.2, 40.0), rng.uniform(0.05, 0.9)
        com = rng.uniform(-0.5, 1.0, 2) * length
        i_g = rng.uniform(1e-4, 1.0)
        ri = rng.normal(size=2)
        ang = rng.uniform(-np.pi, np.pi)
        rj = ri + length * np.array([np.cos(ang), -np.sin(ang)])
        vi, omega = rng.normal(size=2), rng.normal() * 5
        d = rj - ri
        vj = vi + omega * np.array([d[1], -d[0]])  # ω Y × (r_j − r_i)
        qd = np.r_[vi, vj]
        m_e = nat.element_mass_matrix_2d(mass, com, i_g, length)
        truth = planar_kinetic_energy(mass, com, i_g, ri, rj, vi, omega)
        assert 0.5 * qd @ m_e @ qd == pytest.approx(truth, rel=1e-12)
        np.testing.assert_allclose(m_e, m_e.T, atol=0)


def test_global_mass_matrix_kinetic_energy_matches_pinocchio(case):
    """½ q̇ᵀ M q̇ of the assembled M (Fig. 3.11) = Pinocchio's kinetic energy."""
    _, model, pmodel, pose = case
    z, zd, _ = _drivers(pose, seed=9)(0.63)
    q, _ = nat.solve_position(model, z)
    qd = nat.solve_velocity(model, q, zd)
    data = pmodel.createData()
    truth = pin.computeKineticEnergy(pmodel, data, z, zd)
    assert 0.5 * qd @ model.mass_matrix @ qd == pytest.approx(truth, rel=1e-12)


def test_element_mass_matrix_3d_kinetic_energy_matches_pinocchio_inertia():
    """½ q̇_eᵀ M_e q̇_e (Eq. (3.48)) = ½ νᵀ I ν of ``pinocchio.Inertia`` for random twists.

    Element: points i (origin), j and non-orthogonal unit vectors u, v; full inertia tensor.
    """
    rng = np.random.default_rng(1)
    for _ in range(30):
        mass = rng.uniform(0.5, 30.0)
        com = rng.normal(0.0, 0.2, 3)
        rot = pin.exp3(rng.normal(size=3))
        principal = rng.uniform(0.01, 0.5, 3)
        principal[2] = rng.uniform(abs(principal[0] - principal[1]), principal[0] + principal[1])
        inertia = rot @ np.diag(principal) @ rot.T  # valid tensor, not diagonal in local axes
        rj_local = rng.normal(0.0, 0.3, 3)
        u_local, v_local = (w / np.linalg.norm(w) for w in rng.normal(size=(2, 3)))
        m_e = nat.element_mass_matrix_3d(
            mass, com, inertia, distal_local_m=rj_local, u_local=u_local, v_local=v_local
        )
        # random pose of the local frame and random spatial velocity (world frame)
        r_wl = pin.exp3(rng.normal(size=3))
        v_i, omega = rng.normal(size=3), rng.normal(size=3) * 3
        qd = np.concatenate(
            [v_i, v_i + np.cross(omega, r_wl @ rj_local),
             np.cross(omega, r_wl @ u_local), np.cross(omega, r_wl @ v_local)]
        )
        twist_local = pin.Motion(r_wl.T @ v_i, r_wl.T @ omega)  # at the local origin (point i)
        truth = 0.5 * pin.Inertia(mass, com, inertia).vtiv(twist_local)
        assert 0.5 * qd @ m_e @ qd == pytest.approx(truth, rel=1e-10)


# ----------------------------------------------------------------- analytic statics
def test_static_horizontal_two_link_arm():
    r"""Two links held horizontal (+X) under gravity, at rest.

    Free-body diagram (side view, X right, Z up, +Y into the page so +M turns Z→X)::

        F_z ↑                         m₁g ↓ at d₁     τ   m₂g ↓ at d₂
        S ●━━━━━━━━━━━━━━━━━━━━━━━━━━━━━━━━━━━● E ━━━━━━━━━━━━━━━━━━━━━━━━━━━● H
        M_y ↺         L₁                              L₂

    Link 2 about E: ``τ + m₂ g d₂ = 0`` (gravity's moment ``(d₂, 0, 0) × (0, 0, −m₂g)``
    is ``+m₂ g d₂`` about Y) ⇒ ``τ = −m₂ g d₂`` and the elbow driver's multiplier is
    ``λ = +m₂ g d₂``. Whole arm: ``F_z = (m₁ + m₂) g``, ``F_x = 0``,
    ``M_y = −g (m₁ d₁ + m₂ (L₁ + d₂))``.
    """
    g, (m1, m2), (l1, l2), (d1, d2) = 9.81, (2.0, 1.5), (0.30, 0.25), (0.13, 0.11)
    spec = nat.PlanarTreeSpec(
        (
            nat.PlanarSegment("upper", -1, "S", "E", l1, m1, (d1, 0.0), 0.02),
            nat.PlanarSegment("fore", 0, "E", "H", l2, m2, (d2, 0.0), 0.01),
        ),
        name="two_link_arm",
    )
    model = nat.build_natural_model(spec, gravity_mps2=g)
    z = np.array([0.0, 1.0, 0.0, 0.0])
    q, _ = nat.solve_position(model, z)
    eff = nat.inverse_dynamics(model, q, np.zeros(model.n_q))
    assert eff.multipliers[-1] == pytest.approx(m2 * g * d2, rel=1e-12)
    assert eff.joint_torque_Nm[0] == pytest.approx(-m2 * g * d2, rel=1e-12)
    np.testing.assert_allclose(eff.root_force_N, [0.0, (m1 + m2) * g], atol=1e-12)
    assert eff.root_moment_Nm == pytest.approx(-g * (m1 * d1 + m2 * (l1 + d2)), rel=1e-12)


def test_cross_product_form_gives_same_efforts():
    """Eq. (3.28) and the combined angle relation give the same driver multipliers."""
    spec = seven_segment_spec()
    # keep every angle away from ±90° so Eq. (3.28) is regular: a folded pose
    pose = np.array([0.1, 0.08, -0.4, 0.3, 0.2, -0.1, 2.8, -0.4, 0.5])
    z, zd, zdd = _drivers(pose, seed=2)(0.3)
    out = []
    for form in ("combined", "cross"):
        model = nat.build_natural_model(spec, angle_constraint=form)
        q, _ = nat.solve_position(model, z)
        qd = nat.solve_velocity(model, q, zd)
        qdd = nat.solve_acceleration(model, q, qd, zd, zdd)
        out.append(nat.inverse_dynamics(model, q, qdd).generalized)
    np.testing.assert_allclose(out[1], out[0], rtol=1e-10, atol=1e-10)


# ------------------------------------------------------------------------ bad inputs
def _seg(name, parent, prox, dist, length=0.4, mass=1.0, extra=()):
    return nat.PlanarSegment(name, parent, prox, dist, length, mass, (0.2, 0.0), 0.01, extra)


@pytest.mark.parametrize(
    ("segments", "match"),
    [
        ((), "no segments"),
        ((_seg("a", 0, "P", "Q"),), "must be the root"),
        ((_seg("a", -1, "P", "Q"), _seg("b", 0, "X", "R")), "'X' is not a point of its parent"),
        ((_seg("a", -1, "P", "Q"), _seg("b", 2, "Q", "R")), "parent index 2"),
        ((_seg("a", -1, "P", "Q"), _seg("b", 0, "Q", "P")), "'P' is already defined"),
        ((_seg("a", -1, "P", "Q", length=-0.1),), "length_m=-0.1"),
        ((_seg("a", -1, "P", "Q", mass=-1.0),), "mass_kg=-1.0"),
        ((_seg("a", -1, "P", "Q"), _seg("a", 0, "Q", "R")), "duplicated segment names"),
    ],
)
def test_inconsistent_spec_raises(segments, match):
    with pytest.raises(ValueError, match=match):
        nat.PlanarTreeSpec(segments, name="bad")


def test_extra_point_branching_matches_pinocchio():
    """A HAT carrying a child at an extra (off-axis) point, planar C07 Eq. (3.10)."""
    spec = nat.PlanarTreeSpec(
        (
            _seg("hat", -1, "hip", "head", length=0.8, mass=30.0, extra=(("shoulder", 0.5, 0.04),)),
            _seg("arm", 0, "shoulder", "elbow", length=0.3, mass=2.0),
            _seg("thigh", 0, "hip", "knee", mass=8.0),
        ),
        name="branch",
    )
    model, pmodel = nat.build_natural_model(spec), build_pinocchio_planar_model(spec)
    drivers = _drivers(np.array([0.0, 1.0, -1.5, 3.0, 3.1]), seed=4)
    traj = nat.inverse_dynamics_trajectory(model, drivers, np.linspace(0, 0.5, 26))
    data = pmodel.createData()
    tau = np.array([pin.rnea(pmodel, data, *drivers(t)) for t in traj.t_s])
    assert np.abs(traj.generalized - tau).max() <= 1e-8 * np.abs(tau).max()


def test_bad_numeric_inputs_raise():
    model = nat.build_natural_model(seven_segment_spec())
    with pytest.raises(ValueError, match=r"z: expected shape \(9,\)"):
        nat.solve_position(model, np.zeros(8))
    with pytest.raises(ValueError, match="angle_constraint"):
        nat.build_natural_model(seven_segment_spec(), angle_constraint="dot")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="coplanar"):
        nat.element_mass_matrix_3d(1.0, (0, 0, 0), (1, 1, 1), distal_local_m=(1, 1, 0))
    z = seven_segment_reference_pose()
    with pytest.raises(nat.ConvergenceError, match="did not converge in 1 iterations"):
        nat.solve_position(model, z, q0=nat.chain_configuration(model, z) + 0.1, max_iter=1)
